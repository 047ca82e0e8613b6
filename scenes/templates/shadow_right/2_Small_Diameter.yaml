# Feix 2 (power): fingers wrapped round a 3 cm cylinder against the palm, the thumb closing over it (fit error 5.1 mm; written by design_shadow.py)
name: 2_Small_Diameter
category: power
joints: [0.1829, 1.3134, 1.1016, 1.1016, 0.1826, 1.5206, 1.0159, 1.0159, -0.1814,
  1.5121, 1.0137, 1.0137, 0.05, -0.1861, 1.4039, 1.1004, 1.1004, 0.3898, 0.4921, -0.0892,
  -0.6307, 0.6545]
contacts:
- {candidate: ff_proximal_pad}
- {candidate: ff_middle_pad}
- {candidate: ff_tip_pad}
- {candidate: mf_proximal_pad}
- {candidate: mf_middle_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_proximal_pad}
- {candidate: rf_middle_pad}
- {candidate: rf_tip_pad}
- {candidate: lf_proximal_pad}
- {candidate: lf_middle_pad}
- {candidate: lf_tip_pad}
- {candidate: th_middle_pad}
- {candidate: palm_upper_mid}
required_groups: [ff, mf, rf, lf, th, palm]
