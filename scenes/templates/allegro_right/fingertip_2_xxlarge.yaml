# 2-finger fingertip grasp, pads on a 15 cm sphere (fit error 0.7 mm)
name: fingertip_2_xxlarge
category: fingertip
joints: [0.42, 0.6961, -0.124, 0.7352, 0.0, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3, 0.3, 1.0405,
  -0.0307, -0.139, 0.382]
contacts:
- {candidate: ff_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, th]
