# Feix 23 (intermediate): a 1.2 cm rod between the sides of the index and middle fingers (fit error 0.3 mm; written by design_shadow.py)
name: 23_Adduction_Grip
category: intermediate
joints: [-0.1461, 0.7376, 0.7053, 0.7053, 0.0845, 0.858, 0.6286, 0.6286, 0.0, 1.1,
  1.1, 1.1, 0.0, 0.0, 1.1, 1.1, 1.1, 0.0, 0.2, 0.0, 0.0, 0.2]
contacts:
- body: rh_ffmiddle
  point: [-0.009, 0.0, 0.0125]
  normal: [-1.0, 0.0, 0.0]
- body: rh_ffdistal
  point: [-0.008, 0.0, 0.016]
  normal: [-1.0, 0.0, 0.0]
- body: rh_mfmiddle
  point: [0.009, 0.0, 0.0125]
  normal: [1.0, 0.0, 0.0]
- body: rh_mfdistal
  point: [0.008, 0.0, 0.016]
  normal: [1.0, 0.0, 0.0]
required_groups: [ff, mf]
