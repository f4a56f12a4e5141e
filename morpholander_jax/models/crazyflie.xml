<mujoco model="crazyflie">
  <!--
    Bitcraze Crazyflie 2.1 follower.
    Mass 0.027 kg and diagonal inertia (2.3951e-5, 2.3951e-5, 3.2347e-5) kg m^2: MuJoCo Menagerie
    bitcraze_crazyflie_2 (system identification by Landry, 2015); gym-pybullet-drones cf2x uses the
    same mass. Rotors in X configuration at 46 mm from the centre (firmware ARM_LENGTH), i.e.
    0.0325 m per axis (drone-models cf2x_L250 L = 0.03253).
    Motor numbering and layout follow the firmware's legacy X mixer: M1 front-right, M2 back-right,
    M3 back-left, M4 front-left. M1/M3 spin counter-clockwise (reaction torque -z), M2/M4 clockwise
    (+z), so a positive yaw command (more M2/M4) yaws the body counter-clockwise.
    Each rotor is one actuator: ctrl = commanded thrust [N]; first-order lag (dyntype filter,
    dynprm = time constant 0.03 s, drone-models cf2x_L250 thrust_tau); force along the rotor axis and
    yaw torque = 0.00735 N m per N of thrust (drone-models cf2x_L250 thrust2torque). ctrlrange caps
    one rotor at 0.16 N, above the 0.148 N that PWM 65535 gives through control/motors.py.
    Collision: four spheres (r 6 mm) under the motor mounts, where the real drone stands; their
    bottoms are 12 mm below the centre, as the hull's. Box collisions cost far more in MJX: on 2 CPU
    cores, 64 worlds, a box hull gives 1.5e3 team steps/s and these spheres 3.5e3. The hull box is
    visual only (group 3) and names the drone's half height.
    contype 2 / conaffinity 1: the feet touch the terrain (contype 1) and the leader's pads and
    base (conaffinity 2), never another follower or the leader's feet.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <default class="cf_visual">
      <geom contype="0" conaffinity="0" group="1" mass="0" rgba="0.15 0.15 0.15 1"/>
    </default>
    <default class="cf_foot">
      <geom type="sphere" size="0.006" contype="2" conaffinity="1" mass="0" friction="1.0 0.005 0.0001"
            rgba="0.2 0.4 0.9 0.4" group="3"/>
    </default>
    <default class="cf_rotor">
      <general dyntype="filter" dynprm="0.03" gainprm="1" ctrlrange="0 0.16"/>
    </default>
  </default>
  <worldbody>
    <body name="crazyflie" pos="0 0 0.012">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="2.3951e-5 2.3951e-5 3.2347e-5"/>
      <geom name="hull" type="box" size="0.04 0.04 0.012" contype="0" conaffinity="0" mass="0"
            rgba="0.2 0.4 0.9 0.4" group="3"/>
      <geom name="foot1" class="cf_foot" pos="0.0325 -0.0325 -0.006"/>
      <geom name="foot2" class="cf_foot" pos="-0.0325 -0.0325 -0.006"/>
      <geom name="foot3" class="cf_foot" pos="-0.0325 0.0325 -0.006"/>
      <geom name="foot4" class="cf_foot" pos="0.0325 0.0325 -0.006"/>
      <geom class="cf_visual" type="box" size="0.015 0.025 0.004"/>
      <geom class="cf_visual" type="capsule" size="0.003" fromto="-0.0325 -0.0325 0 0.0325 0.0325 0"/>
      <geom class="cf_visual" type="capsule" size="0.003" fromto="-0.0325 0.0325 0 0.0325 -0.0325 0"/>
      <geom class="cf_visual" type="cylinder" size="0.0231 0.001" pos="0.0325 -0.0325 0.006" rgba="0.9 0.2 0.2 0.6"/>
      <geom class="cf_visual" type="cylinder" size="0.0231 0.001" pos="-0.0325 -0.0325 0.006" rgba="0.8 0.8 0.8 0.6"/>
      <geom class="cf_visual" type="cylinder" size="0.0231 0.001" pos="-0.0325 0.0325 0.006" rgba="0.8 0.8 0.8 0.6"/>
      <geom class="cf_visual" type="cylinder" size="0.0231 0.001" pos="0.0325 0.0325 0.006" rgba="0.9 0.2 0.2 0.6"/>
      <site name="imu" pos="0 0 0"/>
      <site name="m1" pos="0.0325 -0.0325 0.006"/>
      <site name="m2" pos="-0.0325 -0.0325 0.006"/>
      <site name="m3" pos="-0.0325 0.0325 0.006"/>
      <site name="m4" pos="0.0325 0.0325 0.006"/>
    </body>
  </worldbody>
  <actuator>
    <general name="m1" class="cf_rotor" site="m1" gear="0 0 1 0 0 -0.00735"/>
    <general name="m2" class="cf_rotor" site="m2" gear="0 0 1 0 0 0.00735"/>
    <general name="m3" class="cf_rotor" site="m3" gear="0 0 1 0 0 -0.00735"/>
    <general name="m4" class="cf_rotor" site="m4" gear="0 0 1 0 0 0.00735"/>
  </actuator>
</mujoco>
