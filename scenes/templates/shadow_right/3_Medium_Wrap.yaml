# Feix 3 (power): fingers and palm round a 5 cm cylinder, the thumb tip on it (fit error 4.4 mm; written by design_shadow.py)
name: 3_Medium_Wrap
category: power
joints: [0.2969, 0.8297, 0.8293, 0.8293, 0.299, 1.1264, 0.784, 0.784, -0.2991, 1.2176,
  0.7669, 0.7669, 0.05, -0.2991, 1.1834, 0.8107, 0.8107, 0.5085, 0.6006, -0.151, -0.6481,
  0.2405]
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
- {candidate: th_tip_pad}
- {candidate: palm_upper_mid}
required_groups: [ff, mf, rf, lf, th, palm]
