"""The grasp pipeline: objects x sizes -> initialise -> refine -> GPU filter -> CPU validation ->
dataset files (DESIGN §2, §8, §9).

Python API::

    from mjx_graspadmm import Pipeline
    from mjx_graspadmm.config import load_config
    summary = Pipeline(load_config(None, ["run.output=out/x"])).run()

One *unit* of work is one object at one size. Per unit:

1. initialise (``init.initialise``, jitted; its outputs are laid out over a
   ``jax.sharding.Mesh`` of ``run.devices`` local devices along the candidate axis);
2. refine in batches of ``admm.batch_size`` (``admm.Refiner`` or an injected ``refine_fn``;
   the candidate sharding is passed on as ``sharding=`` when the refiner accepts it);
3. candidates with a non-finite pose or metric are marked ``stage = "nan"``, those the refiner's
   filter rejected ``"gpu_filter"``; a batch whose refinement raises is marked
   ``"refine_error"`` -- none of them poisons the rest;
4. the survivors are validated on the CPU (``validate.Validator``) in a background thread while
   the main thread starts the next unit's GPU work;
5. the unit's ``.npz`` is written atomically, then the orbax checkpoint and the manifest.

Randomness of a unit comes only from ``dataset.unit_seed(run.seed, object hash, size)``, so the
order of the units and resuming do not change any result.

Resume: at start the output folder is scanned; a unit whose file is complete (readable, right
key) is never redone, whether or not the checkpoint recorded it (a kill between the two).
The orbax checkpoint holds the run state (done and failed units, seed, PRNG key data, elapsed
time); the files are the ground truth. A different result-relevant config in the same output
folder stops the run (exit 2) naming the keys that differ.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import inspect
import json
import logging
import os
import platform
import signal
import sys
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from mjx_graspadmm import dataset as ds
from mjx_graspadmm.config import Config, ConfigError, save_config, to_dict

log = logging.getLogger("mjx_graspadmm")

# run.scale=auto on a CPU-only machine with the built-in objects: a demo that finishes in a few
# minutes on 2 cores. Everything else (user objects, or any GPU) runs the config as given.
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
KILL_ENV = "MJX_GRASPADMM_KILL_AT"  # tests: "point:n" kills the process at the n-th `point`

RESULT_FIELDS = ("root_pos", "root_quat", "joints", "hand_points", "object_points",
                 "object_normals", "mask", "body_index", "template", "metric", "penetration",
                 "gpu_pass")
TRACE_FIELDS = ("residual", "metric", "penetration")
# Optional result fields (zeros when a refiner does not report them).
OPTIONAL_RESULT_FIELDS = {"gpu_cause": np.int32}


_INIT_FNS: dict = {}


class PipelineError(RuntimeError):
    """Bad input found before any work (exit status 2)."""


class OutputError(PipelineError):
    """The output cannot be written any more (disk full, quota, read-only, I/O error): the run
    stops at once (exit status 3). Every file already written is complete; resume continues."""


# Write errors that no retry of the same object-size can fix.
FATAL_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO})


def _fatal_write(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in FATAL_WRITE_ERRNOS


def _output_error(exc: OSError, out: Path) -> OutputError:
    where = exc.filename or out
    return OutputError(f"cannot write {where} ({exc.strerror or exc}); the run stopped, every "
                       "complete object-size is kept; free space and run the same command "
                       "again to resume")


# --------------------------------------------------------------------------- test hook

_hook_counts: dict = {}
_hook_lock = threading.Lock()


def kill_point(name: str) -> None:
    """``MJX_GRASPADMM_KILL_AT=name:n`` SIGKILLs this process at the n-th call with ``name``
    (the kill/resume tests); a no-op otherwise."""
    spec = os.environ.get(KILL_ENV)
    if not spec:
        return
    point, _, n = spec.partition(":")
    if point != name:
        return
    with _hook_lock:
        _hook_counts[name] = _hook_counts.get(name, 0) + 1
        if _hook_counts[name] >= int(n or 1):
            sys.stderr.flush()
            os.kill(os.getpid(), signal.SIGKILL)


# --------------------------------------------------------------------------- helpers

def config_fingerprint(cfg: Config) -> tuple[str, dict]:
    d = to_dict(cfg)
    rel = {f"{s}.{k}": v for s, sec in d.items() for k, v in sec.items()
           if (s, k) not in NON_RESULT_KEYS}
    return hashlib.sha256(json.dumps(rel, sort_keys=True).encode()).hexdigest()[:16], rel


def apply_profile(cfg: Config, profile: dict) -> Config:
    return dataclasses.replace(cfg, **{
        sec: dataclasses.replace(getattr(cfg, sec), **vals) for sec, vals in profile.items()})


def effective_config(cfg: Config, backend: str, objects_given: bool = False) -> tuple[Config, str]:
    """(config to run, profile note). See ``run.scale`` and :data:`DEMO_PROFILE`."""
    if cfg.run.scale == "auto" and cfg.run.objects == "builtin" and not objects_given \
            and backend == "cpu":
        return apply_profile(cfg, DEMO_PROFILE), (
            "demo (run.scale=auto, built-in objects, CPU only): " + json.dumps(
                {f"{s}.{k}": v for s, d in DEMO_PROFILE.items() for k, v in d.items()}))
    return cfg, "full (config as given)"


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


def _np(x):
    return np.asarray(x)


def _get(obj, name):
    if obj is None:
        return None
    if isinstance(obj, dict):
        return obj.get(name)
    return getattr(obj, name, None)


def result_to_numpy(res, n: int) -> dict:
    """A refiner's result (``admm.RefineResult`` or any object/dict with its fields) as numpy
    arrays cut to ``n`` candidates; traces as (K, n) (K = 0 when absent)."""
    out = {}
    for f in RESULT_FIELDS:
        v = _get(res, f)
        if v is None:
            raise ValueError(f"refine result has no field {f!r}")
        out[f] = _np(v)[:n]
    for f, dtype in OPTIONAL_RESULT_FIELDS.items():
        v = _get(res, f)
        out[f] = np.zeros(n, dtype) if v is None else _np(v)[:n].astype(dtype)
    traces = _get(res, "traces")
    for f in TRACE_FIELDS:
        v = _get(traces, f) if traces is not None else None
        for alt in (f"trace_{f}", f"{f}_trace"):
            if v is None:
                v = _get(res, alt)
        out[f"trace_{f}"] = (np.zeros((0, n), np.float32) if v is None
                             else np.asarray(v, np.float32).reshape(len(v), -1)[:, :n])
    return out


def unit_info(arrays) -> dict:
    """Manifest summary of one object-size: attempts, successes, GPU-filter survivors, stages."""
    stages: dict = {}
    for st in arrays["stage"]:
        stages[str(st)] = stages.get(str(st), 0) + 1
    return {"attempts": int(len(arrays["passed"])), "successes": int(np.sum(arrays["passed"])),
            "gpu_pass": int(np.sum(arrays["gpu_pass"])), "stages": dict(sorted(stages.items()))}


def _sig_accepts(fn, name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind == p.VAR_KEYWORD for p in params.values())


def versions() -> dict:
    import jax
    import mujoco

    from mjx_graspadmm import __version__
    return {"mjx_graspadmm": __version__, "mujoco": mujoco.__version__, "jax": jax.__version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "platform": platform.platform()}


# --------------------------------------------------------------------------- objects

@dataclasses.dataclass
class ObjectEntry:
    name: str
    sources: tuple
    content_hash: Optional[str]
    asset: object = None  # ObjectAsset, or None when it failed to load
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.asset is not None


@dataclasses.dataclass
class Unit:
    obj: ObjectEntry
    size: float

    @property
    def key(self) -> str:
        return ds.unit_relpath(self.obj.name, self.obj.content_hash, self.size)[
            len(ds.GRASP_DIR) + 1:-len(".npz")]

    @property
    def relpath(self) -> str:
        return ds.unit_relpath(self.obj.name, self.obj.content_hash, self.size)


@dataclasses.dataclass
class RunSummary:
    output: Path
    stats: dict
    table: str
    units_total: int
    units_done: int
    units_failed: dict
    objects_failed: dict
    elapsed_s: float


# --------------------------------------------------------------------------- run state

class RunState:
    """Done / failed units, seed and elapsed time; saved with orbax after every unit."""

    def __init__(self, out: Path, seed: int):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        if not log.isEnabledFor(logging.DEBUG):  # orbax logs every save at INFO through absl
            logging.getLogger("absl").setLevel(logging.WARNING)
        self.dir = out / "checkpoint"
        self.seed = seed
        self.done: dict[str, dict] = {}
        self.failed: dict[str, str] = {}
        self.elapsed_before = 0.0
        self.session_start = time.time()
        self.step = 0
        opts = ocp.CheckpointManagerOptions(max_to_keep=2, create=True,
                                            enable_async_checkpointing=False)
        self._mgr = ocp.CheckpointManager(self.dir.resolve(), options=opts)
        self._restore()

    def _restore(self):
        ocp = self._ocp
        step = self._mgr.latest_step()
        if step is None:
            return
        try:
            r = self._mgr.restore(step, args=ocp.args.Composite(
                meta=ocp.args.JsonRestore(), rng=ocp.args.StandardRestore()))
        except Exception as exc:  # the files are the ground truth; the checkpoint is a cache
            log.warning("checkpoint %s unreadable (%s); resuming from the dataset files",
                        self.dir, exc)
            return
        meta = r["meta"]
        self.step = step
        self.done = dict(meta.get("done", {}))
        self.failed = dict(meta.get("failed", {}))
        self.elapsed_before = float(meta.get("elapsed_s", 0.0))
        log.info("resuming: checkpoint step %d, %d object-sizes done", step, len(self.done))

    def elapsed(self) -> float:
        return self.elapsed_before + time.time() - self.session_start

    def save(self):
        import jax

        ocp = self._ocp
        self.step += 1
        key = np.asarray(jax.random.key_data(jax.random.PRNGKey(self.seed)))
        meta = {"seed": self.seed, "done": self.done, "failed": self.failed,
                "elapsed_s": self.elapsed()}
        self._mgr.save(self.step, args=ocp.args.Composite(
            meta=ocp.args.JsonSave(meta),
            rng=ocp.args.StandardSave({"base_key": key, "seed": np.int64(self.seed)})),
            force=True)
        self._mgr.wait_until_finished()

    def close(self):
        self._mgr.close()


# --------------------------------------------------------------------------- pipeline

class Pipeline:
    """Grasp synthesis for a set of objects with one hand (see the module docstring).

    ``cfg``: the requested config (``run.scale`` may shrink it, see :func:`effective_config`);
    ``hand``: a HandAsset (default: ``run.hand``); ``objects``: ObjectAssets (default:
    ``run.objects``); ``refine_fn(scaled_object, candidates[, sharding=...])`` returning an
    ``admm.RefineResult``-like object (default: ``admm.Refiner(hand, cfg).refine``).
    Bad config values, hand files, templates or object specs raise ConfigError / HandError /
    TemplateError / PipelineError here, before any work.
    """

    def __init__(self, cfg: Config | None = None, *, hand=None, objects: Sequence | None = None,
                 refine_fn: Callable | None = None, progress: bool | None = None):
        import jax

        from mjx_graspadmm import init
        from mjx_graspadmm.assets.hands import load_hand
        from mjx_graspadmm.assets.templates import load_templates, stack_templates

        from mjx_graspadmm import distributed

        cfg = distributed.resolve(cfg or Config())
        check_run_config(cfg)
        self.requested_cfg = cfg
        self.backend = jax.default_backend()
        self.cfg, self.profile = effective_config(cfg, self.backend, objects is not None)
        self.hand = hand if hand is not None else load_hand(cfg.run.hand)
        t = cfg.run.templates.strip()
        if t and Path(t).is_dir():
            tmpl = load_templates(self.hand, folder=t)
        else:
            tmpl = load_templates(self.hand, names=[s.strip() for s in t.split(",") if s.strip()]
                                  or None)
        self.templates = stack_templates(tmpl, self.hand)
        self.frames = init.template_frames(self.hand, self.templates)
        self.mesh = make_mesh(cfg.run.devices)
        self.sharding = None
        if self.mesh is not None:
            from jax.sharding import NamedSharding, PartitionSpec
            self.sharding = NamedSharding(self.mesh, PartitionSpec(MESH_AXIS))
        self._objects_given = objects
        self._object_paths = None
        if objects is None and cfg.run.objects != "builtin":
            from mjx_graspadmm.assets.objects import ObjectError, resolve_objects
            try:
                self._object_paths = resolve_objects(cfg.run.objects)
            except ObjectError as exc:
                raise ConfigError(f"run.objects: {exc}") from exc
            if not self._object_paths:
                raise ConfigError(f"run.objects: {cfg.run.objects}: no objects found")
        self._refine_fn = refine_fn
        self.progress = cfg.run.progress if progress is None else progress
        self.out = distributed.shard_output(cfg)  # run.output itself with one process
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ stages
    def refiner(self) -> Callable:
        if self._refine_fn is None:
            try:
                from mjx_graspadmm import admm
            except ImportError as exc:
                raise PipelineError(
                    "the ADMM refiner (mjx_graspadmm.admm) is missing; pass refine_fn= to "
                    f"Pipeline to run without it ({exc})") from exc
            self._refine_fn = admm.Refiner(self.hand, self.cfg).refine
        return self._refine_fn

    def load_objects(self) -> list[ObjectEntry]:
        """Every object; one that cannot be read becomes a failed entry with the reason."""
        from mjx_graspadmm.distributed import shard_slice

        if self._objects_given is not None:
            return [ObjectEntry(o.name, tuple(o.sources), o.content_hash, o)
                    for o in shard_slice(self._objects_given, self.cfg)]
        if self._object_paths is None:
            from mjx_graspadmm.assets.procedural import BUILTIN, builtin_object
            return [ObjectEntry(o.name, tuple(o.sources), o.content_hash, o)
                    for o in (builtin_object(n, self.cfg.objects)
                              for n in shard_slice(BUILTIN, self.cfg))]
        from mjx_graspadmm.assets.objects import load_object

        out = []
        for p in shard_slice(self._object_paths, self.cfg):
            name = p.stem if p.is_file() else p.name
            try:
                a = load_object(p, self.cfg.objects)
                out.append(ObjectEntry(a.name, tuple(a.sources), a.content_hash, a))
            except Exception as exc:  # noqa: BLE001 - any unreadable input is recorded
                h = ds.file_sha256(p) if p.is_file() else None
                reason = f"{type(exc).__name__}: {exc}"
                log.warning("object %s failed to load: %s", p, reason)
                out.append(ObjectEntry(name, (str(p),), h, None, reason))
        return out

    def _init_fn(self, n: int):
        """Jitted initialisation; outputs sharded over the mesh when ``n`` divides evenly."""
        import jax

        from mjx_graspadmm import init
        shard = self.sharding if (self.sharding is not None and n % self.mesh.size == 0) \
            else None
        key = (self.cfg.init, self.cfg.quality, shard)
        if key not in _INIT_FNS:  # shared by every Pipeline of this process
            c, q = self.cfg.init, self.cfg.quality
            f = lambda t, fr, sp, sn, com, k: init.initialise(t, fr, sp, sn, com, k, c, q)  # noqa
            _INIT_FNS[key] = jax.jit(f, out_shardings=shard) if shard else jax.jit(f)
        return _INIT_FNS[key]

    def initialise(self, scaled, seed: int):
        """Candidates (numpy pytree) for one object-size."""
        import jax
        import jax.numpy as jnp

        from mjx_graspadmm import init
        sp, sn = init.sample_surface(*scaled.surface(),
                                     self.cfg.init.surface_points, seed)
        cands = self._init_fn(self.cfg.init.attempts)(
            scaled.tensors.to_jax(), self.frames, sp, sn,
            jnp.asarray(scaled.center_of_mass, jnp.float32), jax.random.PRNGKey(seed))
        cands = init.with_hand_points(cands, self.templates)
        return jax.tree_util.tree_map(np.asarray, cands)

    def refine(self, scaled, cands) -> tuple[dict, np.ndarray]:
        """Refine in batches; returns (numpy result, refine_error mask). A batch whose refiner
        raises keeps its initial poses and is flagged."""
        import jax

        fn = self.refiner()
        n = len(cands.root_pos)
        d = self.mesh.size if self.mesh is not None else 1
        bs = min(self.cfg.admm.batch_size, n)
        bs = -(-bs // d) * d
        parts, errors = [], np.zeros(n, bool)
        kw = {"sharding": self.sharding} if (self.sharding is not None
                                              and _sig_accepts(fn, "sharding")) else {}
        want_required = _sig_accepts(fn, "required")
        for start in range(0, n, bs):
            real = np.arange(start, min(start + bs, n))
            idx = np.concatenate([real, np.full(bs - len(real), real[-1])])
            batch = jax.tree_util.tree_map(lambda a: a[idx], cands)
            batch = (jax.device_put(batch, self.sharding) if self.sharding is not None
                     else jax.device_put(batch))
            if want_required:  # (B, G) groups the template needs in contact
                kw["required"] = self.templates.required[cands.template[idx]]
            try:
                part = result_to_numpy(fn(scaled, batch, **kw), len(real))
            except Exception as exc:  # noqa: BLE001 - a failing batch must not stop the run
                log.error("refinement of %s size %s batch %d failed: %s", scaled.name,
                          scaled.size, start // bs, exc)
                part = _identity_result(jax.tree_util.tree_map(lambda a: a[real], cands))
                part["gpu_pass"] = np.zeros(len(real), bool)
                errors[real] = True
            parts.append(part)
        out = {}
        for k in parts[0]:
            axis = 1 if k.startswith("trace_") else 0
            ks = {p[k].shape[0] for p in parts} if axis else None
            if axis and len(ks) > 1:  # batches with different trace lengths: pad with NaN
                K = max(ks)
                parts_k = [np.concatenate([p[k], np.full((K - len(p[k]), p[k].shape[1]),
                                                         np.nan, np.float32)]) for p in parts]
            else:
                parts_k = [p[k] for p in parts]
            out[k] = np.concatenate(parts_k, axis=axis)
        return out, errors

    def validate(self, scaled, res: dict, errors: np.ndarray, cfg: Config | None = None):
        """Stage per candidate and the verdict arrays (numpy), CPU validation of survivors
        (``cfg``: another validation setting, e.g. a lower friction; default the run's)."""
        from mjx_graspadmm.validate import Grasps, Validator

        hand, cfg = self.hand, cfg or self.cfg
        n = len(res["root_pos"])
        nj, k = hand.num_joints, cfg.validate.pregrasp_waypoints
        G, nb = len(self.templates.group_names), len(hand.body_names)
        quat = res["root_quat"].astype(np.float64)
        finite = (np.isfinite(res["root_pos"]).all(1) & np.isfinite(quat).all(1)
                  & np.isfinite(res["joints"]).all(1) & np.isfinite(res["metric"])
                  & np.isfinite(res["penetration"]) & (np.linalg.norm(
                      np.nan_to_num(quat), axis=1) > 1e-6))
        gpu_pass = res["gpu_pass"].astype(bool) & finite & ~errors
        stage = np.where(~finite, "nan", np.where(errors, "refine_error",
                                                  np.where(~gpu_pass, "gpu_filter", "")))
        v = {
            "passed": np.zeros(n, bool), "stage": stage.astype("<U16"),
            "direction": np.full(n, "", "<U2"), "detail": np.full(n, "", "<U128"),
            "displacement_m": np.full(n, np.nan), "rotation_deg": np.full(n, np.nan),
            "val_metric": np.full(n, np.nan), "metric_reference": np.zeros(n, bool),
            "ho_penetration_m": np.full(n, np.nan), "hh_penetration_m": np.full(n, np.nan),
            "num_contacts": np.zeros(n, np.int32), "group_distances": np.full((n, G), np.nan),
            "contact_links": np.zeros((n, nb), bool),
            "squeeze_qpos": np.full((n, 7 + nj), np.nan),
            "pregrasp_qpos": np.full((n, k, 7 + nj), np.nan),
            "pregrasp_count": np.zeros(n, np.int32),
        }
        for i in np.nonzero(stage == "nan")[0]:
            v["detail"][i] = "non-finite pose or metric after refinement"
        for i in np.nonzero(stage == "refine_error")[0]:
            v["detail"][i] = "refinement of this batch raised an error (see the log)"
        todo = np.nonzero(gpu_pass)[0]
        if len(todo):
            val = Validator(hand, scaled.pieces, scaled.center_of_mass, cfg)
            q = quat[todo] / np.linalg.norm(quat[todo], axis=1, keepdims=True)
            grasps = Grasps(res["root_pos"][todo], q, res["joints"][todo])
            req = [[g for g, on in zip(self.templates.group_names,
                                       self.templates.required[t]) if on]
                   for t in res["template"][todo]]
            verdicts = val.validate(grasps, required_groups=req, workers=cfg.validate.workers)
            gidx = {g: j for j, g in enumerate(self.templates.group_names)}
            bidx = {b: j for j, b in enumerate(hand.body_names)}
            for i, vd in zip(todo, verdicts):
                v["passed"][i] = vd.passed
                v["stage"][i] = vd.stage
                v["direction"][i] = vd.direction or ""
                v["detail"][i] = vd.detail[:128]
                v["displacement_m"][i], v["rotation_deg"][i] = vd.displacement_m, vd.rotation_deg
                v["val_metric"][i], v["metric_reference"][i] = vd.metric, vd.metric_reference
                v["ho_penetration_m"][i] = vd.ho_penetration_m
                v["hh_penetration_m"][i] = vd.hh_penetration_m
                v["num_contacts"][i] = vd.num_contacts
                for g, dist in vd.group_distances.items():
                    if g in gidx:
                        v["group_distances"][i, gidx[g]] = dist
                for b in vd.contact_links:
                    if b in bidx:
                        v["contact_links"][i, bidx[b]] = True
                root = np.concatenate([res["root_pos"][i], quat[i] / np.linalg.norm(quat[i])])
                if vd.squeeze_joints is not None:
                    v["squeeze_qpos"][i] = np.concatenate([root, vd.squeeze_joints])
                if vd.pregrasp is not None:
                    p = np.asarray(vd.pregrasp)[:k]
                    v["pregrasp_qpos"][i, :len(p)] = p
                    v["pregrasp_count"][i] = len(p)
        return v

    # ------------------------------------------------------------------ unit arrays
    def unit_arrays(self, unit: Unit, seed: int, scaled, cands, res, errors, v) -> dict:
        hand, T = self.hand, self.templates
        quat = res["root_quat"].astype(np.float64)
        nrm = np.linalg.norm(quat, axis=1, keepdims=True)
        quat = np.where(nrm > 1e-6, quat / np.where(nrm > 1e-6, nrm, 1.0), quat)
        grasp = np.concatenate([res["root_pos"], quat, res["joints"]], 1)
        init_q = np.concatenate([cands.root_pos, cands.root_quat, cands.joints], 1)
        pieces = [np.asarray(p, np.float64) for p in scaled.pieces]
        tmpl = res["template"].astype(np.int32)
        return {
            "format": ds.FORMAT, "unit_key": unit.key, "object": unit.obj.name,
            "object_hash": unit.obj.content_hash, "size": float(unit.size),
            "seed": np.int64(seed), "run_seed": np.int64(self.cfg.run.seed),
            "config_hash": config_fingerprint(self.cfg)[0], "hand": hand.name,
            "joint_names": np.array(hand.joint_names), "body_names": np.array(hand.body_names),
            "group_names": np.array(T.group_names), "template_names": np.array(T.names),
            "grasp_qpos": grasp, "init_qpos": init_q.astype(np.float64),
            "squeeze_qpos": v["squeeze_qpos"], "pregrasp_qpos": v["pregrasp_qpos"],
            "pregrasp_count": v["pregrasp_count"],
            "template": tmpl, "template_name": np.array(T.names)[tmpl],
            "contact_body": res["body_index"].astype(np.int32),
            "contact_mask": res["mask"].astype(bool),
            "contact_hand_points": res["hand_points"].astype(np.float32),
            "contact_hand_normals": T.normals[tmpl].astype(np.float32),
            "contact_object_points": res["object_points"].astype(np.float32),
            "contact_object_normals": res["object_normals"].astype(np.float32),
            "metric": res["metric"].astype(np.float32),
            "penetration": res["penetration"].astype(np.float32),
            "gpu_pass": res["gpu_pass"].astype(bool), "refine_error": errors,
            "gpu_cause": res.get("gpu_cause", np.zeros(len(tmpl), np.int32)).astype(np.int32),
            "init_valid": cands.valid.astype(bool),
            "init_metric": cands.metric.astype(np.float32),
            "trace_residual": res["trace_residual"], "trace_metric": res["trace_metric"],
            "trace_penetration": res["trace_penetration"],
            "object_piece_vertices": np.concatenate(pieces, 0),
            "object_piece_sizes": np.array([len(p) for p in pieces], np.int32),
            "object_center_of_mass": np.asarray(scaled.center_of_mass, np.float64),
            **v,
        }

    # ------------------------------------------------------------------ manifest
    def manifest(self, objects: list[ObjectEntry], units: list[Unit], state: RunState,
                 files: dict) -> dict:
        fp, rel = config_fingerprint(self.cfg)
        hand = self.hand
        objs = []
        for o in objects:
            e = {"name": o.name, "sources": list(o.sources), "content_hash": o.content_hash}
            if not o.ok:
                e.update(status="failed", reason=o.reason, sizes={})
                objs.append(e)
                continue
            sizes = {}
            for u in units:
                if u.obj is not o:
                    continue
                tag = ds.size_tag(u.size)
                if u.key in state.done:
                    sizes[tag] = {"status": "done", "file": u.relpath, **state.done[u.key]}
                elif u.key in state.failed:
                    sizes[tag] = {"status": "failed", "reason": state.failed[u.key]}
                else:
                    sizes[tag] = {"status": "pending", "file": u.relpath}
            st = {s["status"] for s in sizes.values()}
            e.update(status="failed" if st == {"failed"} else "done" if st == {"done"} else
                     "partial" if "failed" in st and "pending" not in st else "pending",
                     sizes=sizes)
            objs.append(e)
        return {
            "format": ds.FORMAT, "versions": versions(), "seed": self.cfg.run.seed,
            "profile": self.profile, "config": to_dict(self.cfg), "config_hash": fp,
            "result_config": rel, "backend": self.backend,
            "devices": self.mesh.size if self.mesh is not None else 1,
            "hand": {"name": hand.name, "mjcf": str(hand.mjcf_path), "spec": str(hand.spec_path),
                     "mjcf_sha256": ds.file_sha256(hand.mjcf_path),
                     "spec_sha256": ds.file_sha256(hand.spec_path),
                     "root_body": hand.root_body, "joint_names": list(hand.joint_names),
                     "body_names": list(hand.body_names),
                     "groups": {g: list(b) for g, b in hand.groups.items()}},
            "templates": list(self.templates.names),
            "qpos_layout": "[x, y, z, qw, qx, qy, qz, joints in hand.joint_names order]; "
                           "object frame = world (object at the origin, identity pose)",
            "objects": objs,
            "units": {"total": len(units), "done": len(state.done), "failed": len(state.failed)},
            "elapsed_s": state.elapsed(),
            "files": files,
        }

    def _check_resume(self):
        old = ds.read_manifest(self.out)
        if old is None or "result_config" not in old:
            return
        fp, rel = config_fingerprint(self.cfg)
        if old.get("config_hash") == fp:
            return
        diff = sorted(k for k in set(rel) | set(old["result_config"])
                      if rel.get(k) != old["result_config"].get(k))
        raise PipelineError(
            f"{self.out} holds a run with a different config ({', '.join(diff)} differ); "
            "use another run.output or delete the folder")

    # ------------------------------------------------------------------ run
    def _check_output_path(self) -> None:
        """run.output must be (or become) a folder: not a file, not below a file."""
        out = self.out
        for p in (out, *out.parents):
            if p.exists() and not p.is_dir():
                what = "is a file" if p == out else f"lies below the file {p}"
                raise PipelineError(f"run.output {out} {what}; choose a folder")

    def _prepare_output(self) -> None:
        """Create run.output, or stop with a PipelineError naming the path when it cannot be
        written (permissions, read-only file system, no space)."""
        out = self.out
        probe = out / f".write-probe-{os.getpid()}"
        try:
            out.mkdir(parents=True, exist_ok=True)
            probe.write_bytes(b"probe")
        except OSError as exc:
            raise PipelineError(f"run.output {out}: cannot write there "
                                f"({exc.strerror or exc})") from exc
        finally:
            probe.unlink(missing_ok=True)

    def run(self) -> RunSummary:
        try:
            return self._run()
        except OSError as exc:
            if _fatal_write(exc):  # a manifest, checkpoint or stats write
                raise _output_error(exc, self.out) from exc
            raise

    def _run(self) -> RunSummary:
        cfg = self.cfg
        self._check_output_path()
        self._check_resume()
        self.refiner()  # a missing refiner stops the run before any file is written
        self._prepare_output()
        stale = ds.remove_stale_temp_files(self.out)
        if stale:
            log.info("removed %d stale temporary file(s) of an interrupted run", stale)
        save_config(cfg, self.out / "config.yaml")
        log.info("hand %s: %d joints, %d templates; profile: %s; backend %s, %d device(s)",
                 self.hand.name, self.hand.num_joints, len(self.templates.names), self.profile,
                 self.backend, self.mesh.size if self.mesh is not None else 1)
        objects = self.load_objects()
        units = [Unit(o, float(s)) for o in objects if o.ok for s in cfg.objects.sizes]
        state = RunState(self.out, cfg.run.seed)
        # The files are the ground truth: a complete file is done even if the checkpoint
        # missed it (killed in between); a recorded unit whose file is gone is redone.
        for u in units:
            path = ds.inside(self.out, u.relpath)
            if ds.verify_unit(path, u.key):
                if u.key not in state.done:  # written, but killed before the checkpoint
                    state.done[u.key] = unit_info(ds.load_unit(path))
                state.failed.pop(u.key, None)
            else:
                if path.exists():
                    log.warning("%s: incomplete or corrupt object-size file; recomputing it",
                                path)
                    path.unlink()
                state.done.pop(u.key, None)
        state.failed = {k: r for k, r in state.failed.items()
                        if k in {u.key for u in units}}
        files = {}
        self._write_manifest(objects, units, state, files)
        pending = [u for u in units if u.key not in state.done]
        log.info("objects: %d (%d failed to load); object-sizes: %d, %d already done",
                 len(objects), sum(not o.ok for o in objects), len(units),
                 len(units) - len(pending))
        bar = self._bar(len(units), len(units) - len(pending))
        counters = {"attempts": 0, "successes": 0, "t0": time.time()}
        try:
            pool = ThreadPoolExecutor(1, thread_name_prefix="validate") if cfg.run.overlap \
                else None
            queue: deque = deque()
            try:
                for u in pending:
                    gpu = self._gpu_stage(u, objects, units, state, files, bar)
                    if gpu is None:
                        continue
                    if pool is None:
                        self._cpu_stage(u, gpu, objects, units, state, files, bar, counters)
                        continue
                    while len(queue) >= 1:  # at most one unit validating behind the GPU
                        queue.popleft().result()
                    queue.append(pool.submit(self._cpu_stage, u, gpu, objects, units, state,
                                             files, bar, counters))
                while queue:
                    queue.popleft().result()
            finally:
                if pool is not None:
                    pool.shutdown(wait=True)
        finally:
            if bar is not None:
                bar.close()
        summary = self._finish(objects, units, state, files)
        state.close()
        return summary

    def _bar(self, total, done):
        if not self.progress:
            return None
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover - tqdm is a dependency
            return None
        return tqdm(total=total, initial=done, desc="object-sizes", unit="obj",
                    dynamic_ncols=True, file=sys.stderr)

    def _write_manifest(self, objects, units, state, files):
        with self._lock:
            ds.write_json_atomic(self.out / "manifest.json",
                                 self.manifest(objects, units, state, files))

    def _fail_unit(self, u, reason, objects, units, state, files):
        log.error("object %s size %s failed: %s", u.obj.name, u.size, reason)
        with self._lock:
            state.failed[u.key] = reason
            state.save()
            self._write_manifest(objects, units, state, files)

    def _gpu_stage(self, u: Unit, objects, units, state, files, bar):
        t0 = time.time()
        try:
            seed = ds.unit_seed(self.cfg.run.seed, u.obj.content_hash, u.size)
            scaled = u.obj.asset.scaled(u.size)
            cands = self.initialise(scaled, seed)
            res, errors = self.refine(scaled, cands)
        except PipelineError:
            raise
        except Exception as exc:  # noqa: BLE001 - recorded, the run goes on
            if _fatal_write(exc):
                raise _output_error(exc, self.out) from exc
            self._fail_unit(u, f"{type(exc).__name__}: {exc}", objects, units, state, files)
            return None
        log.debug("%s size %s: init + refine %.1f s", u.obj.name, u.size, time.time() - t0)
        return seed, scaled, cands, res, errors, time.time() - t0

    def _cpu_stage(self, u: Unit, gpu, objects, units, state, files, bar, counters):
        seed, scaled, cands, res, errors, t_gpu = gpu
        t0 = time.time()
        try:
            v = self.validate(scaled, res, errors)
            arrays = self.unit_arrays(u, seed, scaled, cands, res, errors, v)
            path = ds.inside(self.out, u.relpath)
            ds.save_npz_atomic(path, arrays, hook=lambda _: kill_point("unit_tmp_written"))
        except Exception as exc:  # noqa: BLE001
            if _fatal_write(exc):  # no other object-size could be written either
                raise _output_error(exc, self.out) from exc
            self._fail_unit(u, f"{type(exc).__name__}: {exc}", objects, units, state, files)
            return
        kill_point("unit_written")
        info = unit_info(arrays)
        n, ok = info["attempts"], info["successes"]
        with self._lock:
            state.done[u.key] = {**info, "seconds_gpu": round(t_gpu, 3),
                                 "seconds_cpu": round(time.time() - t0, 3)}
            state.failed.pop(u.key, None)
            state.save()
            kill_point("checkpoint_saved")
            self._write_manifest(objects, units, state, files)
            kill_point("manifest_written")
            counters["attempts"] += n
            counters["successes"] += ok
        log.info("%s size %s: %d/%d grasps passed (GPU filter kept %d)", u.obj.name,
                 ds.size_tag(u.size), ok, n, int(arrays["gpu_pass"].sum()))
        if bar is not None:
            dt = max(time.time() - counters["t0"], 1e-9)
            bar.set_postfix(attempts_s=f"{counters['attempts'] / dt:.2f}",
                            successes_s=f"{counters['successes'] / dt:.2f}")
            bar.update(1)

    def _finish(self, objects, units, state, files) -> RunSummary:
        from mjx_graspadmm import metrics

        records = []
        for u in units:
            if u.key in state.done:
                records.extend(ds.unit_records(ds.load_unit(ds.inside(self.out, u.relpath))))
        elapsed = state.elapsed()
        stats = metrics.summarize_by(records, elapsed) if records else {"all": {}}
        stats["failures"] = {
            "objects": {o.name: o.reason for o in objects if not o.ok},
            "object_sizes": dict(state.failed)}
        stats["elapsed_s"] = elapsed
        stats["profile"] = self.profile
        name = f"GraspADMM ({self.hand.name})"
        table = metrics.markdown_table({name: stats["all"]})
        md = [f"## {name}\n\n", f"profile: {self.profile}\n\n", table]
        if records:
            for key in ("object", "size", "template"):
                md.append(f"\n### by {key}\n\n")
                md.append(metrics.markdown_table(stats[f"by_{key}"]))
        if stats["failures"]["objects"] or stats["failures"]["object_sizes"]:
            md.append("\n### failures\n\n")
            for k, r in {**stats["failures"]["objects"],
                         **stats["failures"]["object_sizes"]}.items():
                md.append(f"- `{k}`: {r}\n")
        ds.write_json_atomic(self.out / "stats.json", stats)
        ds.write_text_atomic(self.out / "stats.md", "".join(md))
        files.update({"stats_json": "stats.json", "stats_md": "stats.md"})
        self._write_manifest(objects, units, state, files)
        return RunSummary(self.out, stats, table, len(units), len(state.done),
                          dict(state.failed), {o.name: o.reason for o in objects if not o.ok},
                          elapsed)


def _identity_result(cands) -> dict:
    """A RefineResult-like dict of the candidates themselves (no hand motion, rho = 0)."""
    n = len(cands.root_pos)
    return {"root_pos": _np(cands.root_pos), "root_quat": _np(cands.root_quat),
            "joints": _np(cands.joints), "hand_points": _np(cands.hand_points),
            "object_points": _np(cands.object_points),
            "object_normals": _np(cands.object_normals), "mask": _np(cands.mask),
            "body_index": _np(cands.body_index), "template": _np(cands.template),
            "metric": _np(cands.metric), "penetration": _np(cands.penetration),
            "gpu_pass": _np(cands.valid).astype(bool), "gpu_cause": np.zeros(n, np.int32),
            "trace_residual": np.zeros((0, n), np.float32),
            "trace_metric": np.zeros((0, n), np.float32),
            "trace_penetration": np.zeros((0, n), np.float32)}

