"""Validation throughput and the BODex Shadow reference GSR.

    python bench/validate.py [--data ../shared/data] [--workers 0] [--limit 400]
                             [--sweep 1 2 4 8 16]

Judges the 400 BODex Shadow grasps (Menagerie Shadow hand without wrist joints, DexGraspNet
objects) with the six-disturbance test and writes ``bench/results/validate.json`` (merged with an
existing file): ``reference.bodex_shadow_gsr`` (%), ``cpu<N>.validations_per_s`` (N = cores),
plus per-object GSR and the stage counts, and the grasp-by-grasp comparison with DexGraspBench's
own verdicts on the same 400 grasps (``reference_grasps/bodex_shadow_dexgraspbench_verdicts.csv``):
``reference.agreement`` (%), ``reference.ours_only`` (pass ours, fail theirs),
``reference.peer_only`` and ``reference.peer_gsr``. ``--disagreements CSV`` lists the grasps that
differ with both sides' object motion.

Where the time goes (``<tag>.profile.*``, tag ``cpu<N>``): ``steps_per_validation`` (mj_step
calls per grasp), ``mean_step_us`` (simulation seconds / steps), and ``share.<stage>`` the
fraction of the grasps' wall time in filters, qp, squeeze, pregrasp and disturbance.
``--sweep`` times the set again at each worker count (after one warm-up batch):
``<tag>.sweep.<n>.validations_per_s`` and ``.parallel_efficiency`` (rate / (n x rate at 1)).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402

from bench.common import write_results  # noqa: E402
from mjx_graspadmm import grasp_io  # noqa: E402
from mjx_graspadmm.assets.hands import load_hand  # noqa: E402
from mjx_graspadmm.config import Config  # noqa: E402
from mjx_graspadmm.validate import default_workers  # noqa: E402


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--workers", type=int, default=0, help="0 = all cores")
    ap.add_argument("--limit", type=int, default=0, help="judge only the first N grasps")
    ap.add_argument("--sweep", type=int, nargs="*", default=[], metavar="N",
                    help="also time the set at these worker counts")
    ap.add_argument("--sweep-limit", type=int, default=0,
                    help="time the sweep on about N grasps spread over the set (0 = all)")
    ap.add_argument("--disagreements", default="", metavar="CSV",
                    help="write the grasps whose verdict differs from DexGraspBench's")
    args = ap.parse_args(argv)
    data = Path(args.data)
    workers = default_workers(args.workers)
    tmp = tempfile.mkdtemp(prefix="bodex_shadow_")   # the rerooted hand MJCF lives here
    xml = grasp_io.menagerie_shadow_mjcf(data / "hands/shadow_hand/right_hand.xml", tmp)
    hand = load_hand(spec=REPO / "tests/data/shadow_menagerie.yaml", mjcf=xml)
    files = grasp_io.find_grasp_files(data / "reference_grasps/bodex_shadow")
    records = grasp_io.load_grasps(files)
    if args.limit:
        records = records[:args.limit]
    t0 = time.perf_counter()
    judged = judge(hand, records, data, workers)
    elapsed = time.perf_counter() - t0
    passed = np.array([j.verdict.passed for j in judged])
    by_obj = {}
    for j in judged:
        by_obj.setdefault(j.record.obj_id, []).append(j.verdict.passed)
    cores = os.cpu_count() or 1
    tag = "cpu2" if cores <= 2 else f"cpu{cores}"
    figures = {
        "reference.bodex_shadow_gsr": round(100.0 * float(passed.mean()), 2),
        "reference.bodex_shadow_grasps": int(len(judged)),
        "reference.bodex_shadow_gsr_by_object": {k: round(100.0 * float(np.mean(v)), 1)
                                                 for k, v in sorted(by_obj.items())},
        "reference.bodex_shadow_stages": dict(Counter(
            f"{j.verdict.stage}{'' if j.verdict.direction is None else ':' + j.verdict.direction}"
            for j in judged)),
        f"{tag}.validations_per_s": round(len(judged) / elapsed, 3),
        f"{tag}.workers": workers,
    }
    figures.update({f"{tag}.profile.{k}": v for k, v in profile(judged).items()})
    figures.update({f"{tag}.sweep.{k}": v for k, v in sweep(
        hand, records[::max(1, len(records) // (args.sweep_limit or len(records)))], data,
        args.sweep).items()})
    shutil.rmtree(tmp, ignore_errors=True)
    verdicts_csv = data / "reference_grasps/bodex_shadow_dexgraspbench_verdicts.csv"
    if verdicts_csv.is_file():
        root = data / "reference_grasps/bodex_shadow"
        figures.update(compare_with_peer(judged, root, verdicts_csv, args.disagreements))
    print(json.dumps(figures, indent=2))
    print("wrote", write_results("validate", tag, figures, "cpu"))
    return figures


def judge(hand, records, data: Path, workers: int):
    return grasp_io.judge_external(hand, records, data / "objects/dexgraspnet", Config(),
                                   workers=workers,
                                   hand_root_offset=grasp_io.BODEX_SHADOW_ROOT_OFFSET)


def sweep(hand, records, data: Path, counts) -> dict:
    """Validations/s at each worker count (after a warm-up batch) and the parallel
    efficiency against one worker."""
    out = {}
    for n in counts:
        judge(hand, records[:max(8, n)], data, n)   # warm-up: scenes, pools, caches
        t0 = time.perf_counter()
        judge(hand, records, data, n)
        out[f"{n}.validations_per_s"] = round(len(records) / (time.perf_counter() - t0), 3)
    base = out.get("1.validations_per_s")
    for n in counts:
        if base:
            out[f"{n}.parallel_efficiency"] = round(out[f"{n}.validations_per_s"] / (n * base), 3)
    return out


def profile(judged) -> dict:
    """Steps per validation, mean mj_step time and the stages' shares of the wall time."""
    seconds = Counter()
    for j in judged:
        seconds.update(j.verdict.seconds)
    steps = sum(j.verdict.sim_steps for j in judged)
    total = sum(seconds.values()) or 1.0
    sim = seconds["pregrasp"] + seconds["disturbance"] + seconds["squeeze"]
    return {"steps_per_validation": round(steps / max(len(judged), 1), 1),
            "mean_step_us": round(1e6 * sim / max(steps, 1), 2),
            **{f"share.{k}": round(v / total, 4) for k, v in sorted(seconds.items())}}


def compare_with_peer(judged, root: Path, verdicts_csv: Path, out_csv: str = "") -> dict:
    """Confusion counts of our verdicts against DexGraspBench's (``reference.*``); the grasps
    that differ go to ``out_csv`` with both sides' object motion."""
    agreement = grasp_io.compare_verdicts(judged, root, verdicts_csv)
    if out_csv and agreement.differing:
        with open(out_csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(agreement.differing[0]))
            w.writeheader()
            w.writerows(agreement.differing)
    return {"reference.agreement": round(100.0 * agreement.agreement, 2),
            "reference.ours_only": agreement.ours_only, "reference.peer_only": agreement.peer_only,
            "reference.peer_gsr": round(100.0 * agreement.peer_gsr, 2)}


if __name__ == "__main__":
    main()
