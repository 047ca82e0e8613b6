# Feix 4 (power): fingers and palm round a 4.5 cm cylinder, the adducted thumb along it (fit error 3.5 mm; written by design_shadow.py)
name: 4_Adducted_Thumb
category: power
joints: [0.2019, 1.1857, 0.8453, 0.8453, 0.202, 1.385, 0.7705, 0.7705, -0.2027, 1.3938,
  0.7682, 0.7682, 0.05, -0.2304, 1.2782, 0.8409, 0.8409, -0.0668, 0.4641, -0.0905,
  -0.6043, 0.6545]
contacts:
- {candidate: ff_middle_pad}
- {candidate: ff_tip_pad}
- {candidate: mf_middle_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_middle_pad}
- {candidate: rf_tip_pad}
- {candidate: lf_middle_pad}
- {candidate: lf_tip_pad}
- {candidate: th_middle_pad}
- {candidate: palm_upper_mid}
required_groups: [ff, mf, rf, lf, th, palm]
