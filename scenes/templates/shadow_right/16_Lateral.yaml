# Feix 16 (intermediate): thumb pad against the radial side of the flexed index (a 1.5 cm object) (fit error 0.2 mm; written by design_shadow.py)
name: 16_Lateral
category: intermediate
joints: [-0.2991, 1.1889, 1.5208, 1.5208, 0.0, 1.1, 1.1, 1.1, 0.0, 1.1, 1.1, 1.1,
  0.0, 0.0, 1.1, 1.1, 1.1, -0.1636, 0.5715, -0.1594, 0.6481, -0.1155]
contacts:
- body: rh_ffmiddle
  point: [0.009, 0.0, 0.0125]
  normal: [1.0, 0.0, 0.0]
- {candidate: th_tip_pad}
required_groups: [ff, th]
