# 4-finger fingertip grasp, pads on a 4 cm cylinder (fit error 4.4 mm)
name: fingertip_4_small
category: fingertip
joints: [0.2466, 1.1251, 0.4491, 0.3517, 0.31, 1.3022, 0.2641, 0.1293, 0.2292, 1.4552,
  0.0586, -0.0684, 1.3439, 0.2579, 0.5918, -0.1054]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, rf, th]
