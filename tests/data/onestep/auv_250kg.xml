<!-- A 250 kg AUV, 3 m long: between REMUS 100 and the shipped Sirene.
     Made from models/auv.xml: a solid ellipsoid 1.005 rho V heavy, hull 2.969 m x 0.400 m. -->
<mujoco model="auv_250kg">
  <compiler angle="radian" autolimits="true"/>
  <!-- Water: MuJoCo's ellipsoid fluid model reads density and viscosity from here.
       Fluid density alone makes no buoyancy: that is the "buoyancy" body below. -->
  <option timestep="0.005" integrator="RK4" density="1000" viscosity="0.0009" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <custom>
    <text name="mjtrack.vehicle" data="auv"/>
  </custom>

  <default>
    <default class="auv">
      <site size="0.02" rgba="1 0.5 0 1" group="4"/>
      <motor ctrllimited="true"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0" fluidshape="none"/>
      </default>
      <!-- The hull is the only geom the water sees: fluidshape="ellipsoid" with MuJoCo's
           default coefficients (blunt drag 0.5, slender drag 0.25, angular drag 1.5,
           Kutta lift 1.0, Magnus lift 1.0), written out so they are on record. -->
      <default class="hull">
        <geom type="ellipsoid" contype="0" conaffinity="0" group="3" density="0"
              fluidshape="ellipsoid" fluidcoef="0.5 0.25 1.5 1.0 1.0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="hull" rgba="0.95 0.75 0.1 1"/>
    <material name="fin" rgba="0.2 0.2 0.25 1"/>
  </asset>

  <worldbody>
    <!-- Body origin = centre of mass; the hull ellipsoid is centred there, axes aligned. -->
    <body name="auv" pos="0 0 0" childclass="auv">
      <freejoint name="root"/>
      <!-- 1.005 rho V: slightly heavy. Solid-ellipsoid inertia m/5 (b^2 + c^2) etc. -->
      <inertial pos="0 0 0" mass="250" diaginertia="4 112.21 112.21"/>
      <camera name="track" mode="trackcom" pos="-9 -9 5" xyaxes="0.7071 -0.7071 0 0.25 0.25 0.9354"/>
      <geom name="hull" class="hull" size="1.48465 0.2 0.2" material="hull"/>
      <geom name="fin_v" class="visual" type="box" size="0.25 0.02 0.35" pos="-1.85 0 0.55" material="fin"/>
      <geom name="fin_h" class="visual" type="box" size="0.25 0.55 0.02" pos="-1.85 0 0" material="fin"/>
      <geom name="nose" class="visual" type="sphere" size="0.12" pos="1.95 0 0" material="fin"/>
      <site name="thrust" pos="0 0 0"/>
      <!-- Centre of buoyancy r_B = (0, 0, 0.15) m, above the CoM: gravcomp pushes up at this body's
           CoM with force mass * gravcomp * g = rho V g. Its mass is below MuJoCo's mjMINVAL (1e-15),
           so the fluid model skips it (no inertia-box drag) and its weight is 1e-16 kg. -->
      <body name="buoyancy" pos="0 0 0.05" gravcomp="2.4875622e+18">
        <inertial pos="0 0 0" mass="1e-16" diaginertia="1e-16 1e-16 1e-16"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- tau_u along body x, tau_q about body y, tau_r about body z; roll is not actuated. -->
    <motor name="surge" class="auv" site="thrust" gear="1 0 0 0 0 0" ctrlrange="-400 400"/>
    <motor name="pitch" class="auv" site="thrust" gear="0 0 0 0 1 0" ctrlrange="-800 800"/>
    <motor name="yaw" class="auv" site="thrust" gear="0 0 0 0 0 1" ctrlrange="-800 800"/>
  </actuator>
</mujoco>
