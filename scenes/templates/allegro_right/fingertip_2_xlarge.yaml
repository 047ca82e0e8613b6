# 2-finger fingertip grasp, pads on a 12 cm sphere (fit error 0.2 mm)
name: fingertip_2_xlarge
category: fingertip
joints: [0.42, 1.085, -0.124, 0.4658, 0.0, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3, 0.3, 1.0393,
  -0.0164, -0.139, 0.2725]
contacts:
- {candidate: ff_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, th]
