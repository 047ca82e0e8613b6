# Feix 9 (precision): index and thumb pads on a 3 cm object (fit error 0.4 mm; written by design_shadow.py)
name: 9_Palmar_Pinch
category: precision
joints: [0.2991, 1.2547, 0.2059, 0.2059, 0.0, 0.3, 0.3, 0.3, 0.0, 0.3, 0.3, 0.3, 0.0,
  0.0, 0.3, 0.3, 0.3, 0.6939, 1.1717, -0.1493, -0.6481, -0.2118]
contacts:
- {candidate: ff_tip_pad}
- {candidate: th_tip_pad}
required_groups: [ff, th]
