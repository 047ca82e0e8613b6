# Feix 13 (precision): five fingertips on a 7 cm ball (fit error 0.9 mm; written by design_shadow.py)
name: 13_Precision_Sphere
category: precision
joints: [0.299, 0.7268, 0.2719, 0.2719, 0.2989, 0.753, 0.3048, 0.3048, -0.2712, 0.8445,
  0.3001, 0.3001, 0.1139, -0.1857, 0.8699, 0.3222, 0.3222, 0.6497, 1.1717, 0.1594,
  -0.4161, -0.1375]
contacts:
- body: rh_ffdistal
  point: [-0.004191, -0.006814, 0.014]
  normal: [-0.523892, -0.851785, 0.0]
- body: rh_mfdistal
  point: [-0.0005, -0.007984, 0.014]
  normal: [-0.062559, -0.998041, 0.0]
- body: rh_rfdistal
  point: [0.003609, -0.00714, 0.014]
  normal: [0.45113, -0.892458, 0.0]
- body: rh_lfdistal
  point: [0.006732, -0.004323, 0.014]
  normal: [0.841458, -0.540323, 0.0]
- body: rh_thdistal
  point: [-0.00079, -0.009467, 0.014]
  normal: [-0.083172, -0.996535, 0.0]
required_groups: [ff, mf, rf, lf, th]
