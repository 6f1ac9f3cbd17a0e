<mujoco model="hummingbird_passive">
  <!-- Purdue hummingbird robot, passive-pitch variant: the pitch hinge is a torsional spring -->
  <include file="hummingbird_common.xml"/>
  <default>
    <default class="pitch">
      <!-- passive pitch hinge: torsional spring about the vertical, limits pi/2 +- 0.785 rad (approximate stiffness);
           the stops are stiff (limit time constant 0.5 ms, MuJoCo default 20 ms): a 34 Hz wing hits them every
           half-beat, and the default let it pass 0.37 rad beyond them -->
      <joint type="hinge" stiffness="4e-3" springref="1.5708" damping="1e-6" armature="1e-8" range="0.7854 2.3562"
             solreflimit="0.0005 1"/>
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
  </actuator>
</mujoco>
