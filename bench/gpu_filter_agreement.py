"""Does the GPU filter throw away grasps the CPU validation would keep? (issue 14)

Per object-size: the initialisation, ADMM refinement, then the exact CPU validation of EVERY
refined candidate (the GPU filter bypassed), against the GPU filter's verdict and its causes
(``RefineResult.gpu_cause``). ``false_rejections`` = GPU rejected, CPU validated: grasps the
pipeline loses for nothing. Writes ``bench/results/gpu_filter_agreement.json``
(``<backend>.<label>.{pipeline_gsr, cpu_all_gsr, false_rejections, attempts, per_unit}``).

    python bench/gpu_filter_agreement.py --objects apple,003_cracker_box,025_mug \\
        --sizes 0.08,0.14,0.2 [--attempts 16] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench.common import PAPER_TEMPLATES, write_results  # noqa: E402


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--objects", required=True, help="comma-separated object folder names")
    ap.add_argument("--sizes", default="0.08,0.14,0.2")
    ap.add_argument("--attempts", type=int, default=16)
    ap.add_argument("--label", default="subset")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    return ap.parse_args(argv)


def make_pipeline(args):
    """(config, Pipeline) over the named objects of ``args.data`` (listed in a temporary file),
    one refinement batch per object-size."""
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline

    paths = [str(p) for o in args.objects.split(",")
             for p in sorted(Path(args.data, "objects").glob(f"*/{o}"))]
    listing = Path(tempfile.mkdtemp()) / "objects.txt"
    listing.write_text("\n".join(paths) + "\n")
    cfg = load_config(None, [
        f"run.templates={PAPER_TEMPLATES}", "run.progress=false", "run.scale=full",
        f"run.objects={listing}", f"objects.sizes=[{args.sizes}]", "init.hypotheses=1024",
        "init.surface_points=256", f"init.attempts={args.attempts}",
        f"admm.batch_size={args.attempts}", *args.set])
    return cfg, Pipeline(cfg)


def unit_agreement(cfg, pipe, refine, entry, size):
    """One object-size: the GPU filter's verdicts and causes against the CPU validation of every
    refined candidate: (the ``per_unit`` record, attempts)."""
    from mjx_graspadmm import dataset as ds
    from mjx_graspadmm import gpu_filter
    from mjx_graspadmm.validate import Grasps, Validator

    group_names = pipe.templates.group_names
    scaled = entry.asset.scaled(size)
    c = pipe.initialise(scaled, ds.unit_seed(cfg.run.seed, entry.content_hash, size))
    r = refine(scaled, c, pipe.templates.required[c.template])
    q = r.root_quat / np.linalg.norm(r.root_quat, axis=1, keepdims=True)
    req = [[g for g, on in zip(group_names, pipe.templates.required[t]) if on]
           for t in r.template]
    val = Validator(pipe.hand, scaled.pieces, scaled.center_of_mass, cfg)
    verdicts = val.validate(Grasps(r.root_pos, q, r.joints), required_groups=req)
    cpu_ok = np.array([v.stage == "ok" for v in verdicts])
    causes = Counter("+".join(n for b, n in gpu_filter.GPU_CAUSES.items() if k & b)
                     or "pass" for k in r.gpu_cause)
    return {"object": entry.name, "size": size, "init_valid": int(c.valid.sum()),
            "pipeline_ok": int(np.sum(cpu_ok & r.gpu_pass)),
            "cpu_all_ok": int(cpu_ok.sum()),
            "false_rejections": int(np.sum(cpu_ok & ~r.gpu_pass)),
            "gpu_causes": dict(causes),
            "cpu_stages": dict(Counter(v.stage for v in verdicts))}, len(cpu_ok)


def agreement_figures(key, totals, units):
    """The figures under ``key`` (<backend>.<label>): rates in % of all attempts."""
    n = max(totals["attempts"], 1)
    return {key: {
        "pipeline_gsr": 100.0 * totals["pipeline_ok"] / n,
        "cpu_all_gsr": 100.0 * totals["cpu_all_ok"] / n,
        "false_rejections": totals["false_rejections"], "attempts": totals["attempts"],
        "per_unit": units}}


def main(argv=None):
    args = parse_args(argv)
    import jax

    cfg, pipe = make_pipeline(args)
    refine = pipe.refiner()
    totals, units = Counter(), []
    for e in pipe.load_objects():
        for size in cfg.objects.sizes:
            unit, attempts = unit_agreement(cfg, pipe, refine, e, size)
            units.append(unit)
            totals.update({k: unit[k] for k in ("pipeline_ok", "cpu_all_ok",
                                                "false_rejections")})
            totals["attempts"] += attempts
            print(unit, flush=True)
    figures = agreement_figures(f"{jax.default_backend()}.{args.label}", totals, units)
    print({k: v for k, v in figures.items()})
    print("wrote", write_results("gpu_filter_agreement", jax.default_backend(), figures,
                                 jax.default_backend()))


if __name__ == "__main__":
    main()
