# 3-finger fingertip grasp, pads on a 15 cm cylinder (fit error 0.7 mm)
name: fingertip_3_xxlarge
category: fingertip
joints: [0.1691, 0.7108, -0.124, 0.5985, 0.2364, 0.6602, 0.0164, 0.692, 0.0, 0.3,
  0.3, 0.3, 1.346, 0.0395, -0.139, 0.4289]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
