# Hand spec for the built-in Allegro hand: refined and validated on the real hand's collision
# geometry (scenes/hands/allegro_right_real.xml: the MuJoCo Menagerie model's box links and
# capsule tips, as DexGraspBench evaluates it). allegro_right_capsules.yaml is the same hand on
# all-capsule links (MJX's fast path), validated on this geometry after a settle.
# Points and normals are in the frame of their body, in metres; normals point OUT of the hand.
# Every finger link's palmar side is its local +x: the link boxes' face at x = +0.0098, the
# fingertip capsules' at x = +0.012; the palm's front face is x = +0.0111.
name: allegro_right
mjcf: allegro_right_real.xml     # relative to this file
root_body: palm
# The templates run.templates=auto runs (name prefixes): the paper's type-unaware setting,
# Dexonomy's Allegro fingertip templates being 4-fingertip grasps.
templates: fingertip_4
# All actuated joints, in qpos order (must match the MJCF exactly).
joints: [ffj0, ffj1, ffj2, ffj3, mfj0, mfj1, mfj2, mfj3, rfj0, rfj1, rfj2, rfj3, thj0, thj1, thj2, thj3]
# Body groups: the fingers and the palm. Templates name these as required groups.
groups:
  ff: [ff_base, ff_proximal, ff_medial, ff_distal, ff_tip]
  mf: [mf_base, mf_proximal, mf_medial, mf_distal, mf_tip]
  rf: [rf_base, rf_proximal, rf_medial, rf_distal, rf_tip]
  th: [th_base, th_proximal, th_medial, th_distal, th_tip]
  palm: [palm]
# Contact candidates: named points (with outward normals) where the hand may touch an object.
contact_candidates:
  ff_proximal_pad: {body: ff_proximal, point: [0.0098, 0, 0.027], normal: [1, 0, 0]}
  ff_medial_pad:   {body: ff_medial,   point: [0.0098, 0, 0.0192], normal: [1, 0, 0]}
  ff_tip_pad:      {body: ff_tip,      point: [0.012, 0, 0.019], normal: [1, 0, 0]}
  ff_tip_front:    {body: ff_tip,      point: [0.012, 0, 0.029], normal: [1, 0, 0]}
  ff_tip_end:      {body: ff_tip,      point: [0.008485, 0, 0.037485], normal: [0.707107, 0, 0.707107]}
  mf_proximal_pad: {body: mf_proximal, point: [0.0098, 0, 0.027], normal: [1, 0, 0]}
  mf_medial_pad:   {body: mf_medial,   point: [0.0098, 0, 0.0192], normal: [1, 0, 0]}
  mf_tip_pad:      {body: mf_tip,      point: [0.012, 0, 0.019], normal: [1, 0, 0]}
  mf_tip_front:    {body: mf_tip,      point: [0.012, 0, 0.029], normal: [1, 0, 0]}
  mf_tip_end:      {body: mf_tip,      point: [0.008485, 0, 0.037485], normal: [0.707107, 0, 0.707107]}
  rf_proximal_pad: {body: rf_proximal, point: [0.0098, 0, 0.027], normal: [1, 0, 0]}
  rf_medial_pad:   {body: rf_medial,   point: [0.0098, 0, 0.0192], normal: [1, 0, 0]}
  rf_tip_pad:      {body: rf_tip,      point: [0.012, 0, 0.019], normal: [1, 0, 0]}
  rf_tip_front:    {body: rf_tip,      point: [0.012, 0, 0.029], normal: [1, 0, 0]}
  rf_tip_end:      {body: rf_tip,      point: [0.008485, 0, 0.037485], normal: [0.707107, 0, 0.707107]}
  th_proximal_pad: {body: th_proximal, point: [0.0098, 0, 0.00885], normal: [1, 0, 0]}
  th_medial_pad:   {body: th_medial,   point: [0.0098, 0, 0.0257], normal: [1, 0, 0]}
  th_tip_pad:      {body: th_tip,      point: [0.012, 0, 0.035], normal: [1, 0, 0]}
  th_tip_front:    {body: th_tip,      point: [0.012, 0, 0.043], normal: [1, 0, 0]}
  th_tip_end:      {body: th_tip,      point: [0.008485, 0, 0.051485], normal: [0.707107, 0, 0.707107]}
  palm_upper_left:  {body: palm, point: [0.0111, 0.035, -0.025], normal: [1, 0, 0]}
  palm_upper_mid:   {body: palm, point: [0.0111, 0.0, -0.025], normal: [1, 0, 0]}
  palm_upper_right: {body: palm, point: [0.0111, -0.035, -0.025], normal: [1, 0, 0]}
  palm_lower_left:  {body: palm, point: [0.0111, 0.035, -0.065], normal: [1, 0, 0]}
  palm_lower_mid:   {body: palm, point: [0.0111, 0.0, -0.065], normal: [1, 0, 0]}
  palm_lower_right: {body: palm, point: [0.0111, -0.035, -0.065], normal: [1, 0, 0]}
