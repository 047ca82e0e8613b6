"""ADMM refinement throughput: refined candidates/s at B candidates, K iterations, S substeps,
with the time split into QP, surface projection and mjx.step.

The candidates come from the initialisation on the built-in mug (0.1 m), tiled to B. The split
times each stage alone at the same batch (jitted, vmapped) and scales by its calls per
refinement; "other" is the rest (Jacobians, link projection, bookkeeping, GPU filter).
Writes bench/results/admm.json: ``<backend>.refined_candidates_per_s`` (best B),
``<backend>.by_batch`` (B -> candidates/s), ``<backend>.split`` (stage -> seconds per batch at
the best B), and the MJX collision settings.

    python bench/admm.py [--batches 1024 4096 16384] [--iterations 50] [--substeps 10]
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

from bench.common import median_time, mug_case, tile, write_results  # noqa: E402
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
    return ap.parse_args(argv)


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


def stage_kernels(cfg, case, mx, substeps):
    """The jitted, vmapped stages alone: (QP gradient, surface projection, ``substeps`` of
    the refinement's mjx.step, through the config's pair budget) over a batch."""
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

    @jax.jit
    def steps(qpos):
        def one(qp_):
            d = mjx.make_data(mx).replace(qpos=qp_)
            d, _ = jax.lax.scan(lambda d, _: (mjx_collision.step(mx, d, budget), None), d,
                                None, length=substeps)
            return d.qpos
        return jax.vmap(one)(qpos)
    return qp, proj, steps


def stage_times(cfg, case, refiner, mx, cands, B, args):
    """Seconds per refinement of B candidates in QP, projection and mjx.step: each stage timed
    alone at the same batch, scaled by its calls per refinement."""
    pts = jnp.asarray(cands.object_points)
    nrm = jnp.asarray(cands.object_normals)
    mask = jnp.asarray(cands.mask)
    qp, proj, steps = stage_kernels(cfg, case, mx, args.substeps)
    qpos = np.tile(refiner.scene.qpos_for(np.array([0.2, 0, 0]), np.array([1.0, 0, 0, 0]),
                                          np.zeros(16)), (B, 1))
    K = args.iterations
    t_qp = median_time(qp, pts, nrm, mask) * 2 * K          # object step + trace
    t_proj = median_time(proj, pts) * 2 * K                  # gradient + re-projection
    t_step = median_time(steps, jnp.asarray(qpos, jnp.float32)) * K
    return t_qp, t_proj, t_step


def main(argv=None):
    args = parse_args(argv)
    backend = jax.default_backend()
    batches = args.batches or ([1024, 4096, 16384] if backend == "gpu" else [32])
    cfg = load_config(None, [f"admm.iterations={args.iterations}",
                             f"admm.substeps={args.substeps}", *args.set])
    case = mug_case(cfg)
    base = case.initialise(jax.random.PRNGKey(0))
    refiner = admm.Refiner(case.hand, cfg)
    mx = refiner.model_for(case.obj)
    by_batch, splits = {}, {}
    for B in batches:
        cands = tile(base, B)
        req = case.templates.required[np.asarray(cands.template)]
        compile_s, total, res = time_refinement(refiner, case.obj, cands, req, args.repeats)
        by_batch[str(B)] = B / total
        t_qp, t_proj, t_step = stage_times(cfg, case, refiner, mx, cands, B, args)
        splits[str(B)] = {"total": total, "qp": t_qp, "projection": t_proj, "mjx_step": t_step,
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
                                   "impl": cfg.scene.mjx_impl}}
    print("wrote", write_results("admm", backend, figures, backend), flush=True)


if __name__ == "__main__":
    main()
