<!--
  Right Shadow Hand, E3M5 kinematics, primitives-only collision, for mjx_regrasp.

  Written for this project from the published E3M5 link lengths and joint ranges
  (the same numbers as the Apache-2.0 MuJoCo Menagerie model; no mesh is used):
    palm -> knuckle  FF (0.033, 0, 0.095)  MF (0.011, 0, 0.099)  RF (-0.011, 0, 0.095) m
    proximal 0.045 m, middle 0.025 m, distal to tip 0.026 m
    J4 +-0.349, J3 -0.262..1.571, J2 and J1 0..1.571 rad, J1+J2 driven by one tendon actuator
    thumb base (0.034, -0.0086, 0.029) rotated 45 deg about y, segments 0.038 and 0.032 m
    THJ5 +-1.047, THJ4 0..1.222, THJ3 +-0.209, THJ2 +-0.698, THJ1 -0.262..1.571 rad
  The little finger is left out (the paper uses T, F, M, R); the wrist is left out (the
  palm is fixed in the world: the paper's palm frame is the time-constant reference).

  Palm frame: fingers extend along +z, the palm's inner side faces -y, x runs from
  ring (-x) to fore finger (+x). Flexion (J3, J2, J1) turns a finger towards -y.

  Actuation (why these gains): position servos, kp = 2 N m/rad on every finger joint
  group, armature 1e-3 kg m^2, critically damped (dampratio 1). A fingertip about 7 cm
  from J3 then has a Cartesian compliance of roughly (0.07^2 + 0.04^2 + 0.016^2)/kp
  = 3.4 mm/N, so the 0.1..2 N forces of the paper are 0.3..7 mm of position offset into
  the object: resolvable by a position-commanded force loop, while gravity sags a
  finger by well under 1 mm. The armature keeps the servo's natural frequency about
  45 rad/s, stable at a 2 ms step with the implicitfast integrator.
  forcerange 1 N m bounds the torque (the tendon-driven joints of the real hand are
  weak: 2 N at a 7 cm lever is 0.14 N m).

  Collision: the hand's geoms have contype 0 / conaffinity 1 and the object contype 1 /
  conaffinity 0, so the hand collides only with the object, never with itself.
  Fingertips are 1 cm spheres (the tactile fingertips), condim 4 (torsional friction,
  as a soft pad gives).
-->
<mujoco model="shadow_e3m5_right">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="hand">
      <joint axis="1 0 0" damping="0.02" armature="0.001"/>
      <geom contype="0" conaffinity="1" condim="4" friction="1 0.005 0.0001"
            solref="0.01 1" solimp="0.9 0.95 0.001" rgba="0.2 0.2 0.22 1"/>
      <position kp="2" dampratio="1" forcerange="-1 1"/>
      <default class="knuckle">
        <joint axis="0 -1 0" range="-0.349 0.349"/>
        <position ctrlrange="-0.349 0.349"/>
      </default>
      <default class="proximal">
        <joint range="-0.262 1.571"/>
        <position ctrlrange="-0.262 1.571"/>
      </default>
      <default class="middle_distal">
        <joint range="0 1.571"/>
        <position ctrlrange="0 3.142"/>
      </default>
      <default class="link">
        <geom type="capsule" size="0.009"/>
      </default>
      <default class="tip">
        <geom type="sphere" size="0.01" rgba="0.85 0.55 0.2 1"/>
        <site type="sphere" size="0.002" rgba="1 0 0 1" group="4"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- palm fixed in the world, palm -y (its inner side) facing world -z: a
         precision grasp from above, where the fingertips alone can hold the object -->
    <body name="palm" childclass="hand" pos="0 0 0.3" quat="0.5 0.5 0.5 0.5">
      <site name="palm_frame" size="0.004" group="4"/>
      <geom name="palm" type="box" size="0.044 0.01 0.048" pos="0 0 0.048" mass="0.3"/>

      <body name="ff_knuckle" pos="0.033 0 0.095">
        <joint name="FFJ4" class="knuckle"/>
        <geom type="sphere" size="0.006" mass="0.008" contype="0" conaffinity="0"/>
        <body name="ff_proximal">
          <joint name="FFJ3" class="proximal"/>
          <geom class="link" fromto="0 0 0.005 0 0 0.04" mass="0.03"/>
          <body name="ff_middle" pos="0 0 0.045">
            <joint name="FFJ2" class="middle_distal"/>
            <geom class="link" fromto="0 0 0.003 0 0 0.021" mass="0.017" size="0.0085"/>
            <body name="ff_distal" pos="0 0 0.025">
              <joint name="FFJ1" class="middle_distal"/>
              <geom name="ff_tip" class="tip" pos="0 0 0.016" mass="0.013"/>
              <site name="ff_tip_centre" class="tip" pos="0 0 0.016"/>
            </body>
          </body>
        </body>
      </body>

      <body name="mf_knuckle" pos="0.011 0 0.099">
        <joint name="MFJ4" class="knuckle"/>
        <geom type="sphere" size="0.006" mass="0.008" contype="0" conaffinity="0"/>
        <body name="mf_proximal">
          <joint name="MFJ3" class="proximal"/>
          <geom class="link" fromto="0 0 0.005 0 0 0.04" mass="0.03"/>
          <body name="mf_middle" pos="0 0 0.045">
            <joint name="MFJ2" class="middle_distal"/>
            <geom class="link" fromto="0 0 0.003 0 0 0.021" mass="0.017" size="0.0085"/>
            <body name="mf_distal" pos="0 0 0.025">
              <joint name="MFJ1" class="middle_distal"/>
              <geom name="mf_tip" class="tip" pos="0 0 0.016" mass="0.013"/>
              <site name="mf_tip_centre" class="tip" pos="0 0 0.016"/>
            </body>
          </body>
        </body>
      </body>

      <body name="rf_knuckle" pos="-0.011 0 0.095">
        <joint name="RFJ4" class="knuckle" axis="0 1 0"/>
        <geom type="sphere" size="0.006" mass="0.008" contype="0" conaffinity="0"/>
        <body name="rf_proximal">
          <joint name="RFJ3" class="proximal"/>
          <geom class="link" fromto="0 0 0.005 0 0 0.04" mass="0.03"/>
          <body name="rf_middle" pos="0 0 0.045">
            <joint name="RFJ2" class="middle_distal"/>
            <geom class="link" fromto="0 0 0.003 0 0 0.021" mass="0.017" size="0.0085"/>
            <body name="rf_distal" pos="0 0 0.025">
              <joint name="RFJ1" class="middle_distal"/>
              <geom name="rf_tip" class="tip" pos="0 0 0.016" mass="0.013"/>
              <site name="rf_tip_centre" class="tip" pos="0 0 0.016"/>
            </body>
          </body>
        </body>
      </body>

      <body name="th_base" pos="0.034 -0.0086 0.029" quat="0.92388 0 0.382683 0">
        <joint name="THJ5" axis="0 0 -1" range="-1.047 1.047"/>
        <geom type="sphere" size="0.008" mass="0.01" contype="0" conaffinity="0"/>
        <body name="th_proximal">
          <joint name="THJ4" range="0 1.222"/>
          <geom class="link" fromto="0 0 0.006 0 0 0.032" mass="0.04" size="0.01"/>
          <body name="th_hub" pos="0 0 0.038">
            <joint name="THJ3" range="-0.209 0.209"/>
            <geom type="sphere" size="0.006" mass="0.005" contype="0" conaffinity="0"/>
            <body name="th_middle">
              <joint name="THJ2" axis="0 -1 0" range="-0.698 0.698"/>
              <geom class="link" fromto="0 0 0.004 0 0 0.027" mass="0.02" size="0.009"/>
              <body name="th_distal" pos="0 0 0.032" quat="0.707107 0 0 -0.707107">
                <joint name="THJ1" range="-0.262 1.571"/>
                <geom name="th_tip" class="tip" pos="0 0 0.017" mass="0.017"/>
                <site name="th_tip_centre" class="tip" pos="0 0 0.017"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <fixed name="FFJ0"><joint joint="FFJ2" coef="1"/><joint joint="FFJ1" coef="1"/></fixed>
    <fixed name="MFJ0"><joint joint="MFJ2" coef="1"/><joint joint="MFJ1" coef="1"/></fixed>
    <fixed name="RFJ0"><joint joint="RFJ2" coef="1"/><joint joint="RFJ1" coef="1"/></fixed>
  </tendon>

  <equality>
    <!-- the E3M5's coupled distal joints: one tendon drives J1 + J2, and J1 follows J2 -->
    <joint name="FF_coupling" joint1="FFJ1" joint2="FFJ2" polycoef="0 1 0 0 0" solref="0.005 1"/>
    <joint name="MF_coupling" joint1="MFJ1" joint2="MFJ2" polycoef="0 1 0 0 0" solref="0.005 1"/>
    <joint name="RF_coupling" joint1="RFJ1" joint2="RFJ2" polycoef="0 1 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="A_THJ5" class="hand" joint="THJ5" ctrlrange="-1.047 1.047"/>
    <position name="A_THJ4" class="hand" joint="THJ4" ctrlrange="0 1.222"/>
    <position name="A_THJ3" class="hand" joint="THJ3" ctrlrange="-0.209 0.209"/>
    <position name="A_THJ2" class="hand" joint="THJ2" ctrlrange="-0.698 0.698"/>
    <position name="A_THJ1" class="hand" joint="THJ1" ctrlrange="-0.262 1.571"/>
    <position name="A_FFJ4" class="knuckle" joint="FFJ4"/>
    <position name="A_FFJ3" class="proximal" joint="FFJ3"/>
    <position name="A_FFJ0" class="middle_distal" tendon="FFJ0"/>
    <position name="A_MFJ4" class="knuckle" joint="MFJ4"/>
    <position name="A_MFJ3" class="proximal" joint="MFJ3"/>
    <position name="A_MFJ0" class="middle_distal" tendon="MFJ0"/>
    <position name="A_RFJ4" class="knuckle" joint="RFJ4"/>
    <position name="A_RFJ3" class="proximal" joint="RFJ3"/>
    <position name="A_RFJ0" class="middle_distal" tendon="RFJ0"/>
  </actuator>
</mujoco>
