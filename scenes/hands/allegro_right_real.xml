<!--
  Allegro Hand V4 (right), the real hand's collision geometry, written for mjx_graspadmm: the
  model the built-in Allegro (allegro_right.yaml) is refined and validated on, and the one the
  all-capsule variant (allegro_right_capsules.yaml) is validated on.

  Bodies, joints, actuators and kinematics are those of allegro_right.xml (the all-capsule
  model). Collision geometry and link inertias are the real hand's as the MuJoCo
  Menagerie model `wonik_allegro/right_hand.xml` gives them and DexGraspBench evaluates on: box
  links (the palm, bases, proximal, medial and distal links), capsule fingertips; masses and
  inertias as that model's compile yields them from its meshes; no joint armature, and only the
  palm-to-finger-base contact exclusions. tests/test_hands.py checks every collision geom
  against the Menagerie model at several poses (<= 0.5 mm) and that the two judge the same grasps
  alike. No meshes. The palmar side of every finger link is its local +x (box face x = +0.0098,
  2.2 mm inside the capsule model's pads).
-->
<mujoco model="allegro_right">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="allegro">
      <joint axis="0 1 0" damping="0.1"/>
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
      <inertial mass="0.35136" pos="-0.008986 -0.003957 -0.04027" quat="0.4718 0.88169 0.0030481 -0.0040611" diaginertia="0.0004477 0.0003007 0.0002435"/>
      <geom name="palm" type="box" size="0.0204 0.0565 0.0475" pos="-0.0093 0 -0.0475"/>
      <!-- Index (first) finger -->
      <body name="ff_base" pos="0 0.0435 -0.001542" quat="0.999048 -0.0436194 0 0">
        <joint name="ffj0" class="base"/>
        <inertial mass="0.007232" pos="-0.0007781 -1.029e-05 0.008282" quat="0.68413 0.68594 -0.17537 0.17521" diaginertia="7.654e-07 6.888e-07 3.55e-07"/>
        <geom name="ff_base" type="box" size="0.0098 0.01375 0.0082" pos="0 0 0.0082"/>
        <body name="ff_proximal" pos="0 0 0.0164">
          <joint name="ffj1" class="proximal"/>
          <inertial mass="0.027276" pos="2.752e-08 -9.06e-05 0.027" quat="1 -3.0623e-06 -2.892e-07 5.6899e-06" diaginertia="1.186e-05 1.128e-05 2.266e-06"/>
          <geom name="ff_proximal" type="box" size="0.0098 0.01375 0.027" pos="0 0 0.027"/>
          <body name="ff_medial" pos="0 0 0.054">
            <joint name="ffj2" class="medial"/>
            <inertial mass="0.018464" pos="-0.0001929 -7.79e-05 0.02259" quat="0.9999 -0.00028701 0.013923 0.00017008" diaginertia="4.287e-06 3.636e-06 1.674e-06"/>
            <geom name="ff_medial" type="box" size="0.0098 0.01375 0.0192" pos="0 0 0.0192"/>
            <body name="ff_distal" pos="0 0 0.0384">
              <joint name="ffj3" class="distal"/>
              <inertial mass="0.0075123" pos="-0.0005208 -3.325e-06 0.007251" quat="0.68775 0.68772 0.16445 -0.1643" diaginertia="7.964e-07 7.282e-07 3.778e-07"/>
              <geom name="ff_distal" type="box" size="0.0098 0.01375 0.008" pos="0 0 0.008"/>
              <body name="ff_tip">
                <inertial mass="0.0068445" pos="7.276e-12 -1.156e-07 0.0254" quat="1 -4.8763e-05 0 0" diaginertia="4.558e-07 4.558e-07 4.496e-07"/>
                <geom name="ff_tip" class="tip" size="0.012 0.01" pos="0 0 0.019"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Middle finger -->
      <body name="mf_base" pos="0 0 0.0007">
        <joint name="mfj0" class="base"/>
        <inertial mass="0.007232" pos="-0.0007781 -1.029e-05 0.008282" quat="0.68413 0.68594 -0.17537 0.17521" diaginertia="7.654e-07 6.888e-07 3.55e-07"/>
        <geom name="mf_base" type="box" size="0.0098 0.01375 0.0082" pos="0 0 0.0082"/>
        <body name="mf_proximal" pos="0 0 0.0164">
          <joint name="mfj1" class="proximal"/>
          <inertial mass="0.027276" pos="2.752e-08 -9.06e-05 0.027" quat="1 -3.0623e-06 -2.892e-07 5.6899e-06" diaginertia="1.186e-05 1.128e-05 2.266e-06"/>
          <geom name="mf_proximal" type="box" size="0.0098 0.01375 0.027" pos="0 0 0.027"/>
          <body name="mf_medial" pos="0 0 0.054">
            <joint name="mfj2" class="medial"/>
            <inertial mass="0.018464" pos="-0.0001929 -7.79e-05 0.02259" quat="0.9999 -0.00028701 0.013923 0.00017008" diaginertia="4.287e-06 3.636e-06 1.674e-06"/>
            <geom name="mf_medial" type="box" size="0.0098 0.01375 0.0192" pos="0 0 0.0192"/>
            <body name="mf_distal" pos="0 0 0.0384">
              <joint name="mfj3" class="distal"/>
              <inertial mass="0.0075123" pos="-0.0005208 -3.325e-06 0.007251" quat="0.68775 0.68772 0.16445 -0.1643" diaginertia="7.964e-07 7.282e-07 3.778e-07"/>
              <geom name="mf_distal" type="box" size="0.0098 0.01375 0.008" pos="0 0 0.008"/>
              <body name="mf_tip">
                <inertial mass="0.0068445" pos="7.276e-12 -1.156e-07 0.0254" quat="1 -4.8763e-05 0 0" diaginertia="4.558e-07 4.558e-07 4.496e-07"/>
                <geom name="mf_tip" class="tip" size="0.012 0.01" pos="0 0 0.019"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Ring finger -->
      <body name="rf_base" pos="0 -0.0435 -0.001542" quat="0.999048 0.0436194 0 0">
        <joint name="rfj0" class="base"/>
        <inertial mass="0.007232" pos="-0.0007781 -1.029e-05 0.008282" quat="0.68413 0.68594 -0.17537 0.17521" diaginertia="7.654e-07 6.888e-07 3.55e-07"/>
        <geom name="rf_base" type="box" size="0.0098 0.01375 0.0082" pos="0 0 0.0082"/>
        <body name="rf_proximal" pos="0 0 0.0164">
          <joint name="rfj1" class="proximal"/>
          <inertial mass="0.027276" pos="2.752e-08 -9.06e-05 0.027" quat="1 -3.0623e-06 -2.892e-07 5.6899e-06" diaginertia="1.186e-05 1.128e-05 2.266e-06"/>
          <geom name="rf_proximal" type="box" size="0.0098 0.01375 0.027" pos="0 0 0.027"/>
          <body name="rf_medial" pos="0 0 0.054">
            <joint name="rfj2" class="medial"/>
            <inertial mass="0.018464" pos="-0.0001929 -7.79e-05 0.02259" quat="0.9999 -0.00028701 0.013923 0.00017008" diaginertia="4.287e-06 3.636e-06 1.674e-06"/>
            <geom name="rf_medial" type="box" size="0.0098 0.01375 0.0192" pos="0 0 0.0192"/>
            <body name="rf_distal" pos="0 0 0.0384">
              <joint name="rfj3" class="distal"/>
              <inertial mass="0.0075123" pos="-0.0005208 -3.325e-06 0.007251" quat="0.68775 0.68772 0.16445 -0.1643" diaginertia="7.964e-07 7.282e-07 3.778e-07"/>
              <geom name="rf_distal" type="box" size="0.0098 0.01375 0.008" pos="0 0 0.008"/>
              <body name="rf_tip">
                <inertial mass="0.0068445" pos="7.276e-12 -1.156e-07 0.0254" quat="1 -4.8763e-05 0 0" diaginertia="4.558e-07 4.558e-07 4.496e-07"/>
                <geom name="rf_tip" class="tip" size="0.012 0.01" pos="0 0 0.019"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <!-- Thumb -->
      <body name="th_base" pos="-0.0182 0.019333 -0.045987" quat="0.477714 -0.521334 -0.521334 -0.477714">
        <joint name="thj0" class="thumb_base"/>
        <inertial mass="0.038258" pos="-0.01792 0.008024 0.01231" quat="0.7009 0.059141 -0.063165 0.70799" diaginertia="1.075e-05 9.166e-06 7.109e-06"/>
        <geom name="th_base" type="box" size="0.0179 0.017 0.02275" pos="-0.0179 0.009 0.0145"/>
        <body name="th_proximal" pos="-0.027 0.005 0.0399">
          <joint name="thj1" class="thumb_proximal"/>
          <inertial mass="0.0072193" pos="-0.000782 -1.025e-05 0.008105" quat="0.68392 0.68572 -0.17622 0.17605" diaginertia="7.637e-07 6.874e-07 3.539e-07"/>
          <geom name="th_proximal" type="box" size="0.0098 0.01375 0.00885" pos="0 0 0.00885"/>
          <body name="th_medial" pos="0 0 0.0177">
            <joint name="thj2" class="thumb_medial"/>
            <inertial mass="0.022496" pos="-0.0001643 1.715e-05 0.02111" quat="0.99996 3.0351e-05 -0.0089642 0.00011318" diaginertia="7.528e-06 6.583e-06 2.141e-06"/>
            <geom name="th_medial" type="box" size="0.0098 0.01375 0.0257" pos="0 0 0.0257"/>
            <body name="th_distal" pos="0 0 0.0514">
              <joint name="thj3" class="thumb_distal"/>
              <inertial mass="0.016334" pos="8.944e-16 3.677e-06 0.01308" quat="1 0.0019454 0 0" diaginertia="2.914e-06 2.59e-06 1.357e-06"/>
              <geom name="th_distal" type="box" size="0.0098 0.01375 0.0157" pos="0 0 0.0157"/>
              <body name="th_tip">
                <inertial mass="0.0068445" pos="7.276e-12 -1.156e-07 0.041" quat="1 -4.8763e-05 0 0" diaginertia="4.558e-07 4.558e-07 4.496e-07"/>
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
