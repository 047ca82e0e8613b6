<!--
  Shadow Dexterous Hand E3M5 (right), written for mjx_graspadmm.

  Kinematics (body offsets and rotations, joint order, axes and ranges, the J1 + J2 coupling)
  follow the real hand as described by the MuJoCo Menagerie model `shadow_hand/right_hand.xml`
  (Apache-2.0); tests/test_shadow_hand.py checks every link origin against it, in the frame of
  rh_palm, over 200 random joint configurations. Body and joint names are the Menagerie's, so a
  grasp made here replays in that model unchanged (its two wrist joints held at 0).

  Differences from the Menagerie model, and why:
  - No forearm, no wrist: rh_palm is the root, a direct child of the worldbody; the scene
    builder gives it its free joint (as for the Allegro's palm). It sits at pos="0 0 0.034",
    where the Menagerie model without its wrist joints (mjx_graspadmm.grasp_io.
    menagerie_shadow_mjcf) and DexGraspBench / BODex's Shadow file put it, so exported root
    poses use the same frame offset (grasp_io.BODEX_SHADOW_ROOT_OFFSET).
  - Collision geometry is MJX-friendly primitives only: capsules on the finger links and
    fingertips (sized to the Menagerie fingertip meshes), spheres on the two thumb hubs,
    boxes for the palm. No meshes.
  - Inertias are explicit solid capsule / sphere / box approximations of each link with the
    real link masses (the scene builder freezes them as written).
  - No joint frictionloss: in MJX every frictionloss dof is one more constraint row in every
    step of the batched optimisation, and the kp 5 targets dwarf the Menagerie's 0.01 N m.

  Palmar side of each link (where the contact candidates of shadow_right.yaml sit): local -y for
  the palm, the finger links, the LF metacarpal and rh_thdistal (their flexion joints turn
  about +x, so flexing moves them towards -y); local -x for rh_thproximal and rh_thmiddle
  (rh_thdistal is turned -90 degrees about z from rh_thmiddle, so its -y is rh_thmiddle's -x).
-->
<mujoco model="shadow_right">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="shadow">
      <!-- The Menagerie's joint damping and armature (see the header on frictionloss). -->
      <joint axis="1 0 0" damping="0.05" armature="0.0002"/>
      <!-- kp as the Allegro file; the scene builder replaces the actuators with its own. -->
      <position kp="5"/>
      <geom type="capsule" size="0.009" rgba="0.2 0.2 0.2 1" condim="1" group="3"/>
      <default class="tip">
        <geom rgba="0.9 0.9 0.9 1"/>
      </default>
      <default class="palm_box">
        <geom type="box"/>
      </default>
      <default class="knuckle">
        <joint axis="0 -1 0" range="-0.349066 0.349066"/>
        <position ctrlrange="-0.349066 0.349066"/>
      </default>
      <default class="proximal">
        <joint range="-0.261799 1.5708"/>
        <position ctrlrange="-0.261799 1.5708"/>
      </default>
      <default class="middle_distal">
        <joint range="0 1.5708"/>
        <!-- one actuator drives the tendon J2 + J1: its target is the sum of the two ranges -->
        <position ctrlrange="0 3.1416"/>
      </default>
      <default class="metacarpal">
        <joint axis="0.573576 0 0.819152" range="0 0.785398"/>
        <position ctrlrange="0 0.785398"/>
      </default>
      <default class="thbase">
        <joint axis="0 0 -1" range="-1.0472 1.0472"/>
        <position ctrlrange="-1.0472 1.0472"/>
      </default>
      <default class="thproximal">
        <joint range="0 1.22173"/>
        <position ctrlrange="0 1.22173"/>
      </default>
      <default class="thhub">
        <joint range="-0.20944 0.20944"/>
        <position ctrlrange="-0.20944 0.20944"/>
      </default>
      <default class="thmiddle">
        <joint axis="0 -1 0" range="-0.698132 0.698132"/>
        <position ctrlrange="-0.698132 0.698132"/>
      </default>
      <default class="thdistal">
        <joint range="-0.261799 1.5708"/>
        <position ctrlrange="-0.261799 1.5708"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="rh_palm" pos="0 0 0.034" childclass="shadow">
      <inertial mass="0.3" pos="0 0 0.037" diaginertia="2.45e-4 4.07e-4 1.91e-4"/>
      <!-- Palm 84 x 24 mm (palmar face y = -0.012), top at z = 0.085 just under the
           knuckles; the radial corner below the index finger is left open for the thumb
           base, with only a dorsal plate behind it, as on the real hand. -->
      <geom name="palm" class="palm_box" size="0.021 0.012 0.048" pos="0 0 0.037"/>
      <geom name="palm_index" class="palm_box" size="0.0105 0.012 0.02" pos="0.0315 0 0.065"/>
      <geom name="palm_thumb_back" class="palm_box" size="0.0105 0.005 0.028"
            pos="0.0315 0.007 0.017"/>
      <geom name="palm_little_base" class="palm_box" size="0.0105 0.012 0.019"
            pos="-0.0315 0 0.008"/>
      <!-- First (index) finger -->
      <body name="rh_ffknuckle" pos="0.033 0 0.095">
        <joint name="rh_FFJ4" class="knuckle"/>
        <inertial mass="0.008" pos="0 0 0" diaginertia="2.68e-7 2.99e-7 2.99e-7"/>
        <geom name="rh_ffknuckle" fromto="-0.001 0 0 0.001 0 0"/>
        <body name="rh_ffproximal">
          <joint name="rh_FFJ3" class="proximal"/>
          <inertial mass="0.03" pos="0 0 0.025" diaginertia="7.47e-6 7.47e-6 1.16e-6"/>
          <geom name="rh_ffproximal" fromto="0 0 0.005 0 0 0.045"/>
          <body name="rh_ffmiddle" pos="0 0 0.045">
            <joint name="rh_FFJ2" class="middle_distal"/>
            <inertial mass="0.017" pos="0 0 0.0125" diaginertia="2.34e-6 2.34e-6 6.44e-7"/>
            <geom name="rh_ffmiddle" fromto="0 0 0 0 0 0.025"/>
            <body name="rh_ffdistal" pos="0 0 0.025">
              <joint name="rh_FFJ1" class="middle_distal"/>
              <inertial mass="0.013" pos="0 0 0.016" diaginertia="1.01e-6 1.01e-6 3.83e-7"/>
              <geom name="rh_ffdistal" class="tip" size="0.008" fromto="0 0 0.008 0 0 0.024"/>
            </body>
          </body>
        </body>
      </body>
      <!-- Middle finger -->
      <body name="rh_mfknuckle" pos="0.011 0 0.099">
        <joint name="rh_MFJ4" class="knuckle"/>
        <inertial mass="0.008" pos="0 0 0" diaginertia="2.68e-7 2.99e-7 2.99e-7"/>
        <geom name="rh_mfknuckle" fromto="-0.001 0 0 0.001 0 0"/>
        <body name="rh_mfproximal">
          <joint name="rh_MFJ3" class="proximal"/>
          <inertial mass="0.03" pos="0 0 0.025" diaginertia="7.47e-6 7.47e-6 1.16e-6"/>
          <geom name="rh_mfproximal" fromto="0 0 0.005 0 0 0.045"/>
          <body name="rh_mfmiddle" pos="0 0 0.045">
            <joint name="rh_MFJ2" class="middle_distal"/>
            <inertial mass="0.017" pos="0 0 0.0125" diaginertia="2.34e-6 2.34e-6 6.44e-7"/>
            <geom name="rh_mfmiddle" fromto="0 0 0 0 0 0.025"/>
            <body name="rh_mfdistal" pos="0 0 0.025">
              <joint name="rh_MFJ1" class="middle_distal"/>
              <inertial mass="0.013" pos="0 0 0.016" diaginertia="1.01e-6 1.01e-6 3.83e-7"/>
              <geom name="rh_mfdistal" class="tip" size="0.008" fromto="0 0 0.008 0 0 0.024"/>
            </body>
          </body>
        </body>
      </body>
      <!-- Ring finger: its knuckle abducts about +y (the index and middle about -y) -->
      <body name="rh_rfknuckle" pos="-0.011 0 0.095">
        <joint name="rh_RFJ4" class="knuckle" axis="0 1 0"/>
        <inertial mass="0.008" pos="0 0 0" diaginertia="2.68e-7 2.99e-7 2.99e-7"/>
        <geom name="rh_rfknuckle" fromto="-0.001 0 0 0.001 0 0"/>
        <body name="rh_rfproximal">
          <joint name="rh_RFJ3" class="proximal"/>
          <inertial mass="0.03" pos="0 0 0.025" diaginertia="7.47e-6 7.47e-6 1.16e-6"/>
          <geom name="rh_rfproximal" fromto="0 0 0.005 0 0 0.045"/>
          <body name="rh_rfmiddle" pos="0 0 0.045">
            <joint name="rh_RFJ2" class="middle_distal"/>
            <inertial mass="0.017" pos="0 0 0.0125" diaginertia="2.34e-6 2.34e-6 6.44e-7"/>
            <geom name="rh_rfmiddle" fromto="0 0 0 0 0 0.025"/>
            <body name="rh_rfdistal" pos="0 0 0.025">
              <joint name="rh_RFJ1" class="middle_distal"/>
              <inertial mass="0.013" pos="0 0 0.016" diaginertia="1.01e-6 1.01e-6 3.83e-7"/>
              <geom name="rh_rfdistal" class="tip" size="0.008" fromto="0 0 0.008 0 0 0.024"/>
            </body>
          </body>
        </body>
      </body>
      <!-- Little finger: on a metacarpal that folds towards the palm (LFJ5) -->
      <body name="rh_lfmetacarpal" pos="-0.033 0 0.02071">
        <joint name="rh_LFJ5" class="metacarpal"/>
        <inertial mass="0.03" pos="0.002 0 0.03225" diaginertia="5.3e-6 5.3e-6 1.83e-6"/>
        <!-- top kept 8 mm under the knuckle so a fully flexed LF proximal clears it -->
        <geom name="rh_lfmetacarpal" size="0.0115" fromto="0.002 0 0.0195 0.002 0 0.045"/>
        <body name="rh_lfknuckle" pos="0 0 0.06579">
          <joint name="rh_LFJ4" class="knuckle" axis="0 1 0"/>
          <inertial mass="0.008" pos="0 0 0" diaginertia="2.68e-7 2.99e-7 2.99e-7"/>
          <geom name="rh_lfknuckle" fromto="-0.001 0 0 0.001 0 0"/>
          <body name="rh_lfproximal">
            <joint name="rh_LFJ3" class="proximal"/>
            <inertial mass="0.03" pos="0 0 0.025" diaginertia="7.47e-6 7.47e-6 1.16e-6"/>
            <geom name="rh_lfproximal" fromto="0 0 0.005 0 0 0.045"/>
            <body name="rh_lfmiddle" pos="0 0 0.045">
              <joint name="rh_LFJ2" class="middle_distal"/>
              <inertial mass="0.017" pos="0 0 0.0125" diaginertia="2.34e-6 2.34e-6 6.44e-7"/>
              <geom name="rh_lfmiddle" fromto="0 0 0 0 0 0.025"/>
              <body name="rh_lfdistal" pos="0 0 0.025">
                <joint name="rh_LFJ1" class="middle_distal"/>
                <inertial mass="0.013" pos="0 0 0.016" diaginertia="1.01e-6 1.01e-6 3.83e-7"/>
                <geom name="rh_lfdistal" class="tip" size="0.008" fromto="0 0 0.008 0 0 0.024"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Thumb: base turned 45 degrees about y, on the palmar side of the palm -->
      <body name="rh_thbase" pos="0.034 -0.00858 0.029" quat="0.92388 0 0.382683 0">
        <joint name="rh_THJ5" class="thbase"/>
        <inertial mass="0.01" pos="0 0 0" diaginertia="6.76e-7 6.76e-7 6.76e-7"/>
        <geom name="rh_thbase" type="sphere" size="0.013"/>
        <body name="rh_thproximal">
          <joint name="rh_THJ4" class="thproximal"/>
          <inertial mass="0.04" pos="0 0 0.02" diaginertia="4.66e-6 4.66e-6 2.01e-6"/>
          <geom name="rh_thproximal" size="0.0105" fromto="0 0 0.011 0 0 0.029"/>
          <body name="rh_thhub" pos="0 0 0.038">
            <joint name="rh_THJ3" class="thhub"/>
            <inertial mass="0.005" pos="0 0 0" diaginertia="2.42e-7 2.42e-7 2.42e-7"/>
            <geom name="rh_thhub" type="sphere" size="0.011"/>
            <body name="rh_thmiddle">
              <joint name="rh_THJ2" class="thmiddle"/>
              <inertial mass="0.02" pos="0 0 0.0165" diaginertia="3.14e-6 3.14e-6 8.45e-7"/>
              <geom name="rh_thmiddle" size="0.0095" fromto="0 0 0.003 0 0 0.03"/>
              <body name="rh_thdistal" pos="0 0 0.032" quat="1 0 0 -1">
                <joint name="rh_THJ1" class="thdistal"/>
                <inertial mass="0.017" pos="0 0 0.01875" diaginertia="1.4e-6 1.4e-6 6.93e-7"/>
                <geom name="rh_thdistal" class="tip" size="0.0095" fromto="0 0 0.012 0 0 0.0255"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- The palm and its children: MuJoCo's parent-child filter skips a parent welded to the
         world, as the palm is when this file is compiled alone (the scenes' free joint lifts
         that), so the pairs are listed as for the Allegro. -->
    <exclude body1="rh_palm" body2="rh_ffknuckle"/>
    <exclude body1="rh_palm" body2="rh_mfknuckle"/>
    <exclude body1="rh_palm" body2="rh_rfknuckle"/>
    <exclude body1="rh_palm" body2="rh_lfmetacarpal"/>
    <exclude body1="rh_palm" body2="rh_thbase"/>
    <!-- The thumb's proximal link starts inside the palm's open radial corner (as the Allegro's
         thumb does); its hub links pass close to the proximal link (the Menagerie's own
         exclude). -->
    <exclude body1="rh_palm" body2="rh_thproximal"/>
    <exclude body1="rh_thproximal" body2="rh_thmiddle"/>
  </contact>

  <!-- J1 + J2 coupling, as the Menagerie model (and the real hand's single tendon motor per
       finger) has it: both stay joints, a fixed tendon sums them and one position actuator
       drives the sum. The tendon fixes only the sum: it puts the same torque on both joints, so
       in free motion they move alike (|J2 - J1| at most ~0.035 rad at kp 5, measured in
       tests/test_shadow_hand.py), and an object stopping the middle link lets the distal one
       take the rest.
       A tendon rather than an equality constraint: the scene builder drops every tendon and
       actuator of the file and rebuilds them from the spec (shadow_right.yaml `actuation`: the
       same couplings in the evaluation scene, one actuator per joint in the optimisation
       scene), whereas an equality would stay in both scenes and lock J1 = J2, which the real
       hand does not do. -->
  <tendon>
    <fixed name="rh_FFJ0">
      <joint joint="rh_FFJ2" coef="1"/>
      <joint joint="rh_FFJ1" coef="1"/>
    </fixed>
    <fixed name="rh_MFJ0">
      <joint joint="rh_MFJ2" coef="1"/>
      <joint joint="rh_MFJ1" coef="1"/>
    </fixed>
    <fixed name="rh_RFJ0">
      <joint joint="rh_RFJ2" coef="1"/>
      <joint joint="rh_RFJ1" coef="1"/>
    </fixed>
    <fixed name="rh_LFJ0">
      <joint joint="rh_LFJ2" coef="1"/>
      <joint joint="rh_LFJ1" coef="1"/>
    </fixed>
  </tendon>

  <actuator>
    <position name="rh_A_FFJ4" joint="rh_FFJ4" class="knuckle"/>
    <position name="rh_A_FFJ3" joint="rh_FFJ3" class="proximal"/>
    <position name="rh_A_FFJ0" tendon="rh_FFJ0" class="middle_distal"/>
    <position name="rh_A_MFJ4" joint="rh_MFJ4" class="knuckle"/>
    <position name="rh_A_MFJ3" joint="rh_MFJ3" class="proximal"/>
    <position name="rh_A_MFJ0" tendon="rh_MFJ0" class="middle_distal"/>
    <position name="rh_A_RFJ4" joint="rh_RFJ4" class="knuckle"/>
    <position name="rh_A_RFJ3" joint="rh_RFJ3" class="proximal"/>
    <position name="rh_A_RFJ0" tendon="rh_RFJ0" class="middle_distal"/>
    <position name="rh_A_LFJ5" joint="rh_LFJ5" class="metacarpal"/>
    <position name="rh_A_LFJ4" joint="rh_LFJ4" class="knuckle"/>
    <position name="rh_A_LFJ3" joint="rh_LFJ3" class="proximal"/>
    <position name="rh_A_LFJ0" tendon="rh_LFJ0" class="middle_distal"/>
    <position name="rh_A_THJ5" joint="rh_THJ5" class="thbase"/>
    <position name="rh_A_THJ4" joint="rh_THJ4" class="thproximal"/>
    <position name="rh_A_THJ3" joint="rh_THJ3" class="thhub"/>
    <position name="rh_A_THJ2" joint="rh_THJ2" class="thmiddle"/>
    <position name="rh_A_THJ1" joint="rh_THJ1" class="thdistal"/>
  </actuator>
</mujoco>
