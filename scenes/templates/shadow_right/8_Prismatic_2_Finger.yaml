# Feix 8 (precision): two fingertips against the thumb on a 4 cm cylinder (fit error 1.4 mm; written by design_shadow.py)
name: 8_Prismatic_2_Finger
category: precision
joints: [0.293, 0.8293, 0.4333, 0.4333, 0.2991, 1.1087, 0.2533, 0.2533, 0.0, 0.3,
  0.3, 0.3, 0.0, 0.0, 0.3, 0.3, 0.3, 0.8703, 1.1717, -0.0752, -0.6481, -0.2118]
contacts:
- {candidate: ff_tip_pad}
- {candidate: mf_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
