<!--
  HFM: haptic feedback manipulator (3 planned joints, fixed wrist, button panel).

  This file is the single source of truth for the robot: geometry, masses,
  inertias and limits.  Everything in Python (kinematics, casadi dynamics,
  limits, safety parameters) is read from the compiled model.  To change an
  inertia, edit the <inertial> element of that body and nothing else.

  Kinematics: standard DH rows (alpha, a, theta, d) of the paper's Table 2,
    L1 (-pi/2, 0,  q1, l1)   l1 = 0.4 m  -> body "upper_arm" pos (0 0 l1), quat Rx(-pi/2)
    L2 (0,     l2, q2, 0 )   l2 = 0.3 m  -> body "forearm"   pos (l2 0 0)
    L3 (0,     l3, q3, 0 )   l3 = 0.4 m  -> body "panel"     pos (l3 0 0)
  so each body frame equals the DH frame of the previous link, rotated by its
  joint about local z.  The world frame is the DH base frame O0 (gravity -z0).

  Limits: the paper's Table 4 (joint range, speed, acceleration, torque).
  Speed and acceleration limits have no native MJCF field; they are stored as
  <custom> numerics ("hfm/qd_max", "hfm/qdd_max", rad/s and rad/s^2).
  Torque limit: actuator ctrlrange times gear (Nm).

  Inertial parameters (masses, inertias, drive armature) were calibrated against the
  paper's Table 5; see README.md beside this file.
-->
<mujoco model="hfm">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="hfm">
      <joint type="hinge" axis="0 0 1" damping="0" armature="3.4" frictionloss="0"/>
      <motor ctrlrange="-180 180" gear="1"/>
      <site group="4"/>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- contype 2 / conaffinity 1: no self-collision, contact with the floor and with
           bodies whose contype is 1 (the floor) or whose conaffinity is 2 (a hand). -->
      <default class="collision">
        <geom type="capsule" group="3" contype="2" conaffinity="1" density="0"/>
      </default>
    </default>
  </default>

  <custom>
    <!-- Table 4: 100 deg/s and 860 deg/s^2 for every joint, in rad/s and rad/s^2. -->
    <numeric name="hfm/qd_max" data="1.7453292519943295 1.7453292519943295 1.7453292519943295"/>
    <numeric name="hfm/qdd_max" data="15.009831567151235 15.009831567151235 15.009831567151235"/>
    <!-- ISO/TS 15066 power and force limiting (paper Section 3.3.2): effective robot
         mass m_R (kg) adopted by the paper, contact area A of the button (mm^2). -->
    <numeric name="hfm/robot_effective_mass" data="20"/>
    <numeric name="hfm/contact_area" data="100"/>
  </custom>

  <worldbody>
    <body name="base" childclass="hfm">
      <!-- Pedestal: the DH base frame O0 is on top of it, 0.5 m above the floor. -->
      <geom class="visual" type="cylinder" size="0.09 0.25" pos="0 0 -0.25" rgba="0.3 0.3 0.3 1"/>
      <body name="waist_link">
        <inertial pos="0 0 0.2" mass="9.2" diaginertia="0.137 0.137 0.046"/>
        <joint name="waist" range="-1.5707963267948966 1.5707963267948966"/>
        <geom class="visual" type="cylinder" size="0.07 0.2" pos="0 0 0.2" rgba="0.85 0.85 0.85 1"/>
        <geom class="collision" type="cylinder" size="0.07 0.2" pos="0 0 0.2"/>
        <body name="upper_arm" pos="0 0 0.4" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <inertial pos="0.15 0 0" mass="8" diaginertia="0.01 0.0651 0.0651"/>
          <joint name="shoulder" range="-0.7853981633974483 0.7853981633974483"/>
          <geom class="visual" type="cylinder" size="0.075 0.06" rgba="0.2 0.4 0.8 1"/>
          <geom class="visual" fromto="0 0 0 0.3 0 0" size="0.05" rgba="0.85 0.85 0.85 1"/>
          <geom class="collision" fromto="0 0 0 0.3 0 0" size="0.05"/>
          <body name="forearm" pos="0.3 0 0">
            <inertial pos="0.2 0 0" mass="4.6" diaginertia="0.00366 0.0629 0.0629"/>
            <joint name="elbow" range="-2.356194490192345 0"/>
            <geom class="visual" type="cylinder" size="0.06 0.05" rgba="0.2 0.4 0.8 1"/>
            <geom class="visual" fromto="0 0 0 0.4 0 0" size="0.04" rgba="0.85 0.85 0.85 1"/>
            <geom class="collision" fromto="0 0 0 0.4 0 0" size="0.04"/>
            <!-- Fixed wrist (joints 4-6 locked) carrying the button panel: a rigid payload. -->
            <body name="panel" pos="0.4 0 0">
              <inertial pos="0 0 0" mass="3.4" diaginertia="0.0229 0.0229 0.0229"/>
              <geom class="visual" type="sphere" size="0.05" rgba="0.2 0.4 0.8 1"/>
              <geom class="visual" type="box" size="0.01 0.08 0.06" pos="0.05 0 0" rgba="0.1 0.1 0.1 1"/>
              <geom class="collision" type="box" size="0.06 0.08 0.06"/>
              <site name="button" pos="0 0 0" size="0.012" rgba="1 0.2 0.2 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor class="hfm" name="waist" joint="waist"/>
    <motor class="hfm" name="shoulder" joint="shoulder"/>
    <motor class="hfm" name="elbow" joint="elbow"/>
  </actuator>

  <sensor>
    <framepos name="button_pos" objtype="site" objname="button"/>
    <framelinvel name="button_linvel" objtype="site" objname="button"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 -0.2 -1.7" ctrl="0 0 0"/>
  </keyframe>
</mujoco>
