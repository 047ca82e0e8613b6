# 4-finger fingertip grasp, pads on a 15 cm cylinder (fit error 1.4 mm)
name: fingertip_4_xxlarge
category: fingertip
joints: [0.42, 0.6129, -0.124, 0.991, 0.3995, 0.7059, 0.0196, 0.5344, 0.42, 0.9471,
  -0.124, 0.1942, 1.2877, 0.116, -0.139, 0.4559]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, rf, th]
