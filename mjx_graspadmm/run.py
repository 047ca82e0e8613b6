"""The main job: ``python -m mjx_graspadmm.run [--config FILE] [section.key=value ...]``.

Runs :class:`mjx_graspadmm.pipeline.Pipeline` on ``run.objects`` with ``run.hand`` and writes the
dataset to ``run.output`` (see README, "Output format"). Running the same command again resumes.

Exit status: 0 done; 1 no object-size could be processed; 2 bad input found before any work
(config key or value, hand files, templates, object spec, the output folder, a different config
in the output folder, missing refiner) -- the message names it; 3 the output could not be
written any more (disk full, quota, read-only, I/O error): the run stopped with every complete
object-size kept, and the same command resumes it.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

from mjx_graspadmm.config import ConfigError, check_runtime, load_config

log = logging.getLogger("mjx_graspadmm")


def main(argv: list[str] | None = None, refine_fn=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mjx_graspadmm.run",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=None, help="YAML config (default: built-in defaults "
                        "= configs/default.yaml)")
    parser.add_argument("overrides", nargs="*", help="section.key=value overrides")
    args = parser.parse_args(argv)
    try:
        cfg = load_config(args.config, args.overrides)
        check_runtime(cfg)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    level = cfg.run.log_level.upper()
    logging.basicConfig(level=level if level in logging.getLevelNamesMapping() else "INFO",
                        format="%(asctime)s %(levelname)s %(message)s")
    if level != "DEBUG":  # library chatter (JAX's TPU/GPU probing, orbax, absl) only at DEBUG
        for name in ("jax", "jax._src", "absl", "orbax"):
            logging.getLogger(name).setLevel(logging.WARNING)
    import jax

    if not jax.config.jax_compilation_cache_dir:  # JAX_COMPILATION_CACHE_DIR wins when set
        jax.config.update("jax_compilation_cache_dir",
                          os.path.expanduser("~/.cache/mjx_graspadmm/jax"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    from mjx_graspadmm import distributed
    from mjx_graspadmm.assets.hands import HandError
    from mjx_graspadmm.assets.templates import TemplateError
    from mjx_graspadmm.pipeline import Pipeline
    from mjx_graspadmm.run_state import OutputError, PipelineError

    try:
        cfg = distributed.resolve(cfg)
        distributed.initialize(cfg)
        pipe = Pipeline(cfg, refine_fn=refine_fn)
        summary = pipe.run()
    except OutputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 3
    except (ConfigError, HandError, TemplateError, PipelineError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(summary.table)
    print(f"dataset: {summary.output} ({summary.units_done}/{summary.units_total} object-sizes; "
          f"stats in stats.md / stats.json)")
    if cfg.run.render > 0 and summary.units_done:
        _render(summary.output, cfg.run.render, cfg.run.render_backend)
    for name, reason in {**summary.objects_failed, **summary.units_failed}.items():
        print(f"failed: {name}: {reason}", file=sys.stderr)
    return 0 if summary.units_done else 1


def _render(run_dir, per_unit: int, backend: str) -> None:
    """Grasp PNGs and convergence plots into RUN_DIR/render, in a child process: MuJoCo picks
    its OpenGL backend (EGL / OSMesa) when first imported, which this process did long ago.
    Without OpenGL, "auto" draws with matplotlib; a failure is a warning, never a failed run."""
    import subprocess

    r = subprocess.run([sys.executable, "-m", "mjx_graspadmm.render", str(run_dir),
                        "--max", str(per_unit), "--backend", backend],
                       capture_output=True, text=True)
    print(r.stdout.strip().replace("images:", "pictures in render/: grasp images:"))
    if "drew with matplotlib" in r.stderr:
        log.debug("pictures: %s", r.stderr.strip())
    if r.returncode != 0 or "skipped" in r.stderr:
        log.warning("pictures: %s; `python -m mjx_graspadmm.render %s` retries",
                    (r.stderr.strip().splitlines() or ["failed"])[-1], run_dir)


if __name__ == "__main__":
    sys.exit(main())
