# 3-finger fingertip grasp, pads on a 6 cm cylinder (fit error 0.1 mm)
name: fingertip_3_mid
category: fingertip
joints: [0.3988, 1.4185, 0.119, -0.177, 0.0034, 1.56, -0.1239, -0.043, 0.0, 0.3, 0.3,
  0.3, 1.346, 0.043, 0.2178, -0.0198]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
