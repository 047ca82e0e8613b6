"""Ranges of the configuration keys (one rule per key of :mod:`mjx_graspadmm.config`) and the
constraints between keys, checked when a config is loaded; problems raise ``ConfigError``
naming the key and where it came from."""

from __future__ import annotations

import dataclasses
import typing
from typing import TYPE_CHECKING, Any, Sequence

if TYPE_CHECKING:
    from mjx_graspadmm.config import Config


class ConfigError(ValueError):
    """A configuration key or value is invalid; the message names it and its source."""


_ADMM_MODES = ("admm", "fixed_contact")
_MJX_IMPLS = ("jax", "warp")
RENDER_BACKENDS = ("auto", "mujoco", "matplotlib")
_LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and v == v and abs(v) != float("inf")


def _solref(v) -> bool:
    return all(_finite(x) and x > 0 for x in v)


def _solimp(v) -> bool:
    """MuJoCo solimp (dmin, dmax, width, midpoint, power): impedances in (0, 1), width >= 0,
    midpoint in (0, 1), power >= 1."""
    d0, d1, width, mid, power = v
    return (all(_finite(x) for x in v) and 0 < d0 < 1 and 0 < d1 < 1 and width >= 0
            and 0 < mid < 1 and power >= 1)


# (predicate, what the value must be) per kind of key.
_KINDS = {
    "pos": (lambda v: _finite(v) and v > 0, "finite and > 0"),
    "nonneg": (lambda v: _finite(v) and v >= 0, "finite and >= 0"),
    "rho": (lambda v: v == float("inf") or (_finite(v) and v >= 0), ">= 0 (or inf)"),
    "pos_inf": (lambda v: v == float("inf") or (_finite(v) and v > 0), "> 0 (or inf)"),
    "ge1": (lambda v: _finite(v) and v >= 1, "finite and >= 1"),
    "angle_deg": (lambda v: _finite(v) and 0 < v <= 180, "in (0, 180] degrees"),
    "int_pos": (lambda v: v > 0, "an integer > 0"),
    "int_nonneg": (lambda v: v >= 0, "an integer >= 0"),
    "int_any": (lambda v: True, "an integer"),
    "solref": (_solref, "(timeconst, dampratio), both finite and > 0"),
    "solimp": (_solimp, "(dmin, dmax, width, midpoint, power) with dmin, dmax, midpoint in "
               "(0, 1), width >= 0, power >= 1"),
    "sizes": (lambda v: len(v) > 0 and all(_finite(x) and x > 0 for x in v)
              and len(set(v)) == len(v), "a non-empty list of distinct sizes, each > 0"),
    "text": (lambda v: True, "a string"),
    "bool": (lambda v: True, "true or false"),
}


def _choice(*allowed):
    return (lambda v: v in allowed, f"one of {allowed}")


# Every key of every section has exactly one rule (tests/test_config.py holds the table
# complete): a kind from _KINDS or a (predicate, description) pair.
RULES: dict[str, Any] = {
    "objects.sizes": "sizes", "objects.num_pieces": "int_pos",
    "objects.gpu_max_hull_vertices": (lambda v: v >= 4, "an integer >= 4 (a tetrahedron)"),
    "objects.cpu_max_hull_vertices": (lambda v: v >= 4, "an integer >= 4 (a tetrahedron)"),
    "objects.max_faces": (lambda v: v >= 4, "an integer >= 4"),
    "objects.grid_resolution": "int_pos", "objects.max_faces_per_cell": "int_pos",
    "objects.grid_margin": "nonneg", "objects.coacd_threshold": "pos",
    "objects.cache_dir": "text", "objects.surface": _choice("auto", "mesh", "pieces"),
    "objects.surface_tolerance": "nonneg",
    "quality.num_edges": _choice(4, 8), "quality.loop_mu": "nonneg",
    "quality.loop_mu_t": "nonneg", "quality.loop_lb": "nonneg",
    "quality.loop_iterations": "int_pos", "quality.loop_warmup_iterations": "int_nonneg",
    "quality.filter_mu": "nonneg", "quality.filter_mu_t": "nonneg", "quality.filter_lb": "nonneg",
    "quality.filter_iterations": "int_pos", "quality.filter_warmup_iterations": "int_nonneg",
    "quality.filter_threshold": "nonneg",
    "scene.opt_timestep": "pos", "scene.opt_weld_torquescale": "pos",
    "scene.opt_weld_solimp": "solimp", "scene.opt_kp": "pos", "scene.joint_margin": "nonneg",
    "scene.opt_solver_iterations": "int_pos", "scene.opt_ls_iterations": "int_pos",
    "scene.hand_solref": "solref", "scene.hand_solimp": "solimp", "scene.eval_timestep": "pos",
    "scene.eval_kp": "pos", "scene.eval_noslip_iterations": "int_nonneg",
    "scene.eval_impratio": "pos", "scene.eval_weld_solimp": "solimp", "scene.object_mass": "pos",
    "scene.eval_hand_solref": "solref", "scene.eval_hand_solimp": "solimp",
    "scene.friction": "nonneg", "scene.torsional_friction": "nonneg",
    "scene.mjx_max_geom_pairs": "int_nonneg", "scene.mjx_max_contact_points": "int_pos",
    "scene.mjx_sphere_pairs": "int_nonneg", "scene.mjx_box_pairs": "int_nonneg",
    "scene.mjx_impl": _choice(*_MJX_IMPLS), "scene.mjx_object_inflation": "nonneg",
    "scene.mjx_capsule_spheres": "nonneg", "scene.mjx_self_collision_links": "int_nonneg",
    "init.surface_points": "int_pos", "init.rotations": "int_pos", "init.hypotheses": "int_pos",
    "init.align_steps": "int_nonneg", "init.align_lr": "pos", "init.attempts": "int_pos",
    "init.max_alignment_distance": "nonneg", "init.max_normal_misalignment": "nonneg",
    "init.max_penetration": "nonneg",
    "init.penetration_check": _choice("skeleton", "spheres"), "init.qp_threshold": "nonneg",
    "init.qp_mu": "nonneg", "init.qp_mu_t": "nonneg",
    "init.qp_iterations": "int_pos", "init.selection": _choice("auto", "pooled", "per_template",
                                                              "per_category"),
    "init.selection_pool": "nonneg", "init.fill": _choice("best", "random"),
    "admm.mode": _choice(*_ADMM_MODES), "admm.iterations": "int_pos", "admm.rho": "rho",
    "admm.step_size": "pos", "admm.substeps": "int_pos", "admm.spring_k": "pos",
    "admm.spring_update": _choice("substep", "step"), "admm.objective": _choice("e", "e2"),
    "admm.annealing": "bool", "admm.lambda_reset": "pos", "admm.palm_lambda_reset": "pos_inf",
    "admm.contact_distance": "nonneg",
    "admm.baseline_normal_k": "nonneg", "admm.baseline_tangential_k": "nonneg",
    "admm.baseline_iterations": "int_pos", "admm.baseline_tolerance": "nonneg",
    "admm.batch_size": "int_pos", "admm.gpu_max_penetration": "nonneg",
    "admm.gpu_max_sphere_penetration": "nonneg", "admm.gpu_max_metric": "rho",
    "templates.bootstrap": "bool", "templates.mode": _choice("orig", "real", "hybrid"),
    "templates.max_generations": "int_nonneg", "templates.buffer": "int_pos",
    "validate.contact_tolerance": "nonneg", "validate.disturbance_force": "nonneg",
    "validate.disturbance_duration": "pos", "validate.max_translation": "pos",
    "validate.max_rotation_deg": "angle_deg", "validate.squeeze_gain": "nonneg",
    "validate.pregrasp_margin": "pos", "validate.pregrasp_steps": "int_pos",
    "validate.pregrasp_waypoints": "int_pos", "validate.workers": "int_nonneg",
    "validate.penetration_tolerance": "nonneg", "validate.joint_limit_tolerance": "nonneg",
    "validate.pregrasp_substeps": "int_pos", "validate.approach_steps": "int_pos",
    "validate.approach_waypoints": "int_pos", "validate.check_every": "int_pos",
    "validate.early_stop_speed": "nonneg", "validate.rest_confirm_steps": "int_pos",
    "validate.approach": _choice("path", "straight"),
    "validate.borderline_band": "ge1", "validate.max_qp_contacts": "int_pos",
    "validate.squeeze_forces": _choice("clarabel", "jax"),
    "validate.qp_solver": _choice("clarabel", "jax"),
    "validate.hand_mjcf": "text", "validate.settle_steps": "int_nonneg",
    "validate.settle_press": "nonneg",
    "validate.external_max_penetration": "nonneg",
    "run.objects": (lambda v: bool(v.strip()), "a non-empty string"),
    "run.hand": (lambda v: bool(v.strip()), "a non-empty string"),
    "run.output": (lambda v: bool(v.strip()), "a non-empty path"),
    "run.seed": "int_nonneg", "run.devices": "int_nonneg",
    "run.log_level": (lambda v: v.upper() in _LOG_LEVELS, f"one of {_LOG_LEVELS}"),
    "run.templates": "text", "run.scale": _choice("auto", "full"), "run.overlap": "bool",
    "run.progress": "bool", "run.render": "int_nonneg",
    "run.render_backend": _choice(*RENDER_BACKENDS), "run.coordinator": "text",
    "run.num_processes": "int_any", "run.process_id": "int_any",
}


def _value(cfg: Config, key: str):
    sec, name = key.split(".")
    return getattr(getattr(cfg, sec), name)


def check_keys(cfg: Config, source: str, keys: Sequence[str] | None = None) -> None:
    """Range checks that types alone cannot express: each of ``keys`` ("section.key", default
    all) against its rule in RULES. All problems are reported at once."""
    problems = []
    if keys is None:
        keys = [f"{sec.name}.{f.name}" for sec in dataclasses.fields(cfg)
                for f in dataclasses.fields(getattr(cfg, sec.name))]
    for key in keys:
        rule = RULES[key]
        ok, what = _KINDS[rule] if isinstance(rule, str) else rule
        v = _value(cfg, key)
        if not ok(v):
            problems.append(f"{key} must be {what}, got {v!r}")
    if problems:
        raise ConfigError(f"{source}: " + "; ".join(problems))


# Keys that must not exceed another key: (key, its bound, why, or "").
AT_MOST = (
    ("quality.loop_warmup_iterations", "quality.loop_iterations", ""),
    ("quality.filter_warmup_iterations", "quality.filter_iterations", ""),
    ("init.attempts", "init.hypotheses", ": attempts are the best of the hypotheses"),
    ("validate.pregrasp_waypoints", "validate.pregrasp_steps", ""),
)


def check_relations(cfg: Config, source: str) -> None:
    """Constraints between keys, checked once the file and every override are applied."""
    problems = [f"{key} ({_value(cfg, key)}) must be <= {bound} ({_value(cfg, bound)}){why}"
                for key, bound, why in AT_MOST if _value(cfg, key) > _value(cfg, bound)]
    if problems:
        raise ConfigError(f"{source}: " + "; ".join(problems))


def check_runtime(cfg: Config) -> None:
    """Checks that need the environment, not just the values (run before any work)."""
    import importlib.util

    if cfg.scene.mjx_impl == "warp" and importlib.util.find_spec("warp") is None:
        raise ConfigError("scene.mjx_impl=warp needs the warp-lang package (pip install "
                          "warp-lang), which is not installed; use scene.mjx_impl=jax")


def coerce(value: Any, tp: Any, where: str) -> Any:
    """Convert a YAML value to the annotated type, or raise ConfigError naming ``where``."""
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        number = None
        if isinstance(value, (int, float)):
            number = float(value)
        elif isinstance(value, str):  # YAML 1.1 reads "1e3" and "inf" as strings
            try:
                number = float(value.strip().replace(".inf", "inf"))
            except ValueError:
                pass
        if number is not None and number == number:  # NaN is never a valid setting
            return number
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected a list of {len(args)} values, got {len(value)}")
        return tuple(coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    raise ConfigError(f"{where}: unsupported type {tp}")  # pragma: no cover - programming error
