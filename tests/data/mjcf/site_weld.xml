<mujoco model="site_weld">
  <!-- A spatial chain (ball, two hinges, two hinges with offsets) whose tip site is welded to a
       site of a fixed, rotated bracket (site form: the two sites' frames coincide). The bracket
       is 2 cm short of the stretched chain at qpos0: the weld closes with the chain bent. -->
  <worldbody>
    <body name="bracket" pos="0.43 0.01 0.1" euler="30 0 -20">
      <site name="s_bracket" pos="0 0.004 0.005" euler="2 3 -1"/>
    </body>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" type="ball"/>
      <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.02 0.03"/>
      <body name="l2" pos="0.2 0 0">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <joint name="j2b" type="hinge" axis="1 0 0" pos="0.01 0 0"/>
        <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.005 0.006 0.007"/>
        <body name="l3" pos="0.2 0 0">
          <joint name="j3" type="hinge" axis="0 0 1"/>
          <joint name="j3b" type="hinge" axis="0 1 0" pos="0 0 0.02"/>
          <inertial pos="0.05 0 0" mass="0.2" diaginertia="0.002 0.003 0.002"/>
          <site name="s_tip" pos="0.05 0.01 0" euler="30 0 -20"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <weld site1="s_tip" site2="s_bracket"/>
  </equality>
  <actuator>
    <motor name="elbow" joint="j2" gear="3"/>
  </actuator>
</mujoco>
