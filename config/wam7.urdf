<?xml version="1.0"?>
<!--
  The 7-DOF Barrett WAM with a badminton racket on its flange, for rally.

  Kinematics: libbarrett's wam7w.conf DH table (standard DH: Rz(θ) Tz(d) Tx(a) Rx(α)).
  Joint i rotates about z of its frame; the fixed part Tz(d) Tx(a) Rx(α) of DH row i is
  the origin of joint i+1 (and of the flange after row 7):
      row   α/π    a (m)    d (m)
      J1   -0.5    0        0
      J2    0.5    0        0
      J3   -0.5    0.045    0.55
      J4    0.5   -0.045    0
      J5   -0.5    0        0.30
      J6    0.5    0        0
      J7    0      0        0.0609
  Masses: libbarrett's link masses 10.77, 3.87, 1.80, 2.17, 0.357, 0.409, 0.0755 kg.
  Inertias: NOT libbarrett's. Each link is a uniform solid cylinder or sphere of its mass
  over its collision shape (placed on the link's body), which is what the simulation
  needs; replace with the measured tensors for model-based control.
  Joint ranges (rad): ±2.6, ±2.0, ±2.8, −0.9…3.1, −4.76…1.24, ±1.6, ±3.0 (libbarrett).
  Effort limits (N·m): 25, 20, 15, 15, 5, 5, 5, the torque limits libbarrett's joint
  control applies (the motors peak higher).
  Velocity limits (rad/s): rally's choice, 5.0 for J1–J4 and 6.0 for J5–J7. libbarrett
  publishes no per-joint limit (its safety module limits Cartesian speeds); these allow a
  3–5 m/s racket head while keeping the heavy joints moderate.
  Collision shapes: cylinders and spheres approximating the housings.

  Racket: 0.68 m overall (the BWF maximum), along the flange's z: a 0.20 m handle, a
  0.20 m shaft, and a head 0.28 m long × 0.22 m wide whose centre is 0.54 m from the
  flange. URDF has no ellipse, so the head's collision is its 0.28 × 0.22 × 0.006 m
  bounding box; rally's hit test uses the inscribed ellipse (semi-axes 0.14, 0.11 m) in
  the frame `racket_head`: origin at the head's centre, x along the handle towards the
  tip, z the face normal (the racket's x).
-->
<robot name="wam7_racket">
  <!-- base: the fixed housing below the shoulder (fixed, so its mass plays no part) -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <mass value="9.97"/>
      <inertia ixx="0.168825" ixy="0" ixz="0" iyy="0.168825" iyz="0" izz="0.071784"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.4"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.4"/></geometry>
    </collision>
  </link>
  <!-- J1: base yaw -->
  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="25" velocity="5"/>
  </joint>
  <!-- shoulder yaw housing -->
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="10.77"/>
      <inertia ixx="0.062825" ixy="0" ixz="0" iyy="0.062825" iyz="0" izz="0.05385"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.2"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.2"/></geometry>
    </collision>
  </link>
  <!-- J2: shoulder pitch (DH row 1: α = −π/2) -->
  <joint name="j2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="20" velocity="5"/>
  </joint>
  <!-- shoulder pitch housing -->
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.87"/>
      <inertia ixx="0.01548" ixy="0" ixz="0" iyy="0.01548" iyz="0" izz="0.01548"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.1"/></geometry>
    </collision>
  </link>
  <!-- J3: shoulder roll (DH row 2: α = π/2) -->
  <joint name="j3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="15" velocity="5"/>
  </joint>
  <!-- upper arm, 0.55 m along z -->
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.275" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.046995" ixy="0" ixz="0" iyy="0.046995" iyz="0" izz="0.00324"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.55"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.55"/></geometry>
    </collision>
  </link>
  <!-- J4: elbow (DH row 3: α = −π/2, a = 0.045, d = 0.55) -->
  <joint name="j4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.045 0 0.55" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="3.1" effort="15" velocity="5"/>
  </joint>
  <!-- elbow and forearm: the forearm runs 0.30 m along −y of this frame -->
  <link name="link4">
    <inertial>
      <origin xyz="-0.045 -0.15 0" rpy="1.5707963267949 0 0"/>
      <mass value="2.17"/>
      <inertia ixx="0.0176313" ixy="0" ixz="0" iyy="0.0176313" iyz="0" izz="0.0027125"/>
    </inertial>
    <visual>
      <origin xyz="-0.045 -0.15 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.045 -0.15 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.05" length="0.3"/></geometry>
    </collision>
  </link>
  <!-- J5: wrist yaw, about the forearm (DH row 4: α = π/2, a = −0.045) -->
  <joint name="j5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="-0.045 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.76" upper="1.24" effort="5" velocity="6"/>
  </joint>
  <!-- wrist yaw housing, at the forearm's end -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <mass value="0.357"/>
      <inertia ixx="0.00028917" ixy="0" ixz="0" iyy="0.00028917" iyz="0" izz="0.00028917"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <!-- J6: wrist pitch (DH row 5: α = −π/2, d = 0.30) -->
  <joint name="j6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.3" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="5" velocity="6"/>
  </joint>
  <!-- wrist pitch housing -->
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.409"/>
      <inertia ixx="0.00026176" ixy="0" ixz="0" iyy="0.00026176" iyz="0" izz="0.00026176"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>
  <!-- J7: wrist roll (DH row 6: α = π/2) -->
  <joint name="j7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="5" velocity="6"/>
  </joint>
  <!-- wrist roll and flange -->
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.0755"/>
      <inertia ixx="5.285e-05" ixy="0" ixz="0" iyy="5.285e-05" iyz="0" izz="6.04e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
    </collision>
  </link>
  <!-- The flange (DH row 7: d = 0.0609), and the racket on it. -->
  <joint name="racket_mount" type="fixed">
    <parent link="link7"/>
    <child link="racket"/>
    <origin xyz="0 0 0.0609" rpy="0 0 0"/>
  </joint>
  <!-- Racket handle (0.20 m, ⌀ 25 mm) and shaft (0.20 m, ⌀ 8 mm) along z. 90 g in all,
       the head included: handle 40 g at 0.10 m, shaft 10 g at 0.30 m, head 40 g at
       0.54 m give the centre of mass at 0.32 m and the inertia below. -->
  <link name="racket">
    <inertial>
      <origin xyz="0 0 0.32" rpy="0 0 0"/>
      <mass value="0.09"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.0003"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0125" length="0.20"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0.30" rpy="0 0 0"/>
      <geometry><cylinder radius="0.004" length="0.20"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0125" length="0.20"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.30" rpy="0 0 0"/>
      <geometry><cylinder radius="0.004" length="0.20"/></geometry>
    </collision>
  </link>
  <!-- The head's centre 0.54 m from the flange. rpy (π, −π/2, 0) turns the frame so that
       its x runs along the handle towards the tip (the racket's z) and its z, the face
       normal, is the racket's x. -->
  <joint name="racket_head_joint" type="fixed">
    <parent link="racket"/>
    <child link="racket_head"/>
    <origin xyz="0 0 0.54" rpy="3.14159265358979 -1.5707963267949 0"/>
  </joint>
  <link name="racket_head">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.22 0.006"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.22 0.006"/></geometry>
    </collision>
  </link>
</robot>
