# 3-finger fingertip grasp, pads on a 12 cm cylinder (fit error 0.5 mm)
name: fingertip_3_xlarge
category: fingertip
joints: [0.3482, 0.8445, 0.0636, 0.3223, 0.3359, 0.7598, 0.3535, 0.2854, 0.0, 0.3,
  0.3, 0.3, 1.2212, 0.0447, 0.1137, 0.1436]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
