<!--
  The paper's scene: the right hand holding a 5 cm sphere in a four-finger precision grasp.

  Object: solid sphere, radius 0.025 m, mass 0.05 kg (a 5 cm wooden/plastic ball),
  sliding friction 1, torsional 0.005 m, rolling 1e-4 m. Radius, mass and friction are
  set from configuration (mjx_regrasp.scene edits this model through mujoco.MjSpec before
  compiling), so nothing here needs editing for a sweep. The object's start position is
  in front of the palm, below it (gravity pulls it away from the palm, so the fingertips
  alone carry it); the grasp itself is solved at reset for whatever radius is configured.

  Phase 1 of the paper (grasp while the object is held fixed in the world) is the weld
  `hold_object`; switching eq_active off releases the object inside a jitted rollout.

  Tactile sensing: one contact sensor per fingertip (geom-geom matching with the object,
  supported by both MJX backends); it reports whether a contact exists, its force in the
  contact frame (normal first), its position and its normal.
-->
<mujoco model="regrasp_scene">
  <include file="shadow_e3m5_right.xml"/>

  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="100"
          iterations="20" ls_iterations="10" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="960" offheight="720"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.38" rgb2="0.26 0.28 0.31"
             width="256" height="256" mark="edge" markrgb="0.4 0.42 0.46"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.1 0.1 0.15"
             width="256" height="256"/>
  </asset>

  <worldbody>
    <light pos="0.3 -0.3 0.8" dir="-0.4 0.4 -1" directional="true"/>
    <camera name="overview" pos="0.26 -0.17 0.33" mode="targetbody" target="object"/>
    <camera name="side" pos="0.12 -0.25 0.25" mode="targetbody" target="object"/>
    <!-- visual-only ground for context: no collision (the dropped object simply falls) -->
    <geom name="ground" type="plane" size="0.5 0.5 0.01" material="grid" contype="0" conaffinity="0"/>
    <body name="object" pos="0.13 0.01 0.255" quat="-0.5 0.5 0.5 0.5">
      <freejoint name="object_free"/>
      <geom name="object" type="sphere" size="0.025" mass="0.05" contype="1" conaffinity="0"
            condim="4" friction="1 0.005 0.0001" solref="0.01 1" solimp="0.9 0.95 0.001"
            rgba="0.3 0.6 0.9 1"/>
      <site name="object_centre" size="0.003" group="4"/>
    </body>
  </worldbody>

  <equality>
    <weld name="hold_object" body1="object" solref="0.004 1" solimp="0.99 0.999 0.001"/>
  </equality>

  <sensor>
    <contact name="th_touch" geom1="th_tip" geom2="object" num="1" reduce="mindist"
             data="found force pos normal tangent"/>
    <contact name="ff_touch" geom1="ff_tip" geom2="object" num="1" reduce="mindist"
             data="found force pos normal tangent"/>
    <contact name="mf_touch" geom1="mf_tip" geom2="object" num="1" reduce="mindist"
             data="found force pos normal tangent"/>
    <contact name="rf_touch" geom1="rf_tip" geom2="object" num="1" reduce="mindist"
             data="found force pos normal tangent"/>
  </sensor>
</mujoco>
