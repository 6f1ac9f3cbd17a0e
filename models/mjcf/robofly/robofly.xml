<mujoco model="robofly">
  <!-- Dickinson's Robofly: one scaled Drosophila wing in mineral oil, servo-driven (see README.md).
       SI units throughout. -->
  <compiler angle="radian" autolimits="true"/>
  <!-- mineral oil: density 880 kg/m^3, kinematic viscosity 1.15e-4 m^2/s (dynamic 0.101 Pa s);
       flapsim reads the density and switches MuJoCo's own fluid model off -->
  <option timestep="0.006" integrator="implicitfast" gravity="0 0 0" density="880" viscosity="0.101"/>

  <default>
    <default class="robofly">
      <joint type="hinge" damping="0" armature="0.05"/>
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
  </default>

  <asset>
    <!-- the planform of flapsim's Planform.drosophila(R=0.25): 46 outline points, 2.3 mm thick;
         x towards the leading edge, y along the span from the stroke axis -->
    <mesh name="wing" vertex="0.00000 0.02467 0.00115  0.00143 0.02572 0.00115  0.00511 0.02885 0.00115  0.00957 0.03400 0.00115  0.01328 0.04107 0.00115  0.01543 0.04994 0.00115  0.01631 0.06044 0.00115  0.01702 0.07236 0.00115  0.01867 0.08550 0.00115  0.02176 0.09961 0.00115  0.02586 0.11441 0.00115  0.02994 0.12965 0.00115  0.03296 0.14502 0.00115  0.03446 0.16026 0.00115  0.03462 0.17506 0.00115  0.03392 0.18917 0.00115  0.03264 0.20231 0.00115  0.03052 0.21423 0.00115  0.02696 0.22473 0.00115  0.02152 0.23360 0.00115  0.01458 0.24067 0.00115  0.00744 0.24582 0.00115  0.00202 0.24895 0.00115  0.00000 0.25000 0.00115  -0.00207 0.24895 0.00115  -0.00788 0.24582 0.00115  -0.01618 0.24067 0.00115  -0.02533 0.23360 0.00115  -0.03376 0.22473 0.00115  -0.04045 0.21423 0.00115  -0.04522 0.20231 0.00115  -0.04863 0.18917 0.00115  -0.05165 0.17506 0.00115  -0.05502 0.16026 0.00115  -0.05872 0.14502 0.00115  -0.06186 0.12965 0.00115  -0.06289 0.11441 0.00115  -0.06032 0.09961 0.00115  -0.05348 0.08550 0.00115  -0.04299 0.07236 0.00115  -0.03064 0.06044 0.00115  -0.01880 0.04994 0.00115  -0.00947 0.04107 0.00115  -0.00361 0.03400 0.00115  -0.00088 0.02885 0.00115  -0.00009 0.02572 0.00115  0.00000 0.02467 -0.00115  0.00143 0.02572 -0.00115  0.00511 0.02885 -0.00115  0.00957 0.03400 -0.00115  0.01328 0.04107 -0.00115  0.01543 0.04994 -0.00115  0.01631 0.06044 -0.00115  0.01702 0.07236 -0.00115  0.01867 0.08550 -0.00115  0.02176 0.09961 -0.00115  0.02586 0.11441 -0.00115  0.02994 0.12965 -0.00115  0.03296 0.14502 -0.00115  0.03446 0.16026 -0.00115  0.03462 0.17506 -0.00115  0.03392 0.18917 -0.00115  0.03264 0.20231 -0.00115  0.03052 0.21423 -0.00115  0.02696 0.22473 -0.00115  0.02152 0.23360 -0.00115  0.01458 0.24067 -0.00115  0.00744 0.24582 -0.00115  0.00202 0.24895 -0.00115  0.00000 0.25000 -0.00115  -0.00207 0.24895 -0.00115  -0.00788 0.24582 -0.00115  -0.01618 0.24067 -0.00115  -0.02533 0.23360 -0.00115  -0.03376 0.22473 -0.00115  -0.04045 0.21423 -0.00115  -0.04522 0.20231 -0.00115  -0.04863 0.18917 -0.00115  -0.05165 0.17506 -0.00115  -0.05502 0.16026 -0.00115  -0.05872 0.14502 -0.00115  -0.06186 0.12965 -0.00115  -0.06289 0.11441 -0.00115  -0.06032 0.09961 -0.00115  -0.05348 0.08550 -0.00115  -0.04299 0.07236 -0.00115  -0.03064 0.06044 -0.00115  -0.01880 0.04994 -0.00115  -0.00947 0.04107 -0.00115  -0.00361 0.03400 -0.00115  -0.00088 0.02885 -0.00115  -0.00009 0.02572 -0.00115"/>
  </asset>

  <custom>
    <text name="flapsim.wing.robofly" data="body=wing; stroke=stroke; deviation=deviation; pitch=pitch;
          planform=drosophila; R=0.25; r_inactive=0.06; strips=20; chord_axis=-1 0 0; span=0 1 0; up=0 0 1"/>
  </custom>

  <worldbody>
    <!-- a view of the whole stroke from the side and above: 1.08 m from the stroke axis, 34 deg down -->
    <camera name="side" pos="0.9 0 0.6" xyaxes="0 1 0 -0.555 0 0.832" fovy="45"/>
    <body name="gearbox" pos="0 0 0" childclass="robofly">
      <geom name="gearbox" type="box" size="0.03 0.02 0.03" pos="0 0 0.05" rgba="0.3 0.3 0.35 1"/>
      <body name="stroke_arm">
        <inertial pos="0 0 0" mass="0.2" diaginertia="1e-4 1e-4 1e-4"/>
        <joint name="stroke" axis="0 0 1" range="-2.0 2.0"/>
        <geom name="stroke_shaft" type="cylinder" size="0.006 0.02" pos="0 0 0.02" rgba="0.6 0.6 0.6 1"/>
        <body name="deviation_arm">
          <inertial pos="0 0 0" mass="0.1" diaginertia="1e-5 1e-5 1e-5"/>
          <joint name="deviation" axis="-1 0 0" range="-0.8 0.8"/>
          <body name="wing">
            <!-- 2.3 mm acrylic (1190 kg/m^3, approximate) over the 0.01497 m^2 planform: 0.0410 kg;
                 centre at the area centroid; inertia of the thin plate of that outline about it
                 (the small product of inertia, 6e-6 kg m^2, is neglected) -->
            <inertial pos="-0.01101 0.14417 0" mass="0.0410" diaginertia="1.135e-4 2.25e-5 1.360e-4"/>
            <joint name="pitch" axis="0 -1 0" range="-0.5 3.6" armature="0.01"/>
            <geom name="wing" type="mesh" mesh="wing" rgba="0.85 0.8 0.55 0.8"/>
            <geom name="sensor_root" type="cylinder" size="0.008 0.03" pos="0 0.03 0" euler="1.5708 0 0"
                  rgba="0.4 0.4 0.4 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- each joint: PD servo on the commanded angle and rate, plus feed-forward of the commanded
         acceleration times the joint's armature (the gearbox's reflected inertia) -->
    <position name="stroke_p" joint="stroke" kp="500" ctrlrange="-2.0 2.0"/>
    <velocity name="stroke_v" joint="stroke" kv="10"/>
    <motor name="stroke_a" joint="stroke" gear="0.05"/>
    <position name="deviation_p" joint="deviation" kp="500" ctrlrange="-0.8 0.8"/>
    <velocity name="deviation_v" joint="deviation" kv="10"/>
    <motor name="deviation_a" joint="deviation" gear="0.05"/>
    <position name="pitch_p" joint="pitch" kp="100" ctrlrange="-0.5 3.6"/>
    <velocity name="pitch_v" joint="pitch" kv="2"/>
    <motor name="pitch_a" joint="pitch" gear="0.01"/>
  </actuator>

  <keyframe>
    <!-- start of the paper's run: the wing at the rear end of the stroke (theta = +80 deg),
         already rotated for the forward stroke (beta = 45 deg) -->
    <key name="start" qpos="1.3962634 0 0.7853982"/>
  </keyframe>
</mujoco>
