# Feix 12 (precision): five fingertips spread round a 10 cm disk (its rim taken as a 10 cm ball) (fit error 0.6 mm; written by design_shadow.py)
name: 12_Precision_Disk
category: precision
joints: [0.2681, 0.6502, 0.3021, 0.3021, 0.2794, 0.7711, 0.2981, 0.2981, -0.2392,
  0.9148, 0.2677, 0.2677, 0.1091, -0.1295, 0.969, 0.2347, 0.2347, -0.046, 1.1713,
  0.1453, -0.0822, 0.2368]
contacts:
- body: rh_ffdistal
  point: [-0.001616, -0.007835, 0.014]
  normal: [-0.202012, -0.979383, 0.0]
- body: rh_mfdistal
  point: [0.001149, -0.007917, 0.014]
  normal: [0.143607, -0.989635, 0.0]
- body: rh_rfdistal
  point: [0.004275, -0.006762, 0.014]
  normal: [0.534393, -0.845236, 0.0]
- body: rh_lfdistal
  point: [0.006688, -0.004389, 0.014]
  normal: [0.836059, -0.548639, 0.0]
- body: rh_thdistal
  point: [-0.001995, -0.009288, 0.014]
  normal: [-0.210043, -0.977692, 0.0]
required_groups: [ff, mf, rf, lf, th]
