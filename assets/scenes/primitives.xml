<!-- Renderer test scene: one geom of every type the rzjax renderer draws (plane, box, sphere,
     capsule, cylinder, ellipsoid, mesh), a builtin checker floor, a directional light that casts
     shadows, a hidden collision-only geom (group 3) and an invisible geom (alpha 0). -->
<mujoco model="primitives">
  <visual>
    <headlight ambient="0.1 0.1 0.1" diffuse="0.4 0.4 0.4" specular="0.2 0.2 0.2"/>
    <map znear="0.01" zfar="50"/>
  </visual>
  <statistic extent="2" center="0 0 0.3"/>
  <default>
    <!-- Only the floor and the free box collide, so MJX (no cylinder-box collision) accepts it. -->
    <geom contype="0" conaffinity="0"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.3 0.35" rgb2="0.55 0.6 0.65"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="4 4" texuniform="true"/>
    <material name="red_mat" rgba="0.85 0.2 0.2 1" specular="0.6" shininess="0.6"/>
    <mesh name="tetra" vertex="0 0 0  0.16 0 0  0 0.16 0  0 0 0.16"/>
    <mesh name="octa" vertex="0.1 0 0  -0.1 0 0  0 0.1 0  0 -0.1 0  0 0 0.12  0 0 -0.12"
          face="0 2 4  2 1 4  1 3 4  3 0 4  2 0 5  1 2 5  3 1 5  0 3 5"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0.5 -0.5 2" dir="-0.25 0.25 -1" directional="true" castshadow="true"
           diffuse="0.7 0.7 0.7" ambient="0.15 0.15 0.15" specular="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="1" conaffinity="1"/>
    <geom name="box" type="box" pos="-0.35 0.0 0.12" size="0.1 0.08 0.12" euler="0 0 25"
          material="red_mat"/>
    <geom name="sphere" type="sphere" pos="0.0 0.0 0.1" size="0.1" rgba="0.2 0.7 0.3 1"/>
    <geom name="capsule" type="capsule" pos="0.35 0.0 0.15" size="0.06 0.1" euler="30 20 0"
          rgba="0.2 0.4 0.9 1"/>
    <geom name="cylinder" type="cylinder" pos="-0.2 0.35 0.1" size="0.08 0.1" euler="0 70 10"
          rgba="0.9 0.7 0.1 1"/>
    <geom name="ellipsoid" type="ellipsoid" pos="0.2 0.35 0.12" size="0.14 0.07 0.1"
          euler="0 0 40" rgba="0.7 0.3 0.8 1"/>
    <geom name="tetra" type="mesh" mesh="tetra" pos="-0.15 -0.35 0.01" euler="0 0 30"
          rgba="0.3 0.8 0.8 1"/>
    <geom name="octa" type="mesh" mesh="octa" pos="0.2 -0.35 0.13" euler="15 25 0"
          rgba="0.95 0.5 0.2 1"/>
    <geom name="collision_only" type="box" pos="0 0 0.5" size="0.3 0.3 0.02" group="3"
          rgba="1 0 0 1"/>
    <geom name="invisible" type="sphere" pos="0 0.1 0.3" size="0.08" rgba="1 1 1 0"/>
    <body name="mover" pos="0 -0.1 0.45">
      <freejoint/>
      <geom name="free_box" type="box" size="0.05 0.04 0.03" euler="10 20 30" rgba="0.9 0.9 0.9 1"
            contype="1" conaffinity="1"/>
    </body>
    <camera name="front" pos="0 -1.4 0.9" xyaxes="1 0 0 0 0.55 0.835" fovy="45"/>
    <camera name="top" pos="0 0 2.0" xyaxes="1 0 0 0 1 0" fovy="40"/>
    <camera name="side" pos="1.3 0.4 0.5" xyaxes="-0.3 0.954 0 -0.25 -0.08 0.965" fovy="50"/>
  </worldbody>
</mujoco>
