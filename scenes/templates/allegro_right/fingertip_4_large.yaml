# 4-finger fingertip grasp, pads on a 9 cm cylinder (fit error 2.2 mm)
name: fingertip_4_large
category: fingertip
joints: [0.2492, 0.7835, 0.3138, 0.5634, 0.3377, 0.7598, 0.6308, -0.045, 0.3237, 1.1054,
  0.1468, -0.1658, 1.3427, 0.1652, 0.4329, -0.0962]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, rf, th]
