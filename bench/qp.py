"""Benchmark of the batched force-closure QP (mjx_graspadmm.quality).

Prints solved QPs/s at batch 16,384 x 5 contacts for the in-loop budget (warm-started) and the
filter budget on the current JAX backend, plus agreement at e <= 1e-3 and the median absolute
error against Clarabel on a 1,000-problem sample.  Merges its figures into bench/results/qp.json
(figures of the other backend are kept).

    python bench/qp.py [--batch 16384] [--repeats 5] [--sample 1000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from bench.common import hardware, median_time, write_results  # noqa: E402
from mjx_graspadmm import quality as Q  # noqa: E402
from mjx_graspadmm.config import QualityConfig  # noqa: E402

M_MAX = 5


def _solver(mu, lb, iterations, warmup, cfg):
    def one(p, n, mask, c, x0):
        G = Q.grasp_matrix(p, n, c, mu, 0.0, cfg.num_edges)
        return Q.solve_qp(G, mask, lb, iterations, x0=x0, warmup_iterations=warmup)
    return jax.jit(jax.vmap(one))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16384)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sample", type=int, default=1000)
    ap.add_argument("--filter-batch", type=int, default=0,
                    help="batch for the filter timing (0: --batch on gpu, 2048 on cpu, where "
                         "throughput is batch-independent and 16,384 x 1,500 iterations is slow)")
    args = ap.parse_args(argv)
    cfg = QualityConfig()
    backend = jax.default_backend()
    key = "gpu" if backend == "gpu" else ("cpu" if backend == "cpu" else backend)
    rng = np.random.default_rng(0)
    B = args.batch
    P = Q.sample_problems(rng, B, M_MAX, m_min=M_MAX)  # 5 real contacts each
    f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
    pts, nrm, msk, ctr = f32(P["points"]), f32(P["normals"]), jnp.asarray(P["mask"]), \
        f32(P["center"])
    K = Q.num_generators(cfg.num_edges, cfg.loop_mu_t > 0)
    # in-loop: warm start from the solution of a 1 mm-perturbed problem (as in the ADMM loop)
    loop = _solver(cfg.loop_mu, cfg.loop_lb, cfg.loop_iterations, cfg.loop_warmup_iterations, cfg)
    x_prev = loop(pts + 1e-3, nrm, msk, ctr, jnp.zeros((B, M_MAX, K), jnp.float32)).x
    t_loop = median_time(loop, pts, nrm, msk, ctr, x_prev, repeats=args.repeats)
    filt = _solver(cfg.filter_mu, cfg.filter_lb, cfg.filter_iterations,
                   cfg.filter_warmup_iterations, cfg)
    Bf = args.filter_batch or (B if backend == "gpu" else min(B, 2048))
    x_cold = jnp.zeros((Bf, M_MAX, K), jnp.float32)
    t_filt = median_time(filt, pts[:Bf], nrm[:Bf], msk[:Bf], ctr[:Bf], x_cold,
                         repeats=max(1, args.repeats // 2))

    # accuracy on a smaller sample of mixed problems (2-5 contacts), filter settings
    S = args.sample
    Ps = Q.sample_problems(np.random.default_rng(1), S, M_MAX)
    sol = filt(f32(Ps["points"]), f32(Ps["normals"]), jnp.asarray(Ps["mask"]), f32(Ps["center"]),
               jnp.zeros((S, M_MAX, K), jnp.float32))
    e = np.asarray(sol.e, np.float64)
    t0 = time.perf_counter()
    e_ref = np.array([Q.reference_metric(Ps["points"][i][Ps["mask"][i]],
                                         Ps["normals"][i][Ps["mask"][i]], Ps["center"][i],
                                         cfg.filter_mu, cfg.filter_mu_t, cfg.filter_lb,
                                         cfg.num_edges)[0] for i in range(S)])
    t_ref = (time.perf_counter() - t0) / S
    thr = cfg.filter_threshold
    figures = {
        f"{key}.inloop_solves_per_s": B / t_loop,
        f"{key}.filter_solves_per_s": Bf / t_filt,
        "agreement_at_1e-3": float(np.mean((e <= thr) == (e_ref <= thr))),
        "median_abs_error": float(np.median(np.abs(e - e_ref))),
    }
    print(f"backend {backend} ({hardware(backend)}), batch {B} x {M_MAX} contacts")
    print(f"in-loop ({cfg.loop_iterations} it, warm): {t_loop * 1e3:.1f} ms/batch, "
          f"{figures[f'{key}.inloop_solves_per_s']:.4g} QPs/s")
    print(f"filter ({cfg.filter_iterations} it, {cfg.filter_warmup_iterations} warm-up, "
          f"batch {Bf}): "
          f"{t_filt * 1e3:.1f} ms/batch, {figures[f'{key}.filter_solves_per_s']:.4g} QPs/s")
    print(f"vs Clarabel on {S}: agreement_at_1e-3 {figures['agreement_at_1e-3']:.4f}, "
          f"median_abs_error {figures['median_abs_error']:.3g}, "
          f"p95 {np.percentile(np.abs(e - e_ref), 95):.3g}; Clarabel {t_ref * 1e3:.2f} ms/QP")
    print("wrote", write_results("qp", key, figures, backend))


if __name__ == "__main__":
    main()
