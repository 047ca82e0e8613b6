# Feix 1 (power): phalanges, palm and thumb around a 7 cm cylinder (fit error 5.2 mm; written by design_shadow.py)
name: 1_Large_Diameter
category: power
joints: [0.2968, 0.6894, 0.6493, 0.6493, 0.2991, 0.9248, 0.6184, 0.6184, -0.2991,
  0.9944, 0.6098, 0.6098, 0.05, -0.2991, 0.9335, 0.6486, 0.6486, 0.1006, 0.6468, -0.1594,
  -0.598, 0.2234]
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
- {candidate: th_tip_pad}
- {candidate: palm_upper_mid}
required_groups: [ff, mf, rf, lf, th, palm]
