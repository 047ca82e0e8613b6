"""Validation throughput and the BODex Shadow reference GSR.

    python bench/validate.py [--data ../shared/data] [--workers 0] [--limit 400]

Judges the 400 BODex Shadow grasps (Menagerie Shadow hand without wrist joints, DexGraspNet
objects) with the six-disturbance test and writes ``bench/results/validate.json`` (merged with an
existing file): ``reference.bodex_shadow_gsr`` (%), ``cpu<N>.validations_per_s`` (N = cores),
plus per-object GSR and the stage counts.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402

from mjx_graspadmm import grasp_io  # noqa: E402
from mjx_graspadmm.assets.hands import load_hand  # noqa: E402
from mjx_graspadmm.config import Config  # noqa: E402
from mjx_graspadmm.validate import default_workers  # noqa: E402


def _hardware() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--workers", type=int, default=0, help="0 = all cores")
    ap.add_argument("--limit", type=int, default=0, help="judge only the first N grasps")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "validate.json"))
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
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                                text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    out = Path(args.out)
    result = {}
    if out.is_file():
        try:
            result = json.loads(out.read_text())
        except json.JSONDecodeError:
            result = {}
    result.update({"command": " ".join([Path(sys.executable).name] + sys.argv),
                   "commit": commit,
                   "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                   "hardware": _hardware()})
    result.setdefault("figures", {}).update(figures)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(figures, indent=2))
    return result


if __name__ == "__main__":
    main()
