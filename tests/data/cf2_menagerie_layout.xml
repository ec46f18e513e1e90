<!-- A Crazyflie 2 in MuJoCo Menagerie's actuator layout (bitcraze_crazyflie_2/cf2.xml): one
     body-thrust motor and three moment motors at one site, negative moment gears, air at
     density 1.225 and viscosity 1.8e-5 (MuJoCo's inertia-box drag), Menagerie's inertial values.
     Written for the tests with primitive geoms (Menagerie's meshes are not vendored); it declares
     no mjtrack.vehicle, so a scenario names vehicle_type = "quadrotor". -->
<mujoco model="cf2 layout">
  <option timestep="0.001" integrator="RK4" density="1.225" viscosity="1.8e-5"/>
  <compiler autolimits="true"/>
  <worldbody>
    <body name="cf2" pos="0 0 0.1">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.027" diaginertia="2.3951e-5 2.3951e-5 3.2347e-5"/>
      <geom type="box" size="0.03 0.03 0.005" contype="0" conaffinity="0" density="0"/>
      <site name="actuation" pos="0 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <motor ctrlrange="0 0.35" gear="0 0 1 0 0 0" site="actuation" name="body_thrust"/>
    <motor ctrlrange="-0.00001 0.00001" gear="0 0 0 -1 0 0" site="actuation" name="x_moment"/>
    <motor ctrlrange="-0.00001 0.00001" gear="0 0 0 0 -1 0" site="actuation" name="y_moment"/>
    <motor ctrlrange="-0.00001 0.00001" gear="0 0 0 0 0 -1" site="actuation" name="z_moment"/>
  </actuator>
</mujoco>
