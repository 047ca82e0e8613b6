# Feix 24 (precision): index and thumb tip ends on a 1 cm object (fit error 0.1 mm; written by design_shadow.py)
name: 24_Tip_Pinch
category: precision
joints: [0.2991, 0.7208, 0.758, 0.758, 0.0, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3, 0.3, 0.0,
  0.0, 0.3, 0.3, 0.3, 0.7991, 1.1416, -0.1594, -0.6481, 0.6384]
contacts:
- {candidate: ff_tip_end}
- {candidate: th_tip_end}
required_groups: [ff, th]
