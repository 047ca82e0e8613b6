# 2-finger fingertip grasp, pads on a 9 cm sphere (fit error 0.2 mm)
name: fingertip_2_large
category: fingertip
joints: [0.4184, 1.135, 0.328, -0.0083, 0.0, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3, 0.3, 1.0419,
  -0.0133, 0.0426, 0.0618]
contacts:
- {candidate: ff_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, th]
