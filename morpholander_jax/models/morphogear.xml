<mujoco model="morphogear">
  <!--
    MorphoGear leader ("MorphoLander" landing platform), after Karaf et al., MorphoLander.
    Base: two 3 mm carbon disks (radius 0.22 m, 4 cm apart) carrying six hexacopter arms, modelled
    as mass only (visual geoms, no contact). Two landing pads of 20 cm diameter on top, at y = +-0.11.
    Four legs of 3 DoF: a shoulder joint whose axis is perpendicular to the central axis (tangential,
    it swings the leg in its vertical radial plane and carries the body weight), a hip joint about
    the radial axis (abduction; levelling keeps it at 0) and a knee (tangential). Servos are
    Dynamixel-like position actuators with their stall torques (12 V, Robotis e-manual) as force
    limits: MX-28 (2.5 N m) at the shoulder, MX-106 (8.4 N m) at the hip, MX-64 (6.0 N m) at the
    knee; servo masses 77 g (MX-28, counted in the base), 153 g (MX-106) and 126 g (MX-64).
    Total mass 3.0 kg. The levelling reads the shoulder load (actuator force / 2.5 N m); with the
    feet 3.5 cm outside the shoulders the standing load is about 4 % of stall, as the paper reports.
    Contacts: feet are spheres (MJX has hfield-sphere, not hfield-cylinder), contype 0 /
    conaffinity 1 so they touch only the terrain. Base and pads are boxes with contype 0 /
    conaffinity 2 so they touch only the followers. Links and disks are visual.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <default class="leader_visual">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
      <default class="servo"><geom type="box" rgba="0.1 0.1 0.1 1"/></default>
      <default class="link"><geom type="capsule" size="0.008" rgba="0.9 0.9 0.85 1"/></default>
      <default class="arm"><geom type="capsule" size="0.01" rgba="0.1 0.1 0.1 1"/></default>
      <default class="rotor"><geom type="cylinder" size="0.12 0.002" rgba="0.7 0.7 0.7 0.3"/></default>
      <default class="disk"><geom type="cylinder" size="0.22 0.0015" rgba="0.05 0.05 0.05 1"/></default>
    </default>
    <default class="foot">
      <geom type="sphere" size="0.015" contype="0" conaffinity="1" mass="0.01" friction="1.0 0.005 0.0001"
            rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="leader_collision">
      <geom type="box" contype="0" conaffinity="2" mass="0" group="3"/>
    </default>
    <default class="leg_joint">
      <joint type="hinge" armature="0.005" damping="0.5"/>
      <default class="shoulder"><joint axis="0 -1 0" range="-1.5 1.5"/></default>
      <default class="hip"><joint axis="1 0 0" range="-0.8 0.8"/></default>
      <default class="knee"><joint axis="0 -1 0" range="-2.8 0.5"/></default>
    </default>
    <default class="mx28"><position kp="30" forcerange="-2.5 2.5"/></default>
    <default class="mx106"><position kp="60" forcerange="-8.4 8.4"/></default>
    <default class="mx64"><position kp="60" forcerange="-6.0 6.0"/></default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.185" childclass="leader_visual">
      <freejoint name="root"/>
      <inertial pos="0 0 0.02" mass="1.524" diaginertia="0.03 0.03 0.05"/>
      <geom class="disk" pos="0 0 0"/>
      <geom class="disk" pos="0 0 0.04"/>
      <geom class="arm" fromto="0.0866 0.0500 0.02 0.3637 0.2100 0.02"/>
      <geom class="rotor" pos="0.3637 0.2100 0.05"/>
      <geom class="arm" fromto="0.0000 0.1000 0.02 0.0000 0.4200 0.02"/>
      <geom class="rotor" pos="0.0000 0.4200 0.05"/>
      <geom class="arm" fromto="-0.0866 0.0500 0.02 -0.3637 0.2100 0.02"/>
      <geom class="rotor" pos="-0.3637 0.2100 0.05"/>
      <geom class="arm" fromto="-0.0866 -0.0500 0.02 -0.3637 -0.2100 0.02"/>
      <geom class="rotor" pos="-0.3637 -0.2100 0.05"/>
      <geom class="arm" fromto="-0.0000 -0.1000 0.02 -0.0000 -0.4200 0.02"/>
      <geom class="rotor" pos="-0.0000 -0.4200 0.05"/>
      <geom class="arm" fromto="0.0866 -0.0500 0.02 0.3637 -0.2100 0.02"/>
      <geom class="rotor" pos="0.3637 -0.2100 0.05"/>
      <geom name="base" class="leader_collision" pos="0 0 0.02" size="0.16 0.16 0.0215"/>
      <geom name="pad0" class="leader_collision" pos="0 0.11 0.0445" size="0.0886 0.0886 0.003" rgba="0.2 0.8 0.2 1"/>
      <geom name="pad1" class="leader_collision" pos="0 -0.11 0.0445" size="0.0886 0.0886 0.003" rgba="0.8 0.2 0.2 1"/>
      <geom class="leader_visual" type="cylinder" pos="0 0.11 0.0445" size="0.1 0.003" rgba="0.2 0.8 0.2 1"/>
      <geom class="leader_visual" type="cylinder" pos="0 -0.11 0.0445" size="0.1 0.003" rgba="0.8 0.2 0.2 1"/>
      <site name="imu" pos="0 0 0"/>
      <site name="pad0" pos="0 0.11 0.0475"/>
      <site name="pad1" pos="0 -0.11 0.0475"/>
    <!-- leg0: front-left, 45 deg -->
    <body name="leg0_thigh" pos="0.127279 0.127279 -0.01" euler="0 0 0.785398">
      <joint name="leg0_shoulder" class="shoulder"/>
      <joint name="leg0_hip" class="hip"/>
      <geom class="servo" size="0.02 0.014 0.017" mass="0.153"/>
      <geom class="link" fromto="0 0 0 0.11 0 0" mass="0.04"/>
      <body name="leg0_shin" pos="0.11 0 0">
        <joint name="leg0_knee" class="knee"/>
        <geom class="servo" size="0.018 0.013 0.016" mass="0.126"/>
        <geom class="link" fromto="0 0 0 0.12 0 0" mass="0.04"/>
        <geom name="leg0_foot" class="foot" pos="0.12 0 0"/>
        <site name="leg0_foot" pos="0.12 0 0"/>
      </body>
    </body>
    <!-- leg1: back-left, 135 deg -->
    <body name="leg1_thigh" pos="-0.127279 0.127279 -0.01" euler="0 0 2.356194">
      <joint name="leg1_shoulder" class="shoulder"/>
      <joint name="leg1_hip" class="hip"/>
      <geom class="servo" size="0.02 0.014 0.017" mass="0.153"/>
      <geom class="link" fromto="0 0 0 0.11 0 0" mass="0.04"/>
      <body name="leg1_shin" pos="0.11 0 0">
        <joint name="leg1_knee" class="knee"/>
        <geom class="servo" size="0.018 0.013 0.016" mass="0.126"/>
        <geom class="link" fromto="0 0 0 0.12 0 0" mass="0.04"/>
        <geom name="leg1_foot" class="foot" pos="0.12 0 0"/>
        <site name="leg1_foot" pos="0.12 0 0"/>
      </body>
    </body>
    <!-- leg2: back-right, -135 deg -->
    <body name="leg2_thigh" pos="-0.127279 -0.127279 -0.01" euler="0 0 -2.356194">
      <joint name="leg2_shoulder" class="shoulder"/>
      <joint name="leg2_hip" class="hip"/>
      <geom class="servo" size="0.02 0.014 0.017" mass="0.153"/>
      <geom class="link" fromto="0 0 0 0.11 0 0" mass="0.04"/>
      <body name="leg2_shin" pos="0.11 0 0">
        <joint name="leg2_knee" class="knee"/>
        <geom class="servo" size="0.018 0.013 0.016" mass="0.126"/>
        <geom class="link" fromto="0 0 0 0.12 0 0" mass="0.04"/>
        <geom name="leg2_foot" class="foot" pos="0.12 0 0"/>
        <site name="leg2_foot" pos="0.12 0 0"/>
      </body>
    </body>
    <!-- leg3: front-right, -45 deg -->
    <body name="leg3_thigh" pos="0.127279 -0.127279 -0.01" euler="0 0 -0.785398">
      <joint name="leg3_shoulder" class="shoulder"/>
      <joint name="leg3_hip" class="hip"/>
      <geom class="servo" size="0.02 0.014 0.017" mass="0.153"/>
      <geom class="link" fromto="0 0 0 0.11 0 0" mass="0.04"/>
      <body name="leg3_shin" pos="0.11 0 0">
        <joint name="leg3_knee" class="knee"/>
        <geom class="servo" size="0.018 0.013 0.016" mass="0.126"/>
        <geom class="link" fromto="0 0 0 0.12 0 0" mass="0.04"/>
        <geom name="leg3_foot" class="foot" pos="0.12 0 0"/>
        <site name="leg3_foot" pos="0.12 0 0"/>
      </body>
    </body>
    </body>
  </worldbody>
  <actuator>
    <position name="leg0_shoulder" class="mx28" joint="leg0_shoulder"/>
    <position name="leg0_hip" class="mx106" joint="leg0_hip"/>
    <position name="leg0_knee" class="mx64" joint="leg0_knee"/>
    <position name="leg1_shoulder" class="mx28" joint="leg1_shoulder"/>
    <position name="leg1_hip" class="mx106" joint="leg1_hip"/>
    <position name="leg1_knee" class="mx64" joint="leg1_knee"/>
    <position name="leg2_shoulder" class="mx28" joint="leg2_shoulder"/>
    <position name="leg2_hip" class="mx106" joint="leg2_hip"/>
    <position name="leg2_knee" class="mx64" joint="leg2_knee"/>
    <position name="leg3_shoulder" class="mx28" joint="leg3_shoulder"/>
    <position name="leg3_hip" class="mx106" joint="leg3_hip"/>
    <position name="leg3_knee" class="mx64" joint="leg3_knee"/>
  </actuator>
</mujoco>
