<!--
  ROBOTIS OP3, the project's own description written from shared/facts/robotis-op3.md:
  joint names, axes and offsets and link masses as ROBOTIS publishes them, primitive geoms
  (no meshes), stated joint limits. Body frame: x forward, y left, z up [m, rad].
  Every link frame is world-aligned at zero angles, where the robot stands in a T-pose.

  Joint limits (the public description gives none; chosen so links do not pass through
  each other, and stated here):
    head_pan +-1.6      head_tilt -0.8..0.8
    sho_pitch +-2.8     sho_roll: arm may go 0.15 past straight down, 1.3 above level
    el +-2.2            hip_yaw +-0.8
    hip_roll: 0.9 out, 0.4 in      hip_pitch: 1.9 forward (flexion), 0.6 back
    knee: 0..2.3 bent backward      ank_pitch +-1.2      ank_roll +-0.6
-->
<mujoco model="op3">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <joint type="hinge" damping="1.084" armature="0.045" frictionloss="0.03" limited="true"/>
    <position kp="21.1" forcerange="-5 5"/>
    <geom contype="1" conaffinity="1" friction="1.0 0.02 0.01" rgba="0.25 0.25 0.27 1"/>
    <default class="shell">
      <geom rgba="0.85 0.85 0.88 1"/>
    </default>
    <site group="4" size="0.008" rgba="1 0.3 0.2 1"/>
  </default>

  <worldbody>
    <body name="body_link" pos="0 0 0.2795">
      <freejoint name="root"/>
      <geom name="torso" class="shell" type="box" pos="-0.01 0 0.075" size="0.045 0.052 0.062" mass="1.349"/>
      <site name="torso_site" pos="0 0 0"/>

      <body name="head_pan_link" pos="-0.001 0 0.1365">
        <joint name="head_pan" axis="0 0 1" range="-1.6 1.6"/>
        <geom name="neck" type="cylinder" pos="0 0 0.012" size="0.012 0.012" mass="0.012"/>
        <body name="head_tilt_link" pos="0.01 0.019 0.0285">
          <joint name="head_tilt" axis="0 -1 0" range="-0.8 0.8"/>
          <geom name="head" class="shell" type="sphere" pos="0.005 -0.019 0.035" size="0.05" mass="0.136"/>
          <site name="head_site" pos="0.005 -0.019 0.035"/>
        </body>
      </body>

      <!-- Left arm -->
      <body name="l_sho_pitch_link" pos="-0.001 0.06 0.111">
        <joint name="l_sho_pitch" axis="0 1 0" range="-2.8 2.8"/>
        <geom name="l_sho_pitch_geom" type="cylinder" pos="0 0.012 0" euler="1.5708 0 0" size="0.012 0.01" mass="0.012"/>
        <body name="l_sho_roll_link" pos="0.019 0.0285 -0.01">
          <joint name="l_sho_roll" axis="-1 0 0" range="-1.3 1.72"/>
          <geom name="l_upper_arm" class="shell" type="capsule" fromto="0 0.025 0 0 0.075 0" size="0.018" mass="0.178"/>
          <body name="l_el_link" pos="0 0.0904 -0.0001">
            <joint name="l_el" axis="1 0 0" range="-2.2 2.2"/>
            <geom name="l_forearm" type="capsule" fromto="0 0.025 0 0 0.115 0" size="0.016" mass="0.041"/>
            <site name="l_hand_site" pos="0 0.13 0"/>
          </body>
        </body>
      </body>

      <!-- Right arm (mirror in y) -->
      <body name="r_sho_pitch_link" pos="-0.001 -0.06 0.111">
        <joint name="r_sho_pitch" axis="0 -1 0" range="-2.8 2.8"/>
        <geom name="r_sho_pitch_geom" type="cylinder" pos="0 -0.012 0" euler="1.5708 0 0" size="0.012 0.01" mass="0.012"/>
        <body name="r_sho_roll_link" pos="0.019 -0.0285 -0.01">
          <joint name="r_sho_roll" axis="-1 0 0" range="-1.72 1.3"/>
          <geom name="r_upper_arm" class="shell" type="capsule" fromto="0 -0.025 0 0 -0.075 0" size="0.018" mass="0.178"/>
          <body name="r_el_link" pos="0 -0.0904 -0.0001">
            <joint name="r_el" axis="1 0 0" range="-2.2 2.2"/>
            <geom name="r_forearm" type="capsule" fromto="0 -0.025 0 0 -0.115 0" size="0.016" mass="0.041"/>
            <site name="r_hand_site" pos="0 -0.13 0"/>
          </body>
        </body>
      </body>

      <!-- Left leg -->
      <body name="l_hip_yaw_link" pos="0 0.035 0">
        <joint name="l_hip_yaw" axis="0 0 -1" range="-0.8 0.8"/>
        <geom name="l_hip_yaw_geom" type="cylinder" pos="0 0 -0.008" size="0.012 0.006" mass="0.012"/>
        <body name="l_hip_roll_link" pos="-0.024 0 -0.0285">
          <joint name="l_hip_roll" axis="-1 0 0" range="-0.9 0.4"/>
          <geom name="l_hip_block" type="box" pos="0.024 0.019 0" size="0.022 0.016 0.016" mass="0.179"/>
          <body name="l_hip_pitch_link" pos="0.0241 0.019 0">
            <joint name="l_hip_pitch" axis="0 1 0" range="-1.9 0.6"/>
            <geom name="l_thigh" class="shell" type="capsule" fromto="0 0 -0.03 0 0 -0.085" size="0.022" mass="0.115"/>
            <body name="l_knee_link" pos="0 0 -0.11015">
              <joint name="l_knee" axis="0 1 0" range="0 2.3"/>
              <geom name="l_shin" class="shell" type="capsule" fromto="0 0 -0.025 0 0 -0.085" size="0.02" mass="0.040"/>
              <body name="l_ank_pitch_link" pos="0 0 -0.11">
                <joint name="l_ank_pitch" axis="0 -1 0" range="-1.2 1.2"/>
                <geom name="l_ankle_block" type="box" pos="-0.012 -0.0095 0" size="0.016 0.016 0.014" mass="0.179"/>
                <body name="l_ank_roll_link" pos="-0.0241 -0.019 0">
                  <joint name="l_ank_roll" axis="1 0 0" range="-0.6 0.6"/>
                  <geom name="l_foot" type="box" pos="0.024 0.013 -0.0265" size="0.0635 0.028 0.004" mass="0.069"/>
                  <site name="l_foot_site" pos="0.024 0.013 -0.0305"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- Right leg (mirror in y) -->
      <body name="r_hip_yaw_link" pos="0 -0.035 0">
        <joint name="r_hip_yaw" axis="0 0 -1" range="-0.8 0.8"/>
        <geom name="r_hip_yaw_geom" type="cylinder" pos="0 0 -0.008" size="0.012 0.006" mass="0.012"/>
        <body name="r_hip_roll_link" pos="-0.024 0 -0.0285">
          <joint name="r_hip_roll" axis="-1 0 0" range="-0.4 0.9"/>
          <geom name="r_hip_block" type="box" pos="0.024 -0.019 0" size="0.022 0.016 0.016" mass="0.179"/>
          <body name="r_hip_pitch_link" pos="0.0241 -0.019 0">
            <joint name="r_hip_pitch" axis="0 -1 0" range="-0.6 1.9"/>
            <geom name="r_thigh" class="shell" type="capsule" fromto="0 0 -0.03 0 0 -0.085" size="0.022" mass="0.115"/>
            <body name="r_knee_link" pos="0 0 -0.11015">
              <joint name="r_knee" axis="0 -1 0" range="-2.3 0"/>
              <geom name="r_shin" class="shell" type="capsule" fromto="0 0 -0.025 0 0 -0.085" size="0.02" mass="0.040"/>
              <body name="r_ank_pitch_link" pos="0 0 -0.11">
                <joint name="r_ank_pitch" axis="0 1 0" range="-1.2 1.2"/>
                <geom name="r_ankle_block" type="box" pos="-0.012 0.0095 0" size="0.016 0.016 0.014" mass="0.179"/>
                <body name="r_ank_roll_link" pos="-0.0241 0.019 0">
                  <joint name="r_ank_roll" axis="1 0 0" range="-0.6 0.6"/>
                  <geom name="r_foot" type="box" pos="0.024 -0.013 -0.0265" size="0.0635 0.028 0.004" mass="0.069"/>
                  <site name="r_foot_site" pos="0.024 -0.013 -0.0305"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Neighbouring links whose geoms touch by construction. -->
  <contact>
    <exclude body1="body_link" body2="l_hip_roll_link"/>
    <exclude body1="body_link" body2="r_hip_roll_link"/>
    <exclude body1="l_hip_yaw_link" body2="l_hip_pitch_link"/>
    <exclude body1="r_hip_yaw_link" body2="r_hip_pitch_link"/>
    <exclude body1="l_hip_roll_link" body2="l_knee_link"/>
    <exclude body1="r_hip_roll_link" body2="r_knee_link"/>
    <exclude body1="l_knee_link" body2="l_ank_roll_link"/>
    <exclude body1="r_knee_link" body2="r_ank_roll_link"/>
    <exclude body1="body_link" body2="l_sho_roll_link"/>
    <exclude body1="body_link" body2="r_sho_roll_link"/>
    <exclude body1="body_link" body2="head_tilt_link"/>
  </contact>

  <!-- Position servos in the joint order of the bus (IDs 1..20). -->
  <actuator>
    <position name="r_sho_pitch" joint="r_sho_pitch" ctrlrange="-2.8 2.8"/>
    <position name="l_sho_pitch" joint="l_sho_pitch" ctrlrange="-2.8 2.8"/>
    <position name="r_sho_roll" joint="r_sho_roll" ctrlrange="-1.72 1.3"/>
    <position name="l_sho_roll" joint="l_sho_roll" ctrlrange="-1.3 1.72"/>
    <position name="r_el" joint="r_el" ctrlrange="-2.2 2.2"/>
    <position name="l_el" joint="l_el" ctrlrange="-2.2 2.2"/>
    <position name="r_hip_yaw" joint="r_hip_yaw" ctrlrange="-0.8 0.8"/>
    <position name="l_hip_yaw" joint="l_hip_yaw" ctrlrange="-0.8 0.8"/>
    <position name="r_hip_roll" joint="r_hip_roll" ctrlrange="-0.4 0.9"/>
    <position name="l_hip_roll" joint="l_hip_roll" ctrlrange="-0.9 0.4"/>
    <position name="r_hip_pitch" joint="r_hip_pitch" ctrlrange="-0.6 1.9"/>
    <position name="l_hip_pitch" joint="l_hip_pitch" ctrlrange="-1.9 0.6"/>
    <position name="r_knee" joint="r_knee" ctrlrange="-2.3 0"/>
    <position name="l_knee" joint="l_knee" ctrlrange="0 2.3"/>
    <position name="r_ank_pitch" joint="r_ank_pitch" ctrlrange="-1.2 1.2"/>
    <position name="l_ank_pitch" joint="l_ank_pitch" ctrlrange="-1.2 1.2"/>
    <position name="r_ank_roll" joint="r_ank_roll" ctrlrange="-0.6 0.6"/>
    <position name="l_ank_roll" joint="l_ank_roll" ctrlrange="-0.6 0.6"/>
    <position name="head_pan" joint="head_pan" ctrlrange="-1.6 1.6"/>
    <position name="head_tilt" joint="head_tilt" ctrlrange="-0.8 0.8"/>
  </actuator>
</mujoco>
