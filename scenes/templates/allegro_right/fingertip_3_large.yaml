# 3-finger fingertip grasp, pads on a 9 cm cylinder (fit error 1.4 mm)
name: fingertip_3_large
category: fingertip
joints: [0.4058, 0.9218, 0.2272, 0.2093, 0.1877, 0.7598, 0.7498, -0.1661, 0.0, 0.3,
  0.3, 0.3, 1.2652, 0.0368, 0.3757, -0.1035]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
