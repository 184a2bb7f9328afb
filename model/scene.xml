<!-- Scene dressing for the micro-lathe: floor, lights and cameras. The machine is in microlathe.xml. -->
<mujoco model="microlathe scene">
  <include file="microlathe.xml"/>

  <statistic center="0 0 0.015" extent="0.05"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-25"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             width="512" height="512" mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="top" pos="0 0 0.2" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0.1 0.1 0.005" material="grid" contype="0" conaffinity="0"/>
    <camera name="overview" pos="0.07 -0.07 0.06" xyaxes="0.707 0.707 0 -0.3 0.3 0.905"/>
    <camera name="tool" pos="0.0 0.035 0.03" xyaxes="-1 0 0 0 -0.3 0.954"/>
  </worldbody>
</mujoco>
