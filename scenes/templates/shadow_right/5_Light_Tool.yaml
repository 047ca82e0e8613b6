# Feix 5 (power): proximal and middle phalanges round a 2.5 cm handle against the palm, the adducted thumb along it (fit error 5.7 mm; written by design_shadow.py)
name: 5_Light_Tool
category: power
joints: [0.2684, 1.2339, 1.2589, 1.2589, 0.2665, 1.5137, 1.1786, 1.1786, -0.2679,
  1.5208, 1.1653, 1.1653, 0.0637, -0.2805, 1.4931, 1.252, 1.252, 0.61, 0.5301, -0.149,
  -0.5797, 0.4877]
contacts:
- {candidate: ff_proximal_pad}
- {candidate: ff_middle_pad}
- {candidate: mf_proximal_pad}
- {candidate: mf_middle_pad}
- {candidate: rf_proximal_pad}
- {candidate: rf_middle_pad}
- {candidate: lf_proximal_pad}
- {candidate: lf_middle_pad}
- {candidate: th_middle_pad}
- {candidate: th_tip_pad}
- {candidate: palm_upper_mid}
required_groups: [ff, mf, rf, lf, th, palm]
