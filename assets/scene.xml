<!-- Template of the frontal-shot scene. mjfrontal/sim/scene.py loads it into an MjSpec and adds what depends
     on the parameters and the face images: the face textures and billboard, the timestep, the rotor limits,
     the drag, the head's pose, the camera's field of view and the offscreen buffer size.

     Geom groups: 0 scene and person, 1 face billboard, 2 drone visuals, 3 collision hulls (hidden).
     The drone's body frame: x forward, z up; rotors in X configuration at 0.225 m from the centre. -->
<mujoco model="mjfrontal">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.0025" gravity="0 0 -9.81"/>

  <default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2" mass="0"/>
    </default>
  </default>

  <visual>
    <global offwidth="64" offheight="64"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight active="0" ambient="0 0 0" diffuse="0 0 0" specular="0 0 0"/>
    <map znear="0.01" zfar="40"/>
  </visual>
  <statistic extent="3" center="0.5 0 1.5"/>

  <asset>
    <texture name="ground" type="2d" builtin="checker" width="256" height="256" rgb1="0.42 0.44 0.40"
             rgb2="0.36 0.38 0.34"/>
    <material name="ground" texture="ground" texrepeat="8 8" reflectance="0"/>
    <material name="backdrop" rgba="0.55 0.62 0.70 1" specular="0"/>
    <material name="skin" rgba="0.85 0.68 0.56 1" specular="0.1"/>
    <material name="cloth" rgba="0.20 0.30 0.50 1" specular="0.1"/>
    <material name="trousers" rgba="0.18 0.18 0.22 1" specular="0.1"/>
    <material name="frame" rgba="0.15 0.15 0.17 1" specular="0.3"/>
    <material name="front" rgba="0.85 0.20 0.15 1" specular="0.3"/>
    <material name="rotor" rgba="0.75 0.80 0.85 0.45" specular="0.2"/>
    <material name="gimbal" rgba="0.05 0.05 0.05 1" specular="0.5"/>
  </asset>

  <worldbody>
    <light name="key" type="directional" pos="3 -2 5" dir="-0.5 0.4 -1" diffuse="0.7 0.7 0.7"
           ambient="0.35 0.35 0.35" specular="0.2 0.2 0.2" castshadow="false"/>
    <light name="fill" type="directional" pos="2 3 4" dir="-0.4 -0.6 -0.7" diffuse="0.3 0.3 0.3"
           specular="0 0 0" castshadow="false"/>
    <geom name="ground" type="plane" size="15 15 0.1" material="ground"/>
    <geom name="backdrop" type="box" pos="-2.5 0 4" size="0.05 15 4" material="backdrop"/>

    <!-- The person below the head; the head itself is the face billboard that the code adds. Collisions
         use one hidden hull per body (group 3); the visual geoms (class "visual") do not collide. -->
    <body name="person" childclass="visual" pos="0 0 0">
      <geom name="person_hull" type="capsule" fromto="0 0 0.1 0 0 1.5" size="0.24" group="3" rgba="1 0 0 0.2"
            contype="1" conaffinity="1"/>
      <geom name="leg_l" type="capsule" fromto="0 0.1 0.05 0 0.1 0.9" size="0.07" material="trousers" group="0"/>
      <geom name="leg_r" type="capsule" fromto="0 -0.1 0.05 0 -0.1 0.9" size="0.07" material="trousers"
            group="0"/>
      <geom name="torso" type="capsule" fromto="0 0 0.95 0 0 1.32" size="0.14" material="cloth" group="0"/>
      <geom name="shoulders" type="capsule" fromto="0 -0.19 1.36 0 0.19 1.36" size="0.06" material="cloth"
            group="0"/>
      <geom name="neck" type="capsule" fromto="0 0 1.4 0 0 1.52" size="0.045" material="skin" group="0"/>
    </body>
    <body name="head" pos="0 0 1.7"/>

    <body name="drone" childclass="visual" pos="1.5 0 1.7">
      <freejoint name="drone"/>
      <inertial pos="0 0 0" mass="1.2" diaginertia="0.0123 0.0123 0.0224"/>
      <geom name="hull" type="box" size="0.29 0.29 0.05" group="3" rgba="1 0 0 0.2" contype="1" conaffinity="1"/>
      <geom name="body" type="box" size="0.06 0.05 0.025" material="frame"/>
      <geom name="arm_fl_br" type="capsule" fromto="0.159 0.159 0 -0.159 -0.159 0" size="0.012" material="frame"/>
      <geom name="arm_fr_bl" type="capsule" fromto="0.159 -0.159 0 -0.159 0.159 0" size="0.012" material="frame"/>
      <geom name="nose" type="box" pos="0.075 0 0" size="0.02 0.03 0.015" material="front"/>
      <geom name="gimbal" type="sphere" pos="0 0 -0.045" size="0.025" material="gimbal"/>
      <geom name="motor_fl" type="cylinder" pos="0.159 0.159 0.015" size="0.018 0.015" material="front"/>
      <geom name="motor_fr" type="cylinder" pos="0.159 -0.159 0.015" size="0.018 0.015" material="front"/>
      <geom name="motor_bl" type="cylinder" pos="-0.159 0.159 0.015" size="0.018 0.015" material="frame"/>
      <geom name="motor_br" type="cylinder" pos="-0.159 -0.159 0.015" size="0.018 0.015" material="frame"/>
      <geom name="prop_fl" type="cylinder" pos="0.159 0.159 0.034" size="0.12 0.003" material="rotor"/>
      <geom name="prop_fr" type="cylinder" pos="0.159 -0.159 0.034" size="0.12 0.003" material="rotor"/>
      <geom name="prop_bl" type="cylinder" pos="-0.159 0.159 0.034" size="0.12 0.003" material="rotor"/>
      <geom name="prop_br" type="cylinder" pos="-0.159 -0.159 0.034" size="0.12 0.003" material="rotor"/>
      <!-- Rotor thrust points; the gear's 6th entry is the reaction yaw torque per newton of thrust
           (fl and br spin one way, fr and bl the other). -->
      <site name="rotor_fl" pos="0.159 0.159 0.034" group="4"/>
      <site name="rotor_fr" pos="0.159 -0.159 0.034" group="4"/>
      <site name="rotor_bl" pos="-0.159 0.159 0.034" group="4"/>
      <site name="rotor_br" pos="-0.159 -0.159 0.034" group="4"/>
      <!-- Gimbal camera at the body origin: targetbody keeps it pointed at the head centre with world up,
           whatever the drone's roll and pitch. -->
      <camera name="gimbal" pos="0 0 0" mode="targetbody" target="head" fovy="9.5"/>
    </body>

    <camera name="third_person" pos="2.9 -2.9 2.5" mode="targetbody" target="head" fovy="50"/>
  </worldbody>

  <actuator>
    <general name="rotor_fl" site="rotor_fl" gear="0 0 1 0 0 -0.016" ctrlrange="0 7.4"/>
    <general name="rotor_fr" site="rotor_fr" gear="0 0 1 0 0 0.016" ctrlrange="0 7.4"/>
    <general name="rotor_bl" site="rotor_bl" gear="0 0 1 0 0 0.016" ctrlrange="0 7.4"/>
    <general name="rotor_br" site="rotor_br" gear="0 0 1 0 0 -0.016" ctrlrange="0 7.4"/>
  </actuator>
</mujoco>
