<mujoco model="morpholander_scene">
  <!--
    The MorphoLander scene: heightfield terrain, the MorphoGear leader at the origin and two
    Crazyflie followers (cf0, cf1) on the ground 1.5 m away, 75 cm apart (the paper's even-terrain
    start). morpholander_jax.sim.scene builds the same scene for any number of followers.
    Terrain: 64 x 64 samples over 3.2 m x 3.2 m (5 cm), heights = hfield_data * 0.15 m; only the
    data vary per world (MJX keeps nrow, ncol and size static). contype 1 / conaffinity 0: the
    terrain touches the feet and the followers, nothing else.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="pyramidal" solver="Newton" iterations="4" ls_iterations="8">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="4M"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <model name="crazyflie" file="crazyflie.xml"/>
    <model name="morphogear" file="morphogear.xml"/>
    <hfield name="terrain" nrow="64" ncol="64" size="1.6 1.6 0.15 0.05"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.45 0.4 0.35" rgb2="0.5 0.45 0.4" width="256" height="256"/>
    <material name="ground" texture="grid" texrepeat="16 16"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="terrain" type="hfield" hfield="terrain" contype="1" conaffinity="0" material="ground"
          friction="1.0 0.005 0.0001"/>
    <camera name="overview" pos="2.6 -2.2 1.8" xyaxes="0.65 0.76 0 -0.35 0.3 0.89"/>
    <attach model="morphogear" body="base" prefix="leader/"/>
    <frame pos="1.5 0.375 0">
      <attach model="crazyflie" body="crazyflie" prefix="cf0/"/>
    </frame>
    <frame pos="1.5 -0.375 0">
      <attach model="crazyflie" body="crazyflie" prefix="cf1/"/>
    </frame>
  </worldbody>
</mujoco>
