<mujoco model="auv scene">
  <include file="auv.xml"/>

  <statistic center="0 0 0" extent="30"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.35 0.35 0.4" specular="0 0 0"/>
    <global azimuth="135" elevation="-25" offwidth="1280" offheight="960"/>
    <rgba haze="0.05 0.25 0.4 1"/>
    <map znear="0.05" zfar="400" fogstart="1" fogend="3"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.1 0.4 0.6" rgb2="0.0 0.05 0.15" width="512" height="3072"/>
    <texture type="2d" name="seabed" builtin="checker" mark="edge" rgb1="0.15 0.3 0.35" rgb2="0.1 0.25 0.3"
             markrgb="0.5 0.6 0.6" width="300" height="300"/>
    <material name="seabed" texture="seabed" texuniform="true" texrepeat="0.2 0.2"/>
    <material name="marker" rgba="0.1 0.9 0.2 0.7"/>
  </asset>

  <worldbody>
    <light pos="0 0 40" dir="0 0 -1" directional="true"/>
    <!-- A visual seabed well below the run; contacts are disabled in the model anyway. -->
    <geom name="seabed" type="plane" size="0 0 1" pos="0 0 -25" material="seabed" contype="0" conaffinity="0"/>
    <camera name="overview" pos="0 -95 55" xyaxes="1 0 0 0 0.346 0.938"/>
    <body name="reference" mocap="true" pos="0 0 0">
      <geom name="reference" type="sphere" size="0.4" material="marker" contype="0" conaffinity="0" group="1" density="0"/>
    </body>
  </worldbody>
</mujoco>
