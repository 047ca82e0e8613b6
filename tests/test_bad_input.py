"""Every bad value gets a named error before any work: one row per config key with one bad value,
an unknown key in every section, the constraints between keys, and the output folder.

Each row runs the real CLI (``python -m mjx_graspadmm.run`` as ``run.main``) and must end with
exit status 2, the offending name in the message, no traceback, and no output folder written.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os

import pytest

from mjx_graspadmm.config import RULES, Config
from tests.test_pipeline import TINY, identity_refine

# One bad value per key: below its range, a wrong type, a non-finite number, a value outside
# its allowed list. Keys that accept any string are listed in FREE_TEXT instead.
BAD_VALUE = dict(line.split(None, 1) for line in """
objects.sizes                      [0.1, 0.1]
objects.num_pieces                 0
objects.gpu_max_hull_vertices      3
objects.cpu_max_hull_vertices      2
objects.max_faces                  0
objects.grid_resolution            0
objects.max_faces_per_cell         -1
objects.grid_margin                -0.1
objects.coacd_threshold            0
objects.surface                    voxels
objects.surface_tolerance          -1
quality.num_edges                  6
quality.loop_mu                    -0.1
quality.loop_mu_t                  inf
quality.loop_lb                    -0.01
quality.loop_iterations            0
quality.loop_warmup_iterations     -1
quality.filter_mu                  -0.6
quality.filter_mu_t                -1
quality.filter_lb                  nan
quality.filter_iterations          0
quality.filter_warmup_iterations   -5
quality.filter_threshold           -1
scene.opt_timestep                 0
scene.opt_weld_torquescale         0
scene.opt_weld_solimp              [0.01, 1.5, 1.0, 0.5, 2.0]
scene.opt_kp                       -5
scene.joint_margin                 -0.1
scene.opt_solver_iterations        0
scene.opt_ls_iterations            0
scene.hand_solref                  [0, 1]
scene.hand_solimp                  [0.9, 0.99, 0.001, 0.5, 0.5]
scene.eval_timestep                inf
scene.eval_kp                      0
scene.eval_noslip_iterations       -2
scene.eval_impratio                0
scene.eval_weld_solimp             [0.9, 0.95, -1, 0.5, 2]
scene.eval_hand_solref             [0, 1]
scene.eval_hand_solimp             [0.5, 0.99, 0.0001, 0.5, 0.5]
scene.object_mass                  0
scene.friction                     -0.6
scene.torsional_friction           -0.02
scene.mjx_max_geom_pairs           -1
scene.mjx_max_contact_points       0
scene.mjx_sphere_pairs             -1
scene.mjx_box_pairs                -2
scene.mjx_impl                     cuda
scene.mjx_object_inflation         -1e-3
scene.mjx_capsule_spheres          -0.005
scene.mjx_self_collision_links     -1
init.surface_points                0
init.rotations                     0
init.hypotheses                    -8
init.align_steps                   -1
init.align_lr                      0
init.attempts                      0
init.max_alignment_distance        -0.005
init.max_normal_misalignment       -1
init.max_penetration               inf
init.penetration_check             surface
init.qp_threshold                  -1
init.qp_mu                         -0.2
init.qp_mu_t                       -0.001
init.qp_iterations                 0
init.selection                     balanced
init.selection_pool                -1
init.fill                          worst
admm.mode                          magic
admm.iterations                    0
admm.rho                           -1
admm.step_size                     inf
admm.objective                     e3
admm.substeps                      0
admm.spring_k                      0
admm.spring_update                 sometimes
admm.annealing                     3
admm.lambda_reset                  0
admm.palm_lambda_reset             -0.1
admm.contact_distance              -1e-3
templates.bootstrap                maybe
templates.mode                     evolved
templates.max_generations          -1
templates.buffer                   0
admm.baseline_normal_k             -500
admm.baseline_tangential_k         -1
admm.baseline_iterations           0
admm.baseline_tolerance            -1e-4
admm.batch_size                    0
admm.gpu_max_penetration           -1
admm.gpu_max_sphere_penetration    nan
admm.gpu_max_metric                -1e-3
validate.contact_tolerance         -2e-3
validate.disturbance_force         -1
validate.disturbance_duration      0
validate.max_translation           0
validate.max_rotation_deg          -5
validate.squeeze_gain              -10
validate.pregrasp_margin           0
validate.pregrasp_steps            0
validate.pregrasp_waypoints        0
validate.workers                   -1
validate.penetration_tolerance     -1e-4
validate.joint_limit_tolerance     inf
validate.pregrasp_substeps         0
validate.approach_steps            0
validate.approach_waypoints        0
validate.approach                  curved
validate.check_every               0
validate.early_stop_speed          -1
validate.rest_confirm_steps        0
validate.qp_solver                 cvxopt
validate.borderline_band           0.5
validate.squeeze_forces            cvxpy
validate.max_qp_contacts           0
validate.external_max_penetration  -1
validate.settle_steps              -1
validate.settle_press              nan
run.objects                        ''
run.hand                           ''
run.output                         ''
run.seed                           -1
run.devices                        -1
run.log_level                      LOUD
run.scale                          huge
run.overlap                        sometimes
run.progress                       2
run.render                         -1
run.render_backend                 opengl
run.num_processes                  1.5
run.process_id                     one
""".strip().splitlines())
# validate.hand_mjcf is a path: a missing or wrong model is refused when the run starts
# (tests/test_hands.py), not by the config rules.
FREE_TEXT = {"objects.cache_dir", "run.templates", "run.coordinator", "validate.hand_mjcf"}

# Bad combinations of valid values (the cases): (overrides, names in the message).
RELATIONS = [
    (["quality.loop_warmup_iterations=100"], "quality.loop_warmup_iterations"),
    (["quality.filter_warmup_iterations=2000"], "quality.filter_warmup_iterations"),
    (["init.attempts=1000", "init.hypotheses=128"], "init.attempts"),
    (["validate.pregrasp_waypoints=30"], "validate.pregrasp_waypoints"),
]

# Malformed overrides and types.
MALFORMED = [
    (["admm.rho"], "admm.rho"), (["admm"], "admm"), (["admm.rho.x=1"], "admm.rho.x"),
    (["admm.rho=[1"], "admm.rho"), (["admm.iterations=1.5"], "admm.iterations"),
    (["objects.sizes=0.1"], "objects.sizes"), (["scene.hand_solref=[1,2,3]"], "scene.hand_solref"),
    (["admmm.rho=1"], "admmm"),
]

SECTIONS = [f.name for f in dataclasses.fields(Config)]


def _rows():
    rows = [pytest.param([f"{k}={v}"], k, id=k) for k, v in BAD_VALUE.items()]
    rows += [pytest.param([f"{s}.no_such_key=1"], f"{s}.no_such_key", id=f"{s}.unknown")
             for s in SECTIONS]
    rows += [pytest.param(o, n, id="+".join(o)) for o, n in RELATIONS + MALFORMED]
    if importlib.util.find_spec("warp") is None:
        rows.append(pytest.param(["scene.mjx_impl=warp"], "warp-lang", id="warp-missing"))
    return rows


ROWS = _rows()


def test_every_key_has_a_rule_and_a_bad_value_row():
    keys = {f"{s}.{f.name}" for s in SECTIONS
            for f in dataclasses.fields(getattr(Config(), s))}
    assert set(RULES) == keys
    assert set(BAD_VALUE) | FREE_TEXT == keys and not set(BAD_VALUE) & FREE_TEXT
    assert len(ROWS) >= 80 + 2  # + the output-folder rows below


def _cli(args, capsys):
    from mjx_graspadmm.run import main
    rc = main(args, refine_fn=identity_refine)
    return rc, capsys.readouterr()


@pytest.mark.parametrize("overrides, names", ROWS)
def test_bad_value_is_named_before_any_work(overrides, names, tmp_path, capsys):
    out = tmp_path / "out"
    rc, cap = _cli(TINY + [f"run.output={out}"] + overrides, capsys)
    assert rc == 2, (rc, cap.err[-2000:])
    assert names in cap.err, cap.err
    assert "Traceback" not in cap.err + cap.out
    assert not out.exists()


def test_output_that_is_a_file_or_below_a_file_is_named(tmp_path, capsys):
    f = tmp_path / "a_file"
    f.write_text("not a folder")
    for out, says in ((f, "is a file"), (f / "run", "lies below the file")):
        rc, cap = _cli(TINY + [f"run.output={out}"], capsys)
        assert rc == 2 and str(out) in cap.err and says in cap.err, cap.err
        assert "Traceback" not in cap.err
    assert f.read_text() == "not a folder"


def test_unwritable_output_is_named(tmp_path, capsys):
    ro = tmp_path / "read_only"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # root ignores the mode bits
            target = "/proc/mjx_graspadmm_run"  # ... but not a read-only file system
        else:
            target = str(ro / "run")
        rc, cap = _cli(TINY + [f"run.output={target}"], capsys)
        assert rc == 2 and target in cap.err and "cannot write" in cap.err, cap.err
        assert "Traceback" not in cap.err
    finally:
        ro.chmod(0o700)
