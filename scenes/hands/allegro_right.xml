<!--
  Allegro Hand V4 (right) on all-capsule links, written for mjx_graspadmm: the refinement model of
  allegro_right_capsules.yaml (MJX's fast path), validated on allegro_right_real.xml.

  Kinematics (body offsets, joint order, axes and ranges, root frame) follow the real hand as
  described by the MuJoCo Menagerie model `wonik_allegro/right_hand.xml`; tests/test_hands.py
  checks every link frame against it. Collision geometry is MJX-friendly primitives only:
  capsules on the finger links and tips (measured 2.6x faster in MJX than boxes), a box palm.
  No meshes. Inertias are explicit solid-box / solid-sphere approximations of each link with the
  real link masses. Position actuators on all 16 joints; the scene builder sets their gains.
  The palmar side of every finger link is its local +x.
-->
<mujoco model="allegro_right">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="allegro">
      <joint axis="0 1 0" damping="0.1" armature="0.001"/>
      <position kp="5"/>
      <geom type="capsule" size="0.012" rgba="0.2 0.2 0.2 1" condim="1" group="3"/>
      <default class="tip">
        <geom rgba="0.9 0.9 0.9 1"/>
      </default>
      <default class="base">
        <joint axis="0 0 1" range="-0.47 0.47"/>
        <position ctrlrange="-0.47 0.47"/>
      </default>
      <default class="proximal">
        <joint range="-0.196 1.61"/>
        <position ctrlrange="-0.196 1.61"/>
      </default>
      <default class="medial">
        <joint range="-0.174 1.709"/>
        <position ctrlrange="-0.174 1.709"/>
      </default>
      <default class="distal">
        <joint range="-0.227 1.618"/>
        <position ctrlrange="-0.227 1.618"/>
      </default>
      <default class="thumb_base">
        <joint axis="-1 0 0" range="0.263 1.396"/>
        <position ctrlrange="0.263 1.396"/>
      </default>
      <default class="thumb_proximal">
        <joint axis="0 0 1" range="-0.105 1.163"/>
        <position ctrlrange="-0.105 1.163"/>
      </default>
      <default class="thumb_medial">
        <joint range="-0.189 1.644"/>
        <position ctrlrange="-0.189 1.644"/>
      </default>
      <default class="thumb_distal">
        <joint range="-0.162 1.719"/>
        <position ctrlrange="-0.162 1.719"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="palm" quat="0 1 0 1" childclass="allegro">
      <inertial mass="0.35" pos="-0.0093 0 -0.0475" diaginertia="6.36e-4 3.12e-4 4.21e-4"/>
      <geom name="palm" type="box" size="0.0204 0.0565 0.0475" pos="-0.0093 0 -0.0475"/>
      <!-- Index (first) finger -->
      <body name="ff_base" pos="0 0.0435 -0.001542" quat="0.999048 -0.0436194 0 0">
        <joint name="ffj0" class="base"/>
        <inertial mass="0.0072" pos="0 0 0.0082" diaginertia="6.15e-7 3.92e-7 6.84e-7"/>
        <geom name="ff_base" fromto="0 0 0 0 0 0.0164"/>
        <body name="ff_proximal" pos="0 0 0.0164">
          <joint name="ffj1" class="proximal"/>
          <inertial mass="0.0273" pos="0 0 0.027" diaginertia="8.35e-6 7.51e-6 2.59e-6"/>
          <geom name="ff_proximal" fromto="0 0 0.004 0 0 0.05"/>
          <body name="ff_medial" pos="0 0 0.054">
            <joint name="ffj2" class="medial"/>
            <inertial mass="0.0185" pos="0 0 0.0192" diaginertia="3.44e-6 2.87e-6 1.76e-6"/>
            <geom name="ff_medial" fromto="0 0 0.004 0 0 0.0344"/>
            <body name="ff_distal" pos="0 0 0.0384">
              <joint name="ffj3" class="distal"/>
              <inertial mass="0.0075" pos="0 0 0.008" diaginertia="6.33e-7 4.0e-7 7.13e-7"/>
              <geom name="ff_distal" fromto="0 0 0.004 0 0 0.008"/>
              <body name="ff_tip">
                <inertial mass="0.0068" pos="0 0 0.022" diaginertia="3.92e-7 3.92e-7 3.92e-7"/>
                <geom name="ff_tip" class="tip" size="0.012 0.01" pos="0 0 0.019"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Middle finger -->
      <body name="mf_base" pos="0 0 0.0007">
        <joint name="mfj0" class="base"/>
        <inertial mass="0.0072" pos="0 0 0.0082" diaginertia="6.15e-7 3.92e-7 6.84e-7"/>
        <geom name="mf_base" fromto="0 0 0 0 0 0.0164"/>
        <body name="mf_proximal" pos="0 0 0.0164">
          <joint name="mfj1" class="proximal"/>
          <inertial mass="0.0273" pos="0 0 0.027" diaginertia="8.35e-6 7.51e-6 2.59e-6"/>
          <geom name="mf_proximal" fromto="0 0 0.004 0 0 0.05"/>
          <body name="mf_medial" pos="0 0 0.054">
            <joint name="mfj2" class="medial"/>
            <inertial mass="0.0185" pos="0 0 0.0192" diaginertia="3.44e-6 2.87e-6 1.76e-6"/>
            <geom name="mf_medial" fromto="0 0 0.004 0 0 0.0344"/>
            <body name="mf_distal" pos="0 0 0.0384">
              <joint name="mfj3" class="distal"/>
              <inertial mass="0.0075" pos="0 0 0.008" diaginertia="6.33e-7 4.0e-7 7.13e-7"/>
              <geom name="mf_distal" fromto="0 0 0.004 0 0 0.008"/>
              <body name="mf_tip">
                <inertial mass="0.0068" pos="0 0 0.022" diaginertia="3.92e-7 3.92e-7 3.92e-7"/>
                <geom name="mf_tip" class="tip" size="0.012 0.01" pos="0 0 0.019"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Ring finger -->
      <body name="rf_base" pos="0 -0.0435 -0.001542" quat="0.999048 0.0436194 0 0">
        <joint name="rfj0" class="base"/>
        <inertial mass="0.0072" pos="0 0 0.0082" diaginertia="6.15e-7 3.92e-7 6.84e-7"/>
        <geom name="rf_base" fromto="0 0 0 0 0 0.0164"/>
        <body name="rf_proximal" pos="0 0 0.0164">
          <joint name="rfj1" class="proximal"/>
          <inertial mass="0.0273" pos="0 0 0.027" diaginertia="8.35e-6 7.51e-6 2.59e-6"/>
          <geom name="rf_proximal" fromto="0 0 0.004 0 0 0.05"/>
          <body name="rf_medial" pos="0 0 0.054">
            <joint name="rfj2" class="medial"/>
            <inertial mass="0.0185" pos="0 0 0.0192" diaginertia="3.44e-6 2.87e-6 1.76e-6"/>
            <geom name="rf_medial" fromto="0 0 0.004 0 0 0.0344"/>
            <body name="rf_distal" pos="0 0 0.0384">
              <joint name="rfj3" class="distal"/>
              <inertial mass="0.0075" pos="0 0 0.008" diaginertia="6.33e-7 4.0e-7 7.13e-7"/>
              <geom name="rf_distal" fromto="0 0 0.004 0 0 0.008"/>
              <body name="rf_tip">
                <inertial mass="0.0068" pos="0 0 0.022" diaginertia="3.92e-7 3.92e-7 3.92e-7"/>
                <geom name="rf_tip" class="tip" size="0.012 0.01" pos="0 0 0.019"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Thumb -->
      <body name="th_base" pos="-0.0182 0.019333 -0.045987" quat="0.477714 -0.521334 -0.521334 -0.477714">
        <joint name="thj0" class="thumb_base"/>
        <inertial mass="0.038" pos="-0.0179 0.009 0.0145" diaginertia="1.02e-5 1.06e-5 7.72e-6"/>
        <geom name="th_base" size="0.016" fromto="-0.0179 0.009 0.0055 -0.0179 0.009 0.0235"/>
        <body name="th_proximal" pos="-0.027 0.005 0.0399">
          <joint name="thj1" class="thumb_proximal"/>
          <inertial mass="0.0072" pos="0 0 0.00885" diaginertia="6.42e-7 4.18e-7 6.84e-7"/>
          <geom name="th_proximal" fromto="0 0 0 0 0 0.0177"/>
          <body name="th_medial" pos="0 0 0.0177">
            <joint name="thj2" class="thumb_medial"/>
            <inertial mass="0.0225" pos="0 0 0.0257" diaginertia="6.37e-6 5.67e-6 2.14e-6"/>
            <geom name="th_medial" fromto="0 0 0.004 0 0 0.0474"/>
            <body name="th_distal" pos="0 0 0.0514">
              <joint name="thj3" class="thumb_distal"/>
              <inertial mass="0.0163" pos="0 0 0.0157" diaginertia="2.37e-6 1.86e-6 1.55e-6"/>
              <geom name="th_distal" fromto="0 0 0.004 0 0 0.022"/>
              <body name="th_tip">
                <inertial mass="0.0068" pos="0 0 0.038" diaginertia="3.92e-7 3.92e-7 3.92e-7"/>
                <geom name="th_tip" class="tip" size="0.012 0.008" pos="0 0 0.035"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="palm" body2="ff_base"/>
    <exclude body1="palm" body2="mf_base"/>
    <exclude body1="palm" body2="rf_base"/>
    <exclude body1="palm" body2="th_base"/>
    <exclude body1="palm" body2="th_proximal"/>
    <exclude body1="ff_base" body2="mf_base"/>
    <exclude body1="mf_base" body2="rf_base"/>
  </contact>

  <actuator>
    <position name="ffa0" joint="ffj0" class="base"/>
    <position name="ffa1" joint="ffj1" class="proximal"/>
    <position name="ffa2" joint="ffj2" class="medial"/>
    <position name="ffa3" joint="ffj3" class="distal"/>
    <position name="mfa0" joint="mfj0" class="base"/>
    <position name="mfa1" joint="mfj1" class="proximal"/>
    <position name="mfa2" joint="mfj2" class="medial"/>
    <position name="mfa3" joint="mfj3" class="distal"/>
    <position name="rfa0" joint="rfj0" class="base"/>
    <position name="rfa1" joint="rfj1" class="proximal"/>
    <position name="rfa2" joint="rfj2" class="medial"/>
    <position name="rfa3" joint="rfj3" class="distal"/>
    <position name="tha0" joint="thj0" class="thumb_base"/>
    <position name="tha1" joint="thj1" class="thumb_proximal"/>
    <position name="tha2" joint="thj2" class="thumb_medial"/>
    <position name="tha3" joint="thj3" class="thumb_distal"/>
  </actuator>
</mujoco>
