# 2-finger fingertip grasp, pads on a 4 cm sphere (fit error 1.6 mm)
name: fingertip_2_small
category: fingertip
joints: [0.0327, 1.4477, 0.2798, -0.177, 0.0, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3, 0.3, 1.346,
  0.0095, 0.3683, -0.112]
contacts:
- {candidate: ff_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, th]
