# Feix 6 (precision): four fingertips against the thumb on a 5 cm cylinder (fit error 4.2 mm; written by design_shadow.py)
name: 6_Prismatic_4_Finger
category: precision
joints: [0.2432, 0.2835, 0.6844, 0.6844, 0.2454, 0.6042, 0.5784, 0.5784, -0.2867,
  0.7938, 0.4079, 0.4079, 0.1312, -0.2991, 0.7388, 0.3317, 0.3317, 0.9972, 1.1717,
  0.1594, -0.5364, -0.2118]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_tip_pad}
- {candidate: lf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, rf, lf, th]
