"""Hands onboarded from their MJCF alone (issue 20): ``hand init --capsules`` on the MuJoCo
Menagerie LEAP, Allegro and Shadow models, each fitted model's deviation from its original
collision geometry, and the MJX rate of each against the built-in Allegro's.

For every hand: ``python -m mjx_graspadmm.hand init <xml> --capsules`` into a temp folder
(templates at the ``--apertures`` given, default ``mid``), then the refinement's vmapped step
of the optimisation scene over ``--worlds`` worlds (``mjx_graspadmm.hand.mjx_step_rate``; the scene
the refiner compiles, an object of 16 cube pieces), the built-in ``allegro_right`` timed the
same way on the same machine. The issue's speed bar is ≥ 70 % of the built-in Allegro's rate.

Writes bench/results/onboarding.json: ``<hand>.fit_max_mm``, ``<hand>.fit_mean_mm`` (the
original surface from the fit, the hand's largest and the mean of its links' means),
``<hand>.fit_back_mean_mm`` (the fit from the original), ``<hand>.excluded_pairs`` (in both
models) and ``<hand>.excluded_pairs_fitted_only``, ``<hand>.templates_written``,
``<backend>.<hand>.mjx_world_steps_per_s`` and ``<backend>.<hand>.mjx_rate_vs_allegro``, with
``<hand>`` one of ``allegro_right`` (built-in), ``leap_hand``, ``allegro_menagerie``,
``shadow_menagerie``.

    python bench/onboarding.py [--data ../shared/data] [--worlds 4096] [--primitives mixed]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402

from bench.common import write_results  # noqa: E402
from mjx_graspadmm import hand as hand_cli  # noqa: E402
from mjx_graspadmm.assets.capsule_fit import PRIMITIVES  # noqa: E402
from mjx_graspadmm.assets.hands import load_hand  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MENAGERIE = {"leap_hand": "hands/leap_hand/right_hand.xml",
             "allegro_menagerie": "hands/wonik_allegro/right_hand.xml",
             "shadow_menagerie": "hands/shadow_hand/right_hand.xml"}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--worlds", type=int, default=4096)
    ap.add_argument("--apertures", default="mid")
    ap.add_argument("--primitives", choices=PRIMITIVES, default="capsule",
                    help="the fit of hand init (figures of mixed under <hand>_mixed.*)")
    args = ap.parse_args(argv)
    backend = jax.default_backend()
    tag = "gpu" if backend == "gpu" else "cpu"
    figures = {}
    base = hand_cli.mjx_step_rate(load_hand("allegro_right"), args.worlds)
    figures[f"{tag}.allegro_right.mjx_world_steps_per_s"] = round(base, 1)
    tmp = Path(tempfile.mkdtemp(prefix="onboarding_"))
    for name, rel in MENAGERIE.items():
        xml = Path(args.data) / rel
        if not xml.is_file():
            print(f"skip {name}: {xml} absent")
            continue
        out = tmp / name
        hand_cli.main(["init", str(xml), "--out", str(out), "--name", name, "--capsules",
                       "--primitives", args.primitives, "--apertures", args.apertures,
                       "--design-starts", "4"])
        spec = out / f"{name}.yaml"
        name += "" if args.primitives == "capsule" else f"_{args.primitives}"
        fit = json.loads((out / "fit.json").read_text())
        figures.update({f"{name}.fit_max_mm": fit["max_mm"], f"{name}.fit_mean_mm": fit["mean_mm"],
                        f"{name}.fit_back_mean_mm": fit["back_mean_mm"],
                        f"{name}.excluded_pairs": len(fit["excluded_pairs"]),
                        f"{name}.excluded_pairs_fitted_only":
                            len(fit["excluded_pairs_fitted_only"]),
                        f"{name}.templates_written": len(list((out / "templates").glob("*.yaml")))})
        rate = hand_cli.mjx_step_rate(load_hand(spec=spec), args.worlds)
        figures[f"{tag}.{name}.mjx_world_steps_per_s"] = round(rate, 1)
        figures[f"{tag}.{name}.mjx_rate_vs_allegro"] = round(rate / base, 3)
    figures[f"{tag}.worlds"] = args.worlds
    print(json.dumps(figures, indent=2))
    # the command, commit and date of a mixed run are kept apart from the capsule run's
    prefix = tag if args.primitives == "capsule" else f"{tag}.{args.primitives}"
    print("wrote", write_results("onboarding", prefix, figures, backend))
    return figures


if __name__ == "__main__":
    main()
