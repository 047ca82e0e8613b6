# Feix 20 (intermediate): a 1 cm pen between the index and thumb pads, on the radial side of the middle finger's tip (fit error 2.2 mm; written by design_shadow.py)
name: 20_Writing_Tripod
category: intermediate
joints: [-0.1643, 1.2726, 0.4387, 0.4387, 0.2668, 1.4607, 0.5479, 0.5479, 0.0, 1.1,
  1.1, 1.1, 0.0, 0.0, 1.1, 1.1, 1.1, 0.7867, 1.1618, -0.0676, -0.5925, -0.1867]
contacts:
- {candidate: ff_tip_pad}
- body: rh_mfdistal
  point: [0.008, 0.0, 0.016]
  normal: [1.0, 0.0, 0.0]
- {candidate: th_tip_pad}
required_groups: [ff, mf, th]
