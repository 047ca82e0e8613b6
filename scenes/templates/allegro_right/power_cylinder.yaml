# power grasp around an 8 cm cylinder: phalanges, palm and thumb (fit error 11.7 mm)
name: power_cylinder
category: power
joints: [-0.152, 1.1126, 0.8487, 0.6431, -0.0532, 1.1743, 0.8435, 0.6529, -0.0516,
  1.1253, 0.8809, 0.6468, 1.346, -0.0543, 0.2389, 1.0927]
contacts:
- {candidate: ff_proximal_pad}
- {candidate: ff_tip_pad}
- {candidate: mf_proximal_pad}
- {candidate: mf_tip_pad}
- {candidate: rf_proximal_pad}
- {candidate: rf_tip_pad}
- {candidate: th_medial_pad}
- {candidate: th_tip_pad}
- {candidate: palm_upper_mid}
required_groups: [ff, mf, rf, th, palm]
