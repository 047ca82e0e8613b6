# The paper's settings (GraspADMM, Allegro, type-unaware). Every key is documented in README.md
# ("Configuration reference"); the constants come from the paper, Dexonomy and DexGraspBench. tests/test_config.py checks
# that this file equals the built-in defaults.
objects:
  sizes: [0.05, 0.08, 0.11, 0.14, 0.17, 0.2]
  num_pieces: 16
  gpu_max_hull_vertices: 64
  cpu_max_hull_vertices: 64
  max_faces: 2048
  grid_resolution: 24
  max_faces_per_cell: 256
  grid_margin: 0.3
  coacd_threshold: 0.05
  cache_dir: ''
  surface: auto
  surface_tolerance: 0.01

quality: {num_edges: 4, loop_mu: 0.1, loop_mu_t: 0.0, loop_lb: 0.01, loop_iterations: 50, loop_warmup_iterations: 0,
  filter_mu: 0.6, filter_mu_t: 0.0, filter_lb: 0.0, filter_iterations: 1500, filter_warmup_iterations: 500,
  filter_threshold: 0.001}

scene:
  opt_timestep: 0.002
  opt_weld_torquescale: 10.0
  opt_weld_solimp: [0.01, 0.095, 1.0, 0.5, 2.0]
  opt_kp: 5.0
  joint_margin: 0.1
  opt_solver_iterations: 10
  opt_ls_iterations: 8
  hand_solref: [0.005, 1.0]
  hand_solimp: [0.9, 0.99, 0.001, 0.5, 2.0]
  eval_timestep: 0.004
  eval_kp: 5.0
  eval_noslip_iterations: 2
  eval_impratio: 10.0
  eval_weld_solimp: [0.9, 0.95, 0.001, 0.5, 2.0]
  object_mass: 0.1
  friction: 0.6
  torsional_friction: 0.02
  mjx_max_geom_pairs: 0
  mjx_max_contact_points: 32
  mjx_sphere_pairs: 96
  mjx_box_pairs: 32
  mjx_impl: jax
  mjx_object_inflation: 0.001
  mjx_capsule_spheres: 0.005
  mjx_self_collision_links: 3

init: {surface_points: 1024, rotations: 8, hypotheses: 8192, align_steps: 100, align_lr: 0.01, attempts: 100,
  max_alignment_distance: 0.005, max_normal_misalignment: 0.5, penetration_check: skeleton, max_penetration: 0.005, qp_threshold: 1.0, qp_mu: 0.6, qp_mu_t: 0.0,
  qp_iterations: 100, selection: auto, selection_pool: 4.0, fill: random}

admm: {mode: admm, iterations: 50, rho: 1000.0, step_size: 0.0002, objective: e2, substeps: 10, spring_k: 500.0, spring_update: substep,
  annealing: true, lambda_reset: 0.02, palm_lambda_reset: .inf, contact_distance: 0.0, baseline_normal_k: 500.0, baseline_tangential_k: 100.0,
  baseline_iterations: 20, baseline_tolerance: 0.0001, batch_size: 1024, gpu_max_penetration: 0.0003,
  gpu_max_sphere_penetration: 0.003, gpu_max_metric: .inf}

templates: {bootstrap: true, mode: hybrid, max_generations: 2, buffer: 1024}

validate: {contact_tolerance: 0.002, disturbance_force: 1.0, disturbance_duration: 2.0, max_translation: 0.05,
  max_rotation_deg: 15.0, squeeze_gain: 10.0, pregrasp_margin: 0.045, pregrasp_steps: 20, pregrasp_waypoints: 10,
  workers: 0, penetration_tolerance: 0.0001, joint_limit_tolerance: 0.001, pregrasp_substeps: 10, approach_steps: 10,
  approach_waypoints: 10, approach: straight, check_every: 50, early_stop_speed: 0.01, rest_confirm_steps: 5, qp_solver: clarabel, borderline_band: 3.0, squeeze_forces: clarabel,
  max_qp_contacts: 24, external_max_penetration: 0.01, settle_steps: 20, settle_press: 0.003}

run: {objects: builtin, hand: allegro_right, output: outputs/default, seed: 0, devices: 0, log_level: INFO,
  templates: auto}
