<mujoco model="ship scene">
  <include file="ship.xml"/>

  <statistic center="0 0 0" extent="8"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-30" offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <material name="marker" rgba="0.1 0.9 0.2 0.7"/>
  </asset>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <!-- The water is visual only: the hull collides with nothing. -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <camera name="overview" pos="0 -14 14" xyaxes="1 0 0 0 0.71 0.71"/>
    <!-- Reference marker: the runner moves it to p_d(t); mocap bodies add no degrees of freedom. -->
    <body name="reference" mocap="true" pos="0 0 0.1">
      <geom name="reference" type="sphere" size="0.08" material="marker" contype="0" conaffinity="0" group="1" density="0"/>
    </body>
  </worldbody>
</mujoco>
