<!--
  The planar body: Amoeba as real physics (sags_brax/envs/planar.py steps it with MJX).

  A puck with three joints, slide x, slide y and hinge yaw, so qpos = [x, y, th]. Two
  actuators, both ctrl in [-1, 1]: "thrust" pushes along the body's own x axis (a site
  transmission, so the force turns with the heading) and "turn" is a yaw motor. Joint
  damping makes it coast to a stop; the slide joints' limits are the walls at +-1 (the
  drawn walls stand one body radius further out, so the puck touches them there).

  Physics (with the env's 5 substeps of 0.01 s, one control step = 0.05 s):
    mass 1, damping 20 -> time constant 0.05 s; thrust gear 8 -> top speed 0.4 = 0.02/step
    Izz 0.01, damping 0.2 -> time constant 0.05 s; turn gear 0.2 pi -> pi rad/s = pi/20/step
  No contacts (the walls are joint limits), no gravity (the plane is horizontal anyway),
  Newton with one iteration: cheap in MJX on CPU.
-->
<mujoco model="planar_body">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0" integrator="Euler" solver="Newton" iterations="1"
          ls_iterations="4" jacobian="dense">
    <flag contact="disable" warmstart="disable"/>
  </option>

  <visual>
    <quality shadowsize="0"/>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.93 0.93 0.93" rgb2="0.85 0.85 0.85"
             width="200" height="200" mark="edge" markrgb="0.75 0.75 0.75"/>
    <material name="floor" texture="grid" texrepeat="25 25" reflectance="0"/>
    <material name="wall" rgba="0.35 0.35 0.4 1"/>
    <material name="body" rgba="0.15 0.35 0.8 1"/>
    <material name="nose" rgba="1 0.55 0 1"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0"/>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" castshadow="false" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
    <!-- the arena: [-1, 1]^2 of positions, walls one body radius outside it -->
    <geom name="floor" type="plane" size="3 3 0.1" material="floor"/>
    <geom name="wall_px" type="box" pos="1.09 0 0.03" size="0.03 1.12 0.03" material="wall"/>
    <geom name="wall_nx" type="box" pos="-1.09 0 0.03" size="0.03 1.12 0.03" material="wall"/>
    <geom name="wall_py" type="box" pos="0 1.09 0.03" size="1.12 0.03 0.03" material="wall"/>
    <geom name="wall_ny" type="box" pos="0 -1.09 0.03" size="1.12 0.03 0.03" material="wall"/>
    <camera name="top" pos="0 0 3.3" xyaxes="1 0 0 0 1 0" fovy="42"/>
    <camera name="angled" pos="0 -2.3 2.1" xyaxes="1 0 0 0 0.67 0.74" fovy="45"/>

    <body name="body" pos="0 0 0.03">
      <joint name="x" type="slide" axis="1 0 0" range="-1 1" damping="20"/>
      <joint name="y" type="slide" axis="0 1 0" range="-1 1" damping="20"/>
      <joint name="yaw" type="hinge" axis="0 0 1" damping="0.2"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <geom name="puck" type="cylinder" size="0.06 0.025" material="body"/>
      <!-- the nose shows the heading (+x of the body frame) -->
      <geom name="nose" type="box" pos="0.06 0 0.028" size="0.05 0.02 0.006" material="nose"/>
      <site name="thrust" pos="0 0 0" size="0.01"/>
    </body>
  </worldbody>

  <actuator>
    <general name="thrust" site="thrust" gear="8 0 0 0 0 0" ctrlrange="-1 1"/>
    <general name="turn" joint="yaw" gear="0.6283185307179586" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
