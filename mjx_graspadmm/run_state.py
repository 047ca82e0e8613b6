"""A run's bookkeeping: its units of work, the orbax run state, the errors that stop a run and
the kill hook of the resume tests.

The orbax checkpoint holds the run state (done and failed units, seed, PRNG key data, elapsed
time); the dataset files are the ground truth, so a complete file the checkpoint missed counts
as done.
"""

from __future__ import annotations

import dataclasses
import errno
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import numpy as np

from mjx_graspadmm import dataset as ds

log = logging.getLogger("mjx_graspadmm")

KILL_ENV = "MJX_GRASPADMM_KILL_AT"  # tests: "point:n" kills the process at the n-th `point`


class PipelineError(RuntimeError):
    """Bad input found before any work (exit status 2)."""


class OutputError(PipelineError):
    """The output cannot be written any more (disk full, quota, read-only, I/O error): the run
    stops at once (exit status 3). Every file already written is complete; resume continues."""


# Write errors that no retry of the same object-size can fix.
FATAL_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO})


def fatal_write(exc: BaseException) -> bool:
    """True for a write error that no retry of the same object-size can fix."""
    return isinstance(exc, OSError) and exc.errno in FATAL_WRITE_ERRNOS


def output_error(exc: OSError, out: Path) -> OutputError:
    """The OutputError that stops the run for the fatal write error ``exc`` below ``out``."""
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


# --------------------------------------------------------------------------- units

@dataclasses.dataclass
class ObjectEntry:
    """One object of the run: its asset, or the reason it failed to load."""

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
    """One unit of work: an object at one size."""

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
    """What :meth:`Pipeline.run` returns: the output folder, statistics and failures."""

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
