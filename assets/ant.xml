<!-- tempdata's AntMaze ant, written from the numbers of D4RL's locomotion/assets/ant.xml
     (d4rl/locomotion/assets/ant.xml). Maze walls are inserted at MAZE_WALLS from the layout grid. -->
<mujoco model="antmaze">
  <compiler angle="degree" coordinate="local" inertiafromgeom="true"/>
  <option timestep="0.02" integrator="RK4"/>
  <visual>
    <global offwidth="1024" offheight="1024"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <default>
    <joint limited="true" armature="1" damping="1"/>
    <geom condim="3" conaffinity="0" margin="0.01" friction="1 0.5 0.5" solref=".02 1" solimp=".8 .8 .01" density="5.0" rgba="0.8 0.6 0.4 1"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".25 .26 .25" rgb2=".15 .16 .15" width="100" height="100"/>
    <material name="floor" texture="grid" texrepeat="40 40" reflectance="0"/>
    <material name="wall" rgba="0.7 0.5 0.3 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 30" dir="0 0 -1" directional="true" diffuse=".8 .8 .8"/>
    <geom name="floor" type="plane" pos="0 0 0" size="40 40 40" conaffinity="1" condim="3" material="floor"/>
<!-- MAZE_WALLS -->
    <body name="torso" pos="0 0 0.75">
      <camera name="track" mode="trackcom" pos="0 -3 3" xyaxes="1 0 0 0 1 1"/>
      <geom name="torso_geom" type="sphere" pos="0 0 0" size="0.25"/>
      <joint name="root" type="free" pos="0 0 0" limited="false" armature="0" damping="0" margin="0.01"/>
      <body name="front_left_leg" pos="0 0 0">
        <geom name="aux_1_geom" type="capsule" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
        <body name="aux_1" pos="0.2 0.2 0">
          <joint name="hip_1" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom name="left_leg_geom" type="capsule" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
          <body pos="0.2 0.2 0">
            <joint name="ankle_1" type="hinge" pos="0 0 0" axis="-1 1 0" range="30 70"/>
            <geom name="left_ankle_geom" type="capsule" fromto="0 0 0 0.4 0.4 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="front_right_leg" pos="0 0 0">
        <geom name="aux_2_geom" type="capsule" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
        <body name="aux_2" pos="-0.2 0.2 0">
          <joint name="hip_2" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom name="right_leg_geom" type="capsule" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
          <body pos="-0.2 0.2 0">
            <joint name="ankle_2" type="hinge" pos="0 0 0" axis="1 1 0" range="-70 -30"/>
            <geom name="right_ankle_geom" type="capsule" fromto="0 0 0 -0.4 0.4 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="back_leg" pos="0 0 0">
        <geom name="aux_3_geom" type="capsule" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
        <body name="aux_3" pos="-0.2 -0.2 0">
          <joint name="hip_3" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom name="back_leg_geom" type="capsule" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
          <body pos="-0.2 -0.2 0">
            <joint name="ankle_3" type="hinge" pos="0 0 0" axis="-1 1 0" range="-70 -30"/>
            <geom name="third_ankle_geom" type="capsule" fromto="0 0 0 -0.4 -0.4 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="right_back_leg" pos="0 0 0">
        <geom name="aux_4_geom" type="capsule" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
        <body name="aux_4" pos="0.2 -0.2 0">
          <joint name="hip_4" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom name="rightback_leg_geom" type="capsule" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
          <body pos="0.2 -0.2 0">
            <joint name="ankle_4" type="hinge" pos="0 0 0" axis="1 1 0" range="30 70"/>
            <geom name="fourth_ankle_geom" type="capsule" fromto="0 0 0 0.4 -0.4 0" size="0.08"/>
          </body>
        </body>
      </body>
    </body>
    <body name="goal_marker" mocap="true" pos="0 0 0.5">
      <site name="goal" type="sphere" size="0.5" rgba="0.2 0.9 0.2 0.35"/>
    </body>
  </worldbody>
  <actuator>
    <!-- D4RL's actuator order is not the qpos order. -->
    <motor joint="hip_4" ctrllimited="true" ctrlrange="-30 30"/>
    <motor joint="ankle_4" ctrllimited="true" ctrlrange="-30 30"/>
    <motor joint="hip_1" ctrllimited="true" ctrlrange="-30 30"/>
    <motor joint="ankle_1" ctrllimited="true" ctrlrange="-30 30"/>
    <motor joint="hip_2" ctrllimited="true" ctrlrange="-30 30"/>
    <motor joint="ankle_2" ctrllimited="true" ctrlrange="-30 30"/>
    <motor joint="hip_3" ctrllimited="true" ctrlrange="-30 30"/>
    <motor joint="ankle_3" ctrllimited="true" ctrlrange="-30 30"/>
  </actuator>
</mujoco>
