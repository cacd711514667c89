<!--
  tempdata's Franka Kitchen: a 9-DoF Franka-like arm in front of the D4RL kitchen layout, built
  from primitives only. Written from the published numbers of D4RL's kitchen model (adept_envs franka and kitchen XML)
  (joint anchors, axes, ranges, damping, masses, actuator gains, collision boxes in world
  coordinates at reset); every static part is a world geom at its measured world position.
  qpos order (nq 30, nv 29): arm 0-6, fingers 7-8, knob/burner pairs 9-16, light switch 17-18,
  slide door 19, hinge doors 20-21, microwave 22, kettle free joint 23-29 - D4RL's order.
  The arm's collision shapes are capsules and boxes around the Panda meshes' bounding boxes;
  arm links do not collide with each other (contype 1 / conaffinity 0), only with the kitchen,
  the kettle and the floor.
-->
<mujoco model="tempdata-kitchen">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <size njmax="2000" nconmax="500"/>

  <visual>
    <!-- Coarser capsules and cylinders than MuJoCo's 28x16: the 64x64 pixel observations look the
         same and the software rasteriser draws the scene 3-4x faster. -->
    <quality offsamples="0" numslices="12" numstacks="6"/>
    <global offwidth="640" offheight="640"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <default>
    <default class="kitchen">
      <geom contype="0" conaffinity="1" condim="3" margin="0.001" rgba="0.78 0.74 0.66 1"/>
    </default>
    <default class="door">
      <geom contype="0" conaffinity="1" condim="3" margin="0.001" solref="0.02 1" solimp="0.8 0.9 0.01" rgba="0.55 0.6 0.66 1"/>
    </default>
    <default class="handle">
      <geom contype="0" conaffinity="1" condim="3" margin="0.001" solref="0.02 1" solimp="0.8 0.9 0.01" rgba="0.8 0.8 0.82 1"/>
    </default>
    <default class="arm">
      <joint damping="100"/>
      <geom contype="1" conaffinity="0" condim="3" rgba="0.92 0.92 0.92 1"/>
    </default>
    <default class="forearm">
      <joint damping="10"/>
      <geom contype="1" conaffinity="0" condim="3" rgba="0.92 0.92 0.92 1"/>
    </default>
    <default class="finger">
      <joint type="slide" axis="0 1 0" range="0 0.04" damping="100" armature="5"/>
      <geom contype="1" conaffinity="0" condim="6" friction="1 0.5 0.0001" solref="0.01 1" solimp="0.8 0.9 0.001" margin="0.001" rgba="0.25 0.25 0.25 1"/>
    </default>
    <default class="knob">
      <joint type="hinge" axis="0 0 1" range="-1.57 0" damping="2" armature="0.001"/>
      <geom contype="0" conaffinity="1" condim="3" margin="0.001" rgba="0.2 0.2 0.2 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0.5 4" dir="0 0 -1" diffuse="0.5 0.5 0.5"/>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.55 0.5 0.45 1"/>

    <!-- ===== Robot: base at (0, 0, 1.8), yaw 1.57, facing +y ===== -->
    <body name="panda0_link0" pos="0 0 1.8" euler="0 0 1.57" childclass="arm">
      <inertial pos="0 0 0.05" mass="2.91242" diaginertia="0.0123 0.0114 0.0083"/>
      <geom name="link0_c" type="capsule" fromto="-0.05 0 0.03 0.02 0 0.1" size="0.07" group="1"/>
      <geom name="pedestal" type="cylinder" pos="0 0 -0.45" size="0.12 0.45" contype="0" conaffinity="0" rgba="0.3 0.3 0.32 1"/>
      <body name="panda0_link1" pos="0 0 0.333">
        <inertial pos="0 -0.03 -0.07" mass="2.7063" diaginertia="0.016 0.015 0.0053"/>
        <joint name="panda0_joint1" range="-2.8973 2.8973"/>
        <geom name="link1_c" type="capsule" fromto="0 0 -0.14 0 -0.07 0" size="0.055"/>
        <body name="panda0_link2" quat="0.707107 -0.707107 0 0">
          <inertial pos="0 -0.07 0.03" mass="2.73046" diaginertia="0.0164 0.0154 0.0054"/>
          <joint name="panda0_joint2" range="-1.7628 1.7628"/>
          <geom name="link2_c" type="capsule" fromto="0 0 0.07 0 -0.14 0" size="0.055"/>
          <body name="panda0_link3" pos="0 -0.316 0" quat="0.707107 0.707107 0 0">
            <inertial pos="0.04 0.03 -0.07" mass="2.04104" diaginertia="0.0087 0.0085 0.0037"/>
            <joint name="panda0_joint3" range="-2.8973 2.8973"/>
            <geom name="link3_c" type="capsule" fromto="0 0 -0.07 0.08 0.05 0" size="0.055"/>
            <body name="panda0_link4" pos="0.0825 0 0" quat="0.707107 0.707107 0 0">
              <inertial pos="-0.04 0.04 0.03" mass="2.08129" diaginertia="0.009 0.0088 0.0038"/>
              <joint name="panda0_joint4" range="-3.0718 -0.4"/>
              <geom name="link4_c" type="capsule" fromto="-0.08 0 0 0 0.07 0.05" size="0.055"/>
              <body name="panda0_link5" pos="-0.0825 0.384 0" quat="0.707107 -0.707107 0 0" childclass="forearm">
                <inertial pos="0 0.04 -0.1" mass="3.00049" diaginertia="0.0262 0.0252 0.0054"/>
                <joint name="panda0_joint5" range="-2.8973 2.8973"/>
                <geom name="link5_c" type="capsule" fromto="0 0 -0.21 0 0.07 0" size="0.055"/>
                <body name="panda0_link6" euler="1.57 0 1.57">
                  <inertial pos="0.06 0.01 0" mass="1.3235" diaginertia="0.004 0.0033 0.0021"/>
                  <joint name="panda0_joint6" range="-1.6573 2.1127"/>
                  <geom name="link6_c" type="capsule" fromto="0 0 0 0.09 0.02 0" size="0.05"/>
                  <body name="panda0_link7" pos="0.088 0 0" euler="1.57 0 0.7854">
                    <inertial pos="0 0 0.11" mass="1.01909" diaginertia="0.0035 0.0029 0.0011"/>
                    <joint name="panda0_joint7" range="-2.8973 2.8973"/>
                    <geom name="link7_c" type="cylinder" pos="0 0 0.075" size="0.045 0.025"/>
                    <geom name="hand_c" type="box" pos="0 0 0.127" quat="0.92388 0 0 -0.382683" size="0.025 0.092 0.046" rgba="0.92 0.92 0.92 1"/>
                    <site name="end_effector" pos="0 0 0.210" size="0.01" rgba="1 0 0 0.4"/>
                    <!-- between the finger pads' centres: where scripted grasps aim -->
                    <site name="grip" pos="0 0 0.226" size="0.005" rgba="0 1 0 0"/>
                    <body name="panda0_leftfinger" pos="0 0 0.1654" quat="0.92388 0 0 -0.382683" childclass="finger">
                      <inertial pos="0 0.01 0.03" mass="0.0927059" diaginertia="6.57e-5 6.1e-5 1.1e-5"/>
                      <joint name="panda0_finger_joint1"/>
                      <geom name="lf_base" type="box" pos="0 0.014 0.015" size="0.0185 0.012 0.0175"/>
                      <geom name="lf_pad" type="box" pos="0 0.009 0.061" size="0.009 0.008 0.027"/>
                    </body>
                    <body name="panda0_rightfinger" pos="0 0 0.1654" quat="0.92388 0 0 -0.382683" childclass="finger">
                      <inertial pos="0 -0.01 0.03" mass="0.0927059" diaginertia="6.57e-5 6.1e-5 1.1e-5"/>
                      <joint name="panda0_finger_joint2" axis="0 -1 0"/>
                      <geom name="rf_base" type="box" pos="0 -0.014 0.015" size="0.0185 0.012 0.0175"/>
                      <geom name="rf_pad" type="box" pos="0 -0.009 0.061" size="0.009 0.008 0.027"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- ===== Static kitchen (world coordinates at reset) ===== -->
    <!-- counters: left block under the microwave, its top; sink cabinet with a rim round the hole -->
    <geom class="kitchen" name="counter_left" type="box" pos="-0.96 0.25 0.78" size="0.46 1.07 0.777"/>
    <geom class="kitchen" name="counter_left_top" type="box" pos="-0.96 0.25 1.57" size="0.463 1.08 0.03" rgba="0.6 0.6 0.6 1"/>
    <geom class="kitchen" name="sink_cabinet" type="box" pos="0.807 0.705 0.71" size="0.304 0.606 0.71"/>
    <geom class="kitchen" name="sink_rim_front" type="box" pos="0.807 0.14 1.535" size="0.304 0.03 0.065" rgba="0.6 0.6 0.6 1"/>
    <geom class="kitchen" name="sink_rim_back" type="box" pos="0.807 1.15 1.535" size="0.304 0.16 0.065" rgba="0.6 0.6 0.6 1"/>
    <geom class="kitchen" name="sink_rim_left" type="box" pos="0.551 0.58 1.535" size="0.048 0.41 0.065" rgba="0.6 0.6 0.6 1"/>
    <geom class="kitchen" name="sink_rim_right" type="box" pos="1.06 0.58 1.535" size="0.05 0.41 0.065" rgba="0.6 0.6 0.6 1"/>
    <geom class="handle" name="sink_bar_top" type="cylinder" pos="0.809 0.055 1.39" euler="0 1.5708 0" size="0.022 0.28"/>
    <geom class="handle" name="sink_bar_bottom" type="cylinder" pos="0.809 0.055 1.14" euler="0 1.5708 0" size="0.022 0.28"/>
    <!-- oven (top at z 1.618, the burners' level) and its handles -->
    <geom class="kitchen" name="oven" type="box" pos="-0.002 0.738 0.808" size="0.5 0.625 0.81" rgba="0.35 0.35 0.37 1"/>
    <geom class="handle" name="oven_handle_top" type="cylinder" pos="0 0.068 1.237" euler="0 1.5708 0" size="0.022 0.28"/>
    <geom class="handle" name="oven_handle_bottom" type="cylinder" pos="0 0.068 0.301" euler="0 1.5708 0" size="0.022 0.28"/>
    <!-- hood (front face at y 0.675; the knobs sit on it) -->
    <geom class="kitchen" name="hood" type="box" pos="0 1.011 2.284" size="0.502 0.336 0.12" rgba="0.4 0.4 0.42 1"/>
    <!-- back walls -->
    <geom class="kitchen" name="backwall" type="box" pos="-0.151 1.394 2.187" size="1.26 0.07 0.6" rgba="0.85 0.82 0.76 1"/>
    <geom class="kitchen" name="backsplash" type="box" pos="-0.151 1.394 1.732" size="1.26 0.08 0.145" rgba="0.85 0.82 0.76 1"/>
    <geom class="kitchen" name="sidewall" type="box" pos="-1.465 0.248 2.187" size="0.07 1.079 0.6" rgba="0.85 0.82 0.76 1"/>
    <geom class="kitchen" name="sidesplash" type="box" pos="-1.465 0.248 1.732" size="0.08 1.079 0.145" rgba="0.85 0.82 0.76 1"/>
    <!-- slide-cabinet carcass: x -0.148..0.750, y 0.75..1.35, z 2.40..2.80, open at the front -->
    <geom class="kitchen" name="slide_back" type="box" pos="0.301 1.34 2.6" size="0.449 0.01 0.2"/>
    <geom class="kitchen" name="slide_top" type="box" pos="0.301 1.05 2.79" size="0.449 0.3 0.01"/>
    <geom class="kitchen" name="slide_bottom" type="box" pos="0.301 1.05 2.41" size="0.449 0.3 0.01"/>
    <geom class="kitchen" name="slide_left" type="box" pos="-0.138 1.05 2.6" size="0.01 0.3 0.2"/>
    <geom class="kitchen" name="slide_right" type="box" pos="0.74 1.05 2.6" size="0.01 0.3 0.2"/>
    <!-- hinge-cabinet carcass: x -1.004..-0.204, y 0.73..1.33, z 2.40..2.80 -->
    <geom class="kitchen" name="hinge_back" type="box" pos="-0.604 1.32 2.6" size="0.4 0.01 0.2"/>
    <geom class="kitchen" name="hinge_top" type="box" pos="-0.604 1.03 2.79" size="0.4 0.3 0.01"/>
    <geom class="kitchen" name="hinge_bottom" type="box" pos="-0.604 1.03 2.41" size="0.4 0.3 0.01"/>
    <geom class="kitchen" name="hinge_left" type="box" pos="-0.994 1.03 2.6" size="0.01 0.3 0.2"/>
    <geom class="kitchen" name="hinge_right" type="box" pos="-0.214 1.03 2.6" size="0.01 0.3 0.2"/>
    <geom class="kitchen" name="hinge_middle" type="box" pos="-0.604 1.03 2.6" size="0.01 0.3 0.19"/>

    <!-- ===== Knobs (hinge, axis -y) driving the burners (slide, no collision) ===== -->
    <body name="knob1" pos="-0.133 0.678 2.226" euler="1.57 0 0" childclass="knob">
      <inertial pos="0 0 0.026" mass="0.02" diaginertia="2e-5 2e-5 2e-5"/>
      <joint name="knob_Joint_1"/>
      <geom type="box" pos="0 0 0.038" size="0.014 0.048 0.018"/>
      <geom type="cylinder" pos="0 0 0.013" size="0.05 0.008" rgba="0.6 0.6 0.6 1"/>
    </body>
    <body name="burner1" pos="0.221 0.339 1.593">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="burner_Joint_1" type="slide" axis="0 0 -1" range="-0.009 0" damping="2" armature="0.001"/>
      <geom type="cylinder" pos="0 0 0.026" size="0.09 0.002" contype="0" conaffinity="0" rgba="0.15 0.15 0.15 1"/>
    </body>
    <body name="knob2" pos="-0.256 0.678 2.226" euler="1.57 0 0" childclass="knob">
      <inertial pos="0 0 0.026" mass="0.02" diaginertia="2e-5 2e-5 2e-5"/>
      <joint name="knob_Joint_2"/>
      <geom type="box" pos="0 0 0.038" size="0.014 0.048 0.018"/>
      <geom type="cylinder" pos="0 0 0.013" size="0.05 0.008" rgba="0.6 0.6 0.6 1"/>
      <site name="knob2_site" pos="0 0 0.038" size="0.01" rgba="1 0 0 0"/>
    </body>
    <body name="burner2" pos="-0.225 0.339 1.593">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="burner_Joint_2" type="slide" axis="0 0 -1" range="-0.009 0" damping="2" armature="0.001" stiffness="1"/>
      <geom type="cylinder" pos="0 0 0.026" size="0.09 0.002" contype="0" conaffinity="0" rgba="0.15 0.15 0.15 1"/>
    </body>
    <body name="knob3" pos="-0.133 0.678 2.34" euler="1.57 0 0" childclass="knob">
      <inertial pos="0 0 0.026" mass="0.02" diaginertia="2e-5 2e-5 2e-5"/>
      <joint name="knob_Joint_3"/>
      <geom type="box" pos="0 0 0.038" size="0.014 0.048 0.018"/>
      <geom type="cylinder" pos="0 0 0.013" size="0.05 0.008" rgba="0.6 0.6 0.6 1"/>
    </body>
    <body name="burner3" pos="0.219 0.78 1.593">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="burner_Joint_3" type="slide" axis="0 0 -1" range="-0.009 0" damping="2" armature="0.001" stiffness="1"/>
      <geom type="cylinder" pos="0 0 0.026" size="0.09 0.002" contype="0" conaffinity="0" rgba="0.15 0.15 0.15 1"/>
    </body>
    <body name="knob4" pos="-0.256 0.678 2.34" euler="1.57 0 0" childclass="knob">
      <inertial pos="0 0 0.026" mass="0.02" diaginertia="2e-5 2e-5 2e-5"/>
      <joint name="knob_Joint_4"/>
      <geom type="box" pos="0 0 0.038" size="0.014 0.048 0.018"/>
      <geom type="cylinder" pos="0 0 0.013" size="0.05 0.008" rgba="0.6 0.6 0.6 1"/>
      <site name="knob4_site" pos="0 0 0.038" size="0.01" rgba="1 0 0 0"/>
    </body>
    <body name="burner4" pos="-0.222 0.78 1.593">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="burner_Joint_4" type="slide" axis="0 0 -1" range="-0.009 0" damping="2" armature="0.001" stiffness="1"/>
      <geom type="cylinder" pos="0 0 0.026" size="0.09 0.002" contype="0" conaffinity="0" rgba="0.15 0.15 0.15 1"/>
    </body>

    <!-- ===== Light switch (hinge about z; lever pushed toward -x) and the light it drives ===== -->
    <body name="lightswitchroot" pos="-0.4 0.691 2.28">
      <inertial pos="-0.0046 0.35 0.0131" mass="0.1" diaginertia="0.001 0.001 0.001"/>
      <joint name="lightswitch_joint" type="hinge" axis="0 0 1" range="-0.7 0" damping="2" frictionloss="1" armature="0.001"/>
      <geom class="handle" name="light_lever" type="capsule" pos="0.0263 -0.065 0" euler="-1.57 -0.4 0" size="0.021 0.03"/>
      <site name="light_site" pos="0.032 -0.075 0" size="0.01" rgba="1 0 0 0"/>
    </body>
    <body name="lightblock" pos="-0.004 0.638 2.194">
      <inertial pos="0 0 0" mass="0.01" diaginertia="0.001 0.001 0.001"/>
      <joint name="light_joint" type="slide" axis="0 0 -1" range="-0.05 0" damping="2" frictionloss="1" armature="0.001"/>
      <geom type="box" size="0.2 0.01 0.01" contype="0" conaffinity="0" rgba="0.9 0.8 0.3 1"/>
    </body>

    <!-- ===== Slide cabinet door (slide along +x) ===== -->
    <body name="slidelink" pos="0.075 0.73 2.6">
      <inertial pos="-0.075 -0.055 0" mass="0.34" diaginertia="0.0103 0.007 0.0044"/>
      <joint name="slidedoor_joint" type="slide" axis="1 0 0" range="0 0.44" damping="2" frictionloss="2" armature="0.01"/>
      <geom class="door" name="slide_panel" type="box" pos="0 -0.02 0" size="0.225 0.03 0.195"/>
      <geom class="handle" name="slide_handle" type="cylinder" pos="-0.183 -0.123 0" size="0.022 0.159"/>
      <geom class="handle" type="cylinder" pos="-0.183 -0.07 -0.114" euler="1.5708 0 0" size="0.019 0.053"/>
      <geom class="handle" type="cylinder" pos="-0.183 -0.07 0.114" euler="1.5708 0 0" size="0.019 0.053"/>
      <site name="slide_site" pos="-0.183 -0.123 0" size="0.01" rgba="1 0 0 0"/>
    </body>

    <!-- ===== Hinge cabinet doors (about z at the outer edges) ===== -->
    <body name="hingeleftdoor" pos="-0.984 0.71 2.6">
      <inertial pos="0.233 -0.054 0" mass="0.34" diaginertia="0.008 0.0047 0.0046"/>
      <joint name="leftdoorhinge" type="hinge" axis="0 0 1" range="-1.57 0" damping="2" frictionloss="2" armature="0.01"/>
      <geom class="door" name="left_panel" type="box" pos="0.184 -0.016 0" size="0.193 0.03 0.2"/>
      <geom class="handle" name="left_handle" type="cylinder" pos="0.301 -0.13 0" size="0.022 0.16"/>
      <geom class="handle" type="cylinder" pos="0.301 -0.077 -0.114" euler="1.5708 0 0" size="0.019 0.053"/>
      <geom class="handle" type="cylinder" pos="0.301 -0.077 0.114" euler="1.5708 0 0" size="0.019 0.053"/>
      <site name="hinge_site1" pos="0.301 -0.13 0" size="0.01" rgba="1 0 0 0"/>
    </body>
    <body name="hingerightdoor" pos="-0.224 0.71 2.6">
      <inertial pos="-0.233 -0.054 0" mass="0.34" diaginertia="0.008 0.0047 0.0046"/>
      <joint name="rightdoorhinge" type="hinge" axis="0 0 1" range="0 1.57" damping="2" frictionloss="2" armature="0.01"/>
      <geom class="door" name="right_panel" type="box" pos="-0.185 -0.015 0" size="0.193 0.03 0.2"/>
      <geom class="handle" name="right_handle" type="cylinder" pos="-0.302 -0.127 0" size="0.022 0.16"/>
      <geom class="handle" type="cylinder" pos="-0.302 -0.074 -0.114" euler="1.5708 0 0" size="0.019 0.053"/>
      <geom class="handle" type="cylinder" pos="-0.302 -0.074 0.114" euler="1.5708 0 0" size="0.019 0.053"/>
      <site name="hinge_site2" pos="-0.302 -0.127 0" size="0.01" rgba="1 0 0 0"/>
    </body>

    <!-- ===== Microwave (yaw 0.3): carcass in its own frame, door hinged at its left edge ===== -->
    <body name="microroot" pos="-0.85 0.725 1.6" quat="0.9888 0 0 0.1494">
      <geom class="kitchen" name="micro_bottom" type="box" pos="0 0.04 0.01" size="0.35 0.21 0.01" rgba="0.3 0.3 0.3 1"/>
      <geom class="kitchen" name="micro_top" type="box" pos="0 0.04 0.364" size="0.35 0.21 0.01" rgba="0.3 0.3 0.3 1"/>
      <geom class="kitchen" name="micro_left" type="box" pos="-0.34 0.04 0.187" size="0.01 0.21 0.167" rgba="0.3 0.3 0.3 1"/>
      <geom class="kitchen" name="micro_back" type="box" pos="0 0.24 0.187" size="0.35 0.01 0.167" rgba="0.3 0.3 0.3 1"/>
      <geom class="kitchen" name="micro_panel" type="box" pos="0.265 0.04 0.187" size="0.085 0.21 0.167" rgba="0.2 0.2 0.22 1"/>
      <geom class="kitchen" name="micro_divider" type="box" pos="0.175 0.04 0.187" size="0.005 0.2 0.16" rgba="0.3 0.3 0.3 1"/>
      <body name="microdoorroot" pos="-0.345 -0.176 0.192">
        <inertial pos="0.309 -0.04 0" mass="0.26" diaginertia="0.0098 0.0069 0.0033"/>
        <joint name="microjoint" type="hinge" axis="0 0 1" range="-2.094 0" damping="2" frictionloss="2" armature="0.01"/>
        <geom class="door" name="micro_door" type="box" pos="0.259 -0.026 0" size="0.259 0.024 0.185" rgba="0.2 0.2 0.22 0.9"/>
        <geom class="handle" name="micro_handle" type="capsule" pos="0.475 -0.108 0" size="0.02 0.13"/>
        <geom class="handle" type="capsule" pos="0.475 -0.074 0.13" euler="1.5708 0 0" size="0.02 0.03"/>
        <geom class="handle" type="capsule" pos="0.475 -0.074 -0.13" euler="1.5708 0 0" size="0.02 0.03"/>
        <site name="microhandle_site" pos="0.475 -0.108 0" size="0.01" rgba="1 0 0 0"/>
      </body>
    </body>

    <!-- ===== Kettle (free joint), on burner 2 at reset ===== -->
    <body name="kettle" pos="-0.269 0.35 1.626">
      <freejoint name="kettle_root"/>
      <inertial pos="-0.003 0 0.068" mass="0.88" diaginertia="0.0087 0.007 0.0063"/>
      <geom name="kettle_body" type="box" pos="0 0 0.058" size="0.122 0.122 0.058" contype="1" conaffinity="1" condim="4" solref="0.02 1" solimp="0.8 0.9 0.01" margin="0.001" rgba="0.75 0.75 0.78 1"/>
      <geom name="kettle_handle" type="capsule" pos="0 0 0.259" euler="0 1.5708 0" size="0.032 0.1" contype="1" conaffinity="1" condim="4" solref="0.02 1" solimp="0.8 0.9 0.01" margin="0.001" rgba="0.2 0.2 0.2 1"/>
      <geom type="capsule" pos="0.092 0 0.18" size="0.023 0.06" contype="1" conaffinity="1" condim="4" solref="0.02 1" solimp="0.8 0.9 0.01" margin="0.001" rgba="0.2 0.2 0.2 1"/>
      <geom type="capsule" pos="-0.092 0 0.18" size="0.023 0.06" contype="1" conaffinity="1" condim="4" solref="0.02 1" solimp="0.8 0.9 0.01" margin="0.001" rgba="0.2 0.2 0.2 1"/>
      <geom name="kettle_spout" type="cylinder" pos="-0.126 0 0.07" euler="0 2.25 0" size="0.031 0.05" contype="1" conaffinity="1" condim="4" solref="0.02 1" solimp="0.8 0.9 0.01" margin="0.001" rgba="0.75 0.75 0.78 1"/>
      <site name="kettle_site" pos="0 0 0.259" size="0.01" rgba="1 0 0 0"/>
    </body>
  </worldbody>

  <equality>
    <joint joint1="knob_Joint_1" joint2="burner_Joint_1" polycoef="0 174 0 0 0"/>
    <joint joint1="knob_Joint_2" joint2="burner_Joint_2" polycoef="0 174 0 0 0"/>
    <joint joint1="knob_Joint_3" joint2="burner_Joint_3" polycoef="0 174 0 0 0"/>
    <joint joint1="knob_Joint_4" joint2="burner_Joint_4" polycoef="0 174 0 0 0"/>
    <joint joint1="lightswitch_joint" joint2="light_joint" polycoef="0 14 0 0 0"/>
  </equality>

  <actuator>
    <position name="panda0_joint1" joint="panda0_joint1" kp="870" forcerange="-87 87" ctrlrange="-2.9671 2.9671"/>
    <position name="panda0_joint2" joint="panda0_joint2" kp="870" forcerange="-87 87" ctrlrange="-1.8326 1.8326"/>
    <position name="panda0_joint3" joint="panda0_joint3" kp="870" forcerange="-87 87" ctrlrange="-2.9671 2.9671"/>
    <position name="panda0_joint4" joint="panda0_joint4" kp="870" forcerange="-87 87" ctrlrange="-3.1416 0"/>
    <position name="panda0_joint5" joint="panda0_joint5" kp="120" forcerange="-12 12" ctrlrange="-2.9671 2.9671"/>
    <position name="panda0_joint6" joint="panda0_joint6" kp="120" forcerange="-12 12" ctrlrange="-3.7525 2.1817"/>
    <position name="panda0_joint7" joint="panda0_joint7" kp="120" forcerange="-12 12" ctrlrange="-2.9671 2.9671"/>
    <position name="r_gripper_finger_joint" joint="panda0_finger_joint1" kp="500" forcerange="-70 70" ctrlrange="0 0.04"/>
    <position name="l_gripper_finger_joint" joint="panda0_finger_joint2" kp="500" forcerange="-70 70" ctrlrange="0 0.04"/>
  </actuator>
</mujoco>
