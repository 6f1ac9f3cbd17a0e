<mujoco>
  <!-- The Purdue hummingbird robot (see README.md for the source of every number). SI units.
       Included by hummingbird.xml (actuated pitch) and hummingbird_passive.xml (spring pitch hinge),
       which define the default class "pitch" and the actuators. -->
  <compiler angle="radian" autolimits="true"/>
  <!-- air at 20 C: 1.204 kg/m^3, 1.8e-5 Pa s; flapsim reads the density and turns MuJoCo's fluid model off -->
  <option timestep="1e-4" integrator="implicitfast" density="1.204" viscosity="1.8e-5"/>

  <default>
    <default class="hb">
      <geom contype="0" conaffinity="0" group="1"/>
      <default class="stroke">
        <!-- resonant drive spring 0.01338 N m/rad about mid-stroke; motor and gear inertia (approximate) -->
        <joint type="hinge" stiffness="0.01338" springref="0" armature="2e-6" range="-1.63 1.63"/>
      </default>
      <default class="deviation">
        <joint type="hinge" armature="2e-6" range="-0.3 0.3"/>
      </default>
      <default class="wing">
        <geom type="mesh" rgba="0.85 0.85 0.95 0.7"/>
      </default>
    </default>
  </default>

  <include file="hummingbird_wing.xml"/>


  <custom>
    <text name="flapsim.wing.left" data="body=wing_left; stroke=stroke_left; deviation=deviation_left;
          pitch=pitch_left; planform=edges; edges=hb_planform; strips=16; chord_axis=-1 0 0; span=0 1 0"/>
    <text name="flapsim.wing.right" data="body=wing_right; stroke=stroke_right; deviation=deviation_right;
          pitch=pitch_right; planform=edges; edges=hb_planform; strips=16; chord_axis=-1 0 0; span=0 -1 0"/>
  </custom>

  <worldbody>
    <body name="torso" pos="0 0 0.3" childclass="hb">
      <freejoint name="root"/>
      <!-- torso 10.907 g with the robot's inertia about its centre of mass -->
      <inertial pos="0 0 0" mass="0.010907" diaginertia="4.2381e-6 3.9702e-6 2.44095e-6"/>
      <geom name="torso" type="box" size="0.008 0.012 0.025" pos="0 0 -0.025" rgba="0.25 0.3 0.4 1"
            contype="1" conaffinity="1"/>
      <geom name="gearbox" type="box" size="0.006 0.016 0.004" pos="0 0 0.004" rgba="0.5 0.5 0.55 1"/>
      <site name="imu" pos="0 0 0" size="0.003"/>
      <!-- follows the vehicle's centre of mass from 0.5 m, front left, slightly above -->
      <camera name="track" mode="trackcom" pos="0.35 -0.35 0.15" xyaxes="0.707 0.707 0 -0.2 0.2 0.96"/>
      <body name="stroke_left" pos="0 0.015 0.008">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-11 1e-11 1e-11"/>
        <joint name="stroke_left" class="stroke" axis="0 0 1"/>
        <body name="deviation_left">
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-11 1e-11 1e-11"/>
          <joint name="deviation_left" class="deviation" axis="-1 0 0"/>
          <body name="wing_left">
            <!-- 0.7081 g leading-edge spar on the pitch axis + 0.0626 g membrane over the planform -->
            <inertial pos="-0.000885 0.034736 0" mass="0.0007707" diaginertia="3.1421e-7 9.567e-9 3.2377e-7"/>
            <joint name="pitch_left" class="pitch" axis="0 -1 0"/>
            <geom name="wing_left" class="wing" mesh="wing_left"/>
          </body>
        </body>
      </body>
      <body name="stroke_right" pos="0 -0.015 0.008">
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-11 1e-11 1e-11"/>
        <joint name="stroke_right" class="stroke" axis="0 0 -1"/>
        <body name="deviation_right">
          <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-11 1e-11 1e-11"/>
          <joint name="deviation_right" class="deviation" axis="1 0 0"/>
          <body name="wing_right">
            <inertial pos="-0.000885 -0.034736 0" mass="0.0007707" diaginertia="3.1421e-7 9.567e-9 3.2377e-7"/>
            <joint name="pitch_right" class="pitch" axis="0 -1 0"/>
            <geom name="wing_right" class="wing" mesh="wing_right"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <!-- the position measurement (motion capture): position and orientation of the IMU site -->
    <framepos name="position" objtype="site" objname="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- hovering at 0.3 m, wings at the start of a wingbeat (rear, pitched for the forward stroke) -->
    <key name="hover" qpos="0 0 0.3 1 0 0 0  1.2 0 0.7854  1.2 0 0.7854"/>
  </keyframe>
</mujoco>
