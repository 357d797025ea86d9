<!-- The scene: options, a grid floor, lights and named cameras. Robots, target and obstacles
     are attached to it by nsb_mujoco.model. Gravity is off (the paper's plant has g = 0). -->
<mujoco model="nsb_scene">
  <option timestep="0.001" gravity="0 0 0" integrator="Euler"/>
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.93 0.93 0.93" rgb2="0.85 0.85 0.85" width="512" height="512" mark="edge" markrgb="0.7 0.7 0.7"/>
    <material name="grid" texture="grid" texrepeat="40 40" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 40" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="100 100 0.1" pos="0 0 -12" material="grid" contype="0" conaffinity="0"/>
    <camera name="top" pos="0 0 60" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="iso" pos="30 -30 25" xyaxes="0.707 0.707 0 -0.4 0.4 0.825" fovy="45"/>
  </worldbody>
</mujoco>
