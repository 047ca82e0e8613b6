# 4-finger fingertip grasp, pads on a 6 cm cylinder (fit error 5.6 mm)
name: fingertip_4_mid
category: fingertip
joints: [0.3929, 0.4158, 1.3752, -0.1212, 0.3802, 0.7294, 0.986, -0.1769, 0.1993,
  1.1529, 0.2517, -0.1428, 1.2598, 0.3123, 0.6825, -0.1058]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, rf, th]
