# 2-finger fingertip grasp, pads on a 6 cm sphere (fit error 0.0 mm)
name: fingertip_2_mid
category: fingertip
joints: [0.0579, 1.436, 0.1283, -0.1246, 0.0, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3, 0.3, 1.3453,
  -0.0212, 0.2351, -0.1054]
contacts:
- {candidate: ff_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, th]
