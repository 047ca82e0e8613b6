# Feix 27 (precision): index, middle, ring and thumb pads on a 5 cm ball (fit error 1.3 mm; written by design_shadow.py)
name: 27_Quadpod
category: precision
joints: [0.285, 0.9865, 0.2346, 0.2346, 0.2683, 1.0633, 0.2414, 0.2414, -0.0924, 1.2048,
  0.2478, 0.2478, 0.0, 0.0, 0.3, 0.3, 0.3, 0.7498, 1.1717, 0.1594, -0.5825, -0.1932]
contacts:
- body: rh_ffdistal
  point: [-0.003734, -0.007075, 0.014]
  normal: [-0.466765, -0.884381, 0.0]
- body: rh_mfdistal
  point: [0.001105, -0.007923, 0.014]
  normal: [0.13811, -0.990417, 0.0]
- body: rh_rfdistal
  point: [0.006619, -0.004493, 0.014]
  normal: [0.8274, -0.561613, 0.0]
- body: rh_thdistal
  point: [-0.001779, -0.009332, 0.014]
  normal: [-0.187259, -0.982311, 0.0]
required_groups: [ff, mf, rf, th]
