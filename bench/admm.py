"""ADMM refinement throughput: refined candidates/s at B candidates, K iterations, S substeps,
with the time split into QP, surface projection and mjx.step (its collision -- kinematics,
broad and narrow phase -- and the rest: constraint build, solve, integration).

The candidates come from the initialisation on the built-in mug (0.1 m), tiled to B. The split
times each stage alone at the same batch (jitted, vmapped; the steps from the refined poses, so
with the contacts the refinement ends in) and scales by its calls per refinement; "other" is
the rest (Jacobians, link projection, bookkeeping, GPU filter).
Writes bench/results/admm.json: ``<backend>.refined_candidates_per_s`` (best B),
``<backend>.by_batch`` (B -> candidates/s), ``<backend>.split`` (stage -> seconds per batch at
the best B), and the MJX collision settings.

    python bench/admm.py [--batches 1024 4096 16384] [--iterations 50] [--substeps 10]
    python bench/admm.py --set scene.opt_ls_iterations=8 --label ls8   # an A/B under gpu.ls8.*
    python bench/admm.py --set run.hand=allegro_right_capsules --label capsules   # another hand
    python bench/admm.py --quality-check cpu.s25_budget_default cpu.s25_budget_10_8

``--quality-check OLD NEW`` runs nothing: it records issue 16's quality check, the ADMM GSR of
two ``bench/quality.py`` runs of one subset (same initialisations and seed, the old and the new
setting), under ``<backend>.quality_check.*`` with the backend the labels were measured on.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402

from bench.common import median_time, mug_case, read_results, tile, write_results  # noqa: E402
from mjx_graspadmm import admm, geometry, mjx_collision, quality  # noqa: E402
from mjx_graspadmm.config import load_config  # noqa: E402


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=None)
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--substeps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="config overrides (e.g. objects.gpu_max_hull_vertices=64)")
    ap.add_argument("--label", default="",
                    help="figures go under <backend>.<label>.* (default: <backend>.*)")
    ap.add_argument("--quality-check", nargs=2, metavar=("OLD", "NEW"), default=None,
                    help="no run: the ADMM GSR of two quality.json labels (old and new setting)")
    return ap.parse_args(argv)


def quality_check(old: str, new: str) -> Path:
    """Write ``<backend>.quality_check.{old_gsr,new_gsr,...}`` from the quality bench's labels
    ``old`` and ``new`` (e.g. ``cpu.s25_budget_default``), which must share a backend and an
    object-size setting, so that the same initialisations were refined."""
    results = read_results("quality")["figures"]
    runs = {}
    for label in (old, new):
        if f"{label}.methods" not in results:
            raise SystemExit(f"--quality-check: no {label}.methods in bench/results/quality.json")
        runs[label] = (results[f"{label}.methods"]["admm"], results[f"{label}.setting"])
    backend = old.split(".")[0]
    if new.split(".")[0] != backend or runs[old][1] != runs[new][1]:
        raise SystemExit(f"--quality-check: {old} and {new} differ in backend or setting")
    (a, setting), (b, _) = runs[old], runs[new]
    figures = {f"{backend}.quality_check": {
        "old_gsr": a["gsr"], "new_gsr": b["gsr"], "old_label": old, "new_label": new,
        "attempts": a["attempts"], "objects": setting["objects"], "sizes": setting["sizes"]}}
    print(f"quality check: GSR {a['gsr']:.1f} -> {b['gsr']:.1f} over {a['attempts']} attempts")
    return write_results("admm", backend, figures, backend)


def time_refinement(refiner, obj, cands, req, repeats):
    """(compile + first run seconds, median seconds of ``repeats`` runs, last result)."""
    t0 = time.perf_counter()
    refiner.refine(obj, cands, req)
    compile_s = time.perf_counter() - t0
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = refiner.refine(obj, cands, req)
        ts.append(time.perf_counter() - t0)
    return compile_s, float(np.median(ts)), res


def stage_kernels(cfg, case, mx, substeps, joint_adr):
    """The jitted, vmapped stages alone: (QP gradient, surface projection, ``substeps`` of
    the refinement's mjx.step through the config's pair budget, and of its collision alone)
    over a batch of hand poses (qpos, mocap target)."""
    tensors, com, q = case.tensors, case.com, cfg.quality
    budget = mjx_collision.PairBudget.from_config(cfg.scene)

    @jax.jit
    def qp(p, n, m):
        def one(p, n, m):
            return jax.grad(lambda p: quality.metric_squared(
                p, n, m, com, q.loop_mu, q.loop_mu_t, q.loop_lb, q.loop_iterations,
                q.num_edges)[0])(p)
        return jax.vmap(one)(p, n, m)

    proj = jax.jit(lambda p: geometry.closest_point(tensors, p).point)

    def start(qpos, mocap_pos, mocap_quat):
        return mjx.make_data(mx).replace(qpos=qpos, ctrl=qpos[jnp.asarray(joint_adr)],
                                         mocap_pos=mocap_pos, mocap_quat=mocap_quat)

    @jax.jit
    def steps(qpos, mocap_pos, mocap_quat):
        def one(*pose):
            d, _ = jax.lax.scan(lambda d, _: (mjx_collision.step(mx, d, budget), None),
                                start(*pose), None, length=substeps)
            return d.qpos
        return jax.vmap(one)(qpos, mocap_pos, mocap_quat)

    @jax.jit
    def collide(qpos, mocap_pos, mocap_quat):
        # kinematics + broad/narrow phase alone, substeps times; the pose moves by 1e-6 per
        # call so XLA cannot hoist the work out of the loop.
        def one(*pose):
            def body(d, i):
                d = mjx.kinematics(mx, d.replace(qpos=d.qpos + 1e-6 * i))
                return mjx_collision.collision(mx, d, budget), None
            d, _ = jax.lax.scan(body, start(*pose), jnp.arange(substeps, dtype=jnp.float32))
            return d._impl.contact.dist
        return jax.vmap(one)(qpos, mocap_pos, mocap_quat)
    return qp, proj, steps, collide


def stage_times(cfg, case, refiner, mx, cands, res, args):
    """Seconds per refinement of B candidates in QP, projection, mjx.step and its collision
    (kinematics, broad and narrow phase): each stage timed alone at the same batch, the steps
    from the refined poses ``res`` (the contacts the refinement ends in), scaled by its calls
    per refinement."""
    pts = jnp.asarray(cands.object_points)
    nrm = jnp.asarray(cands.object_normals)
    mask = jnp.asarray(cands.mask)
    sc = refiner.scene
    qp, proj, steps, collide = stage_kernels(cfg, case, mx, args.substeps, sc.joint_qpos_adr)
    qpos = np.stack([sc.qpos_for(*pose) for pose in zip(res.root_pos, res.root_quat,
                                                         res.joints)])
    mocap_pos = np.zeros((len(qpos), sc.model.nmocap, 3))
    mocap_quat = np.tile([1.0, 0, 0, 0], (len(qpos), sc.model.nmocap, 1))
    mocap_pos[:, sc.mocap_id], mocap_quat[:, sc.mocap_id] = res.root_pos, res.root_quat
    pose = [jnp.asarray(x, jnp.float32) for x in (qpos, mocap_pos, mocap_quat)]
    K = args.iterations
    t_qp = median_time(qp, pts, nrm, mask) * 2 * K          # object step + trace
    t_proj = median_time(proj, pts) * 2 * K                  # gradient + re-projection
    t_step = median_time(steps, *pose) * K
    t_collision = median_time(collide, *pose) * K
    return t_qp, t_proj, t_step, t_collision


def main(argv=None):
    args = parse_args(argv)
    if args.quality_check:
        print("wrote", quality_check(*args.quality_check))
        return
    backend = jax.default_backend()
    batches = args.batches or ([1024, 4096, 16384] if backend == "gpu" else [32])
    cfg = load_config(None, [f"admm.iterations={args.iterations}",
                             f"admm.substeps={args.substeps}", *args.set])
    from mjx_graspadmm.assets.hands import load_hand
    case = mug_case(cfg, load_hand(cfg.run.hand))
    base = case.initialise(jax.random.PRNGKey(0))
    refiner = admm.Refiner(case.hand, cfg)
    mx = refiner.model_for(case.obj)
    by_batch, splits = {}, {}
    for B in batches:
        cands = tile(base, B)
        req = case.templates.required[np.asarray(cands.template)]
        compile_s, total, res = time_refinement(refiner, case.obj, cands, req, args.repeats)
        by_batch[str(B)] = B / total
        t_qp, t_proj, t_step, t_coll = stage_times(cfg, case, refiner, mx, cands, res, args)
        splits[str(B)] = {"total": total, "qp": t_qp, "projection": t_proj, "mjx_step": t_step,
                          "mjx_step.collision": t_coll,
                          "mjx_step.constraint_solve_and_rest": max(t_step - t_coll, 0.0),
                          "other": max(total - t_qp - t_proj - t_step, 0.0),
                          "compile_and_first_run": compile_s}
        print(f"B={B}: {total:.2f} s/batch, {B / total:.1f} refined candidates/s; split "
              + ", ".join(f"{k} {v:.2f}s" for k, v in splits[str(B)].items())
              + f"; gpu_pass {np.mean(res.gpu_pass):.2f}")
        report(backend, args, cfg, by_batch, splits)


def report(backend, args, cfg, by_batch, splits):
    """Write the figures so far (after every batch: a run cut short keeps what it measured)."""
    key = f"{backend}.{args.label}" if args.label else backend
    best = max(by_batch, key=by_batch.get)
    figures = {f"{key}.refined_candidates_per_s": by_batch[best],
               f"{key}.by_batch": dict(by_batch), f"{key}.split": splits[best],
               f"{key}.split_by_batch": dict(splits),
               f"{key}.settings": {"iterations": args.iterations, "substeps": args.substeps,
                                   "mjx_max_geom_pairs": cfg.scene.mjx_max_geom_pairs,
                                   "mjx_max_contact_points": cfg.scene.mjx_max_contact_points,
                                   "mjx_sphere_pairs": cfg.scene.mjx_sphere_pairs,
                                   "mjx_box_pairs": cfg.scene.mjx_box_pairs,
                                   "pieces": cfg.objects.num_pieces,
                                   "hull_vertices": cfg.objects.gpu_max_hull_vertices,
                                   "impl": cfg.scene.mjx_impl,
                                   "solver_iterations": cfg.scene.opt_solver_iterations,
                                   "ls_iterations": cfg.scene.opt_ls_iterations}}
    print("wrote", write_results("admm", backend, figures, backend), flush=True)


if __name__ == "__main__":
    main()
