# Hand spec for the MuJoCo Menagerie Shadow hand (right_hand.xml) after
# mjx_graspadmm.grasp_io.menagerie_shadow_mjcf: wrist joints removed, root rh_palm (the frame of
# BODex / DexGraspBench root poses). The MJCF is given at load time:
#   load_hand(spec="tests/data/shadow_menagerie.yaml", mjcf=<rerooted xml>)
# Contact candidates are rough palmar points on the collision primitives (the palm faces -y,
# fingers flex about their local x axis); validation of external grasps does not use them.
name: shadow_menagerie
root_body: rh_palm
joints: [rh_FFJ4, rh_FFJ3, rh_FFJ2, rh_FFJ1, rh_MFJ4, rh_MFJ3, rh_MFJ2, rh_MFJ1,
         rh_RFJ4, rh_RFJ3, rh_RFJ2, rh_RFJ1, rh_LFJ5, rh_LFJ4, rh_LFJ3, rh_LFJ2, rh_LFJ1,
         rh_THJ5, rh_THJ4, rh_THJ3, rh_THJ2, rh_THJ1]
groups:
  ff: [rh_ffknuckle, rh_ffproximal, rh_ffmiddle, rh_ffdistal]
  mf: [rh_mfknuckle, rh_mfproximal, rh_mfmiddle, rh_mfdistal]
  rf: [rh_rfknuckle, rh_rfproximal, rh_rfmiddle, rh_rfdistal]
  lf: [rh_lfmetacarpal, rh_lfknuckle, rh_lfproximal, rh_lfmiddle, rh_lfdistal]
  th: [rh_thbase, rh_thproximal, rh_thhub, rh_thmiddle, rh_thdistal]
  palm: [rh_palm]
contact_candidates:
  ff_proximal_pad: {body: rh_ffproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  ff_middle_pad:   {body: rh_ffmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  mf_proximal_pad: {body: rh_mfproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  mf_middle_pad:   {body: rh_mfmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  rf_proximal_pad: {body: rh_rfproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  rf_middle_pad:   {body: rh_rfmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  lf_proximal_pad: {body: rh_lfproximal, point: [0, -0.009, 0.025], normal: [0, -1, 0]}
  lf_middle_pad:   {body: rh_lfmiddle,   point: [0, -0.009, 0.0125], normal: [0, -1, 0]}
  th_middle_pad:   {body: rh_thmiddle,   point: [0.009, 0, 0.012], normal: [1, 0, 0]}
  palm_center:     {body: rh_palm,       point: [-0.002, -0.012, 0.038], normal: [0, -1, 0]}
# Driven as DexGraspBench's Shadow hand file drives it (assets/hand/shadow/right_hand.xml @
# 1e7a5a6f): J2 + J1 of each finger on one tendon actuator, as in the Menagerie model and the
# real hand; every actuator kp 5 (SceneConfig.eval_kp), |force| <= 3, no ctrlrange.
actuation:
  couplings: [[rh_FFJ2, rh_FFJ1], [rh_MFJ2, rh_MFJ1], [rh_RFJ2, rh_RFJ1], [rh_LFJ2, rh_LFJ1]]
  forcerange: 3.0
  ctrl_limited: false
