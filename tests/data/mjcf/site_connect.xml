<mujoco model="site_connect">
  <!-- A spatial four-bar whose loop is closed between two sites (connect site1/site2); the
       follower hangs from a ball joint, the crank axis is skew (axisangle). Angles in radians. -->
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0 0 0.2" axisangle="0 0 1 0.3">
      <body name="crank">
        <joint name="crank" type="hinge" axis="0.2 1 0.1"/>
        <inertial pos="0.05 0 0" mass="0.2" diaginertia="2e-4 3e-4 2e-4"/>
        <body name="coupler" pos="0.1 0 0">
          <joint name="coupler" type="ball" pos="0 0 0"/>
          <inertial pos="0.05 0 0.05" mass="0.1" diaginertia="1e-4 2e-4 1e-4"/>
          <site name="coupler_tip" pos="0.1 0 0.1"/>
        </body>
      </body>
      <body name="follower" pos="0.25 0 0">
        <joint name="follower" type="hinge" axis="0 1 0" pos="0 0 -0.05"/>
        <inertial pos="0 0 0.05" mass="0.15" diaginertia="2e-4 2e-4 1e-4"/>
        <site name="follower_tip" pos="-0.05 0 0.1"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect site1="follower_tip" site2="coupler_tip"/>
  </equality>
  <actuator>
    <motor name="crank" joint="crank"/>
    <motor name="follower" joint="follower"/>
  </actuator>
</mujoco>
