<!-- A 1.5 kg F450-class quadrotor (user-like, made from models/quadrotor.xml): arms 0.225 m, rotors 0..8 N,
     drag moment 0.016 m per newton. -->
<mujoco model="quad_f450">
  <compiler angle="radian" autolimits="true"/>
  <!-- viscosity: an effective value, so that MuJoCo's inertia-box Stokes drag gives the Crazyflie's
       identified linear drag at hover (models/README.md); density 0 leaves the quadratic term out. -->
  <option timestep="0.001" integrator="RK4" density="0" viscosity="0.007753"/>

  <custom>
    <!-- Tells mjtrack which nominal vehicle model reads this MJCF. -->
    <text name="mjtrack.vehicle" data="quadrotor"/>
  </custom>

  <default>
    <default class="quadrotor">
      <site size="0.004" rgba="1 0.5 0 1" group="4"/>
      <!-- Rotors push along their site's z (body z); the torque entry is the rotor's drag moment,
           km / kf = 7.94e-12 / 3.16e-10 = 0.025127 m per newton of thrust, signed by spin direction. -->
      <motor ctrlrange="0 8"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <!-- Free flight: no contacts (a set-point started upside down must not hit the floor). -->
      <default class="collision">
        <geom contype="0" conaffinity="0" group="3" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="frame" rgba="0.12 0.12 0.14 1"/>
    <material name="board" rgba="0.1 0.45 0.2 1"/>
    <material name="prop_cw" rgba="0.9 0.35 0.1 0.8"/>
    <material name="prop_ccw" rgba="0.1 0.6 0.9 0.8"/>
  </asset>

  <worldbody>
    <body name="quadrotor" pos="0 0 1" childclass="quadrotor">
      <freejoint name="root"/>
      <!-- Explicit inertial at the body origin, aligned with the body axes (principal). -->
      <inertial pos="0 0 0" mass="1.5" diaginertia="0.029 0.029 0.055"/>
      <camera name="track" mode="trackcom" pos="0 -0.6 0.35" xyaxes="1 0 0 0 0.5 0.866"/>
      <geom name="board" class="visual" type="box" size="0.016 0.016 0.004" material="board"/>
      <geom name="arm_a" class="visual" type="capsule" size="0.0025" fromto="-0.028 -0.028 0 0.028 0.028 0"
            material="frame"/>
      <geom name="arm_b" class="visual" type="capsule" size="0.0025" fromto="-0.028 0.028 0 0.028 -0.028 0"
            material="frame"/>
      <geom name="nose" class="visual" type="box" size="0.008 0.003 0.003" pos="0.02 0 0.005" material="prop_ccw"/>
      <geom name="prop0" class="visual" type="cylinder" size="0.0231 0.001" pos="0.028 -0.028 0.006" material="prop_cw"/>
      <geom name="prop1" class="visual" type="cylinder" size="0.0231 0.001" pos="-0.028 -0.028 0.006" material="prop_ccw"/>
      <geom name="prop2" class="visual" type="cylinder" size="0.0231 0.001" pos="-0.028 0.028 0.006" material="prop_cw"/>
      <geom name="prop3" class="visual" type="cylinder" size="0.0231 0.001" pos="0.028 0.028 0.006" material="prop_ccw"/>
      <geom name="hull_collision" class="collision" type="cylinder" size="0.05 0.01"/>
      <!-- Rotor sites at the CoM height: the thrusts make roll and pitch moments by their lever arms alone. -->
      <site name="rotor0" pos="0.159 -0.159 0"/>
      <site name="rotor1" pos="-0.159 -0.159 0"/>
      <site name="rotor2" pos="-0.159 0.159 0"/>
      <site name="rotor3" pos="0.159 0.159 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="rotor0" class="quadrotor" site="rotor0" gear="0 0 1 0 0 -0.016"/>
    <motor name="rotor1" class="quadrotor" site="rotor1" gear="0 0 1 0 0 0.016"/>
    <motor name="rotor2" class="quadrotor" site="rotor2" gear="0 0 1 0 0 -0.016"/>
    <motor name="rotor3" class="quadrotor" site="rotor3" gear="0 0 1 0 0 0.016"/>
  </actuator>
</mujoco>
