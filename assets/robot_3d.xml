<!-- A point robot in space: three slide joints (x, y, z), a sphere, one motor per joint.
     The body sits at the origin of the frame it is attached to, so qpos is the robot's
     position in that frame. Mass, damping and ctrlrange are set per scenario by nsb_mujoco.model. -->
<mujoco model="point_robot_3d">
  <worldbody>
    <body name="body">
      <inertial pos="0 0 0" mass="1" diaginertia="0.001 0.001 0.001"/>
      <joint name="x" type="slide" axis="1 0 0" damping="0"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0"/>
      <joint name="z" type="slide" axis="0 0 1" damping="0"/>
      <geom name="sphere" type="sphere" size="0.3" contype="0" conaffinity="0" rgba="0.2 0.5 0.9 1" mass="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="x" joint="x" gear="1" ctrllimited="true" ctrlrange="-100 100"/>
    <motor name="y" joint="y" gear="1" ctrllimited="true" ctrlrange="-100 100"/>
    <motor name="z" joint="z" gear="1" ctrllimited="true" ctrlrange="-100 100"/>
  </actuator>
</mujoco>
