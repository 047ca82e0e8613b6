# 3-finger fingertip grasp, pads on a 4 cm cylinder (fit error 5.1 mm)
name: fingertip_3_small
category: fingertip
joints: [0.0362, 1.1015, 0.6751, 0.1159, 0.1182, 1.317, 0.4216, -0.1707, 0.0, 0.3,
  0.3, 0.3, 1.293, 0.3107, 0.4991, 0.0495]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
