"""The main job as a benchmark: ``python -m mjx_graspadmm.run`` on an object set, with its summary
written to bench/results/pipeline.json (``<backend>[.label].{objects_completed,
object_sizes_total, gsr, osr, attempts_per_s, successes_per_s, elapsed_s}``).

    python bench/pipeline.py [--objects builtin | ../shared/data/objects] [KEY=VALUE ...]

For issue 8's GPU run: ``python bench/pipeline.py --objects ../shared/data/objects
init.attempts=8 run.output=/tmp/pipe`` (all 43 objects x 6 sizes). The run resumes when the
same command is given again, so it can be spread over several device calls.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import write_results  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="builtin")
    ap.add_argument("--label", default="", help="figures under <backend>.<label>.*")
    ap.add_argument("--from", dest="run_dir", default=None,
                    help="read the summary of a finished run folder instead of running")
    ap.add_argument("overrides", nargs="*", help="section.key=value config overrides")
    args = ap.parse_args(argv)
    import jax

    from mjx_graspadmm.config import load_config
    from mjx_graspadmm.pipeline import Pipeline

    if args.run_dir:   # a finished run (e.g. the README's first command): its stats
        import json

        from mjx_graspadmm import dataset as ds
        from mjx_graspadmm.run_state import RunSummary
        run = Path(args.run_dir)
        m, stats = ds.read_manifest(run), json.loads((run / "stats.json").read_text())
        s = RunSummary(run, stats, (run / "stats.md").read_text(), m["units"]["total"],
                       m["units"]["done"], {}, {}, stats["elapsed_s"])
        pipe = type("P", (), {"profile": m["profile"]})
        backend = m["backend"]
    else:
        cfg = load_config(None, ["run.output=/tmp/mjx_graspadmm_pipeline", "run.progress=false",
                                 f"run.objects={args.objects}", *args.overrides])
        pipe = Pipeline(cfg)
        s = pipe.run()
        backend = jax.default_backend()
    a = s.stats.get("all", {})
    key = f"{backend}.{args.label}" if args.label else backend
    figures = {f"{key}.objects_completed": s.units_done, f"{key}.object_sizes_total":
               s.units_total, f"{key}.gsr": a.get("GSR"), f"{key}.osr": a.get("OSR"),
               f"{key}.cdc_mm": a.get("CDC_mm"), f"{key}.cln": a.get("CLN"),
               f"{key}.pd_mm": a.get("PD_mm"), f"{key}.div": a.get("Div"),
               f"{key}.attempts_per_s": a.get("attempts_per_s"),
               f"{key}.successes_per_s": a.get("successes_per_s"),
               f"{key}.elapsed_s": s.elapsed_s, f"{key}.profile": pipe.profile,
               f"{key}.per_object": {k: {"gsr": v.get("GSR"), "successes": v.get("successes"),
                                         "attempts": v.get("attempts")}
                                     for k, v in s.stats.get("by_object", {}).items()}}
    print(s.table)
    print("wrote", write_results("pipeline", backend, figures, backend))


if __name__ == "__main__":
    main()
