"""Initialisation throughput: hypotheses aligned + filtered per second, candidates per second.

One object-size (built-in "mug" at 0.1 m by default), fingertip templates, the default
initialisation settings (8,192 hypotheses, 100 Adam steps, 100 candidates). Writes
bench/results/init.json with ``<backend>.ms_per_object_8192_hypotheses``,
``<backend>.hypotheses_per_s`` and ``<backend>.candidates_per_s``.

    python bench/init.py [--object builtin_mug] [--hypotheses 8192] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from bench.common import median_time, write_results  # noqa: E402
from mjx_graspadmm import init  # noqa: E402
from mjx_graspadmm.assets.hands import load_hand  # noqa: E402
from mjx_graspadmm.assets.procedural import builtin_object  # noqa: E402
from mjx_graspadmm.assets.templates import load_templates, stack_templates  # noqa: E402
from mjx_graspadmm.config import InitConfig, QualityConfig  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="mug")
    ap.add_argument("--size", type=float, default=0.1)
    ap.add_argument("--hypotheses", type=int, default=8192)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    backend = jax.default_backend()
    hand = load_hand("allegro_right")
    templates = stack_templates(load_templates(hand, names=["fingertip"]), hand)
    frames = init.template_frames(hand, templates)
    obj = builtin_object(args.object).scaled(args.size)
    cfg = dataclasses.replace(InitConfig(), hypotheses=args.hypotheses)
    sp, sn = init.sample_surface(*obj.surface(), cfg.surface_points, 0)
    tensors = obj.tensors.to_jax()
    com = jnp.asarray(obj.center_of_mass, jnp.float32)

    def run(key):
        return init.initialise(tensors, frames, sp, sn, com, key, cfg, QualityConfig())

    seconds = median_time(run, jax.random.PRNGKey(0), repeats=args.repeats)
    cands = run(jax.random.PRNGKey(0))
    figures = {
        f"{backend}.ms_per_object_{args.hypotheses}_hypotheses": seconds * 1e3,
        f"{backend}.hypotheses_per_s": args.hypotheses / seconds,
        f"{backend}.candidates_per_s": cfg.attempts / seconds,
        f"{backend}.valid_fraction": float(jnp.mean(cands.valid)),
    }
    for k, v in figures.items():
        print(f"{k}: {v:.4g}")
    print("wrote", write_results("init", backend, figures, backend))


if __name__ == "__main__":
    main()
