"""The ADMM refiner on MJX (CPU, B = 32): modes, convergence, no NaN, one compile per hand,
and the MJX hand step against CPU MuJoCo. One Refiner (one compile) is shared by all tests; the
sharded test compiles only the sharded program, in its subprocess."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_graspadmm import admm, gpu_filter, init
from mjx_graspadmm.assets.pieces import inflate_hull
from mjx_graspadmm.assets.hands import load_hand
from mjx_graspadmm.assets.procedural import builtin_objects
from mjx_graspadmm.assets.templates import load_templates, stack_templates
from mjx_graspadmm.config import load_config
from mjx_graspadmm.scene import build_optimisation_scene
from mjx_graspadmm.validate import Grasps, Validator

# B = 64 hangs in XLA:CPU (jax 0.10.2: every thread blocked after compile); 32 runs.
B = 32
OVERRIDES = ["admm.iterations=12", "admm.baseline_iterations=12", "init.hypotheses=512",
             f"init.attempts={B}", "init.align_steps=60"]
CFG = load_config(None, OVERRIDES)


@pytest.fixture(scope="module")
def setup():
    # The all-capsule Allegro: the broadphase and sharding checks below are exact on it. On the
    # real hand's box links one broadphase step differs from mjx.step's by up to 2.3 mrad on
    # one refined mug candidate at any box budget (16 or 32), cause not yet found.
    hand = load_hand("allegro_right_capsules")
    templates = stack_templates(load_templates(hand, names=["fingertip"]), hand)
    frames = init.template_frames(hand, templates)
    objs = {o.name: o for o in builtin_objects(CFG.objects)}
    refiner = admm.Refiner(hand, CFG)
    return hand, templates, frames, objs, refiner


def _candidates(setup, name, size=0.1, seed=0):
    hand, templates, frames, objs, _ = setup
    obj = objs[name].scaled(size)
    sp, sn = init.sample_surface(obj.vertices, obj.faces, 128, seed)
    c = init.initialise(obj.tensors.to_jax(), frames, sp, sn,
                        jnp.asarray(obj.center_of_mass, jnp.float32), jax.random.PRNGKey(seed),
                        CFG.init, CFG.quality)
    c = init.with_hand_points(c, templates)
    return obj, c, templates.required[np.asarray(c.template)]


@pytest.fixture(scope="module")
def runs(setup):
    """The same initial candidates refined in four modes (one compiled program)."""
    refiner = setup[4]
    obj, c, req = _candidates(setup, "builtin_mug")
    base = admm.AdmmParams.from_config(CFG)
    modes = {
        "admm": base,
        "rho_inf": dataclasses.replace(base, rho=jnp.float32(np.inf)),
        "rho_0": dataclasses.replace(base, rho=jnp.float32(0.0)),
        "fixed_contact": dataclasses.replace(base, baseline=jnp.bool_(True)),
    }
    return obj, c, {k: refiner.refine(obj, c, req, p) for k, p in modes.items()}


def test_admm_lowers_metric_and_residual(runs):
    _, c, res = runs
    a, inf = res["admm"], res["rho_inf"]
    # Measured on this set (mug, 32 candidates, 12 iterations, Dexonomy's loose weld): the
    # mean loop metric e ends at 0.260 for rho = 1e3 against 0.286 for frozen targets
    # (rho = inf), medians 0.174 vs 0.193. (It rises from 0.212 after the first object step:
    # the penalty pulls the targets to where the hand can reach while the residual falls.)
    assert a.metric_trace[-1].mean() < inf.metric_trace[-1].mean()
    assert np.median(a.metric_trace[-1]) < np.median(inf.metric_trace[-1])
    # The hand follows its targets: the median residual |p_h - p_o'| falls by more than half
    # within 12 iterations and ends below 3 mm (measured with the 1 mm-inflated 64-vertex
    # hulls: median 15.3 -> 1.6 mm).
    r0, r1 = np.median(a.residual_trace[0]), np.median(a.residual_trace[-1])
    assert r1 < 0.5 * r0, (r0, r1)
    assert r1 < 3e-3, r1


def test_gpu_filter_leaves_the_metric_to_the_validation(runs):
    """By default (``admm.gpu_max_metric`` = inf) no candidate is rejected for its metric at
    the hand points' projections, which still comes back finite for every candidate; some of
    these refined mug candidates lie above the validation's 1e-3, so the check would bite."""
    _, _, res = runs
    for mode in ("admm", "fixed_contact"):
        r = res[mode]
        assert not np.any(r.gpu_cause & gpu_filter.GPU_METRIC), mode
        assert np.all(np.isfinite(r.metric)), mode
    assert np.sum(res["admm"].metric > CFG.quality.filter_threshold) >= 1


def test_mode_extremes(runs):
    _, c, res = runs
    inf, zero = res["rho_inf"], res["rho_0"]
    # rho = inf: object targets exactly unchanged. They start at the closest surface points of
    # the initial targets (inside the compiled program; an eager recomputation differs by
    # float32 rounding), which the fixed-contact baseline never moves either.
    start = np.asarray(init.geometry.closest_point(runs[0].tensors.to_jax(),
                                                   jnp.asarray(c.object_points)).point)
    assert np.array_equal(inf.object_points, res["fixed_contact"].object_points)
    np.testing.assert_allclose(inf.object_points, start, atol=1e-6)
    assert np.abs(res["admm"].object_points - start).max() > 1e-4  # while ADMM moves them
    # rho = 0: the hand stays where it started.
    np.testing.assert_allclose(zero.joints, np.asarray(c.joints), atol=1e-6)
    np.testing.assert_allclose(zero.root_pos, np.asarray(c.root_pos), atol=1e-6)
    # fixed-contact baseline: hand points never slide on their links.
    np.testing.assert_array_equal(res["fixed_contact"].hand_points, np.asarray(c.hand_points))


def test_per_candidate_modes_match_separate_runs(setup, runs):
    """Two modes in one batch (half ADMM, half rho = inf; the quality benchmark refines all
    its methods this way) give the separate runs' poses within 1e-4 (float32 reassociation)."""
    obj, c, res = runs
    refiner = setup[4]
    n = len(c.root_pos)
    base = admm.AdmmParams.from_config(CFG)
    mixed = admm.AdmmParams.stack([base, dataclasses.replace(base, rho=jnp.float32(np.inf))],
                                  [n // 2, n - n // 2])
    req = setup[1].required[np.asarray(c.template)]
    out = refiner.refine(obj, c, req, mixed)
    h = n // 2
    np.testing.assert_allclose(out.joints[:h], res["admm"].joints[:h], atol=1e-4)
    np.testing.assert_allclose(out.joints[h:], res["rho_inf"].joints[h:], atol=1e-4)
    np.testing.assert_allclose(out.object_points[h:], res["rho_inf"].object_points[h:],
                               atol=1e-6)


def test_no_nan_with_bad_candidates(setup, runs):
    obj, c, res = runs
    refiner = setup[4]
    rng = np.random.default_rng(0)
    bad = dataclasses.replace(
        c,
        root_pos=np.asarray(c.root_pos).copy(),
        joints=np.asarray(c.joints).copy())
    bad.root_pos[:4] = 0.0                                   # hand root inside the object
    bad.root_pos[4:8] += rng.normal(0, 0.5, (4, 3))          # far away
    bad.joints[8:12] = rng.uniform(-3, 3, (4, 16))           # beyond joint limits
    out = refiner.refine(obj, bad, np.asarray(res["admm"].gpu_pass)[:, None]
                         .repeat(len(setup[0].groups), 1) & False)
    for f in ("root_pos", "root_quat", "joints", "object_points", "metric"):
        assert np.all(np.isfinite(getattr(out, f))), f
    assert np.all(np.isfinite(out.residual_trace)) and np.all(np.isfinite(out.metric_trace))
    # The hand root at the mug's centre: measured, two of these hands end in its wall (23 and
    # 28 mm deep) and the GPU filter rejects them for penetration; two end in the cavity
    # touching nothing (no penetration), which the GPU filter passes (it checks no metric) and
    # the CPU validation rejects (self-penetration, QP).
    pen_bits = gpu_filter.GPU_MJX_PENETRATION | gpu_filter.GPU_SPHERE_PENETRATION
    deep = out.penetration[:4] > 0.01
    assert deep.sum() >= 1 and np.all(out.gpu_cause[:4][deep] & pen_bits)
    kept = np.nonzero(out.gpu_pass[:4])[0]
    if len(kept):
        q = out.root_quat[kept] / np.linalg.norm(out.root_quat[kept], axis=1, keepdims=True)
        val = Validator(setup[0], obj.pieces, obj.center_of_mass, CFG)
        verdicts = val.validate(Grasps(out.root_pos[kept], q, out.joints[kept]),
                                required_groups=[[]] * len(kept), workers=1)
        assert not any(v.passed for v in verdicts), [v.stage for v in verdicts]


def test_one_compile_serves_every_object(setup, runs):
    refiner = setup[4]
    before = refiner._program._cache_size()
    obj, c, req = _candidates(setup, "builtin_box", size=0.08, seed=1)
    refiner.refine(obj, c, req)
    obj, c, req = _candidates(setup, "builtin_torus", size=0.14, seed=2)
    refiner.refine(obj, c, req)
    assert refiner._program._cache_size() == before == 1


def test_mjx_hand_step_matches_cpu_mujoco(setup):
    """Same start (hand clear of the object), controls and applied forces: joints after S
    substeps of the refinement's step (``mjx_collision.step`` at the default pair budget)
    agree within 1e-3 rad with CPU MuJoCo's."""
    from mjx_graspadmm import mjx_collision

    hand, _, _, objs, refiner = setup
    budget = mjx_collision.PairBudget.from_config(CFG.scene)
    obj = objs["builtin_box"].scaled(0.1)
    mx = refiner.model_for(obj)
    scene = build_optimisation_scene(
        hand, [p for p, k in zip(obj.gpu_pieces, obj.gpu_piece_mask) if k], CFG.scene)
    m = scene.model
    rng = np.random.default_rng(3)
    n = 4
    qpos = np.stack([scene.qpos_for(np.array([0.25, 0, 0]), np.array([1.0, 0, 0, 0]),
                                    rng.uniform(0.1, 0.8, 16)) for _ in range(n)])
    ctrl = qpos[:, scene.joint_qpos_adr] + rng.normal(0, 0.2, (n, 16))
    qfrc = np.zeros((n, m.nv))
    qfrc[:, 6:] = rng.normal(0, 0.05, (n, 16))

    @jax.jit
    def mjx_run(qpos, ctrl, qfrc):
        def one(q, u, f):
            d = mjx.make_data(mx).replace(qpos=q, ctrl=u, qfrc_applied=f)
            d = d.replace(mocap_pos=d.mocap_pos.at[0].set(q[:3]),
                          mocap_quat=d.mocap_quat.at[0].set(q[3:7]))
            d, _ = jax.lax.scan(lambda d, _: (mjx_collision.step(mx, d, budget), None), d, None,
                                length=CFG.admm.substeps)
            return d.qpos
        return jax.vmap(one)(qpos, ctrl, qfrc)

    got = np.asarray(mjx_run(jnp.asarray(qpos, jnp.float32), jnp.asarray(ctrl, jnp.float32),
                             jnp.asarray(qfrc, jnp.float32)))
    d = mujoco.MjData(m)
    worst = 0.0
    for i in range(n):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos[i]
        d.ctrl[:] = ctrl[i]
        d.qfrc_applied[:] = qfrc[i]
        d.mocap_pos[0], d.mocap_quat[0] = qpos[i, :3], qpos[i, 3:7]
        mujoco.mj_step(m, d, CFG.admm.substeps)
        worst = max(worst, np.abs(d.qpos[scene.joint_qpos_adr] -
                                  got[i, scene.joint_qpos_adr]).max())
    assert worst < 1e-3, worst


def test_gpu_contact_check_is_a_superset_of_the_cpu_one_on_fat_pieces(setup):
    """Real objects often ship convex pieces standing millimetres out of their surface mesh
    (measured: YCB cracker box 1.8 mm median, 025_mug 3.4 mm, at size 0.1). The GPU filter
    judges finger contact on the pieces, as the CPU validation does, so it never rejects a
    candidate whose required fingers the CPU finds within 2 mm. Built-in box with its piece
    inflated by 2.5 mm: 0 such false rejections (wave 1, judging the hand points on the mesh,
    rejected most of the candidates the CPU accepted on the YCB box), on a set where at least
    a quarter of the candidates do touch with every required finger."""
    from mjx_graspadmm.validate import Validator

    hand, templates, _, objs, refiner = setup
    obj, c, req = _candidates(setup, "builtin_box", size=0.1, seed=4)
    fat = [inflate_hull(p, 2.5e-3) for p in obj.pieces]
    fat_gpu = [inflate_hull(p, 2.5e-3) if k else p
               for p, k in zip(obj.gpu_pieces, obj.gpu_piece_mask)]
    obj = dataclasses.replace(obj, pieces=tuple(fat), gpu_pieces=fat_gpu)
    out = refiner.refine(obj, c, req)
    val = Validator(hand, obj.pieces, obj.center_of_mass, CFG)
    names = {i: n for n, i in val.eval.hand_body_ids.items()}
    groups = list(templates.group_names)
    cpu_touch = []
    for i in range(len(out.root_pos)):
        pr = val.probe(out.root_pos[i], out.root_quat[i] / np.linalg.norm(out.root_quat[i]),
                       out.joints[i])
        touched = {hand.group_of_body(names[int(b)]) for b in pr.bodies}
        cpu_touch.append(all(groups[g] in touched for g in np.nonzero(req[i])[0]))
    cpu_touch = np.array(cpu_touch)
    gpu_far = (out.gpu_cause & gpu_filter.GPU_GROUP_DISTANCE) > 0
    assert not np.any(cpu_touch & gpu_far), np.nonzero(cpu_touch & gpu_far)
    assert cpu_touch.sum() >= len(cpu_touch) // 4, cpu_touch.sum()


def test_gpu_survivors_on_the_box_do_not_penetrate_the_cpu_pieces(setup):
    """MJX's colliders clip against the best face only, so the pieces' coplanar triangles are
    merged into polygons (``mjx_pieces``). Built-in box at 0.1 m, 32 candidates, 12
    iterations, measured: 20 candidates pass the GPU filter and none of them penetrates the
    CPU validation's pieces (max signed distance -0.7 mm); with triangle faces 12 passed, 3 of
    them 2-2.7 mm deep, and 18 of the 32 ended more than 1 mm deep."""
    from mjx_graspadmm.validate import Validator

    hand, _, _, _, refiner = setup
    obj, c, req = _candidates(setup, "builtin_box")
    out = refiner.refine(obj, c, req)
    val = Validator(hand, obj.pieces, obj.center_of_mass, CFG)
    depth = []
    for i in range(len(out.root_pos)):
        pr = val.probe(out.root_pos[i], out.root_quat[i] / np.linalg.norm(out.root_quat[i]),
                       out.joints[i])
        depth.append(max(0.0, -pr.ho_min) if np.isfinite(pr.ho_min) else 0.0)
    depth = np.array(depth)
    assert out.gpu_pass.sum() >= 16, out.gpu_pass.sum()
    assert depth[out.gpu_pass].max() <= CFG.validate.penetration_tolerance, depth[out.gpu_pass]
    assert np.sum(depth > 1e-3) <= 2, np.sort(depth)[-5:]


def test_refinement_matches_the_recorded_digest(runs):
    """Every RefineResult array of the four modes on the built-in mug is bit-identical to the
    digest recorded before the issue-17 redesign (tests/golden.py; exact in the recorded
    environment)."""
    from tests import golden

    _, _, res = runs
    golden.check("admm_mug_four_modes", {
        f"{mode}.{f.name}": getattr(r, f.name)
        for mode, r in res.items() for f in dataclasses.fields(r)})


def test_broadphase_step_is_mjx_step_on_refined_grasps(setup, runs):
    """On the refined mug grasps (hands pressing the object), one step through the exact
    broadphase at the default pair budget (mjx_collision) equals ``mjx.step``: joints within
    1e-6 rad, the same active contacts (depths within 1e-7 m), and no pair that reaches its
    piece's box left out; a budget of 1 sphere pair leaves pairs out (the count can fail)."""
    from mjx_graspadmm import mjx_collision

    refiner = setup[4]
    obj, _, res = runs
    mx = refiner.model_for(obj)
    st = refiner.static
    r = res["admm"]
    budget = mjx_collision.PairBudget.from_config(CFG.scene)

    def one(rp, rq, j):
        d = mjx.make_data(mx)
        q = d.qpos.at[st.root_qpos_adr:st.root_qpos_adr + 3].set(rp)
        q = q.at[st.root_qpos_adr + 3:st.root_qpos_adr + 7].set(rq)
        d = d.replace(qpos=q.at[jnp.asarray(st.joint_qpos_adr)].set(j))
        ours, theirs = mjx_collision.step(mx, d, budget), mjx.step(mx, d)
        depth = lambda x: jnp.sort(jnp.minimum(x._impl.contact.dist, 0.0))  # noqa: E731
        return (jnp.max(jnp.abs(ours.qpos - theirs.qpos)),
                jnp.max(jnp.abs(depth(ours) - depth(theirs))), jnp.sum(depth(theirs) < 0),
                mjx_collision.overflow(mx, theirs, budget),   # at the step's start poses
                mjx_collision.overflow(mx, theirs, mjx_collision.PairBudget(1, 1)))

    dq, ddepth, active, left_out, left_out_of_one = jax.jit(jax.vmap(one))(
        *(jnp.asarray(x, jnp.float32) for x in (r.root_pos, r.root_quat, r.joints)))
    assert np.sum(active) > len(active), "the refined hands should press the mug"
    assert float(np.max(dq)) <= 1e-6 and float(np.max(ddepth)) <= 1e-7, (np.max(dq),
                                                                          np.max(ddepth))
    assert all(int(np.max(v)) == 0 for v in left_out.values()), left_out
    assert int(np.max(left_out_of_one["mjGEOM_SPHERE"])) > 0


SHARDED_SCRIPT = """
import json, sys
sys.path.insert(0, {repo!r})
import jax, jax.numpy as jnp, numpy as np
from jax.sharding import NamedSharding, PartitionSpec
assert jax.device_count() == 2, jax.devices()
from mjx_graspadmm import admm, init
from mjx_graspadmm.assets.hands import load_hand
from mjx_graspadmm.assets.procedural import builtin_object
from mjx_graspadmm.config import load_config
from mjx_graspadmm.run_config import make_mesh
z = np.load({inputs!r})
cfg = load_config(None, {overrides!r})
c = init.Candidates(**{{k[2:]: z[k] for k in z.files if k.startswith("c_")}})
obj = builtin_object("mug", cfg.objects).scaled(0.1)
sh = NamedSharding(make_mesh(2), PartitionSpec("candidates"))
two = admm.Refiner(load_hand("allegro_right_capsules"), cfg).refine(obj, jax.device_put(c, sh),
                                                            z["required"])
print("RESULT" + json.dumps({{k: np.asarray(getattr(two, k)).tolist() for k in {keys!r}}}))
"""


def test_real_refiner_sharded_over_2_devices_equals_unsharded(setup, runs, tmp_path):
    """The refiner with the candidate axis sharded over 2 (fake CPU) devices, in a subprocess
    (the model and mesh tensors replicated, the candidates split) against this module's
    unsharded ADMM run of the same candidates; the pipeline's sharded test uses a stand-in
    refiner, this one compiles the real program (once: the reference is the shared fixture)."""
    import json
    import os
    import subprocess
    import sys

    from tests.conftest import REPO_ROOT

    obj, c, res = runs
    keys = ("joints", "root_pos", "object_points", "gpu_pass")
    inputs = tmp_path / "candidates.npz"
    np.savez(inputs, required=setup[1].required[np.asarray(c.template)],
             **{"c_" + f.name: np.asarray(getattr(c, f.name)) for f in dataclasses.fields(c)})
    script = SHARDED_SCRIPT.format(repo=str(REPO_ROOT), inputs=str(inputs),
                                   overrides=OVERRIDES, keys=keys)
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_COMPILATION_CACHE_DIR=str(REPO_ROOT / ".cache" / "jax"))
    r = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                       timeout=1500)
    assert r.returncode == 0, r.stderr[-3000:]
    two = json.loads(r.stdout.split("RESULT", 1)[1])
    one = res["admm"]
    # Partitioning reorders float32 reductions, and 12 iterations of contact dynamics amplify
    # that for some candidates. Observed (32 mug candidates): 16 match to <= 2.6e-6 rad on every
    # joint, the median candidate's worst joint differs by 1.2e-4 rad, the worst by 0.07 rad,
    # and every GPU-filter verdict agrees. A sharding fault (a shard refining another
    # candidate's data, an unreplicated model) would move most candidates, not half. Asserted:
    # >= 12 candidates within 1e-5 rad, median <= 1e-3 rad, >= 30 of 32 verdicts the same.
    dj = np.abs(np.asarray(one.joints) - np.asarray(two["joints"], float)).max(1)
    assert np.sum(dj <= 1e-5) >= 12 and np.median(dj) <= 1e-3, np.sort(dj)
    for k in ("root_pos", "object_points"):
        d = np.abs(np.asarray(getattr(one, k)) - np.asarray(two[k], float))
        assert np.median(d) <= 1e-4, (k, np.median(d))
    same = np.sum(np.asarray(one.gpu_pass) == np.asarray(two["gpu_pass"]))
    assert same >= 30, same


def test_object_step_objective_e_is_e2_step_over_2e(setup):
    """``admm.objective``: with rho = 0 the object step moves each target along -grad of the
    metric term, so on the box's flat faces (re-projection leaves an in-face move as it is) the
    move under "e" is the move under "e2" divided by 2e (grad e = grad e^2 / 2e), within 2 %."""
    from mjx_graspadmm import quality
    obj = setup[3]["builtin_box"].scaled(0.1)
    tensors, center = obj.tensors.to_jax(), jnp.asarray(obj.center_of_mass, jnp.float32)
    hx, hy, hz = (obj.vertices.max(0) - obj.vertices.min(0)) / 2
    p = jnp.asarray([[hx, 0.01, 0.0], [-hx, -0.012, 0.004], [0.008, hy, -0.006],
                     [0.0, -hy, 0.01]], jnp.float32) + center
    n = -jnp.asarray([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], jnp.float32)  # inward
    mask = jnp.ones(4, bool)
    lam, x0 = jnp.zeros((4, 3)), jnp.zeros((4, CFG.quality.num_edges))
    moves = {}
    for objective in ("e", "e2"):
        cfg = load_config(None, OVERRIDES + [f"admm.objective={objective}",
                                             "admm.step_size=5e-3"])
        params = dataclasses.replace(admm.AdmmParams.from_config(cfg), rho=jnp.float32(0.0))
        p_new, _, _ = jax.jit(lambda: admm.object_step(cfg, tensors, center, params, mask, p, p,
                                                       n, lam, x0))()
        moves[objective] = np.asarray(p_new - p)
    q = CFG.quality
    e, _ = quality.metric(p, n, mask, center, q.loop_mu, q.loop_mu_t, q.loop_lb,
                          q.loop_iterations, q.num_edges)
    assert float(e) > 1e-3 and np.abs(moves["e2"]).max() > 5e-6
    np.testing.assert_allclose(moves["e"], moves["e2"] / (2 * float(e)), rtol=0.02,
                               atol=2e-3 * np.abs(moves["e"]).max())


def test_palm_lambda_reset_spares_the_root_contacts(setup):
    """``admm.palm_lambda_reset``: after one dual step from |lam| = 3 cm on every contact, with
    ``lambda_reset`` 2 cm a finger contact restarts at 0 while a palm contact (the root body)
    keeps lam + r under ``palm_lambda_reset = inf`` and restarts at 0 under 2 cm (exact)."""
    refiner = setup[4]
    st, mx = refiner.static, refiner.base
    assert st.root_link == 0
    d = mjx.forward(mx, mjx.make_data(mx))
    body_index = jnp.asarray([st.root_link, 3, 7])          # the palm and two finger links
    mask = jnp.ones(3, bool)
    local = jnp.zeros((3, 3))
    target = jnp.full((3, 3), 0.05)
    lam = jnp.tile(jnp.asarray([[0.03, 0.0, 0.0]]), (3, 1))
    state = admm.AdmmState(data=d, p_o=target, n_o=target, p_h_local=local, lam=lam,
                           x_qp=jnp.zeros((3, CFG.quality.num_edges)),
                           frozen=jnp.zeros((), bool), last_dist=jnp.full((), jnp.inf))
    out = {}
    for palm in ("inf", "0.02"):
        cfg = load_config(None, OVERRIDES + [f"admm.palm_lambda_reset={palm}"])
        params = admm.AdmmParams.from_config(cfg)
        new, _, _ = admm.dual_step(cfg, st, params, body_index, mask, state, d, local, target)
        out[palm] = np.asarray(new)
    p_h = np.asarray(d.xpos[st.hand_body_ids[st.root_link]])  # the palm's point: its origin
    np.testing.assert_allclose(out["inf"][0], np.asarray(lam[0]) + p_h - 0.05, atol=1e-6)
    assert np.all(out["inf"][1:] == 0.0) and np.all(out["0.02"] == 0.0)
