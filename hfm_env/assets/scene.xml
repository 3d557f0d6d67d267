<!--
  HFM scene: the robot (hfm.xml), a floor, lights, and the control-panel area SC.

  SC (paper Section 3.3.1) is the site "control_panel": a 0.6 m x 0.5 m rectangle
  (box half-sizes 0.3 x 0.25, drawn 2 mm thick).  Its local x axis is world y (the
  0.6 m side, left-right for the user), its local y axis runs up the panel, tilted
  45 deg towards the robot, and its local z axis is the panel normal pointing to the
  user's side SP.  Center (0.42, 0, 0.72) m in the DH base frame.  This placement
  maximises the smallest distance to the joint limits of the inverse kinematics over
  the rectangle (about 23 deg); see hfm_env/assets/README.md.
-->
<mujoco model="hfm scene">
  <include file="hfm.xml"/>

  <statistic center="0.3 0 0.4" extent="1.2"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="150" elevation="-20"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
      rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
      reflectance="0.2"/>
  </asset>

  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="floor" pos="0 0 -0.5" size="0 0 0.05" type="plane" material="groundplane"/>
    <site name="control_panel" type="box" pos="0.42 0 0.72" size="0.3 0.25 0.001"
      xyaxes="0 1 0 -0.7071067811865476 0 0.7071067811865476" rgba="1 0 0 0.25" group="1"/>
  </worldbody>
</mujoco>
