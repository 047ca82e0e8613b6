"""Replay a finished run in DexGraspBench's own evaluator and compare verdicts grasp by grasp.

    python bench/replay.py RUN_DIR --dexgraspbench DIR [--python PY] [--hand allegro]
                           [--workers 2] [--label NAME] [--sample N] [--seed S]

Exports the run with ``python -m mjx_graspadmm.export --format dexgraspbench --all`` (no
conversion afterwards), puts the files at ``DIR/output/<exp>_<hand>/graspdata`` and runs the
evaluator as its README says (``python src/main.py task=eval exp_name=<exp> hand=<hand>``, from
``DIR`` with the interpreter ``PY`` of its own environment: it pins mujoco 3.3.2 and numpy
1.26). DexGraspBench is not a dependency: point ``--dexgraspbench`` at a checkout of
JYChen18/DexGraspBench @ 1e7a5a6f whose ``third_party/mujoco_menagerie`` holds the Menagerie
hands.

The comparison covers the attempts our validator simulated (stage ``ok`` or ``disturbance``:
they have our squeeze and pregrasp poses); attempts that our post-filters rejected before the
simulation have no squeeze pose to replay. Writes ``bench/results/replay.json`` under
``<hand>[.<label>].*``: ``agreement`` (%), ``ours_only`` (pass ours, fail theirs),
``peer_only``, ``ours_gsr`` and ``peer_gsr`` (% of the compared grasps), ``grasps``,
``peer_pene_over_1mm`` (our passing grasps that the peer measures penetrating the object by
more than 1 mm) and ``peer_pene_over_1mm_pct`` (% of our passing grasps), ``peer_pene_max_mm``;
``<hand>[.<label>].all_attempts.*``, the same over every exported attempt (a post-filter
rejection counts as our failure).

``--sample N`` judges a size-stratified random sample of N exported attempts (every attempt,
passed or not; the same number per size where a size has enough, seeded by ``--seed``) instead
of all of them. Every comparison is also written per size (``.size_<m>.*``) and, for objects of
the fixed splits of the shared objects (``bench/splits.py``), per split (``.split_<name>.*``,
and per split and size), each over all the judged attempts.

``--rejudge`` also runs our evaluator alone on the exported files (the six-disturbance test from
the files' own pregrasp / grasp / squeeze, no post-filters, as for the BODex reference grasps)
and compares it with the peer's on every exported grasp: ``<hand>.evaluator.*``, the evaluator
against the evaluator, apart from the run's post-filters.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402

from bench.common import write_results  # noqa: E402
from mjx_graspadmm import dataset as ds  # noqa: E402
from mjx_graspadmm import export, grasp_io  # noqa: E402

SIMULATED = ("ok", "disturbance")


def our_verdicts(run_dir: Path) -> dict:
    """relpath ``<object>/<scale folder>/<i>.npy`` -> (passed, stage) of every attempt."""
    out = {}
    for path in ds.find_units(run_dir):
        u = ds.load_unit(path)
        folder = f"{ds.safe_name(str(u['object']))}/{export.scale_folder(float(u['size']))}"
        for i, (ok, stage) in enumerate(zip(u["passed"], u["stage"])):
            out[f"{folder}/{i}.npy"] = (bool(ok), str(stage))
    return out


def stratified_sample(keys: list, n: int, seed: int) -> list:
    """``n`` of ``keys`` (``<object>/<scale folder>/<i>.npy``), as evenly over the scale folders
    as their counts allow (a size with fewer attempts than its share gives the rest to the
    others), drawn at random with ``seed``; all of them when ``n`` is 0 or not smaller."""
    if n <= 0 or n >= len(keys):
        return sorted(keys)
    rng = np.random.default_rng(seed)
    by_size: dict = {}
    for k in sorted(keys):
        by_size.setdefault(k.split("/")[1], []).append(k)
    pools = {s: list(rng.permutation(v)) for s, v in sorted(by_size.items())}
    take = {s: 0 for s in pools}
    left = n
    while left > 0:
        open_ = [s for s in pools if take[s] < len(pools[s])]
        share = max(left // len(open_), 1)
        for s in open_:
            add = min(share, len(pools[s]) - take[s], left)
            take[s] += add
            left -= add
    return sorted(k for s, v in pools.items() for k in v[:take[s]])


def size_of(key: str) -> str:
    """The object size (m, 2 decimals) of an exported key's scale folder ``scaleNNN_pose000``."""
    folder = key.split("/")[1]
    return f"{float(folder[5:].split('_')[0].replace('p', '.')) / 100:.2f}"


def grouped(ours: dict, peer: dict) -> dict:
    """:func:`compare` over every attempt, per size, per split and per split and size."""
    from bench.splits import split_of_object

    out = {}
    groups: dict = {}
    for k in ours:
        if k not in peer:
            continue
        sz, sp = size_of(k), split_of_object(k.split("/")[0])
        groups.setdefault(f"size_{sz}", []).append(k)
        if sp:
            groups.setdefault(f"split_{sp}", []).append(k)
            groups.setdefault(f"split_{sp}.size_{sz}", []).append(k)
    for g, keys in sorted(groups.items()):
        figs = compare({k: ours[k] for k in keys}, peer, simulated_only=False)
        figs.pop("differing")
        out.update({f"{g}.{k}": v for k, v in figs.items()})
    return out


def run_peer(dgb: Path, python: str, hand: str, grasp_dir: Path, workers: int) -> dict:
    """DexGraspBench's verdicts: relpath -> its evaluation dict (succ_flag, ho_pene, ...)."""
    exp = f"mjxreplay{os.getpid()}"
    save = dgb / "output" / f"{exp}_{hand}"
    save.mkdir(parents=True, exist_ok=False)
    (save / "graspdata").symlink_to(grasp_dir.resolve(), target_is_directory=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}
    env.pop("JAX_PLATFORMS", None)
    cmd = [python, "src/main.py", "task=eval", f"exp_name={exp}", f"hand={hand}",
           f"n_worker={workers}"]
    print("running", " ".join(cmd), "in", dgb, flush=True)
    subprocess.run(cmd, cwd=dgb, env=env, check=True)
    results = {}
    root = save / "evaluation"
    for p in glob.glob(str(root / "**" / "*.npy"), recursive=True):
        rel = Path(p).relative_to(root).as_posix()
        results[rel] = np.load(p, allow_pickle=True).item()
    return results


def compare(ours: dict, peer: dict, simulated_only: bool = True) -> dict:
    """The figures over the attempts our validator simulated (or, ``simulated_only=False``,
    every attempt: a post-filter rejection counts as our failure) that the peer evaluated."""
    keys = sorted(k for k, (_, stage) in ours.items()
                  if (stage in SIMULATED or not simulated_only) and k in peer)
    o = np.array([ours[k][0] for k in keys], bool)
    p = np.array([bool(peer[k]["succ_flag"]) for k in keys], bool)
    pene = np.array([float(peer[k].get("ho_pene", np.nan)) for k in keys])
    n = max(len(keys), 1)
    deep = o & (pene > 1e-3)
    c = grasp_io.confusion(o, p)
    return {"grasps": len(keys), "agreement": round(100.0 * c["agreement"], 2),
            "ours_only": c["ours_only"], "peer_only": c["peer_only"],
            "ours_gsr": round(100.0 * o.sum() / n, 2), "peer_gsr": round(100.0 * c["peer_gsr"], 2),
            "peer_pene_over_1mm": int(deep.sum()),
            "peer_pene_over_1mm_pct": round(100.0 * deep.sum() / max(o.sum(), 1), 2),
            "peer_pene_max_mm": round(1e3 * float(np.nanmax(np.where(o, pene, 0.0))), 3)
            if len(keys) else 0.0,
            "differing": [k for k, a, b in zip(keys, o, p) if a != b]}


def rejudge(files: list, run_dir: Path, peer: dict, out: Path, overrides=()) -> dict:
    """Our evaluator on the exported files against the peer's verdicts on the same files."""
    from collections import defaultdict

    from mjx_graspadmm import peer_frames
    from mjx_graspadmm.assets.hands import load_hand, validation_hand
    from mjx_graspadmm.config import load_config

    manifest = ds.read_manifest(run_dir) or {}
    h = manifest.get("hand", {})
    hand = (load_hand(spec=h["spec"], mjcf=h["mjcf"]) if h.get("spec")
            else load_hand("allegro_right"))
    cfg = load_config(run_dir / "config.yaml", overrides)
    hand = validation_hand(hand, cfg.validate.hand_mjcf)   # the model the run validated on
    records = grasp_io.load_grasps(files)
    by_root = defaultdict(list)
    for r, f in zip(records, files):
        by_root[Path(str(np.load(f, allow_pickle=True).item()["obj_path"])).parent].append(r)
    ours = {}
    for root, recs in by_root.items():
        for j in grasp_io.judge_external(hand, recs, root, cfg,
                                         hand_root_offset=peer_frames.root_offset(hand)):
            ours[Path(j.record.source).relative_to(out).as_posix()] = (j.verdict.passed, "ok")
    figs = compare(ours, peer)
    figs.pop("differing")
    return figs


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--dexgraspbench", required=True, help="DexGraspBench checkout (1e7a5a6f)")
    ap.add_argument("--python", default="python", help="the interpreter of its environment")
    ap.add_argument("--hand", default="allegro", help="its hand config name")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--label", default="")
    ap.add_argument("--out", default="", help="export folder (default RUN_DIR/export/replay)")
    ap.add_argument("--rejudge", action="store_true",
                    help="also judge the exported files with our evaluator alone")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="config overrides of that evaluator (on the run's config)")
    ap.add_argument("--sample", type=int, default=0,
                    help="judge a size-stratified sample of this many attempts (0 = all)")
    ap.add_argument("--seed", type=int, default=0, help="the sample's seed")
    args = ap.parse_args(argv)
    run_dir, dgb = Path(args.run_dir), Path(args.dexgraspbench).resolve()
    if not (dgb / "src" / "main.py").is_file():
        raise SystemExit(f"{dgb}: not a DexGraspBench checkout (no src/main.py)")
    out = Path(args.out) if args.out else run_dir / "export" / "replay"
    paths = export.export_run(run_dir, "dexgraspbench", out, include_all=True)
    print(f"exported {len(paths)} grasps to {out}", flush=True)
    judged_dir = out
    if args.sample:
        keys = [Path(p).relative_to(out).as_posix() for p in paths]
        chosen = stratified_sample(keys, args.sample, args.seed)
        judged_dir = out.parent / f"{out.name}_sample{args.sample}_seed{args.seed}"
        for k in chosen:   # links to the exported files: DexGraspBench globs this tree
            link = judged_dir / k
            link.parent.mkdir(parents=True, exist_ok=True)
            if not link.exists():
                link.symlink_to((out / k).resolve())
        paths = [out / k for k in chosen]
        print(f"judging a size-stratified sample of {len(chosen)} in {judged_dir}", flush=True)
    t0 = time.perf_counter()   # (the written object folders under out/objects hold no .npy)
    peer = run_peer(dgb, args.python, args.hand, judged_dir, args.workers)
    wall = time.perf_counter() - t0
    verdicts = our_verdicts(run_dir)
    figs = compare(verdicts, peer)
    differing = figs.pop("differing")
    prefix = args.hand + (f".{args.label}" if args.label else "")
    figures = {f"{prefix}.{k}": v for k, v in figs.items()}
    every = compare(verdicts, peer, simulated_only=False)
    every.pop("differing")
    figures.update({f"{prefix}.all_attempts.{k}": v for k, v in every.items()})
    figures.update({f"{prefix}.{k}": v for k, v in grouped(verdicts, peer).items()})
    figures[f"{prefix}.peer_seconds_per_grasp"] = round(wall / max(len(peer), 1), 3)
    if args.rejudge:
        figures.update({f"{prefix}.evaluator.{k}": v for k, v in
                        rejudge([Path(p) for p in paths], run_dir, peer, out, args.set).items()})
    print(json.dumps(figures, indent=2))
    print("differing:", *differing, sep="\n  ")
    print("wrote", write_results("replay", "cpu", figures, "cpu"))
    return figures


if __name__ == "__main__":
    main()
