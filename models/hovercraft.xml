<!-- Caltech MVWT hovercraft (Aguiar & Hespanha 2003, Section 5.1; Cremean et al. 2002).
     Every number's source is in models/README.md. -->
<mujoco model="hovercraft">
  <compiler angle="radian" autolimits="true"/>
  <!-- RK4 at 1 ms matches the paper's ODE to ~1e-11; Euler would integrate joint damping implicitly. -->
  <option timestep="0.001" integrator="RK4"/>

  <custom>
    <!-- Tells mjtrack which nominal vehicle model reads this MJCF. -->
    <text name="mjtrack.vehicle" data="hovercraft"/>
  </custom>

  <default>
    <default class="hovercraft">
      <joint damping="4.5" armature="0" limited="false"/>
      <site size="0.01" rgba="1 0.5 0 1" group="4"/>
      <motor ctrlrange="-4.5 4.5" ctrllimited="true"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- The slides are planar: any contact would lock them, so the hull never collides. -->
      <default class="collision">
        <geom contype="0" conaffinity="0" group="3" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="deck" rgba="0.85 0.85 0.88 1"/>
    <material name="skirt" rgba="0.15 0.15 0.18 1"/>
    <material name="fan" rgba="0.9 0.35 0.1 1"/>
    <material name="nose" rgba="0.1 0.6 0.9 1"/>
  </asset>

  <worldbody>
    <body name="hull" pos="0 0 0.06" childclass="hovercraft">
      <!-- Order matters: slides first, then yaw, so qvel = (x', y', theta'). -->
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="yaw" type="hinge" axis="0 0 1" damping="0.41"/>
      <!-- Explicit inertial: otherwise MuJoCo would silently use the geoms' inertia. -->
      <inertial pos="0 0 0" mass="5.5" diaginertia="0.047 0.047 0.047"/>
      <camera name="track" mode="trackcom" pos="0 -1.6 1.6" xyaxes="1 0 0 0 0.7071 0.7071"/>
      <geom name="deck" class="visual" type="cylinder" size="0.2 0.02" material="deck"/>
      <geom name="skirt" class="visual" type="cylinder" size="0.21 0.03" pos="0 0 -0.035" material="skirt"/>
      <geom name="nose" class="visual" type="box" size="0.05 0.015 0.012" pos="0.16 0 0.03" material="nose"/>
      <geom name="fan_s_duct" class="visual" type="cylinder" size="0.045 0.04" pos="-0.1 -0.123 0.07"
            zaxis="1 0 0" material="fan"/>
      <geom name="fan_p_duct" class="visual" type="cylinder" size="0.045 0.04" pos="-0.1 0.123 0.07"
            zaxis="1 0 0" material="fan"/>
      <geom name="hull_collision" class="collision" type="cylinder" size="0.21 0.05"/>
      <!-- Thrust acts at the CoM height (z = 0 in the body) so the fans make no roll/pitch moment. -->
      <site name="fan_s" pos="-0.1 -0.123 0"/>
      <site name="fan_p" pos="-0.1 0.123 0"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Starboard (right, -y) and port (left, +y) fans pushing along body x:
         (u1, u2) = (F_s + F_p, l (F_s - F_p)) with l = 0.123 m. -->
    <motor name="fan_s" class="hovercraft" site="fan_s" gear="1 0 0 0 0 0"/>
    <motor name="fan_p" class="hovercraft" site="fan_p" gear="1 0 0 0 0 0"/>
  </actuator>
</mujoco>
