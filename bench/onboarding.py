"""Hands onboarded from their MJCF alone (issue 20): ``hand init --capsules`` on the MuJoCo
Menagerie LEAP, Allegro and Shadow models, each fitted model's deviation from its original
collision geometry, and the MJX rate of each against the built-in Allegro's.

For every hand: ``python -m mjx_graspadmm.hand init <xml> --capsules`` into a temp folder
(templates at the ``--apertures`` given, default ``mid``), then the refinement's vmapped step
of the optimisation scene over ``--worlds`` worlds (``mjx_graspadmm.hand.mjx_step_rate``; the scene
the refiner compiles, an object of 16 cube pieces; ``--worlds 0`` skips it), the built-in
``allegro_right`` timed the same way on the same machine. One step from the open pose touches
nothing, so this rate does not rank the hands as refinement does; issue 20's speed bar (≥ 70 %
of the built-in Allegro's) is on the refine rate of ``--refine-batch`` below.

Writes bench/results/onboarding.json: ``<hand>.fit_max_mm``, ``<hand>.fit_mean_mm`` (the
original surface from the fit, the hand's largest and the mean of its links' means),
``<hand>.fit_back_mean_mm`` (the fit from the original), ``<hand>.excluded_pairs`` (in both
models) and ``<hand>.excluded_pairs_fitted_only``, ``<hand>.templates_written``,
``<backend>.<hand>.mjx_world_steps_per_s`` and ``<backend>.<hand>.mjx_rate_vs_allegro``, with
``<hand>`` one of ``allegro_right`` (built-in), ``leap_hand``, ``allegro_menagerie``,
``shadow_menagerie``.

With ``--refine-batch B`` it also times the whole refinement (``admm.Refiner.refine``, paper
defaults K = 50, S = 10, GPU filter included) of B candidates of the built-in mug at 0.1 m with
each hand's own fingertip templates: ``<backend>.<hand>.refined_candidates_per_s`` and
``<backend>.<hand>.refine_rate_vs_allegro`` (issue 20's bar: >= 0.7 at B = 4,096). Each hand
compiles in its own process, side by side; the timed calls take turns (a file lock), so no two
hands share the GPU while timed. ``--specs DIR`` takes the hands already onboarded in
DIR/<hand>/<hand>.yaml (``hand init`` is CPU work: minutes per hand) instead of running init.

``--gsr LABEL`` only collects: ``gpu.<hand>.gsr`` of an onboarded hand from the quality bench
run under that label (``python bench/quality.py --methods admm --set
run.hand=DIR/leap_hand.yaml --label leap_hand``: the 43 shared objects at the fingertip
templates), beside ``gpu.allegro_right.gsr`` from the quality bench's own run.

    python bench/onboarding.py [--data ../shared/data] [--worlds 4096] [--primitives mixed]
        [--specs DIR] [--refine-batch 4096]
    python bench/onboarding.py --gsr leap_hand
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from bench.common import mug_case, read_results, tile, write_results  # noqa: E402
from mjx_graspadmm import admm  # noqa: E402
from mjx_graspadmm import hand as hand_cli  # noqa: E402
from mjx_graspadmm.assets.capsule_fit import PRIMITIVES  # noqa: E402
from mjx_graspadmm.assets.hands import load_hand  # noqa: E402
from mjx_graspadmm.config import load_config  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MENAGERIE = {"leap_hand": "hands/leap_hand/right_hand.xml",
             "allegro_menagerie": "hands/wonik_allegro/right_hand.xml",
             "shadow_menagerie": "hands/shadow_hand/right_hand.xml"}


def refine_rate(spec: str, batch: int, lock: Path, hands: int) -> float:
    """Warm refined candidates/s of ``batch`` candidates of the mug case for the hand of
    ``spec`` (a spec YAML, or a built-in hand's name): compile and a first call; once all
    ``hands`` children are that far (:func:`mark_ready`), one timed call holding ``lock``."""
    cfg = load_config(None, [])
    hand = hand_of(spec)
    case = mug_case(cfg, hand)
    cands = tile(jax.jit(case.initialise)(jax.random.PRNGKey(0)), batch)
    req = case.templates.required[np.asarray(cands.template)]
    refiner = admm.Refiner(hand, cfg)
    t0 = time.perf_counter()
    refiner.refine(case.obj, cands, req)
    print(f"{hand.name}: compile + first call {time.perf_counter() - t0:.1f} s", flush=True)
    mark_ready(lock)
    while len(list(lock.parent.glob("ready_*"))) < hands:   # no first call on the GPU
        time.sleep(0.5)                                      # while one is timed
    with open(lock, "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)      # released when the file closes
        t0 = time.perf_counter()
        refiner.refine(case.obj, cands, req)
        return batch / (time.perf_counter() - t0)


def hand_of(spec: str):
    """The hand of a spec YAML's path, or of a built-in hand's name."""
    return load_hand(spec=spec) if spec.endswith(".yaml") else load_hand(spec)


def mark_ready(lock: Path) -> None:
    """This child is past its first call, or failed (so that the others do not wait)."""
    (lock.parent / f"ready_{os.getpid()}").touch()


def refine_rates(specs: dict[str, str], batch: int) -> dict[str, float]:
    """{hand: refined candidates/s} of :func:`refine_rate`, each hand in a child process (NaN
    where its child failed; its error is on stderr)."""
    lock = Path(tempfile.mkdtemp(prefix="onboarding_lock_")) / "timing"
    env = dict(os.environ, XLA_PYTHON_CLIENT_PREALLOCATE="false")   # the hands share the GPU
    procs = {name: subprocess.Popen([sys.executable, __file__, "--refine-child", spec,
                                     "--refine-batch", str(batch), "--lock", str(lock),
                                     "--hands", str(len(specs))],
                                    stdout=subprocess.PIPE, text=True, env=env)
             for name, spec in specs.items()}
    rates = {}
    for name, proc in procs.items():
        out = proc.communicate()[0]
        print(out, end="", flush=True)
        found = [line.split()[1] for line in out.splitlines() if line.startswith("REFINE_RATE ")]
        rates[name] = float(found[-1]) if found and proc.returncode == 0 else float("nan")
    return rates


def onboard(name: str, xml: Path, args, tmp: Path) -> Path:
    """The spec of ``name``: DIR/<name>/<name>.yaml of ``--specs`` if there, else written now by
    ``hand init --capsules`` into ``tmp``."""
    if args.specs and (Path(args.specs) / name / f"{name}.yaml").is_file():
        return Path(args.specs) / name / f"{name}.yaml"
    out = tmp / name
    hand_cli.main(["init", str(xml), "--out", str(out), "--name", name, "--capsules",
                   "--primitives", args.primitives, "--apertures", args.apertures,
                   "--design-starts", "4"])
    return out / f"{name}.yaml"


def fit_figures(name: str, spec: Path) -> dict:
    fit = json.loads((spec.parent / "fit.json").read_text())
    return {f"{name}.fit_max_mm": fit["max_mm"], f"{name}.fit_mean_mm": fit["mean_mm"],
            f"{name}.fit_back_mean_mm": fit["back_mean_mm"],
            f"{name}.excluded_pairs": len(fit["excluded_pairs"]),
            f"{name}.excluded_pairs_fitted_only": len(fit["excluded_pairs_fitted_only"]),
            f"{name}.templates_written": len(list((spec.parent / "templates").glob("*.yaml")))}


def collect_gsr(label: str) -> dict:
    """``gpu.<label>.gsr`` and ``gpu.allegro_right.gsr`` (ADMM) from bench/results/quality.json
    into onboarding.json, with the attempts each was measured at."""
    quality_json = read_results("quality")
    quality, figures = quality_json["figures"], {}
    for hand, key in ((label, f"gpu.{label}.methods"), ("allegro_right", "gpu.methods")):
        admm_figures = quality[key]["admm"]
        figures[f"gpu.{hand}.gsr"] = admm_figures["gsr"]
        figures[f"gpu.{hand}.osr"] = admm_figures["osr"]
        figures[f"gpu.{hand}.gsr_attempts"] = admm_figures["attempts"]
    print(json.dumps(figures, indent=2))
    print("wrote", write_results("onboarding", "gpu.gsr", figures, "gpu",
                                 measured_on=quality_json["hardware"].get(f"gpu.{label}")))
    return figures


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--worlds", type=int, default=4096)
    ap.add_argument("--apertures", default="mid")
    ap.add_argument("--primitives", choices=PRIMITIVES, default="capsule",
                    help="the fit of hand init (figures of mixed under <hand>_mixed.*)")
    ap.add_argument("--specs", default="", help="hands onboarded already: DIR/<hand>/<hand>.yaml")
    ap.add_argument("--refine-batch", type=int, default=0,
                    help="also time the refinement of B candidates per hand (0: not)")
    ap.add_argument("--gsr", default="", metavar="LABEL",
                    help="only collect gpu.<LABEL>.gsr from bench/results/quality.json")
    ap.add_argument("--refine-child", default="", help=argparse.SUPPRESS)
    ap.add_argument("--lock", default="", help=argparse.SUPPRESS)
    ap.add_argument("--hands", type=int, default=1, help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    if args.refine_child:
        try:
            rate = refine_rate(args.refine_child, args.refine_batch, Path(args.lock), args.hands)
        finally:
            mark_ready(Path(args.lock))
        print(f"REFINE_RATE {rate}")
        return {}
    if args.gsr:
        return collect_gsr(args.gsr)
    backend = jax.default_backend()
    tag = "gpu" if backend == "gpu" else "cpu"
    # the command, commit and date of a mixed run are kept apart from the capsule run's
    prefix = tag if args.primitives == "capsule" else f"{tag}.{args.primitives}"
    figures = {}
    tmp = Path(tempfile.mkdtemp(prefix="onboarding_"))
    specs = {"allegro_right": "allegro_right"}
    for name, rel in MENAGERIE.items():
        xml = Path(args.data) / rel
        if not xml.is_file():
            print(f"skip {name}: {xml} absent")
            continue
        spec = onboard(name, xml, args, tmp)
        name += "" if args.primitives == "capsule" else f"_{args.primitives}"
        figures.update(fit_figures(name, spec))
        specs[name] = str(spec)
    if args.refine_batch:   # first: the children compile while this process holds no GPU
        rates = refine_rates(specs, args.refine_batch)
        for name, rate in rates.items():
            figures[f"{tag}.{name}.refined_candidates_per_s"] = round(rate, 1)
            figures[f"{tag}.{name}.refine_rate_vs_allegro"] = round(
                rate / rates["allegro_right"], 3)
        figures[f"{tag}.refine_batch"] = args.refine_batch
        write_results("onboarding", prefix, figures, backend)   # kept if the rest is cut short
    if args.worlds:
        steps = {name: hand_cli.mjx_step_rate(hand_of(spec), args.worlds)
                 for name, spec in specs.items()}
        for name, rate in steps.items():
            figures[f"{tag}.{name}.mjx_world_steps_per_s"] = round(rate, 1)
            if name != "allegro_right":
                figures[f"{tag}.{name}.mjx_rate_vs_allegro"] = round(
                    rate / steps["allegro_right"], 3)
        figures[f"{tag}.worlds"] = args.worlds
    print(json.dumps(figures, indent=2))
    print("wrote", write_results("onboarding", prefix, figures, backend))
    return figures


if __name__ == "__main__":
    main()
