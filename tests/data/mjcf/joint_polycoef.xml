<mujoco model="joint_polycoef">
  <!-- A planar four-bar plus a second crank coupled to the first by a nonlinear polynomial
       (equality joint polycoef), driven through a fixed tendon by a general actuator. -->
  <compiler angle="radian"/>
  <worldbody>
    <body name="crank" pos="0 0 0">
      <joint name="crank" type="hinge" axis="1 0 0" damping="0.01"/>
      <inertial pos="0 0 0.05" mass="0.1" diaginertia="1e-4 1e-4 1e-5"/>
      <body name="coupler" pos="0 0 0.1">
        <joint name="coupler" type="hinge" axis="1 0 0"/>
        <inertial pos="0 0.06 0" mass="0.1" diaginertia="1e-5 1e-4 1e-4"/>
      </body>
    </body>
    <body name="follower" pos="0 0.12 0.1">
      <joint name="follower" type="hinge" axis="1 0 0" pos="0 0 -0.1"/>
      <inertial pos="0 0 -0.05" mass="0.1" diaginertia="1e-4 1e-4 1e-5"/>
    </body>
    <body name="second" pos="0 -0.1 0">
      <joint name="second" type="hinge" axis="1 0 0" ref="0.2"/>
      <inertial pos="0 0 0.04" mass="0.05" diaginertia="5e-5 5e-5 5e-6"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="pair">
      <joint joint="crank" coef="0.7"/>
      <joint joint="second" coef="0.3"/>
    </fixed>
  </tendon>
  <equality>
    <connect body1="follower" body2="coupler" anchor="0 0 0"/>
    <joint name="gear" joint1="second" joint2="crank" polycoef="0.05 0.8 0.3 -0.2 0"/>
  </equality>
  <actuator>
    <general name="drive" tendon="pair" gainprm="2" biastype="affine" biasprm="0.1 -3 -0.2"/>
  </actuator>
</mujoco>
