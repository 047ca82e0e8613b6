# Feix 7 (precision): three fingertips against the thumb on a 4.5 cm cylinder (fit error 2.8 mm; written by design_shadow.py)
name: 7_Prismatic_3_Finger
category: precision
joints: [0.2668, 0.5361, 0.5823, 0.5823, 0.2946, 0.8173, 0.4531, 0.4531, -0.2991,
  1.0037, 0.2706, 0.2706, 0.0, 0.0, 0.3, 0.3, 0.3, 0.9972, 1.1717, 0.045, -0.6481,
  -0.2118]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, rf, th]
