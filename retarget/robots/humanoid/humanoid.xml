<!--
  A human-proportioned humanoid (1.70 m standing, ~70 kg) with articulated hands: per hand a
  two-joint thumb, a two-joint index finger and the middle, ring and little fingers grouped
  into one two-joint unit. Written for this project. Body frame: x forward, y left, z up;
  every link frame is world-aligned at zero angles, where it stands in a T-pose with the
  proportions of marrs' reference skeleton. Positive angles mean the same motion on both
  sides (flexion, lowering the arm, adduction).
  Shoulders are pitch (forward flexion, about the lateral axis), then roll (lowering the
  arm), then yaw (twist about the upper arm): their gimbal singularity is the arm held
  straight out sideways, a pose people pass through but rarely hold. (A first joint
  about the vertical axis, as before, put it at arms hanging down: the commonest pose,
  where the solver then drifted into the mirrored branch and onto the joint limits.)
  Ranges [rad]: pitch -1.0 (arm back) .. 3.1 (overhead, forward); roll -1.6 (overhead,
  sideways) .. 2.3 (across the chest, as a handshake on the midline needs); yaw +-1.6.
-->
<mujoco model="humanoid">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <joint type="hinge" limited="true" armature="0.02" damping="2" frictionloss="0.1"/>
    <geom contype="1" conaffinity="1" friction="1.0 0.02 0.01" rgba="0.30 0.45 0.70 1"/>
    <position kp="150" forcerange="-120 120"/>
    <default class="skin"><geom rgba="0.55 0.62 0.78 1"/></default>
    <default class="finger">
      <joint damping="0.05" armature="0.001" frictionloss="0.005"/>
      <geom type="capsule" rgba="0.80 0.70 0.60 1"/>
      <position kp="3" forcerange="-3 3"/>
    </default>
    <default class="arm"><joint damping="4"/><position kp="200" forcerange="-150 150"/></default>
    <default class="wrist"><joint damping="1"/><position kp="30" forcerange="-20 20"/></default>
    <default class="leg"><joint damping="8"/><position kp="600" forcerange="-400 400"/></default>
    <default class="spine"><joint damping="8"/><position kp="600" forcerange="-400 400"/></default>
    <default class="neck"><joint damping="2"/><position kp="60" forcerange="-40 40"/></default>
    <site group="4" size="0.01" rgba="1 0.3 0.2 1"/>
  </default>

  <worldbody>
  <body name="pelvis" pos="0 0 0.96">
    <freejoint name="root"/>
    <geom name="pelvis" class="skin" type="capsule" fromto="0 -0.08 -0.03 0 0.08 -0.03" size="0.09" mass="10"/>
    <body name="torso" pos="-0.01 0 0.11">
      <joint name="abdomen_z" axis="0 0 1" range="-0.8 0.8" class="spine"/>
      <joint name="abdomen_y" axis="0 1 0" range="-0.6 1.0" class="spine"/>
      <joint name="abdomen_x" axis="1 0 0" range="-0.5 0.5" class="spine"/>
      <geom name="waist" class="skin" type="capsule" fromto="0 -0.07 0.04 0 0.07 0.04" size="0.085" mass="8"/>
      <geom name="chest" class="skin" type="capsule" fromto="0 -0.1 0.24 0 0.1 0.24" size="0.10" mass="17"/>
      <body name="head" pos="-0.01 0 0.40">
        <joint name="neck_z" axis="0 0 1" range="-1.2 1.2" class="neck"/>
        <joint name="neck_y" axis="0 1 0" range="-0.6 0.8" class="neck"/>
        <geom name="neck" class="skin" type="capsule" fromto="0 0 -0.03 0.01 0 0.06" size="0.045" mass="1"/>
        <geom name="head" class="skin" type="sphere" pos="0.03 0 0.13" size="0.095" mass="4.5"/>
        <site name="head_site" pos="0.04 0 0.09"/>
      </body>

      <body name="l_upper_arm" pos="-0.01 0.1850 0.335">
        <joint name="l_shoulder_pitch" axis="0 -1 0" range="-1.0 3.1" class="arm"/>
        <joint name="l_shoulder_roll" axis="-1 0 0" range="-1.6 2.3" class="arm"/>
        <joint name="l_shoulder_yaw" axis="0 1 0" range="-1.6 1.6" class="arm"/>
        <geom name="l_upper_arm" class="skin" type="capsule" fromto="0 0.0300 0 0 0.2350 0" size="0.045" mass="2.0"/>
        <body name="l_forearm" pos="0 0.2650 0">
          <joint name="l_elbow" axis="0 0 -1" range="0 2.5" class="arm"/>
          <geom name="l_forearm" class="skin" type="capsule" fromto="0 0.0300 0 0 0.2200 0" size="0.035" mass="1.2"/>
          <body name="l_hand" pos="0 0.2500 0">
            <joint name="l_wrist_y" axis="0 1 0" range="-1.5 1.5" class="wrist"/>
            <joint name="l_wrist_x" axis="-1 0 0" range="-1.2 1.2" class="wrist"/>
            <geom name="l_palm" class="skin" type="box" pos="0 0.0500 0" size="0.042 0.04 0.013" mass="0.35"/>
            <site name="l_hand_site" pos="0 0 0"/>
            <body name="l_index" pos="0.026 0.0900 0.002">
              <joint name="l_index1" axis="-1 0 0" range="-0.2 1.6" class="finger"/>
              <geom name="l_index_p" class="finger" fromto="0 0.0040 0 0 0.0330 0" size="0.0085" mass="0.015"/>
              <body name="l_index_d" pos="0 0.0370 0">
                <joint name="l_index2" axis="-1 0 0" range="0 2.2" class="finger"/>
                <geom name="l_index_d" class="finger" fromto="0 0.0040 0 0 0.0400 0" size="0.0075" mass="0.01"/>
              </body>
            </body>
            <body name="l_fingers" pos="0.006 0.0950 0.002">
              <joint name="l_fingers1" axis="-1 0 0" range="-0.2 1.6" class="finger"/>
              <geom name="l_middle_p" class="finger" fromto="0 0.0040 0 0 0.0360 0" size="0.0085" mass="0.015"/>
              <geom name="l_ring_p" class="finger" fromto="-0.019 0.0000 -0.002 -0.019 0.0310 -0.002" size="0.008" mass="0.013"/>
              <geom name="l_pinky_p" class="finger" fromto="-0.036 -0.0120 -0.005 -0.036 0.0140 -0.005" size="0.007" mass="0.01"/>
              <body name="l_fingers_d" pos="0 0.0400 0">
                <joint name="l_fingers2" axis="-1 0 0" range="0 2.2" class="finger"/>
                <geom name="l_middle_d" class="finger" fromto="0 0.0040 0 0 0.0450 0" size="0.0075" mass="0.01"/>
                <geom name="l_ring_d" class="finger" fromto="-0.019 -0.0040 -0.002 -0.019 0.0370 -0.002" size="0.0072" mass="0.009"/>
                <geom name="l_pinky_d" class="finger" fromto="-0.036 -0.0170 -0.005 -0.036 0.0160 -0.005" size="0.0065" mass="0.007"/>
              </body>
            </body>
            <body name="l_thumb" pos="0.030 0.0250 -0.012">
              <joint name="l_thumb_z" axis="0 0 1" range="-0.6 0.6" class="finger"/>
              <joint name="l_thumb_y" axis="0 1 0" range="-0.3 1.5" class="finger"/>
              <geom name="l_thumb" class="finger" fromto="0.005 0.0050 -0.001 0.036 0.0450 -0.008" size="0.009" mass="0.02"/>
            </body>
          </body>
        </body>
      </body>

      <body name="r_upper_arm" pos="-0.01 -0.1850 0.335">
        <joint name="r_shoulder_pitch" axis="0 -1 0" range="-1.0 3.1" class="arm"/>
        <joint name="r_shoulder_roll" axis="1 0 0" range="-1.6 2.3" class="arm"/>
        <joint name="r_shoulder_yaw" axis="0 -1 0" range="-1.6 1.6" class="arm"/>
        <geom name="r_upper_arm" class="skin" type="capsule" fromto="0 -0.0300 0 0 -0.2350 0" size="0.045" mass="2.0"/>
        <body name="r_forearm" pos="0 -0.2650 0">
          <joint name="r_elbow" axis="0 0 1" range="0 2.5" class="arm"/>
          <geom name="r_forearm" class="skin" type="capsule" fromto="0 -0.0300 0 0 -0.2200 0" size="0.035" mass="1.2"/>
          <body name="r_hand" pos="0 -0.2500 0">
            <joint name="r_wrist_y" axis="0 -1 0" range="-1.5 1.5" class="wrist"/>
            <joint name="r_wrist_x" axis="1 0 0" range="-1.2 1.2" class="wrist"/>
            <geom name="r_palm" class="skin" type="box" pos="0 -0.0500 0" size="0.042 0.04 0.013" mass="0.35"/>
            <site name="r_hand_site" pos="0 0 0"/>
            <body name="r_index" pos="0.026 -0.0900 0.002">
              <joint name="r_index1" axis="1 0 0" range="-0.2 1.6" class="finger"/>
              <geom name="r_index_p" class="finger" fromto="0 -0.0040 0 0 -0.0330 0" size="0.0085" mass="0.015"/>
              <body name="r_index_d" pos="0 -0.0370 0">
                <joint name="r_index2" axis="1 0 0" range="0 2.2" class="finger"/>
                <geom name="r_index_d" class="finger" fromto="0 -0.0040 0 0 -0.0400 0" size="0.0075" mass="0.01"/>
              </body>
            </body>
            <body name="r_fingers" pos="0.006 -0.0950 0.002">
              <joint name="r_fingers1" axis="1 0 0" range="-0.2 1.6" class="finger"/>
              <geom name="r_middle_p" class="finger" fromto="0 -0.0040 0 0 -0.0360 0" size="0.0085" mass="0.015"/>
              <geom name="r_ring_p" class="finger" fromto="-0.019 -0.0000 -0.002 -0.019 -0.0310 -0.002" size="0.008" mass="0.013"/>
              <geom name="r_pinky_p" class="finger" fromto="-0.036 0.0120 -0.005 -0.036 -0.0140 -0.005" size="0.007" mass="0.01"/>
              <body name="r_fingers_d" pos="0 -0.0400 0">
                <joint name="r_fingers2" axis="1 0 0" range="0 2.2" class="finger"/>
                <geom name="r_middle_d" class="finger" fromto="0 -0.0040 0 0 -0.0450 0" size="0.0075" mass="0.01"/>
                <geom name="r_ring_d" class="finger" fromto="-0.019 0.0040 -0.002 -0.019 -0.0370 -0.002" size="0.0072" mass="0.009"/>
                <geom name="r_pinky_d" class="finger" fromto="-0.036 0.0170 -0.005 -0.036 -0.0160 -0.005" size="0.0065" mass="0.007"/>
              </body>
            </body>
            <body name="r_thumb" pos="0.030 -0.0250 -0.012">
              <joint name="r_thumb_z" axis="0 0 -1" range="-0.6 0.6" class="finger"/>
              <joint name="r_thumb_y" axis="0 1 0" range="-0.3 1.5" class="finger"/>
              <geom name="r_thumb" class="finger" fromto="0.005 -0.0050 -0.001 0.036 -0.0450 -0.008" size="0.009" mass="0.02"/>
            </body>
          </body>
        </body>
      </body>
    </body>

    <body name="l_thigh" pos="0 0.0900 -0.08">
      <joint name="l_hip_y" axis="0 1 0" range="-2.2 0.5" class="leg"/>
      <joint name="l_hip_x" axis="-1 0 0" range="-0.9 0.4" class="leg"/>
      <joint name="l_hip_z" axis="0 0 1" range="-0.8 0.8" class="leg"/>
      <geom name="l_thigh" class="skin" type="capsule" fromto="0 0.0000 -0.04 0 0.0100 -0.36" size="0.065" mass="7.0"/>
      <body name="l_shin" pos="0 0.0100 -0.40">
        <joint name="l_knee" axis="0 1 0" range="0 2.5" class="leg"/>
        <geom name="l_shin" class="skin" type="capsule" fromto="-0.005 0 -0.03 -0.025 0 -0.37" size="0.05" mass="3.5"/>
        <body name="l_foot" pos="-0.03 0 -0.41">
          <joint name="l_ankle_y" axis="0 1 0" range="-0.9 0.7" class="leg"/>
          <joint name="l_ankle_x" axis="-1 0 0" range="-0.5 0.5" class="leg"/>
          <geom name="l_foot" class="skin" type="box" pos="0.06 0.0050 -0.045" size="0.11 0.045 0.025" mass="1.0"/>
          <site name="l_toe_site" pos="0.13 0.0100 -0.055"/>
        </body>
      </body>
    </body>

    <body name="r_thigh" pos="0 -0.0900 -0.08">
      <joint name="r_hip_y" axis="0 1 0" range="-2.2 0.5" class="leg"/>
      <joint name="r_hip_x" axis="1 0 0" range="-0.9 0.4" class="leg"/>
      <joint name="r_hip_z" axis="0 0 -1" range="-0.8 0.8" class="leg"/>
      <geom name="r_thigh" class="skin" type="capsule" fromto="0 -0.0000 -0.04 0 -0.0100 -0.36" size="0.065" mass="7.0"/>
      <body name="r_shin" pos="0 -0.0100 -0.40">
        <joint name="r_knee" axis="0 1 0" range="0 2.5" class="leg"/>
        <geom name="r_shin" class="skin" type="capsule" fromto="-0.005 0 -0.03 -0.025 0 -0.37" size="0.05" mass="3.5"/>
        <body name="r_foot" pos="-0.03 0 -0.41">
          <joint name="r_ankle_y" axis="0 1 0" range="-0.9 0.7" class="leg"/>
          <joint name="r_ankle_x" axis="1 0 0" range="-0.5 0.5" class="leg"/>
          <geom name="r_foot" class="skin" type="box" pos="0.06 -0.0050 -0.045" size="0.11 0.045 0.025" mass="1.0"/>
          <site name="r_toe_site" pos="0.13 -0.0100 -0.055"/>
        </body>
      </body>
    </body>
  </body>
  </worldbody>

  <contact>
    <exclude body1="torso" body2="l_thigh"/>
    <exclude body1="torso" body2="r_thigh"/>
    <exclude body1="pelvis" body2="l_upper_arm"/>
    <exclude body1="pelvis" body2="r_upper_arm"/>
    <exclude body1="pelvis" body2="head"/>
    <exclude body1="l_hand" body2="l_index_d"/>
    <exclude body1="l_hand" body2="l_fingers_d"/>
    <exclude body1="r_hand" body2="r_index_d"/>
    <exclude body1="r_hand" body2="r_fingers_d"/>
    <exclude body1="l_index" body2="l_fingers"/>
    <exclude body1="r_index" body2="r_fingers"/>
    <exclude body1="l_index_d" body2="l_fingers_d"/>
    <exclude body1="r_index_d" body2="r_fingers_d"/>
    <exclude body1="l_index" body2="l_thumb"/>
    <exclude body1="r_index" body2="r_thumb"/>
  </contact>

  <actuator>
    <position name="abdomen_z" joint="abdomen_z" class="spine" inheritrange="1"/>
    <position name="abdomen_y" joint="abdomen_y" class="spine" inheritrange="1"/>
    <position name="abdomen_x" joint="abdomen_x" class="spine" inheritrange="1"/>
    <position name="neck_z" joint="neck_z" class="neck" inheritrange="1"/>
    <position name="neck_y" joint="neck_y" class="neck" inheritrange="1"/>
    <position name="l_shoulder_pitch" joint="l_shoulder_pitch" class="arm" inheritrange="1"/>
    <position name="l_shoulder_roll" joint="l_shoulder_roll" class="arm" inheritrange="1"/>
    <position name="l_shoulder_yaw" joint="l_shoulder_yaw" class="arm" inheritrange="1"/>
    <position name="l_elbow" joint="l_elbow" class="arm" inheritrange="1"/>
    <position name="l_wrist_y" joint="l_wrist_y" class="wrist" inheritrange="1"/>
    <position name="l_wrist_x" joint="l_wrist_x" class="wrist" inheritrange="1"/>
    <position name="l_index1" joint="l_index1" class="finger" inheritrange="1"/>
    <position name="l_index2" joint="l_index2" class="finger" inheritrange="1"/>
    <position name="l_fingers1" joint="l_fingers1" class="finger" inheritrange="1"/>
    <position name="l_fingers2" joint="l_fingers2" class="finger" inheritrange="1"/>
    <position name="l_thumb_z" joint="l_thumb_z" class="finger" inheritrange="1"/>
    <position name="l_thumb_y" joint="l_thumb_y" class="finger" inheritrange="1"/>
    <position name="r_shoulder_pitch" joint="r_shoulder_pitch" class="arm" inheritrange="1"/>
    <position name="r_shoulder_roll" joint="r_shoulder_roll" class="arm" inheritrange="1"/>
    <position name="r_shoulder_yaw" joint="r_shoulder_yaw" class="arm" inheritrange="1"/>
    <position name="r_elbow" joint="r_elbow" class="arm" inheritrange="1"/>
    <position name="r_wrist_y" joint="r_wrist_y" class="wrist" inheritrange="1"/>
    <position name="r_wrist_x" joint="r_wrist_x" class="wrist" inheritrange="1"/>
    <position name="r_index1" joint="r_index1" class="finger" inheritrange="1"/>
    <position name="r_index2" joint="r_index2" class="finger" inheritrange="1"/>
    <position name="r_fingers1" joint="r_fingers1" class="finger" inheritrange="1"/>
    <position name="r_fingers2" joint="r_fingers2" class="finger" inheritrange="1"/>
    <position name="r_thumb_z" joint="r_thumb_z" class="finger" inheritrange="1"/>
    <position name="r_thumb_y" joint="r_thumb_y" class="finger" inheritrange="1"/>
    <position name="l_hip_y" joint="l_hip_y" class="leg" inheritrange="1"/>
    <position name="l_hip_x" joint="l_hip_x" class="leg" inheritrange="1"/>
    <position name="l_hip_z" joint="l_hip_z" class="leg" inheritrange="1"/>
    <position name="l_knee" joint="l_knee" class="leg" inheritrange="1"/>
    <position name="l_ankle_y" joint="l_ankle_y" class="leg" inheritrange="1"/>
    <position name="l_ankle_x" joint="l_ankle_x" class="leg" inheritrange="1"/>
    <position name="r_hip_y" joint="r_hip_y" class="leg" inheritrange="1"/>
    <position name="r_hip_x" joint="r_hip_x" class="leg" inheritrange="1"/>
    <position name="r_hip_z" joint="r_hip_z" class="leg" inheritrange="1"/>
    <position name="r_knee" joint="r_knee" class="leg" inheritrange="1"/>
    <position name="r_ankle_y" joint="r_ankle_y" class="leg" inheritrange="1"/>
    <position name="r_ankle_x" joint="r_ankle_x" class="leg" inheritrange="1"/>
  </actuator>
</mujoco>
