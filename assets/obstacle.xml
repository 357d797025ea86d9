<!-- An obstacle: a sphere. nsb_mujoco.model makes the body mocap when the obstacle moves
     and sets the geom radius from the scenario. Visual only unless the scenario turns contacts on. -->
<mujoco model="obstacle">
  <worldbody>
    <body name="body">
      <geom name="sphere" type="sphere" size="0.5" contype="0" conaffinity="0" rgba="0.35 0.35 0.35 1" mass="0.001"/>
    </body>
  </worldbody>
</mujoco>
