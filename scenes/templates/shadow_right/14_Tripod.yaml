# Feix 14 (precision): index, middle and thumb pads on a 4 cm ball (fit error 0.5 mm; written by design_shadow.py)
name: 14_Tripod
category: precision
joints: [0.2924, 1.1885, 0.1519, 0.1519, 0.2991, 1.3433, 0.1247, 0.1247, 0.0, 0.3,
  0.3, 0.3, 0.0, 0.0, 0.3, 0.3, 0.3, 0.5473, 1.1717, 0.1594, -0.3825, -0.2118]
contacts:
- body: rh_ffdistal
  point: [-0.002437, -0.00762, 0.014]
  normal: [-0.304626, -0.952472, 0.0]
- body: rh_mfdistal
  point: [0.003208, -0.007329, 0.014]
  normal: [0.400993, -0.916081, 0.0]
- body: rh_thdistal
  point: [-0.002903, -0.009046, 0.014]
  normal: [-0.305579, -0.952167, 0.0]
required_groups: [ff, mf, th]
