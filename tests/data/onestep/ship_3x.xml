<!-- A 3.8 m, 643 kg boat: CyberShip II Froude-scaled by 3 in length (user-like, made from models/ship.xml):
     masses x27, inertias x243, damping: linear x15.6 (force) and x140 (yaw), quadratic x9 and x243. -->
<mujoco model="ship_3x">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="RK4"/>

  <custom>
    <!-- Tells mjtrack which nominal vehicle model reads this MJCF. -->
    <text name="mjtrack.vehicle" data="ship"/>
    <!-- The hull's hydrodynamics in body axes (surge, sway, yaw), which MuJoCo has no model for:
         mjtrack's planar completion (mjtrack/plants/added_mass.py) applies them inside every
         mj_forward, and the nominal model reads the same numbers. -->
    <numeric name="mjtrack.hull.added_mass" data="54 270 243"/>
    <numeric name="mjtrack.hull.linear_damping" data="11.2631 13.8683 266.563"/>
    <numeric name="mjtrack.hull.quadratic_damping" data="11.9468 328.256 182.25"/>
  </custom>

  <default>
    <default class="ship">
      <joint armature="0" damping="0" limited="false"/>
      <site size="0.01" rgba="1 0.5 0 1" group="4"/>
      <motor ctrlrange="-54 54"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- Planar slides: any contact would lock them, so the hull never collides. -->
      <default class="collision">
        <geom contype="0" conaffinity="0" group="3" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="hull" rgba="0.85 0.3 0.2 1"/>
    <material name="deck" rgba="0.9 0.9 0.85 1"/>
    <material name="bridge" rgba="0.2 0.3 0.5 1"/>
  </asset>

  <worldbody>
    <body name="hull" pos="0 0 0.05" childclass="ship">
      <!-- Slides first, then yaw, so qvel = (x', y', psi'), as the hovercraft. -->
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <!-- The rigid body alone (the added mass is the completion's), CoM at the body origin (x_g dropped):
           23.0 kg here and 0.8 kg in the superstructure below, 23.8 kg and I_z = 1.76 kg m^2 in all. -->
      <inertial pos="0 0 0" mass="621" diaginertia="413.1 413.1 413.1"/>
      <camera name="track" mode="trackcom" pos="0 -3.5 3.0" xyaxes="1 0 0 0 0.65 0.76"/>
      <geom name="hull" class="visual" type="ellipsoid" size="0.6275 0.145 0.055" material="hull"/>
      <geom name="deck" class="visual" type="box" size="0.45 0.12 0.01" pos="-0.05 0 0.05" material="deck"/>
      <!-- A child body makes MuJoCo store the slides' mass block in full (a lone body is "simple":
           diagonal), which the planar completion needs for R M_A R'. It sits at the origin, so the CoM stays. -->
      <body name="superstructure">
        <inertial pos="0 0 0" mass="21.6" diaginertia="14.58 14.58 14.58"/>
        <geom name="bridge" class="visual" type="box" size="0.08 0.09 0.04" pos="0.3 0 0.1" material="bridge"/>
      </body>
      <geom name="hull_collision" class="collision" type="ellipsoid" size="0.6275 0.145 0.055"/>
      <!-- Actuation at the CoM: a surge force and a yaw moment (Pettersen & Nijmeijer's tau_u, tau_r). -->
      <site name="propulsion" pos="0 0 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="surge" class="ship" site="propulsion" gear="1 0 0 0 0 0"/>
    <motor name="yaw" class="ship" site="propulsion" gear="0 0 0 0 0 1" ctrlrange="-121.5 121.5"/>
  </actuator>
</mujoco>
