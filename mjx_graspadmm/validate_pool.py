"""Forked process pool for the validation (filters, Clarabel QP, pregrasp and disturbance test).

These MuJoCo bindings were measured to hold the GIL in ``mj_step`` (no speed-up from threads),
so :meth:`mjx_graspadmm.validate.Validator.validate` judges a batch in forked processes: the
children inherit the compiled scenes and run MuJoCo and Clarabel only, never JAX. Each job goes
through a public method of the Validator: :meth:`Validator.judge_one` (the whole grasp, with the
QP in Clarabel) or :meth:`Validator.simulate_one` (the simulations, after a QP in JAX in the
parent).

A worker that dies (killed, out of memory, a crash in MuJoCo) breaks the pool: the grasps that
were being simulated at that moment (marked in shared memory) are retried once, each alone in a
fresh process, and recorded as ``validate_error`` if that process dies too; the grasps not yet
started go on in a fresh pool. The other grasps keep their verdicts.
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from mjx_graspadmm.validate import Grasps, Validator, Verdict


def default_workers(workers: int = 0) -> int:
    """``workers`` if > 0, else the cores this process may use."""
    if workers and workers > 0:
        return int(workers)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def simulate_in_processes(validator: Validator, grasps: Grasps, jobs: list, nproc: int,
                          method: str = "simulate_one") -> list[Verdict]:
    """``validator.<method>(grasps, *job)`` for every job (``job[1]`` its Verdict, the stand-in
    if the worker dies), in a forked pool of ``nproc`` processes (see the module docstring for
    what happens when a worker dies)."""
    global _ACTIVE
    ctx = multiprocessing.get_context("fork")
    started = ctx.RawArray("b", len(jobs))  # 1 = a worker began this grasp
    sims: list = [None] * len(jobs)

    def run_pool(indices, size):
        with ProcessPoolExecutor(size, mp_context=ctx) as procs:
            futures = {k: procs.submit(_simulate_job, k) for k in indices}
            for k, fut in futures.items():
                try:
                    sims[k] = fut.result()
                except BrokenProcessPool:
                    pass

    _ACTIVE = (validator, grasps, jobs, started, method)
    try:
        with warnings.catch_warnings():
            # Forking a process that has JAX threads: safe here, the children run
            # MuJoCo and Clarabel only (a QP in JAX runs in this process).
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.filterwarnings("ignore", message=".*os.fork.*", category=RuntimeWarning)
            pending = list(range(len(jobs)))
            for _ in range(3):  # a pool that dies with nothing started is retried twice
                run_pool(pending, min(nproc, len(pending)))
                lost = [k for k in pending if sims[k] is None]
                for k in (k for k in lost if started[k]):  # running when the pool died
                    started[k] = 0
                    run_pool([k], 1)
                    if sims[k] is None:
                        v = jobs[k][1]
                        v.stage = "validate_error"
                        v.detail = "the validation worker died twice on this grasp"
                        sims[k] = v
                pending = [k for k in lost if sims[k] is None]
                if not pending:
                    break
            for k in pending:
                v = jobs[k][1]
                v.stage, v.detail = "validate_error", "the validation pool kept dying"
                sims[k] = v
    finally:
        _ACTIVE = None
    return sims


_ACTIVE = None  # (Validator, Grasps, jobs, started flags, method) for forked workers


def _simulate_job(k: int):
    val, grasps, jobs, started, method = _ACTIVE
    started[k] = 1
    return getattr(val, method)(grasps, *jobs[k])
