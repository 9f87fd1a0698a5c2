<mujoco model="space_capture scene">
  <include file="space_capture.xml"/>

  <statistic center="1.25 0 0.4" extent="3.5"/>

  <visual>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.25 0.25 0.25" specular="0 0 0"/>
    <rgba haze="0.02 0.02 0.05 1"/>
    <global azimuth="-90" elevation="-15" offwidth="1280" offheight="720"/>
    <quality shadowsize="1024"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.02 0.02 0.06" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.08 0.08 0.12" rgb2="0.1 0.1 0.15"
             markrgb="0.3 0.3 0.4" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="8 8" texuniform="true" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="1 -4 6" dir="-0.1 0.6 -1" directional="true" diffuse="0.8 0.8 0.75"/>
    <light name="fill" pos="-2 3 3" dir="0.4 -0.6 -0.5" directional="true" diffuse="0.25 0.25 0.3"/>
    <!-- A visual reference plane below the scene (no gravity, no contact). -->
    <geom name="floor" type="plane" pos="0 0 -2.2" size="0 0 0.05" material="grid" contype="0" conaffinity="0"/>
    <!-- Frames both bodies from the side, looking along +y at the capture workspace. -->
    <camera name="overview" pos="1.3 -6.0 1.8" xyaxes="1 0 0 0 0.34 0.94" fovy="45"/>
    <camera name="oblique" pos="4.8 -3.6 2.6" xyaxes="0.6 0.8 0 -0.33 0.25 0.91" fovy="45"/>
  </worldbody>
</mujoco>
