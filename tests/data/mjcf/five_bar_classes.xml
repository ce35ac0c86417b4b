<mujoco model="five_bar_classes">
  <!-- A planar 5-bar (two cranks, two distal links) written the way Menagerie files are:
       <default> classes, childclass, angles in degrees (the compiler's default), joint ref,
       inertia from capsule geoms, a keyframe. The loop is closed by a connect between the two
       distal links' tips. -->
  <compiler angle="degree"/>
  <option gravity="0 0 -9.81"/>
  <default>
    <default class="link">
      <joint type="hinge" axis="0 1 0" damping="0.02" armature="0.001"/>
      <geom type="capsule" size="0.01" density="2700"/>
      <default class="crank">
        <joint damping="0.05"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="frame" euler="0 0 0" childclass="link">
      <body name="crank_left" pos="-0.05 0 0">
        <joint name="motor_left" class="crank" ref="-10"/>
        <geom fromto="0 0 0 0 0 0.1"/>
        <body name="distal_left" pos="0 0 0.1" euler="0 -35 0">
          <joint name="passive_left"/>
          <geom fromto="0 0 0 0.075 0 0.08"/>
        </body>
      </body>
      <body name="crank_right" pos="0.05 0 0">
        <joint name="motor_right" class="crank"/>
        <geom fromto="0 0 0 0 0 0.1"/>
        <body name="distal_right" pos="0 0 0.1">
          <joint name="passive_right" stiffness="0.3" springref="5"/>
          <geom fromto="0 0 0 -0.05 0 0.08"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="tips" body1="distal_left" body2="distal_right" anchor="0.075 0 0.08"/>
  </equality>
  <actuator>
    <motor name="left" joint="motor_left" gear="2"/>
    <position name="right" joint="motor_right" kp="5" kv="0.1"/>
  </actuator>
  <keyframe>
    <key name="bent" qpos="-5 3 2 -4"/>
  </keyframe>
</mujoco>
