# Hand spec for the built-in Shadow hand E3M5, right (scenes/hands/shadow_right.xml).
# Kinematic constants and names: the MuJoCo Menagerie Shadow Hand E3M5 model (Apache-2.0),
# without its two wrist joints; see the MJCF's header.
# Points and normals are in the frame of their body, in metres; normals point OUT of the hand.
# Palmar sides: local -y of the palm, of every finger link, of the LF metacarpal and of
# rh_thdistal; local -x of rh_thproximal and rh_thmiddle. Surfaces: palm face y = -0.012,
# proximal/middle capsules r 9 mm, finger tips r 8 mm (segment z 0.008..0.024), LF
# metacarpal r 11.5 mm about x = 0.002, thumb proximal r 10.5 mm, thumb middle and tip
# r 9.5 mm (tip segment z 0.012..0.0255).
name: shadow_right
mjcf: shadow_right.xml           # relative to this file
root_body: rh_palm
# The templates run.templates=auto runs: every built-in type (type-aware, the paper's Table III).
templates: ""
# The CPU demo's object size (run.scale=auto; bounding-box half-diagonal, m). The types were
# designed around 1-10 cm objects; at 0.06 (BODex's smallest DexGraspNet scale) the built-in
# objects are 5-9 cm across, at 0.1 they are 9-15 cm and no power or intermediate type fits
# (their initialisations penetrate them by 10-45 mm).
demo_size: 0.06
# All joints, in qpos order (must match the MJCF exactly): J1 and J2 of each finger are both
# joints; the actuation section below couples them. Same order as BODex / DexGraspBench's
# 22 finger joints.
joints: [rh_FFJ4, rh_FFJ3, rh_FFJ2, rh_FFJ1, rh_MFJ4, rh_MFJ3, rh_MFJ2, rh_MFJ1,
         rh_RFJ4, rh_RFJ3, rh_RFJ2, rh_RFJ1, rh_LFJ5, rh_LFJ4, rh_LFJ3, rh_LFJ2, rh_LFJ1,
         rh_THJ5, rh_THJ4, rh_THJ3, rh_THJ2, rh_THJ1]
# Body groups, base to tip (the scene's finger self-collision pairs take the last links of
# each group). The LF metacarpal goes with its finger, as in tests/data/shadow_menagerie.yaml
# (Dexonomy's body_group lists it with the palm).
groups:
  ff: [rh_ffknuckle, rh_ffproximal, rh_ffmiddle, rh_ffdistal]
  mf: [rh_mfknuckle, rh_mfproximal, rh_mfmiddle, rh_mfdistal]
  rf: [rh_rfknuckle, rh_rfproximal, rh_rfmiddle, rh_rfdistal]
  lf: [rh_lfmetacarpal, rh_lfknuckle, rh_lfproximal, rh_lfmiddle, rh_lfdistal]
  th: [rh_thbase, rh_thproximal, rh_thhub, rh_thmiddle, rh_thdistal]
  palm: [rh_palm]
# Contact candidates: named points (with outward normals) where the hand may touch an object.
# Named like the Allegro's (<finger>_tip_* on the distal link) so templates read alike.
contact_candidates:
  ff_proximal_pad: {body: rh_ffproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  ff_middle_pad:   {body: rh_ffmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  ff_tip_pad:      {body: rh_ffdistal,   point: [0, -0.008, 0.014], normal: [0, -1, 0]}
  ff_tip_front:    {body: rh_ffdistal,   point: [0, -0.008, 0.022], normal: [0, -1, 0]}
  ff_tip_end:      {body: rh_ffdistal,   point: [0, -0.005657, 0.029657], normal: [0, -0.707107, 0.707107]}
  mf_proximal_pad: {body: rh_mfproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  mf_middle_pad:   {body: rh_mfmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  mf_tip_pad:      {body: rh_mfdistal,   point: [0, -0.008, 0.014], normal: [0, -1, 0]}
  mf_tip_front:    {body: rh_mfdistal,   point: [0, -0.008, 0.022], normal: [0, -1, 0]}
  mf_tip_end:      {body: rh_mfdistal,   point: [0, -0.005657, 0.029657], normal: [0, -0.707107, 0.707107]}
  rf_proximal_pad: {body: rh_rfproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  rf_middle_pad:   {body: rh_rfmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  rf_tip_pad:      {body: rh_rfdistal,   point: [0, -0.008, 0.014], normal: [0, -1, 0]}
  rf_tip_front:    {body: rh_rfdistal,   point: [0, -0.008, 0.022], normal: [0, -1, 0]}
  rf_tip_end:      {body: rh_rfdistal,   point: [0, -0.005657, 0.029657], normal: [0, -0.707107, 0.707107]}
  lf_metacarpal_pad: {body: rh_lfmetacarpal, point: [0.002, -0.0115, 0.032], normal: [0, -1, 0]}
  lf_proximal_pad: {body: rh_lfproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  lf_middle_pad:   {body: rh_lfmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  lf_tip_pad:      {body: rh_lfdistal,   point: [0, -0.008, 0.014], normal: [0, -1, 0]}
  lf_tip_front:    {body: rh_lfdistal,   point: [0, -0.008, 0.022], normal: [0, -1, 0]}
  lf_tip_end:      {body: rh_lfdistal,   point: [0, -0.005657, 0.029657], normal: [0, -0.707107, 0.707107]}
  th_proximal_pad: {body: rh_thproximal, point: [-0.0105, 0, 0.02], normal: [-1, 0, 0]}
  th_middle_pad:   {body: rh_thmiddle,   point: [-0.0095, 0, 0.0165], normal: [-1, 0, 0]}
  th_tip_pad:      {body: rh_thdistal,   point: [0, -0.0095, 0.014], normal: [0, -1, 0]}
  th_tip_front:    {body: rh_thdistal,   point: [0, -0.0095, 0.0235], normal: [0, -1, 0]}
  th_tip_end:      {body: rh_thdistal,   point: [0, -0.006718, 0.032218], normal: [0, -0.707107, 0.707107]}
  # "left" = the index side (+x), as the Allegro's palm_*_left is its index side.
  palm_upper_left:  {body: rh_palm, point: [0.03, -0.012, 0.072], normal: [0, -1, 0]}
  palm_upper_mid:   {body: rh_palm, point: [0.0, -0.012, 0.072], normal: [0, -1, 0]}
  palm_upper_right: {body: rh_palm, point: [-0.015, -0.012, 0.072], normal: [0, -1, 0]}
  palm_lower_left:  {body: rh_palm, point: [0.012, -0.012, 0.03], normal: [0, -1, 0]}
  palm_lower_mid:   {body: rh_palm, point: [0.0, -0.012, 0.03], normal: [0, -1, 0]}
  palm_lower_right: {body: rh_palm, point: [-0.015, -0.012, 0.03], normal: [0, -1, 0]}
# The evaluation scene drives the hand as DexGraspBench's Shadow hand file does (the values
# of tests/data/shadow_menagerie.yaml, which make our verdicts agree with DexGraspBench's on
# the BODex Shadow grasps): J2 + J1 of each finger on one tendon actuator, as in the Menagerie
# model and the real hand; |force| <= 3; no ctrlrange. The optimisation scene still gives each
# joint its own actuator.
actuation:
  couplings: [[rh_FFJ2, rh_FFJ1], [rh_MFJ2, rh_MFJ1], [rh_RFJ2, rh_RFJ1], [rh_LFJ2, rh_LFJ1]]
  forcerange: 3.0
  ctrl_limited: false
