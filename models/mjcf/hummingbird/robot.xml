<mujoco model="hummingbird_robot">
  <!-- The Purdue hummingbird robot as built: a DC motor per side driving the stroke spring at resonance,
       a free pitch hinge with stops, the leading-edge hardware on the stroke joint (it does not pitch).
       Every number is from purdue-biorobotics/flappy (see README.md, "The robot", for file and entry):
         masses, inertias, link frames: flappy/urdf/fwmav/flapper_sc_nominal.urdf;
         stroke-plane offset 23.7357 mm, shoulder width 13.95 mm, spring 0.0133 N m/rad, stroke stops
         +-1.63 rad, pitch stops +-0.785 rad, motor constants: flappy/envs/config/mav_config_list.json, entry 0;
         the motor law: flappy/envs/fwmav/fwmav.py (class Actuator), flappy/envs/fwmav/Actuator.cpp.
       SI units; the frames are the URDF's (x forward, z up, the stroke axis along z). -->
  <compiler angle="radian" autolimits="true"/>
  <!-- air at 20 C: 1.204 kg/m^3, 1.8e-5 Pa s; flapsim reads the density and turns MuJoCo's fluid model off -->
  <!-- timestep 1/(34 Hz x 294): a whole number of steps per wingbeat, so that the stepped simulation is
       periodic over one wingbeat (at 1e-4 s a wingbeat was 294.12 steps and the wake never repeated) -->
  <option timestep="0.00010004001600640257" integrator="implicitfast" density="1.204" viscosity="1.8e-5"/>
  <include file="hummingbird_wing.xml"/>

  <default>
    <default class="robot">
      <geom contype="0" conaffinity="0" group="1"/>
      <default class="stroke">
        <!-- the resonant drive: spring 0.0133 N m/rad about mid-stroke 0 (config entry 0), stops +-1.63 rad;
             the URDF's joint damping 8e-9 and friction 1e-9 plus the motor's, reflected through the
             gear (N = 10, efficiency 0.85): rotor inertia 7.03e-10 N^2 eta = 5.9755e-8 kg m^2, viscous
             9.74e-9 N^2 eta = 8.279e-7 N m s, Coulomb 2e-5 N eta = 1.7e-4 N m -->
        <joint type="hinge" stiffness="0.0133" springref="0" range="-1.63 1.63" armature="5.9755e-8"
               damping="8.359e-7" frictionloss="1.70001e-4"/>
      </default>
      <default class="pitch">
        <!-- the free wing hinge: no spring, stops +-0.785 rad about the vertical (paper angle pi/2), URDF
             damping 1e-9 and friction 1e-8; stiff stops (limit time constant 0.3 ms, three timesteps: a 34 Hz wing meets them every half-beat; 0.5 ms let it pass 0.07 rad beyond, 0.2 ms chattered) -->
        <joint type="hinge" range="0.7854 2.3562" damping="1e-9" frictionloss="1e-8" solreflimit="0.0003 1"/>
      </default>
      <default class="wing">
        <geom type="mesh" rgba="0.85 0.85 0.95 0.7"/>
      </default>
      <default class="motor">
        <!-- the DC motor and gear on the stroke joint, voltage in (ctrl, V, within the 18 V supply):
             torque = N eta K_t (V - K_t N qdot) / R = 1.1996e-3 V - 2.0993e-5 qdot  (N m), with K_t 1.75e-3
             N m/A, R 12.4 ohm, N 10, eta 0.85; its inertia, damping and friction are the joint's (above) -->
        <general gaintype="fixed" gainprm="1.19960e-3" biastype="affine" biasprm="0 0 -2.09929e-5"
                 ctrlrange="-18 18"/>
      </default>
    </default>
  </default>

  <custom>
    <text name="flapsim.wing.left" data="body=wing_left; stroke=stroke_left; pitch=pitch_left; planform=edges;
          edges=hb_planform; strips=16; chord_axis=-1 0 0; span=0 1 0"/>
    <text name="flapsim.wing.right" data="body=wing_right; stroke=stroke_right; pitch=pitch_right; planform=edges;
          edges=hb_planform; strips=16; chord_axis=-1 0 0; span=0 -1 0"/>
  </custom>

  <worldbody>
    <body name="torso" pos="0 0 0.3" childclass="robot">
      <freejoint name="root"/>
      <!-- torso 10.9067 g, its centre of mass and full inertia (URDF link torso) -->
      <inertial pos="0.0001797 0.0000008 -0.0013998" mass="0.0109067"
                fullinertia="4.2381285e-6 3.9701646e-6 2.4409505e-6 -7.68896e-11 1.655e-11 3.011e-13"/>
      <geom name="torso" type="box" size="0.008 0.012 0.025" pos="0 0 -0.02" rgba="0.25 0.3 0.4 1"
            contype="1" conaffinity="1" mass="0"/>
      <geom name="gearbox" type="box" size="0.006 0.016 0.004" pos="0 0 0.0197" rgba="0.5 0.5 0.55 1" mass="0"/>
      <site name="imu" pos="0 0 0" size="0.003"/>
      <camera name="track" mode="trackcom" pos="0.35 -0.35 0.15" xyaxes="0.707 0.707 0 -0.2 0.2 0.96"/>
      <!-- left stroke joint: 13.95 mm out, 23.7357 mm above the torso frame, axis +z -->
      <body name="stroke_left" pos="0 0.01395 0.0237357">
        <!-- the 0.7081 g leading-edge hardware: on the stroke joint, it does not pitch (URDF left_leading_edge) -->
        <inertial pos="-0.0002837 0.0033023 -0.0063984" mass="0.0007081"
                  fullinertia="1.328411e-07 4.77258e-08 9.06904e-08 -4.16e-11 -4.99e-10 1.25149e-08"/>
        <joint name="stroke_left" class="stroke" axis="0 0 1"/>
        <body name="wing_left">
          <!-- the 0.0626 g membrane (URDF left_wing), in flapsim's wing frame (chord along -x at pitch 0) -->
          <inertial pos="-0.0098917 0.0373242 -0.0000024" mass="0.0000626"
                    fullinertia="1.92209e-08 2.2204e-09 2.14402e-08 1.968e-10 1e-13 0"/>
          <joint name="pitch_left" class="pitch" axis="0 -1 0"/>
          <geom name="wing_left" class="wing" mesh="wing_left" mass="0"/>
        </body>
      </body>
      <body name="stroke_right" pos="0 -0.01395 0.0237357">
        <inertial pos="-0.0002837 -0.0033023 -0.0063984" mass="0.0007081"
                  fullinertia="1.328411e-07 4.77258e-08 9.06904e-08 4.16e-11 -4.99e-10 -1.25149e-08"/>
        <joint name="stroke_right" class="stroke" axis="0 0 -1"/>
        <body name="wing_right">
          <inertial pos="-0.0098917 -0.0373242 -0.0000024" mass="0.0000626"
                    fullinertia="1.92209e-08 2.2204e-09 2.14402e-08 -1.968e-10 -1e-13 0"/>
          <joint name="pitch_right" class="pitch" axis="0 -1 0"/>
          <geom name="wing_right" class="wing" mesh="wing_right" mass="0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="motor_left" class="motor" joint="stroke_left"/>
    <general name="motor_right" class="motor" joint="stroke_right"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <framepos name="position" objtype="site" objname="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- at rest at 0.3 m: stroke at mid-stroke, wings hanging vertical (pitch pi/2) -->
    <key name="hover" qpos="0 0 0.3 1 0 0 0  0 1.5708  0 1.5708"/>
  </keyframe>
</mujoco>
