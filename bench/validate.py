"""Validation throughput and the BODex Shadow reference GSR.

    python bench/validate.py [--data ../shared/data] [--workers 0] [--limit 400]

Judges the 400 BODex Shadow grasps (Menagerie Shadow hand without wrist joints, DexGraspNet
objects) with the six-disturbance test and writes ``bench/results/validate.json`` (merged with an
existing file): ``reference.bodex_shadow_gsr`` (%), ``cpu<N>.validations_per_s`` (N = cores),
plus per-object GSR and the stage counts, and the grasp-by-grasp comparison with DexGraspBench's
own verdicts on the same 400 grasps (``reference_grasps/bodex_shadow_dexgraspbench_verdicts.csv``):
``reference.agreement`` (%), ``reference.ours_only`` (pass ours, fail theirs),
``reference.peer_only`` and ``reference.peer_gsr``. ``--disagreements CSV`` lists the grasps that
differ with both sides' object motion.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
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
    ap.add_argument("--disagreements", default="", metavar="CSV",
                    help="write the grasps whose verdict differs from DexGraspBench's")
    args = ap.parse_args(argv)
    data = Path(args.data)
    workers = default_workers(args.workers)
    with tempfile.TemporaryDirectory() as tmp:
        xml = grasp_io.menagerie_shadow_mjcf(data / "hands/shadow_hand/right_hand.xml", tmp)
        hand = load_hand(spec=REPO / "tests/data/shadow_menagerie.yaml", mjcf=xml)
        files = grasp_io.find_grasp_files(data / "reference_grasps/bodex_shadow")
        records = grasp_io.load_grasps(files)
        if args.limit:
            records = records[:args.limit]
        t0 = time.perf_counter()
        judged = grasp_io.judge_external(hand, records, data / "objects/dexgraspnet", Config(),
                                         workers=workers,
                                         hand_root_offset=grasp_io.BODEX_SHADOW_ROOT_OFFSET)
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
    verdicts_csv = data / "reference_grasps/bodex_shadow_dexgraspbench_verdicts.csv"
    if verdicts_csv.is_file():
        root = data / "reference_grasps/bodex_shadow"
        figures.update(compare_with_peer(judged, root, verdicts_csv, args.disagreements))
    print(json.dumps(figures, indent=2))
    print("wrote", write_results("validate", tag, figures, "cpu"))
    return figures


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
