"""Template bootstrapping's effect on GSR and Div: the pipeline run twice on the same objects,
``templates.bootstrap`` on and off (everything else the same), and the figures of each run.

With bootstrapping, object-size k draws templates from the grasps of the object-sizes before
k - 1, so only the later object-sizes of a run can differ; the figures are given over all
object-sizes and over those that had a bootstrapped library (``late``), with the share of the
attempts that started from a bootstrapped template and the library size at the end.

Writes ``bench/results/bootstrap.json``: ``<backend>.<on|off>.{gsr,div,attempts}``,
``<backend>.<on|off>.late.{gsr,div,attempts}``, ``<backend>.on.bootstrapped_share``,
``<backend>.on.library`` (templates per type at the end).

    python bench/bootstrap.py [--data ../shared/data] [--objects a,b,c] [--sizes 0.08,0.14]
        [--attempts 16] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench.common import write_results  # noqa: E402

DEFAULT_OBJECTS = "apple,025_mug,core_bottle_523cddb320608c09a37f3fc191551700"


def run_once(args, bootstrap: bool, out: Path):
    from mjx_graspadmm import dataset as ds
    from mjx_graspadmm import metrics, schema
    from mjx_graspadmm.assets.objects import load_object
    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline

    from mjx_graspadmm.assets.object_inputs import resolve_objects

    cfg = load_config(None, [
        f"run.output={out}", "run.scale=full", "run.progress=false", "run.render=0",
        f"objects.sizes=[{args.sizes}]", f"init.attempts={args.attempts}",
        f"templates.bootstrap={'true' if bootstrap else 'false'}", *args.set])
    found = {(p.stem if p.is_file() else p.name): p
             for p in resolve_objects(str(Path(args.data) / "objects"))}
    missing = [n for n in args.objects.split(",") if n not in found]
    if missing:
        raise SystemExit(f"--objects: not among the shared objects: {', '.join(missing)}")
    objects = [load_object(found[n], cfg.objects) for n in args.objects.split(",")]
    shutil.rmtree(out, ignore_errors=True)
    pipe = Pipeline(cfg, objects=objects)
    pipe.run()
    units = [ds.load_unit(p) for p in ds.find_units(out)]
    order = {(o.name, float(s)): i for i, (o, s) in enumerate(
        (o, s) for o in objects for s in cfg.objects.sizes)}
    units.sort(key=lambda u: order[(str(u["object"]), float(u["size"]))])
    records = [schema.unit_records(u) for u in units]

    def figures(recs):
        flat = [r for rs in recs for r in rs]
        s = metrics.summarize(flat) if flat else {"GSR": float("nan"), "Div": float("nan"),
                                                  "attempts": 0}
        return {"gsr": s["GSR"], "div": s["Div"], "attempts": s["attempts"]}

    out_fig = {**figures(records), "late": figures(records[2:])}
    if bootstrap:
        gen = np.concatenate([u["template_generation"] for u in units])
        out_fig["bootstrapped_share"] = float(np.mean(gen > 0))
        out_fig["library"] = {k: v["templates"] for k, v in pipe.library.summary().items()}
    return out_fig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--objects", default=DEFAULT_OBJECTS)
    ap.add_argument("--sizes", default="0.08,0.14")
    ap.add_argument("--attempts", type=int, default=16)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--label", default="")
    ap.add_argument("--output", default="/tmp/mjx_graspadmm_bootstrap")
    args = ap.parse_args(argv)
    import jax
    backend = jax.default_backend()
    res = {}
    for on in (False, True):
        key = "on" if on else "off"
        res[key] = run_once(args, on, Path(args.output) / key)
        print(key, res[key], flush=True)
    prefix = backend + (f".{args.label}" if args.label else "")
    print("wrote", write_results("bootstrap", prefix, {f"{prefix}.{k}": v for k, v in res.items()},
                                 backend))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
