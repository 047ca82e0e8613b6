"""The main job: ``python -m mjx_graspadmm.run [--config FILE] [section.key=value ...]``.

Stages built so far run for real on the configured hand and objects; the stages still missing
are reported by name and the command exits with status 3 instead of pretending to produce a
dataset. Bad input (config key/value, hand files) stops the run before any work, naming it.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from mjx_graspadmm.assets.hands import HandError, load_hand
from mjx_graspadmm.config import ConfigError, load_config, save_config

log = logging.getLogger("mjx_graspadmm")

# Pipeline stages not implemented yet, with the issue that delivers each.
MISSING_STAGES = [
    ("ADMM refinement on MJX", "issue 6"),
    ("pipeline wiring of initialisation -> refinement -> validation, dataset writer, resume, "
     "pictures", "issue 8"),
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mjx_graspadmm.run",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None, help="YAML config (default: built-in defaults "
                        "= configs/default.yaml)")
    parser.add_argument("overrides", nargs="*", help="section.key=value overrides")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config, args.overrides)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(level=cfg.run.log_level, format="%(asctime)s %(levelname)s %(message)s")
    try:
        hand = load_hand(cfg.run.hand)
    except HandError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(cfg.run.output)
    save_config(cfg, out / "config.yaml")
    log.info("hand %s: %d joints, %d contact candidates", hand.name, hand.num_joints,
             len(hand.candidate_names))
    objects = _load_objects(cfg)
    log.info("objects: %d loaded from %s", len(objects), cfg.run.objects)
    log.info("effective config saved to %s", out / "config.yaml")
    print("The grasp pipeline is not complete yet; these stages are not built:", file=sys.stderr)
    for stage, issue in MISSING_STAGES:
        print(f"  - {stage} ({issue})", file=sys.stderr)
    print("No dataset was written.", file=sys.stderr)
    return 3


def _load_objects(cfg):
    if cfg.run.objects == "builtin":
        from mjx_graspadmm.assets.procedural import builtin_objects
        return builtin_objects(cfg.objects)
    from mjx_graspadmm.assets.objects import load_objects
    return load_objects(cfg.run.objects, cfg.objects)


if __name__ == "__main__":
    sys.exit(main())
