<!-- A 7-DoF arm with a parallel-jaw gripper, written from primitive geoms.
     Kinematics follow the common spherical-shoulder / spherical-wrist layout
     (yaw-pitch-roll, elbow pitch, roll-pitch-roll), like a KUKA iiwa:
     shoulder 0.36 m above the table, upper arm 0.46 m, forearm 0.44 m,
     wrist centre to tool centre point (tcp) 0.15 m.
     Every link is gravity-compensated (gravcomp), so the position servos only
     fight inertia and contact: tracking error stays at a millimetre. -->
<mujoco model="arm">
  <compiler angle="radian"/>
  <default>
    <default class="arm">
      <joint type="hinge" damping="2" armature="0.05" limited="true"/>
      <!-- contype 2 / conaffinity 1: arm parts touch the table, cups and bins
           but not each other (the folded elbow would otherwise self-collide). -->
      <geom contype="2" conaffinity="1" rgba="0.82 0.82 0.84 1"/>
      <position ctrllimited="true" forcelimited="true"/>
      <default class="dark">
        <geom rgba="0.25 0.25 0.27 1"/>
      </default>
    </default>
    <default class="finger">
      <joint type="slide" range="0 0.05" damping="5" armature="0.01" limited="true"/>
      <!-- High friction pads with torsional friction (condim 4) stop the cup from
           swinging about the grasp axis. -->
      <geom type="box" contype="2" conaffinity="1" condim="4" friction="1.5 0.02 0.0001"
            rgba="0.25 0.25 0.27 1" solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="arm">
      <geom name="base" type="cylinder" fromto="0 0 0 0 0 0.12" size="0.075" class="dark"/>
      <body name="link1" pos="0 0 0.12" gravcomp="1">
        <joint name="joint1" axis="0 0 1" range="-2.96 2.96"/>
        <geom type="capsule" fromto="0 0 0.02 0 0 0.2" size="0.06"/>
        <body name="link2" pos="0 0 0.24" gravcomp="1">
          <joint name="joint2" axis="0 1 0" range="-2.09 2.09"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.06" class="dark"/>
          <body name="link3" pos="0 0 0.22" gravcomp="1">
            <joint name="joint3" axis="0 0 1" range="-2.96 2.96"/>
            <geom type="capsule" fromto="0 0 0.02 0 0 0.22" size="0.055"/>
            <body name="link4" pos="0 0 0.24" gravcomp="1">
              <!-- +-150 deg: reaching the near edge of the workspace folds the elbow
                   to ~136 deg. -->
              <joint name="joint4" axis="0 1 0" range="-2.6 2.6"/>
              <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.05" class="dark"/>
              <body name="link5" pos="0 0 0.22" gravcomp="1">
                <joint name="joint5" axis="0 0 1" range="-2.96 2.96"/>
                <geom type="capsule" fromto="0 0 0.02 0 0 0.18" size="0.045"/>
                <body name="link6" pos="0 0 0.22" gravcomp="1">
                  <joint name="joint6" axis="0 1 0" range="-2.09 2.09"/>
                  <geom type="sphere" size="0.048" class="dark"/>
                  <body name="link7" pos="0 0 0.07" gravcomp="1">
                    <joint name="joint7" axis="0 0 1" range="-3.05 3.05"/>
                    <geom type="cylinder" fromto="0 0 -0.02 0 0 0.02" size="0.04"/>
                    <body name="hand" pos="0 0 0.02" gravcomp="1">
                      <geom name="palm" type="box" pos="0 0 0.015" size="0.025 0.065 0.015" class="dark"/>
                      <!-- The fingers close along the hand's y axis; joint value = distance
                           of each pad's inner face from the centre line. -->
                      <body name="finger_left" pos="0 0 0.03" gravcomp="1">
                        <joint name="finger_left" class="finger" axis="0 1 0"/>
                        <geom name="pad_left" class="finger" pos="0 0.006 0.03" size="0.012 0.006 0.03"/>
                      </body>
                      <body name="finger_right" pos="0 0 0.03" gravcomp="1">
                        <joint name="finger_right" class="finger" axis="0 -1 0"/>
                        <geom name="pad_right" class="finger" pos="0 -0.006 0.03" size="0.012 0.006 0.03"/>
                      </body>
                      <!-- Tool centre point: between the pad centres. -->
                      <site name="tcp" pos="0 0 0.06" size="0.005" rgba="1 1 1 0" group="5"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- One motor drives both fingers symmetrically, like a real parallel gripper. -->
    <joint name="fingers_coupled" joint1="finger_left" joint2="finger_right" polycoef="0 1 0 0 0"
           solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="joint1" joint="joint1" class="arm" kp="6000" kv="250" ctrlrange="-2.96 2.96" forcerange="-600 600"/>
    <position name="joint2" joint="joint2" class="arm" kp="6000" kv="250" ctrlrange="-2.09 2.09" forcerange="-600 600"/>
    <position name="joint3" joint="joint3" class="arm" kp="3000" kv="120" ctrlrange="-2.96 2.96" forcerange="-300 300"/>
    <position name="joint4" joint="joint4" class="arm" kp="3000" kv="120" ctrlrange="-2.6 2.6" forcerange="-300 300"/>
    <position name="joint5" joint="joint5" class="arm" kp="1000" kv="30" ctrlrange="-2.96 2.96" forcerange="-150 150"/>
    <position name="joint6" joint="joint6" class="arm" kp="1000" kv="30" ctrlrange="-2.09 2.09" forcerange="-100 100"/>
    <position name="joint7" joint="joint7" class="arm" kp="300" kv="6" ctrlrange="-3.05 3.05" forcerange="-50 50"/>
    <!-- Squeeze force = kp x (commanded - actual) per pad, capped at 25 N. -->
    <position name="gripper" joint="finger_left" kp="400" kv="10" ctrllimited="true" ctrlrange="0 0.05"
              forcelimited="true" forcerange="-25 25"/>
  </actuator>
</mujoco>
