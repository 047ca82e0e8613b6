# 4-finger fingertip grasp, pads on a 12 cm cylinder (fit error 0.7 mm)
name: fingertip_4_xlarge
category: fingertip
joints: [0.4158, 0.8421, 0.0044, 0.2681, 0.4161, 0.7598, 0.3915, 0.1251, 0.4194, 1.0366,
  -0.1236, 0.5205, 1.2608, 0.1313, 0.1163, 0.1789]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, rf, th]
