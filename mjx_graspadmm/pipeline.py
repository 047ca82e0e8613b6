"""The grasp pipeline: objects x sizes -> initialise -> refine -> GPU filter -> CPU validation ->
dataset files.

Python API::

    from mjx_graspadmm import Pipeline
    from mjx_graspadmm.config import load_config
    summary = Pipeline(load_config(None, ["run.output=out/x"])).run()

One *unit* of work is one object at one size. Per unit:

1. initialise (``init.initialise``, jitted; its outputs are laid out over a
   ``jax.sharding.Mesh`` of ``run.devices`` local devices along the candidate axis);
2. refine in batches of ``admm.batch_size`` (``admm.Refiner`` or an injected ``refine_fn``,
   the refiner protocol of :mod:`mjx_graspadmm.stages`; the candidate sharding is passed on);
3. candidates with a non-finite pose or metric are marked ``stage = "nan"``, those the refiner's
   filter rejected ``"gpu_filter"``; a batch whose refinement raises is marked
   ``"refine_error"`` -- none of them poisons the rest;
4. the survivors are validated on the CPU (``validate.Validator``) in a background thread while
   the main thread starts the next unit's GPU work;
5. the unit's ``.npz`` is written atomically, then the orbax checkpoint and the manifest.

Randomness of a unit comes only from ``dataset.unit_seed(run.seed, object hash, size)``; with
template bootstrapping (``templates.bootstrap``, :mod:`mjx_graspadmm.template_library`) unit k
also draws templates from the grasps of the finished units before k - 1 (rebuilt from their
files on resume), so resuming does not change any result; without it, neither does the order.

Resume: at start the output folder is scanned; a unit whose file is complete (readable, right
key) is never redone, whether or not the checkpoint recorded it (a kill between the two).
The orbax checkpoint holds the run state (:mod:`mjx_graspadmm.run_state`); the files are the
ground truth. A different result-relevant config in the same output
folder stops the run (exit 2) naming the keys that differ.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

import numpy as np

from mjx_graspadmm import dataset as ds
from mjx_graspadmm import report, schema, stages, template_library
from mjx_graspadmm.config import Config, ConfigError, save_config
from mjx_graspadmm.run_config import (MESH_AXIS, check_run_config, config_fingerprint,
                                      effective_config, make_mesh, resolve_selection,
                                      resolve_templates)
from mjx_graspadmm.run_state import (ObjectEntry, PipelineError,
                                     RunState, RunSummary, Unit, fatal_write, kill_point,
                                     output_error)

log = logging.getLogger("mjx_graspadmm")

_INIT_FNS: dict = {}


class Pipeline:
    """Grasp synthesis for a set of objects with one hand (see the module docstring).

    ``cfg``: the requested config (``run.scale`` may shrink it, see :func:`effective_config`);
    ``hand``: a HandAsset (default: ``run.hand``); ``objects``: ObjectAssets (default:
    ``run.objects``); ``refine_fn``: a refiner (the protocol of :mod:`mjx_graspadmm.stages`;
    default: ``admm.Refiner(hand, cfg).refine``).
    Bad config values, hand files, templates or object specs raise ConfigError / HandError /
    TemplateError / PipelineError here, before any work.
    """

    def __init__(self, cfg: Config | None = None, *, hand=None, objects: Sequence | None = None,
                 refine_fn: Callable | None = None, progress: bool | None = None):
        import jax

        from mjx_graspadmm.assets.hands import load_hand, validation_hand
        from mjx_graspadmm.assets.templates import run_templates, stack_templates

        from mjx_graspadmm import distributed

        cfg = distributed.resolve(cfg or Config())
        check_run_config(cfg)
        self.requested_cfg = cfg
        self.backend = jax.default_backend()
        self.hand = hand if hand is not None else load_hand(cfg.run.hand)
        self.cfg, self.profile = effective_config(cfg, self.backend, objects is not None,
                                                  self.hand.demo_size)
        validation_hand(self.hand, cfg.validate.hand_mjcf)  # a bad model stops here, not mid-run
        self.cfg = resolve_templates(self.cfg, self.hand)
        self.templates = stack_templates(run_templates(self.hand, self.cfg.run.templates),
                                         self.hand)
        self.cfg = resolve_selection(self.cfg, self.templates.categories)
        self.library = template_library.TemplateLibrary(self.hand, self.templates, self.cfg)
        self.mesh = make_mesh(cfg.run.devices)
        self.sharding = None
        if self.mesh is not None:
            from jax.sharding import NamedSharding, PartitionSpec
            self.sharding = NamedSharding(self.mesh, PartitionSpec(MESH_AXIS))
        self._objects_given = objects
        self._object_paths = None
        if objects is None and cfg.run.objects != "builtin":
            from mjx_graspadmm.assets.object_inputs import ObjectError, resolve_objects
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
        """The run's refiner: the one given, else the MJX ADMM refiner (compiled lazily)."""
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
            scaled.tensors.to_jax(), self.library.frames(), sp, sn,
            jnp.asarray(scaled.center_of_mass, jnp.float32), jax.random.PRNGKey(seed))
        cands = init.with_hand_points(cands, self.library.slots)
        return jax.tree_util.tree_map(np.asarray, cands)

    def refine(self, scaled, cands, refine_fn: Callable | None = None
               ) -> tuple[dict, np.ndarray]:
        """Refine in batches of ``admm.batch_size`` with ``refine_fn`` (default: the run's
        refiner); returns (numpy result, refine_error mask), see
        :func:`stages.refine_in_batches`."""
        return stages.refine_in_batches(
            refine_fn or self.refiner(), scaled, cands, lambda t: self.templates.required[t],
            self.cfg.admm.batch_size, self.sharding,
            self.mesh.size if self.mesh is not None else 1)

    def validate(self, scaled, res: dict, errors: np.ndarray, cfg: Config | None = None):
        """Stage per candidate and the verdict arrays (numpy), CPU validation of survivors
        (``cfg``: another validation setting, e.g. a lower friction; default the run's)."""
        return stages.validate_survivors(self.hand, self.templates, scaled, res, errors,
                                         cfg or self.cfg)

    def unit_arrays(self, unit: Unit, seed: int, scaled, cands, res, errors, v,
                    slot_info: dict | None = None) -> dict:
        """Every array of one object-size file (:func:`schema.unit_arrays`; ``slot_info``:
        the candidates' ``TemplateLibrary.slot_info``, taken at initialisation)."""
        return schema.unit_arrays(self.cfg, config_fingerprint(self.cfg)[0], self.hand,
                                  self.templates, unit, seed, scaled, cands, res, errors, v,
                                  slot_info or self.library.slot_info(cands.slot))

    def manifest(self, objects: list[ObjectEntry], units: list[Unit], state: RunState,
                 files: dict) -> dict:
        return report.manifest(self.cfg, self.hand, self.templates, self.profile, self.backend,
                               self.mesh.size if self.mesh is not None else 1, objects, units,
                               state, files, self.library.summary())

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
            if fatal_write(exc):  # a manifest, checkpoint or stats write
                raise output_error(exc, self.out) from exc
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
        if self.library.units:  # grown by an earlier run(): start from the run's templates
            self.library = template_library.TemplateLibrary(self.hand, self.templates, cfg)
        state = RunState(self.out, cfg.run.seed)
        self._reconcile(units, state)
        files = {}
        self._write_manifest(objects, units, state, files)
        pending = [u for u in units if u.key not in state.done]
        log.info("objects: %d (%d failed to load); object-sizes: %d, %d already done",
                 len(objects), sum(not o.ok for o in objects), len(units),
                 len(units) - len(pending))
        bar = self._bar(len(units), len(units) - len(pending))
        try:
            self._process(pending, objects, units, state, files, bar)
        finally:
            if bar is not None:
                bar.close()
        summary = self._finish(objects, units, state, files)
        state.close()
        return summary

    def _reconcile(self, units: list[Unit], state: RunState) -> None:
        """The files are the ground truth: a complete file is done even if the checkpoint
        missed it (killed in between); a recorded unit whose file is gone is redone."""
        for u in units:
            path = ds.inside(self.out, u.relpath)
            if ds.verify_unit(path, u.key):
                if u.key not in state.done:  # written, but killed before the checkpoint
                    state.done[u.key] = schema.unit_info(ds.load_unit(path))
                state.failed.pop(u.key, None)
            else:
                if path.exists():
                    log.warning("%s: incomplete or corrupt object-size file; recomputing it",
                                path)
                    path.unlink()
                state.done.pop(u.key, None)
        state.failed = {k: r for k, r in state.failed.items()
                        if k in {u.key for u in units}}

    def _process(self, pending: list[Unit], objects, units, state, files, bar) -> None:
        """GPU stage of each pending unit, then its CPU stage: with ``run.overlap`` in one
        background thread, at most one unit validating behind the GPU work. Before unit k's
        GPU stage the template library takes the grasps of the finished units before k - 1
        (waiting for such a unit's validation when a resumed run skipped the one between)."""
        counters = {"attempts": 0, "successes": 0, "t0": time.time()}
        pool = ThreadPoolExecutor(1, thread_name_prefix="validate") if self.cfg.run.overlap \
            else None
        queue: deque = deque()   # (unit index, future)
        index = {u.key: i for i, u in enumerate(units)}
        try:
            for u in pending:
                k = index[u.key]
                if self.library.grows:
                    while queue and queue[0][0] <= k - 2:
                        queue.popleft()[1].result()
                    self._grow_library(units, k - 1, state)
                gpu = self._gpu_stage(u, objects, units, state, files, bar)
                if gpu is None:
                    continue
                if pool is None:
                    self._cpu_stage(u, gpu, objects, units, state, files, bar, counters)
                    continue
                while len(queue) >= 1:  # at most one unit validating behind the GPU
                    queue.popleft()[1].result()
                queue.append((k, pool.submit(self._cpu_stage, u, gpu, objects, units, state,
                                             files, bar, counters)))
            while queue:
                queue.popleft()[1].result()
        finally:
            if pool is not None:
                pool.shutdown(wait=True)

    def _grow_library(self, units: list[Unit], stop: int, state: RunState) -> None:
        """Offer the template library the grasps of every finished unit of ``units[:stop]``
        it has not seen, in order (files are the ground truth, as on resume)."""
        for u in units[len(self.library.units):max(stop, 0)]:
            with self._lock:
                done = u.key in state.done
            if done:
                arrays = ds.load_unit(ds.inside(self.out, u.relpath))
                with self._lock:  # the validation thread writes the manifest, which reads it
                    self.library.add_unit(u.key, arrays)
            else:
                self.library.units.append(u.key)  # failed: never offered later either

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
            slot_info = self.library.slot_info(cands.slot)
            res, errors = self.refine(scaled, cands)
        except PipelineError:
            raise
        except Exception as exc:  # noqa: BLE001 - recorded, the run goes on
            if fatal_write(exc):
                raise output_error(exc, self.out) from exc
            self._fail_unit(u, f"{type(exc).__name__}: {exc}", objects, units, state, files)
            return None
        log.debug("%s size %s: init + refine %.1f s", u.obj.name, u.size, time.time() - t0)
        return seed, scaled, cands, res, errors, slot_info, time.time() - t0

    def _cpu_stage(self, u: Unit, gpu, objects, units, state, files, bar, counters):
        seed, scaled, cands, res, errors, slot_info, t_gpu = gpu
        t0 = time.time()
        try:
            v = self.validate(scaled, res, errors)
            arrays = self.unit_arrays(u, seed, scaled, cands, res, errors, v, slot_info)
            path = ds.inside(self.out, u.relpath)
            ds.save_npz_atomic(path, arrays, hook=lambda _: kill_point("unit_tmp_written"))
        except Exception as exc:  # noqa: BLE001
            if fatal_write(exc):  # no other object-size could be written either
                raise output_error(exc, self.out) from exc
            self._fail_unit(u, f"{type(exc).__name__}: {exc}", objects, units, state, files)
            return
        kill_point("unit_written")
        info = schema.unit_info(arrays)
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
        records = []
        for u in units:
            if u.key in state.done:
                records.extend(schema.unit_records(ds.load_unit(ds.inside(self.out, u.relpath))))
        elapsed = state.elapsed()
        stats, table = report.write_stats(self.out, f"GraspADMM ({self.hand.name})",
                                          self.profile, records, objects, state.failed,
                                          elapsed)
        files.update({"stats_json": "stats.json", "stats_md": "stats.md"})
        self._write_manifest(objects, units, state, files)
        return RunSummary(self.out, stats, table, len(units), len(state.done),
                          dict(state.failed), {o.name: o.reason for o in objects if not o.ok},
                          elapsed)
