# Feix 25 (intermediate): thumb pad against the radial side of the middle finger, the index tip on top (a 2.5 cm object) (fit error 3.0 mm; written by design_shadow.py)
name: 25_Lateral_Tripod
category: intermediate
joints: [-0.2349, 0.7295, 0.6888, 0.6888, -0.2991, 1.2985, 0.05, 0.05, 0.0, 1.1, 1.1,
  1.1, 0.0, 0.0, 1.1, 1.1, 1.1, 0.9289, 0.8057, 0.1594, -0.4524, -0.2118]
contacts:
- {candidate: ff_tip_pad}
- body: rh_mfmiddle
  point: [0.009, 0.0, 0.0125]
  normal: [1.0, 0.0, 0.0]
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
