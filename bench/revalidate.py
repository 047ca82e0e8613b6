"""Re-validate the attempts of a quality run on this machine's CPU, with other validation
settings: measures a change to the CPU validation without refining again (no GPU needed).

The records of ``bench/quality.py --save-records`` hold every attempt's refined pose. Attempts
stopped before the CPU validation (``gpu_filter``, ``refine_error``, ``nan``) keep their
stage; every other attempt is validated again (filters, QP, squeeze, pregrasp, six
disturbances) with the config overrides of ``--set``, on the object-size its record names,
loaded from ``--data`` as the quality bench loads it. The verdict fields of each record are
replaced (passed, stage, direction, group distances, contact links, penetrations), so the output
is a records file in the same format: ``bench/quality.py --merge OUT --label L`` makes its
figures and funnel. Validation is deterministic CPU MuJoCo, so with unchanged settings the replay
gives the recorded verdicts back (up to floating-point differences between machines).

Writes ``bench/results/revalidate.json``: ``cpu.<label>.<method>.{attempts,gsr_before,
gsr_after,changed}`` and ``...transitions`` ("old->new": count).

    python bench/revalidate.py RECORDS.json --out NEW.json [--set KEY=VALUE ...] [--label L]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from bench.common import write_results  # noqa: E402

# Stages decided before the CPU validation (mjx_graspadmm.stages.first_stages): kept as recorded.
BEFORE_VALIDATION = {"gpu_filter", "refine_error", "nan"}


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("records", help="records of bench/quality.py --save-records")
    ap.add_argument("--out", required=True, help="the re-validated records (same format)")
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="config overrides of the validation")
    ap.add_argument("--workers", type=int, default=0, help="validation workers (0 = all cores)")
    ap.add_argument("--label", default="", help="figures under cpu.<label>.*")
    return ap.parse_args(argv)


def apply_verdict(rec: dict, v) -> dict:
    """``rec`` with the verdict fields of ``v`` (a validate.Verdict)."""
    return {**rec, "passed": bool(v.passed), "stage": v.stage, "direction": v.direction or "",
            "group_distances": {g: float(x) for g, x in v.group_distances.items()},
            "contact_links": sorted(v.contact_links),
            "ho_penetration_m": float(v.ho_penetration_m),
            "hh_penetration_m": float(v.hh_penetration_m)}


def revalidate_unit(pipe, obj, size: float, recs: list[dict], workers: int) -> list[dict]:
    """The records of one object-size, those past the GPU filter validated again."""
    from mjx_graspadmm.assets.hands import validation_hand
    from mjx_graspadmm.validate import Grasps, Validator

    todo = [i for i, r in enumerate(recs) if r["stage"] not in BEFORE_VALIDATION]
    if not todo:
        return list(recs)
    cfg, tmpl = pipe.cfg, pipe.templates
    index = {n: t for t, n in enumerate(tmpl.names)}
    unknown = sorted({recs[i]["template"] for i in todo} - set(index))
    if unknown:
        raise SystemExit(f"{obj.name} {size}: templates not loaded by this config: {unknown}")
    scaled = obj.asset.scaled(size)
    val = Validator(validation_hand(pipe.hand, cfg.validate.hand_mjcf), scaled.pieces,
                    scaled.center_of_mass, cfg)
    quat = np.array([recs[i]["root_quat"] for i in todo], np.float64)
    grasps = Grasps(np.array([recs[i]["root_pos"] for i in todo]),
                    quat / np.linalg.norm(quat, axis=1, keepdims=True),
                    np.array([recs[i]["joints"] for i in todo]))
    required = tmpl.required_names([index[recs[i]["template"]] for i in todo])
    verdicts = val.validate(grasps, required_groups=required, workers=workers)
    out = list(recs)
    for i, v in zip(todo, verdicts):
        out[i] = apply_verdict(recs[i], v)
    return out


def revalidate(pipe, objects: dict, records: dict, workers: int, log=print) -> dict:
    """Every method's records re-validated, object-size by object-size."""
    out = {}
    for method, recs in records.items():
        units = {}
        for r in recs:
            units.setdefault((r["object"], float(r["size"])), []).append(r)
        new = []
        for (name, size), unit in units.items():
            if name not in objects:
                raise SystemExit(f"object {name!r} of the records is not under the data folder")
            fresh = revalidate_unit(pipe, objects[name], size, unit, workers)
            log(f"{method} {name} {size}: passed {sum(r['passed'] for r in unit)} -> "
                f"{sum(r['passed'] for r in fresh)} of {len(unit)}")
            new.extend(fresh)
        out[method] = new
    return out


def summary(old: list[dict], new: list[dict]) -> dict:
    trans = Counter(f"{a['stage']}->{b['stage']}" for a, b in zip(old, new)
                    if a["stage"] != b["stage"])
    n = len(old)
    return {"attempts": n, "gsr_before": 100.0 * sum(r["passed"] for r in old) / n,
            "gsr_after": 100.0 * sum(r["passed"] for r in new) / n,
            "changed": sum(trans.values()), "transitions": dict(sorted(trans.items()))}


def main(argv=None):
    args = parse_args(argv)
    from bench import quality as bq

    run = json.loads(Path(args.records).read_text())
    records = run["records"]
    names = sorted({r["object"] for recs in records.values() for r in recs})
    qargs = bq.parse_args(["--data", args.data, "--objects", ",".join(names),
                           "--attempts", str(run["setting"]["attempts"]), "--set", *args.set])
    pipe, objs = bq.setup(qargs, 1)
    t0 = time.time()
    new = revalidate(pipe, {o.name: o for o in objs}, records, args.workers,
                     log=lambda s: print(s, flush=True))
    out = {**run, "records": new, "revalidated": {"from": args.records, "set": args.set}}
    Path(args.out).write_text(json.dumps(out))
    prefix = "cpu" + (f".{args.label}" if args.label else "")
    figures = {f"{prefix}.{m}": summary(records[m], new[m]) for m in records}
    figures[f"{prefix}.wall_s"] = time.time() - t0
    for m in records:
        f = figures[f"{prefix}.{m}"]
        print(f"{m}: GSR {f['gsr_before']:.1f} -> {f['gsr_after']:.1f} % of {f['attempts']}, "
              f"{f['changed']} changed: {f['transitions']}")
    print("wrote", write_results("revalidate", prefix, figures, "cpu"), "and", args.out)


if __name__ == "__main__":
    main()
