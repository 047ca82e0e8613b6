"""What a run runs with: the demo profile, the ``run`` section's checks, the resume fingerprint,
the device mesh and the library versions recorded in the manifest."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform

import numpy as np

from mjx_graspadmm.config import Config, ConfigError, to_dict

# run.scale=auto on a CPU-only machine with the built-in objects: a demo that finishes in a few
# minutes on 2 cores. Everything else (user objects, or any GPU) runs the config as given. The
# object size is the hand spec's ``demo_size`` (default 0.1, the middle of the paper's sizes).
DEMO_PROFILE = {
    "objects": {"sizes": (0.1,)},
    "init": {"hypotheses": 1024, "surface_points": 256, "attempts": 32},
}

# Settings that do not change any result (excluded from the resume fingerprint).
NON_RESULT_KEYS = {("run", "log_level"), ("run", "devices"), ("run", "progress"),
                   ("run", "overlap"), ("run", "output"), ("validate", "workers"),
                   ("objects", "cache_dir"), ("run", "render"), ("run", "coordinator")}

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")
SCALES = ("auto", "full")
MESH_AXIS = "candidates"


def config_fingerprint(cfg: Config) -> tuple[str, dict]:
    """(16-hex SHA-256 of the result-relevant settings, those settings as ``{"sec.key": v}``):
    two runs with the same fingerprint write the same files."""
    d = to_dict(cfg)
    rel = {f"{s}.{k}": v for s, sec in d.items() for k, v in sec.items()
           if (s, k) not in NON_RESULT_KEYS}
    return hashlib.sha256(json.dumps(rel, sort_keys=True).encode()).hexdigest()[:16], rel


def apply_profile(cfg: Config, profile: dict) -> Config:
    """``cfg`` with the ``{section: {key: value}}`` of ``profile`` replaced."""
    return dataclasses.replace(cfg, **{
        sec: dataclasses.replace(getattr(cfg, sec), **vals) for sec, vals in profile.items()})


def effective_config(cfg: Config, backend: str, objects_given: bool = False,
                     demo_size: float | None = None) -> tuple[Config, str]:
    """(config to run, profile note). See ``run.scale`` and :data:`DEMO_PROFILE`;
    ``demo_size``: the hand's demo object size (its spec's ``demo_size``), default 0.1."""
    if cfg.run.scale == "auto" and cfg.run.objects == "builtin" and not objects_given \
            and backend == "cpu":
        profile = dict(DEMO_PROFILE)
        if demo_size is not None:
            profile["objects"] = {"sizes": (float(demo_size),)}
        return apply_profile(cfg, profile), (
            "demo (run.scale=auto, built-in objects, CPU only): " + json.dumps(
                {f"{s}.{k}": v for s, d in profile.items() for k, v in d.items()}))
    return cfg, "full (config as given)"


def resolve_templates(cfg: Config, hand) -> Config:
    """``cfg`` with ``run.templates`` "auto" replaced by the hand spec's default templates, so
    the saved config and the resume fingerprint name what ran."""
    if cfg.run.templates.strip() != "auto":
        return cfg
    return dataclasses.replace(cfg, run=dataclasses.replace(
        cfg.run, templates=hand.default_templates))


def resolve_selection(cfg: Config, categories) -> Config:
    """``cfg`` with ``init.selection`` "auto" resolved for the run's template ``categories``:
    per_category when any is a taxonomy category (a type-aware run gives every category, and
    within it every grasp type, its share of the attempts, padded with rejected hypotheses as
    Dexonomy pads each template's run), else pooled."""
    if cfg.init.selection != "auto":
        return cfg
    typed = any(c != "fingertip" for c in categories)
    return dataclasses.replace(cfg, init=dataclasses.replace(
        cfg.init, selection="per_category" if typed else "pooled"))


def check_run_config(cfg: Config) -> None:
    """Range checks of the ``run`` section (ConfigError names the key)."""
    r = cfg.run
    if r.log_level.upper() not in LOG_LEVELS:
        raise ConfigError(f"run.log_level must be one of {LOG_LEVELS}, got {r.log_level!r}")
    if r.scale not in SCALES:
        raise ConfigError(f"run.scale must be one of {SCALES}, got {r.scale!r}")
    if r.devices < 0:
        raise ConfigError(f"run.devices must be >= 0 (0 = all), got {r.devices}")
    if not r.output.strip():
        raise ConfigError("run.output must not be empty")


def make_mesh(devices: int = 0):
    """A 1-D mesh over ``devices`` local devices (0 = all); None when only one is used."""
    import jax
    from jax.sharding import Mesh

    devs = jax.local_devices()
    if devices > len(devs):
        raise ConfigError(f"run.devices={devices}: only {len(devs)} local "
                          f"{devs[0].platform} device(s)")
    devs = devs[:devices or len(devs)]
    return Mesh(np.array(devs), (MESH_AXIS,)) if len(devs) > 1 else None


def versions() -> dict:
    """Versions of this package and of what its results depend on (for the manifest)."""
    import jax
    import mujoco

    from mjx_graspadmm import __version__
    return {"mjx_graspadmm": __version__, "mujoco": mujoco.__version__, "jax": jax.__version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "platform": platform.platform()}
