<mujoco model="hummingbird">
  <!-- Purdue hummingbird robot, actuated-pitch variant (default) -->
  <include file="hummingbird_common.xml"/>
  <default>
    <default class="pitch">
      <!-- pitch driven by a servo within the passive hinge limits pi/2 +- 0.785 rad -->
      <joint type="hinge" armature="1e-8" range="0.7854 2.3562"/>
    </default>
  </default>
  <actuator>
    <!-- each driven joint: PD servo on the commanded angle and rate, plus a feed-forward motor
         (gear 1: the controller sends armature * acceleration + spring torque) -->
    <position name="stroke_left_p" joint="stroke_left" kp="13" ctrlrange="-1.63 1.63"/>
    <velocity name="stroke_left_v" joint="stroke_left" kv="0.013"/>
    <motor name="stroke_left_a" joint="stroke_left" gear="1"/>
    <position name="stroke_right_p" joint="stroke_right" kp="13" ctrlrange="-1.63 1.63"/>
    <velocity name="stroke_right_v" joint="stroke_right" kv="0.013"/>
    <motor name="stroke_right_a" joint="stroke_right" gear="1"/>
    <position name="deviation_left_p" joint="deviation_left" kp="13" ctrlrange="-0.3 0.3"/>
    <velocity name="deviation_left_v" joint="deviation_left" kv="0.013"/>
    <motor name="deviation_left_a" joint="deviation_left" gear="1"/>
    <position name="deviation_right_p" joint="deviation_right" kp="13" ctrlrange="-0.3 0.3"/>
    <velocity name="deviation_right_v" joint="deviation_right" kv="0.013"/>
    <motor name="deviation_right_a" joint="deviation_right" gear="1"/>
    <position name="pitch_left_p" joint="pitch_left" kp="0.3" ctrlrange="0.7854 2.3562"/>
    <velocity name="pitch_left_v" joint="pitch_left" kv="0.0003"/>
    <motor name="pitch_left_a" joint="pitch_left" gear="1"/>
    <position name="pitch_right_p" joint="pitch_right" kp="0.3" ctrlrange="0.7854 2.3562"/>
    <velocity name="pitch_right_v" joint="pitch_right" kv="0.0003"/>
    <motor name="pitch_right_a" joint="pitch_right" gear="1"/>
  </actuator>
</mujoco>
