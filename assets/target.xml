<!-- The moving target: a mocap body (its position is written every step from the scenario's motion). -->
<mujoco model="target">
  <worldbody>
    <body name="body" mocap="true">
      <geom name="marker" type="sphere" size="0.35" contype="0" conaffinity="0" rgba="0.9 0.15 0.15 1" mass="0.001"/>
    </body>
  </worldbody>
</mujoco>
