"""What MJX's collision budget costs and buys (issue 14): refinement throughput and the GPU
filter's outcome for each ``scene.mjx_max_geom_pairs`` value and each
``scene.mjx_capsule_spheres`` spacing (0 = the hand's capsules collide themselves; > 0 = each
capsule as a chain of spheres, 123 spheres for the Allegro's 20 capsules), on the same
candidates.

MJX culls each collision group (one hand geom type against one object piece) to its
``max_geom_pairs`` pairs nearest by bounding-sphere distance. For a large piece that ranks by
distance to the piece's centre, not to its surface, so a fingertip pressing a face near an edge
can be culled while links that touch nothing are kept, and the refinement drives it into the
object unseen. 0 = no cull (every hand geom against every piece).

Inputs: ``bench/common.mug_case`` (Allegro, fingertip templates, built-in mug at 0.1 m), tiled
to B candidates; compile excluded; one timed refinement per value.

Writes bench/results/collision_budget.json: ``<backend>.refined_candidates_per_s.<pairs>``,
``<backend>.gpu_pass_fraction.<pairs>``, ``<backend>.median_penetration_mm.<pairs>`` and
``<backend>.cost_ratio`` (seconds per candidate of the last value over the first); the key is
the pair budget, or ``<pairs>/spheres=<spacing>`` when several spacings are given; with
``--spheres`` the figures go under ``<backend>.spheres.*``. ``--self-collision`` compares
``scene.mjx_self_collision_links`` values (finger-finger pairs), keys ending
``/self_collision_links=<n>``, under ``<backend>.self_collision.*``.

    python bench/collision_budget.py [--pairs 8 0] [--spheres 0 0.005] [--self-collision 0 3]
        [--batch 4096]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from bench.common import mug_case, tile, write_results  # noqa: E402
from mjx_graspadmm import admm  # noqa: E402
from mjx_graspadmm.config import load_config  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, nargs="+", default=[8, 0])
    ap.add_argument("--spheres", type=float, nargs="+", default=None,
                    help="scene.mjx_capsule_spheres values (default: the config's)")
    ap.add_argument("--self-collision", type=int, nargs="+", default=None,
                    help="scene.mjx_self_collision_links values (default: the config's)")
    ap.add_argument("--batch", type=int, default=None, help="candidates (GPU 4096, CPU 16)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    backend = jax.default_backend()
    B = args.batch or (4096 if backend == "gpu" else 16)
    rate, passed, pen = {}, {}, {}
    base = None
    spheres = args.spheres or [None]
    links_values = args.self_collision or [None]
    variants = [(p, sp, n) for p in args.pairs for sp in spheres for n in links_values]
    for pairs, spacing, links in variants:
        extra = [] if spacing is None else [f"scene.mjx_capsule_spheres={spacing}"]
        extra += [] if links is None else [f"scene.mjx_self_collision_links={links}"]
        cfg = load_config(None, [f"scene.mjx_max_geom_pairs={pairs}", *extra, *args.set])
        case = mug_case(cfg)
        if base is None:  # the same candidates for every value
            base = jax.block_until_ready(jax.jit(case.initialise)(jax.random.PRNGKey(0)))
        cands = tile(base, B)
        req = case.templates.required[np.asarray(cands.template)]
        refiner = admm.Refiner(case.hand, cfg)
        t0 = time.perf_counter()
        refiner.refine(case.obj, cands, req)  # compile
        t_compile = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = refiner.refine(case.obj, cands, req)
        dt = time.perf_counter() - t0
        key = str(pairs) if len(spheres) == 1 else f"{pairs}/spheres={spacing}"
        key += "" if links is None else f"/self_collision_links={links}"
        rate[key], passed[key] = B / dt, float(np.mean(res.gpu_pass))
        pen[key] = float(np.median(res.penetration) * 1e3)
        print(f"{backend} {key} B={B}: {B / dt:.1f} candidates/s, compile {t_compile:.0f}"
              f" s, gpu_pass {passed[key]:.3f}, median MJX penetration {pen[key]:.3f} mm",
              flush=True)
    first, last = list(rate)[0], list(rate)[-1]
    # sphere-chain comparisons sit beside the pair-budget ones: <backend>.spheres.*
    # self-collision ones at <backend>.self_collision.*
    prefix = (f"{backend}.self_collision" if args.self_collision else
              f"{backend}.spheres" if args.spheres else backend)
    figures = {f"{prefix}.refined_candidates_per_s": rate,
               f"{prefix}.gpu_pass_fraction": passed,
               f"{prefix}.median_penetration_mm": pen,
               f"{prefix}.cost_ratio": rate[first] / rate[last], f"{prefix}.batch": B}
    print(figures)
    print("wrote", write_results("collision_budget", prefix, figures, backend))


if __name__ == "__main__":
    main()
