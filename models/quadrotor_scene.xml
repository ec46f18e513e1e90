<mujoco model="quadrotor scene">
  <include file="quadrotor.xml"/>

  <statistic center="0 0 1" extent="3"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-25" offwidth="1280" offheight="960"/>
    <map znear="0.01" zfar="60"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="2 2" reflectance="0.1"/>
    <material name="marker" rgba="0.1 0.9 0.2 0.7"/>
  </asset>

  <worldbody>
    <light pos="0 0 8" dir="0 0 -1" directional="true"/>
    <!-- Visual only: the vehicle's geoms collide with nothing. -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <camera name="overview" pos="0 -4.5 3.5" xyaxes="1 0 0 0 0.6 0.8"/>
    <body name="reference" mocap="true" pos="0 0 1">
      <geom name="reference" type="sphere" size="0.02" material="marker" contype="0" conaffinity="0" group="1" density="0"/>
    </body>
  </worldbody>
</mujoco>
