<!--
  rosebot arm: a Universal Robots UR5e (6-DOF) carrying a bypass pruner with a wrist stereo camera.

  Kinematics are the UR5e's published DH parameters (Universal Robots, "DH parameters for calculations
  of kinematics and dynamics"): d1 = 0.1625, a2 = 0.425, a3 = 0.3922, d4 = 0.1333, d5 = 0.0997,
  d6 = 0.0996 m, laid out as in the MuJoCo Menagerie UR5e model (body frames at the joint axes).
  Joint ranges: +-2pi on every joint as published, except the elbow at +-pi (the self-collision limit
  the controller enforces). Published joint speed limit: 180 deg/s on all six joints. Link masses and
  inertias follow the UR5e's published dynamics (total arm 20.6 kg).

  This one file is read by MuJoCo (the scene attaches it) and by Pinocchio
  (pinocchio.buildModelFromMJCF), so every frame below is defined once.

  Frames (all right-handed, metres, radians):
    base            the robot base frame, z up, at the base mounting flange.
    flange          the tool flange (UR tool0): z out of the flange.
    cut_point       site at the jaw centre. Its axes: z = approach direction (out of the tool, into the
                    branch), y = jaw hinge axis = normal of the cutting plane (the branch tangent goes
                    here), x = across the 1.4 cm jaw opening.
    left_camera_optical / right_camera_optical
                    sites at the two camera centres, optical convention (x right, y down, z forward):
                    cut_point's axes turned 12 deg about x, so the optical axis tilts down toward the
                    jaws; the MuJoCo cameras of the same names sit there too.
  The stereo pair is rectified and parallel, 0.03 m baseline along x, 0.065 m above the jaws (-y), and
  0.15 m behind the cut point along z. Its lenses: 720x480 px, f = 600 px (62 x 44 deg). The 12 deg tilt
  puts both the jaw centre (image row ~360) and the approach axis far ahead (row ~112) in the image; an
  untilted camera at this focal length would see the jaw centre below the image (row ~500).
-->
<mujoco model="ur5e_cutter">
  <compiler angle="radian" autolimits="true"/>

  <custom>
    <!-- Motion limits per joint (shoulder_pan .. wrist_3). Velocity: the UR5e's published 180 deg/s.
         UR publishes no joint acceleration or jerk limit; these are rosebot's choices for a garden arm
         working next to a plant (URScript's default joint acceleration is 1.4 rad/s^2). -->
    <numeric name="rosebot/max_velocity" data="3.14159 3.14159 3.14159 3.14159 3.14159 3.14159"/>
    <numeric name="rosebot/max_acceleration" data="4.0 4.0 4.0 6.0 6.0 6.0"/>
    <numeric name="rosebot/max_jerk" data="40.0 40.0 40.0 60.0 60.0 60.0"/>
    <!-- Control: the UR5e's real-time interface runs at 500 Hz; physics steps at the same rate. -->
    <numeric name="rosebot/control_rate_hz" data="500"/>
    <!-- Cutter: jaw opening at the jaw centre (m) and the moving jaw's open/closed angles (rad). -->
    <numeric name="rosebot/jaw_opening" data="0.014"/>
    <numeric name="rosebot/jaw_open_closed" data="0.0 0.42"/>
  </custom>

  <default>
    <default class="ur5e">
      <joint axis="0 1 0" range="-6.28319 6.28319" armature="0.1" damping="1"/>
      <position ctrlrange="-6.2831 6.2831"/>
      <!-- Servo damping kv is sized for MuJoCo's Euler step at the 500 Hz control rate: the step is stable
           only while kv * dt / I < 2 for the joint's smallest effective inertia I (armature included).
           wrist_3 carries ~0.05 kg m^2, so kv = 60 (the earlier value) gave kv dt / I = 2.4 and a
           torque-saturated limit cycle; kv = 20 gives 0.8 (damping ratio ~1.6). The shoulder pan's
           inertia drops to ~0.35 kg m^2 with the arm folded, where kv = 100 gives 0.6. -->
      <default class="size3">
        <position kp="3000" kv="100" forcerange="-150 150"/>
        <default class="size3_limited">
          <joint range="-3.1415 3.1415"/>
          <position ctrlrange="-3.1415 3.1415"/>
        </default>
      </default>
      <default class="size1">
        <joint armature="0.05" damping="0.5"/>
        <position kp="800" kv="20" forcerange="-28 28"/>
      </default>
      <default class="link">
        <geom type="capsule" contype="1" conaffinity="1" group="2" rgba="0.62 0.66 0.70 1"/>
      </default>
      <default class="tool">
        <geom contype="1" conaffinity="1" group="2" rgba="0.15 0.15 0.16 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="ur5e">
      <inertial mass="4.0" pos="0 0 0.04" diaginertia="0.00443333 0.00443333 0.0072"/>
      <geom name="base_geom" class="link" type="cylinder" size="0.075 0.045" pos="0 0 0.045"/>
      <body name="shoulder_link" pos="0 0 0.1625">
        <inertial mass="3.761" pos="0 0 0" diaginertia="0.0102675 0.0102675 0.00666"/>
        <joint name="shoulder_pan_joint" class="size3" axis="0 0 1"/>
        <geom name="shoulder_geom" class="link" size="0.06 0.03" pos="0 0 0" quat="0.7071068 0.7071068 0 0"/>
        <body name="upper_arm_link" pos="0 0.138 0" quat="0.7071068 0 0.7071068 0">
          <inertial mass="8.058" pos="0 0 0.2125" diaginertia="0.133886 0.133886 0.0151074"/>
          <joint name="shoulder_lift_joint" class="size3"/>
          <geom name="upper_arm_geom" class="link" size="0.055" fromto="0 0 0.05 0 0 0.38"/>
          <body name="forearm_link" pos="0 -0.1317 0.425">
            <inertial mass="2.846" pos="0 0 0.196" diaginertia="0.0311796 0.0311796 0.004095"/>
            <joint name="elbow_joint" class="size3_limited"/>
            <geom name="forearm_geom" class="link" size="0.042" fromto="0 0 0.06 0 0 0.35"/>
            <body name="wrist_1_link" pos="0 0 0.3922" quat="0.7071068 0 0.7071068 0">
              <inertial mass="1.37" pos="0 0.127 0" diaginertia="0.0025599 0.0025599 0.0021942"/>
              <joint name="wrist_1_joint" class="size1"/>
              <geom name="wrist_1_geom" class="link" size="0.04" fromto="0 0.06 0 0 0.115 0"/>
              <body name="wrist_2_link" pos="0 0.127 0">
                <inertial mass="1.3" pos="0 0 0.1" diaginertia="0.0025599 0.0025599 0.0021942"/>
                <joint name="wrist_2_joint" class="size1" axis="0 0 1"/>
                <geom name="wrist_2_geom" class="link" size="0.04" fromto="0 0 0.03 0 0 0.075"/>
                <body name="wrist_3_link" pos="0 0 0.0997">
                  <inertial mass="0.365" pos="0 0.0771683 0" quat="0.7071068 0 0 0.7071068"
                            diaginertia="0.000132134 9.90863e-05 9.90863e-05"/>
                  <joint name="wrist_3_joint" class="size1"/>
                  <geom name="wrist_3_geom" class="link" type="cylinder" size="0.038 0.01" pos="0 0.08 0"
                        quat="0.7071068 0.7071068 0 0"/>
                  <site name="flange" pos="0 0.0996 0" quat="0.7071068 -0.7071068 0 0"/>

                  <!-- The bypass pruner, in the flange frame (z out of the flange). -->
                  <body name="cutter" pos="0 0.0996 0" quat="0.7071068 -0.7071068 0 0">
                    <inertial mass="0.65" pos="0 -0.01 0.09" diaginertia="0.0022 0.0022 0.0004"/>
                    <geom name="cutter_housing" class="tool" type="capsule" size="0.02" fromto="0 0 0.012 0 0 0.13"/>
                    <geom name="cutter_neck" class="tool" type="box" size="0.012 0.006 0.015" pos="0 0 0.15"/>
                    <geom name="camera_bar" class="tool" type="box" size="0.03 0.012 0.014" pos="0 -0.065 0.036"
                          rgba="0.05 0.05 0.05 1"/>
                    <geom name="camera_mount" class="tool" type="box" size="0.008 0.022 0.012" pos="0 -0.038 0.03"/>
                    <!-- Fixed jaw (the hook/anvil) on +x, inner edge at x = +0.007. -->
                    <geom name="fixed_jaw" class="tool" type="box" size="0.004 0.0025 0.036" pos="0.011 0 0.196"
                          rgba="0.55 0.55 0.58 1"/>
                    <!-- Moving blade, hinged about y at its root; open, its inner edge is at x = -0.007. -->
                    <body name="moving_jaw" pos="-0.007 0.0045 0.163">
                      <inertial mass="0.05" pos="-0.004 0 0.035" diaginertia="2e-5 2e-5 2e-6"/>
                      <joint name="jaw_joint" type="hinge" axis="0 -1 0" range="-0.05 0.45" armature="0.001" damping="0.05"/>
                      <geom name="moving_blade" class="tool" type="box" size="0.004 0.0015 0.036" pos="-0.004 0 0.033"
                            rgba="0.82 0.82 0.85 1"/>
                    </body>
                    <site name="cut_point" pos="0 0 0.2" size="0.002" rgba="1 0 0 1"/>
                    <site name="left_camera_optical" pos="-0.015 -0.065 0.05" quat="0.9945219 -0.1045285 0 0" size="0.002"/>
                    <site name="right_camera_optical" pos="0.015 -0.065 0.05" quat="0.9945219 -0.1045285 0 0" size="0.002"/>
                    <!-- MuJoCo cameras look along their -z with y up: the optical frame turned pi about x
                         (quat = the sites' 12 deg tilt, then pi about x: 168 deg about x). -->
                    <camera name="left_camera" pos="-0.015 -0.065 0.05" quat="0.1045285 0.9945219 0 0"
                            resolution="720 480" sensorsize="0.0072 0.0048" focalpixel="600 600"/>
                    <camera name="right_camera" pos="0.015 -0.065 0.05" quat="0.1045285 0.9945219 0 0"
                            resolution="720 480" sensorsize="0.0072 0.0048" focalpixel="600 600"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position class="size3" name="shoulder_pan" joint="shoulder_pan_joint"/>
    <position class="size3" name="shoulder_lift" joint="shoulder_lift_joint"/>
    <position class="size3_limited" name="elbow" joint="elbow_joint"/>
    <position class="size1" name="wrist_1" joint="wrist_1_joint"/>
    <position class="size1" name="wrist_2" joint="wrist_2_joint"/>
    <position class="size1" name="wrist_3" joint="wrist_3_joint"/>
    <position name="jaw" joint="jaw_joint" kp="20" kv="0.3" ctrlrange="-0.05 0.45" forcerange="-5 5"/>
  </actuator>
</mujoco>
