<!--
  Space manipulator system (SMS) and tumbling target of
  "Fuzzy-aided closed-loop inverse kinematics control for capturing a tumbling satellite".

  This file is the single source of every physical constant (Table 3, eqs. 1-9, 21, 35).
  Python reads masses, inertias, lengths and ranges back from the compiled MjModel by name.
  See assets/README.md for the map from each paper symbol to the attribute below.
-->
<mujoco model="space_capture">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- Zero gravity, RK4 at 0.01 s (the env may override the step). Contacts are not
       simulated: in the paper a collision is a failure, so the env measures clearance
       with mj_geomDistance instead of letting bodies push each other. -->
  <option timestep="0.01" integrator="RK4" gravity="0 0 0">
    <flag contact="disable"/>
  </option>

  <default>
    <!-- Joints carry their range for the controller's objective (eq. 32) and the env's
         violation check (eq. 35) but are not hard stops unless the env enforces them. -->
    <joint type="hinge" limited="false" damping="0" armature="0" frictionloss="0"/>
    <motor ctrllimited="true" ctrlrange="-1000 1000"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" density="0"/>
    </default>
    <default class="collision">
      <geom contype="1" conaffinity="1" group="3" density="0" rgba="0.8 0.2 0.2 0.3"/>
    </default>
    <default class="tool">
      <!-- The end-effector tool segment is meant to touch the capture point, so it is
           not part of the arm's collision geometry. -->
      <geom contype="0" conaffinity="0" group="2" density="0" rgba="0.95 0.75 0.1 1"/>
    </default>
  </default>

  <asset>
    <material name="servicer_gold" rgba="0.85 0.68 0.25 1" specular="0.6" shininess="0.6"/>
    <material name="panel_blue" rgba="0.12 0.18 0.45 1" specular="0.8"/>
    <material name="arm_white" rgba="0.9 0.9 0.92 1" specular="0.3"/>
    <material name="target_grey" rgba="0.55 0.58 0.62 1" specular="0.4"/>
    <material name="ring_red" rgba="0.85 0.15 0.1 1"/>
    <material name="ring_dark" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <!-- Body 0: the servicer. Its centre is the inertial origin (r_S = 0). The three hinges
         are listed yaw, pitch, roll: MuJoCo composes joints of one body in order, each
         about the axis as already rotated, so C_NS = Rz(psi) Ry(theta) Rx(phi): the 3-2-1
         Euler angles of eq. 8 are exactly the generalised coordinates (eq. 9). -->
    <body name="servicer" pos="0 0 0">
      <inertial pos="0 0 0" mass="250" diaginertia="25 25 25"/>
      <joint name="servicer_yaw" axis="0 0 1" range="-3.141592653589793 3.141592653589793"/>
      <joint name="servicer_pitch" axis="0 1 0" range="-1.5707963267948966 1.5707963267948966"/>
      <joint name="servicer_roll" axis="1 0 0" range="-3.141592653589793 3.141592653589793"/>
      <geom name="servicer_visual" class="visual" type="box" size="0.5 0.5 0.5" material="servicer_gold"/>
      <geom name="servicer_panel_pos" class="visual" type="box" pos="0 1.1 0" size="0.35 0.6 0.01" material="panel_blue"/>
      <geom name="servicer_panel_neg" class="visual" type="box" pos="0 -1.1 0" size="0.35 0.6 0.01" material="panel_blue"/>
      <geom name="servicer_collision" class="collision" type="box" size="0.5 0.5 0.5"/>
      <site name="servicer_center" pos="0 0 0" size="0.02"/>

      <!-- Body 1: link 1. Joint 1 sits at rho_0 on the servicer's +x face (eq. 1) and turns
           about the local z (eq. 6). Thin rod of length 2 rho_1 with its centre of mass at rho_1. -->
      <body name="link1" pos="0.5 0 0">
        <inertial pos="0.5 0 0" mass="25" diaginertia="2.5 2.5 2.5"/>
        <joint name="arm_joint1" axis="0 0 1" range="-1.5707963267948966 1.5707963267948966"/>
        <geom name="link1_visual" class="visual" type="capsule" fromto="0 0 0 1 0 0" size="0.035" material="arm_white"/>
        <geom name="joint1_visual" class="visual" type="cylinder" size="0.06 0.06" material="ring_dark"/>
        <geom name="link1_collision" class="collision" type="capsule" fromto="0.06 0 0 1 0 0" size="0.04"/>

        <!-- Body 2: link 2, at the tip of link 1 (eq. 2), about the local z (eq. 7). -->
        <body name="link2" pos="1 0 0">
          <inertial pos="0.5 0 0" mass="25" diaginertia="2.5 2.5 2.5"/>
          <joint name="arm_joint2" axis="0 0 1" range="-3.141592653589793 3.141592653589793"/>
          <geom name="link2_visual" class="visual" type="capsule" fromto="0 0 0 0.9 0 0" size="0.035" material="arm_white"/>
          <geom name="joint2_visual" class="visual" type="cylinder" size="0.055 0.055" material="ring_dark"/>
          <geom name="link2_collision" class="collision" type="capsule" fromto="0 0 0 0.85 0 0" size="0.04"/>
          <geom name="end_effector_tool" class="tool" type="capsule" fromto="0.9 0 0 1 0 0" size="0.02"/>
          <site name="end_effector" pos="1 0 0" size="0.025" rgba="0.1 0.9 0.2 1"/>
        </body>
      </body>
    </body>

    <!-- Body 3: the target. Translation fixed at r_T (zero relative translational velocity
         after rendezvous); it rotates freely and torque-free (eq. 20). The ball joint's
         velocity is the body-frame angular velocity omega_T of eq. 20. -->
    <body name="target" pos="2.5 0 0">
      <inertial pos="0 0 0" mass="180" diaginertia="18 18 18"/>
      <joint name="target_rotation" type="ball" damping="0"/>
      <geom name="target_visual" class="visual" type="box" size="0.5 0.5 0.5" material="target_grey"/>
      <geom name="target_collision" class="collision" type="box" size="0.5 0.5 0.5"/>
      <!-- Docking ring around the capture point on the +z face (eq. 21). -->
      <geom name="docking_ring" class="visual" type="cylinder" pos="0 0 0.5" size="0.16 0.012" material="ring_red"/>
      <geom name="docking_hatch" class="visual" type="cylinder" pos="0 0 0.505" size="0.11 0.012" material="ring_dark"/>
      <site name="capture_point" pos="0 0 0.5" size="0.025" rgba="1 1 0 1"/>
    </body>
  </worldbody>

  <!-- One motor per generalised coordinate, in the paper's order (eq. 9): the action
       vector is tau_s of eq. 10 directly, in N m. -->
  <actuator>
    <motor name="servicer_roll_motor" joint="servicer_roll"/>
    <motor name="servicer_pitch_motor" joint="servicer_pitch"/>
    <motor name="servicer_yaw_motor" joint="servicer_yaw"/>
    <motor name="arm_joint1_motor" joint="arm_joint1"/>
    <motor name="arm_joint2_motor" joint="arm_joint2"/>
  </actuator>

  <!-- The arm's clearance, one sensor per collision-geom pair: from the target (both
       links), and from the servicer's own box (link 2 and the end-effector tool, which is
       meant to touch the capture point only; link 1 is mounted on the box, so it always
       sits at its face). Each is the signed distance [m] (negative when
       penetrating), capped at the cutoff, equal to mj_geomDistance(..., distmax=cutoff).
       Contacts are off, so these are how the env detects a collision; a sensor reads the
       state at the start of each physics step. -->
  <sensor>
    <distance name="clearance_link1_target" geom1="link1_collision" geom2="target_collision" cutoff="10"/>
    <distance name="clearance_link2_target" geom1="link2_collision" geom2="target_collision" cutoff="10"/>
    <distance name="clearance_link2_servicer" geom1="link2_collision" geom2="servicer_collision" cutoff="10"/>
    <distance name="clearance_tool_servicer" geom1="end_effector_tool" geom2="servicer_collision" cutoff="10"/>
  </sensor>

  <!-- qpos order: yaw, pitch, roll, theta1, theta2, target quaternion (w x y z).
       home = the paper's training start (Table 4): q_s(0) = [pi/2, -pi/3, 0, -0.3, -0.1]. -->
  <keyframe>
    <key name="home" qpos="0 -1.0471975511965976 1.5707963267948966 -0.3 -0.1 1 0 0 0"/>
  </keyframe>
</mujoco>
