# Feix 11 (power): middle phalanges, tips, thumb and palm on an 8 cm ball (fit error 3.2 mm; written by design_shadow.py)
name: 11_Power_Sphere
category: power
joints: [-0.0863, 1.1682, 0.5459, 0.5459, -0.2001, 1.0669, 0.5287, 0.5287, 0.1109,
  0.9666, 0.5679, 0.5679, 0.154, -0.1081, 0.8929, 0.6238, 0.6238, 0.1495, 1.1717,
  -0.0192, 0.0356, 0.6723]
contacts:
- body: rh_ffmiddle
  point: [-0.00532, -0.007259, 0.0125]
  normal: [-0.591163, -0.806552, 0.0]
- body: rh_ffdistal
  point: [-0.0048, -0.0064, 0.014]
  normal: [-0.599996, -0.800003, 0.0]
- body: rh_mfmiddle
  point: [-0.00078, -0.008966, 0.0125]
  normal: [-0.086676, -0.996237, 0.0]
- body: rh_mfdistal
  point: [-0.0007, -0.007969, 0.014]
  normal: [-0.087541, -0.996161, 0.0]
- body: rh_rfmiddle
  point: [0.002735, -0.008574, 0.0125]
  normal: [0.303923, -0.952697, 0.0]
- body: rh_rfdistal
  point: [0.002452, -0.007615, 0.014]
  normal: [0.30654, -0.951858, 0.0]
- body: rh_lfmiddle
  point: [0.004953, -0.007514, 0.0125]
  normal: [0.55036, -0.834928, 0.0]
- body: rh_lfdistal
  point: [0.004447, -0.00665, 0.014]
  normal: [0.555923, -0.831234, 0.0]
- body: rh_thdistal
  point: [0.002286, -0.009221, 0.014]
  normal: [0.240595, -0.970626, 0.0]
- {candidate: palm_upper_mid}
required_groups: [ff, mf, rf, lf, th, palm]
