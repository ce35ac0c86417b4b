<mujoco model="weld_relpose">
  <!-- A three-joint chain whose end is welded to a fixed bracket with an explicit relpose that
       does NOT hold at qpos0 (the compiler keeps it): the closure must be found by projection. -->
  <worldbody>
    <body name="bracket" pos="0.4 0 0.3" euler="0 30 0"/>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 1 0"/>
      <joint name="s1" type="slide" axis="0 0 1"/>
      <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <body name="l2" pos="0.2 0 0">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.005 0.005 0.005"/>
        <body name="l3" pos="0.2 0 0">
          <joint name="j3" type="hinge" axis="0 1 0"/>
          <inertial pos="0.05 0 0" mass="0.2" diaginertia="0.002 0.002 0.002"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <weld name="grip" body1="l3" body2="bracket" relpose="0.02 0 -0.01 0.9990482 0 0.0436194 0"/>
  </equality>
  <actuator>
    <motor joint="j1"/>
    <motor joint="s1"/>
  </actuator>
</mujoco>
