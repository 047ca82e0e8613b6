"""Throughput on one machine: GPU (MJX) refinement against the same ADMM algorithm on CPU
MuJoCo using every core of the same machine (bench/cpu_admm.py), same inputs, one run.

Inputs: the initialisation of the built-in mug at 0.1 m (fingertip templates), tiled to B.
For each B: refined candidates/s of ``admm.Refiner.refine`` (K, S as given; compile excluded),
the GPU-filter pass fraction, and validated successes/s of the whole pipeline at that rate:
``min(refined/s x pass fraction, validations/s) x success fraction``, the validation rate and
success fraction measured on a sample of the GPU survivors with every core. The CPU-MuJoCo
implementation (bench/cpu_admm.py) refines ``--cpu-per-worker`` of the same candidates in each of
``--workers`` processes, one per core, and once in one process: their ratio per process is the
parallel efficiency (the same load per core).
Stage breakdown per refined candidate: initialisation, refinement (GPU, with the GPU filter),
CPU validation, I/O (writing the object-size file); bench/admm.py splits the refinement further
into QP, projection and mjx.step.

Writes bench/results/throughput.json: ``<backend>.refined_candidates_per_s`` (best B),
``<backend>.by_batch``, ``<backend>.cpu_mujoco_candidates_per_s``, ``cpu<N>.parallel_efficiency``
(N = worker processes), ``gpu_over_cpu_ratio``
(GPU only), ``<backend>.stages_s_per_candidate``; ``<backend>.compile_s`` (first call minus a
warm call at B = 4,096, else the largest B; per B in ``compile_s_by_batch``), compiled cold into
a new persistent-cache folder, and ``<backend>.cached_start_s``: seconds from launching the
script again in a fresh process on that cache to its first refined batch of that B.

    python bench/throughput.py [--batches 1024 4096 16384] [--cpu-per-worker 16] [--workers N]
    python bench/throughput.py --cpu-only [--workers N]   # the CPU-MuJoCo figures alone
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from bench.common import mug_case, tile, write_results  # noqa: E402
from bench.cpu_admm import ParallelCpuAdmm  # noqa: E402
from mjx_graspadmm import admm  # noqa: E402
from mjx_graspadmm import dataset as ds  # noqa: E402
from mjx_graspadmm.config import load_config  # noqa: E402
from mjx_graspadmm.validate import Grasps, Validator  # noqa: E402
from mjx_graspadmm.validate_pool import default_workers  # noqa: E402


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=None)
    ap.add_argument("--cpu-per-worker", type=int, default=16,
                    help="CPU-MuJoCo candidates per worker process")
    ap.add_argument("--workers", type=int, default=0,
                    help="CPU-MuJoCo worker processes (0 = all cores)")
    ap.add_argument("--cpu-only", action="store_true",
                    help="only the CPU-MuJoCo rate and parallel efficiency (cpu<N>.*)")
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--substeps", type=int, default=10)
    ap.add_argument("--validate", type=int, default=256,
                    help="GPU survivors validated (timed warm, after one grasp per worker)")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    ap.add_argument("--cache-dir", default="",
                    help="JAX persistent compile cache (default: a new empty folder, so the "
                         "first compile is cold and the cached start reads only this run's)")
    ap.add_argument("--first-batch", type=int, default=0, metavar="B",
                    help="internal: refine one batch of B and print when it is done")
    return ap.parse_args(argv)


def timed_initialisation(case, cfg):
    """(base candidates, initialisation seconds per candidate); the compile is excluded."""
    init_fn = jax.jit(case.initialise)
    jax.block_until_ready(init_fn(jax.random.PRNGKey(0)))
    t0 = time.perf_counter()
    base = jax.block_until_ready(init_fn(jax.random.PRNGKey(0)))
    return base, (time.perf_counter() - t0) / cfg.init.attempts


def refine_rates(refiner, case, base, batches, backend):
    """Refined candidates/s and GPU-filter pass fraction per B (keyed by str(B)), and the
    result at the fastest B. Writes ``by_batch`` after every B: a run cut short keeps it."""
    templates, obj = case.templates, case.obj
    by_batch, pass_frac, compile_s, res_best = {}, {}, {}, None
    for B in batches:
        cands = tile(base, B)
        req = templates.required[np.asarray(cands.template)]
        t0 = time.perf_counter()
        refiner.refine(obj, cands, req)                           # compile
        first = time.perf_counter() - t0
        print(f"{backend} B={B}: compile + first run {first:.1f} s", flush=True)
        t0 = time.perf_counter()
        res = refiner.refine(obj, cands, req)
        dt = time.perf_counter() - t0
        compile_s[str(B)] = first - dt
        by_batch[str(B)] = B / dt
        pass_frac[str(B)] = float(np.mean(res.gpu_pass))
        res_best = res if res_best is None or B / dt >= max(by_batch.values()) else res_best
        print(f"{backend} B={B}: {B / dt:.1f} refined candidates/s "
              f"(gpu_pass {pass_frac[str(B)]:.2f})", flush=True)
        write_results("throughput", backend, {f"{backend}.by_batch": dict(by_batch),
                                              f"{backend}.compile_s_by_batch": dict(compile_s)},
                      backend)
    return by_batch, pass_frac, compile_s, res_best


def cached_start_seconds(args, batch: int) -> float:
    """Seconds from launching this script again (``--first-batch``: a fresh process, the
    same JAX persistent cache) to its first refined batch of ``batch`` candidates: the start a
    user sees on a second run. NaN (and the child's error printed) if the child failed."""
    import os
    import subprocess

    env = dict(os.environ, XLA_PYTHON_CLIENT_PREALLOCATE="false")  # this process holds memory
    cmd = [sys.executable, __file__, "--first-batch", str(batch), "--cache-dir", args.cache_dir,
           "--iterations", str(args.iterations), "--substeps", str(args.substeps),
           "--set", *args.set]
    launched = time.time()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    for line in r.stdout.splitlines():
        if line.startswith("FIRST_BATCH_AT "):
            return float(line.split()[1]) - launched
    print("cached start failed:", r.stderr[-2000:], flush=True)
    return float("nan")


def first_batch(cfg, case, batch: int) -> None:
    """``--first-batch``: initialise, refine one batch and print the wall clock time."""
    init_fn = jax.jit(case.initialise)
    cands = tile(init_fn(jax.random.PRNGKey(0)), batch)
    req = case.templates.required[np.asarray(cands.template)]
    res = admm.Refiner(case.hand, cfg).refine(case.obj, cands, req)
    jax.block_until_ready(res.joints)
    print(f"FIRST_BATCH_AT {time.time():.3f}", flush=True)


def validation_rate(res, case, cfg, limit):
    """(validations/s, success fraction, number validated) of the CPU validation with every
    core on the first ``limit`` GPU survivors of ``res``, warm: one untimed batch of one
    grasp per worker goes first, so the timed batch pays neither the filter QP's compile nor
    the first scene touches (as in a run, where the validation serves many object-sizes)."""
    hand, templates, obj = case.hand, case.templates, case.obj
    idx = np.nonzero(res.gpu_pass)[0][:limit]
    val = Validator(hand, obj.pieces, obj.center_of_mass, cfg)
    q = res.root_quat[idx] / np.linalg.norm(res.root_quat[idx], axis=1, keepdims=True)
    req_names = [[g for g, on in zip(templates.group_names, templates.required[t]) if on]
                 for t in res.template[idx]]
    grasps, workers = Grasps(res.root_pos[idx], q, res.joints[idx]), default_workers(0)
    warm = np.arange(min(workers, len(idx)))
    val.validate(grasps.subset(warm), required_groups=[req_names[i] for i in warm],
                 workers=workers)
    t0 = time.perf_counter()
    verdicts = val.validate(grasps, required_groups=req_names, workers=workers)
    t_val = time.perf_counter() - t0
    val_per_s = len(idx) / t_val if len(idx) else float("nan")
    success = float(np.mean([v.passed for v in verdicts])) if verdicts else 0.0
    return val_per_s, success, len(idx)


def io_seconds_per_candidate(res, batch):
    """Seconds per candidate to write ``res`` (``batch`` candidates) as one object-size file."""
    arrays = {k: np.asarray(getattr(res, k)) for k in ("root_pos", "root_quat", "joints",
                                                      "hand_points", "object_points",
                                                      "object_normals", "metric")}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ds.save_npz_atomic(Path(tmp) / "unit.npz", arrays)
        return (time.perf_counter() - t0) / batch


def cpu_mujoco_rate(case, cfg, base, refiner, batches, per_worker, workers):
    """(refined candidates/s with ``workers`` processes on ``workers x per_worker`` of the same
    candidates, the parallel efficiency against one process on ``per_worker`` (the same load
    per core), median |joint difference| to MJX in rad) of the same algorithm on CPU MuJoCo."""
    hand, templates, obj = case.hand, case.templates, case.obj
    rates = {}
    for n in sorted({1, workers}):
        with ParallelCpuAdmm(hand, cfg, obj, n) as cpu:
            cc = tile(base, n * per_worker)
            cpu.refine(cc)                        # each worker compiles for its chunk's shape
            t0 = time.perf_counter()
            qpos_cpu = cpu.refine(cc)
            rates[n] = n * per_worker / (time.perf_counter() - t0)
    efficiency = rates[workers] / (workers * rates[1])
    if refiner is None:                                   # --cpu-only: no MJX comparison
        return rates[workers], efficiency, float("nan")
    # agreement with the MJX result on the same candidates (float32 GPU vs float64 CPU)
    B = workers * per_worker
    cmp = tile(base, max(batches[0], B))
    res_cmp = refiner.refine(obj, cmp, templates.required[np.asarray(cmp.template)])
    jq = list(refiner.static.joint_qpos_adr)
    dj = np.abs(qpos_cpu[:, jq] - res_cmp.joints[:B])
    print(f"cpu-mujoco ({workers} processes, B={B}): {rates[workers]:.2f} refined candidates/s, "
          f"1 process {rates[1]:.2f}/s, parallel efficiency {efficiency:.2f}; "
          f"median |joint difference| to MJX {np.median(dj):.4f} rad", flush=True)
    return rates[workers], efficiency, float(np.median(dj))


def cpu_baseline_figures(workers: int, batch: int, rate: float, efficiency: float) -> dict:
    """The CPU-MuJoCo baseline's figures under ``cpu<workers>`` (issue 16's keys)."""
    return {f"cpu{workers}.cpu_mujoco_candidates_per_s": rate,
            f"cpu{workers}.parallel_efficiency": efficiency,
            f"cpu{workers}.cpu_mujoco_batch": batch}


def throughput_figures(key, args, cfg, by_batch, pass_frac, validation, t_init, t_io, cpu):
    """The figures of bench/results/throughput.json under ``key`` (the backend);
    ``validation`` = validation_rate(...), ``cpu`` = (workers, batch, rate, parallel
    efficiency, joint difference)."""
    val_per_s, success, n_validated = validation
    workers, cpu_batch, cpu_rate, efficiency, dj = cpu
    best = max(by_batch, key=by_batch.get)
    refined = by_batch[best]
    pipeline_rate = min(refined * pass_frac[best], val_per_s) * success
    figures = {
        f"{key}.refined_candidates_per_s": refined, f"{key}.by_batch": by_batch,
        f"{key}.gpu_pass_fraction": pass_frac,
        f"{key}.validations_per_s": val_per_s, f"{key}.validated_success_fraction": success,
        f"{key}.validated_successes_per_s": pipeline_rate,
        f"{key}.cpu_mujoco_candidates_per_s": cpu_rate, f"{key}.cpu_mujoco_workers": workers,
        f"{key}.cpu_mujoco_batch": cpu_batch,
        **cpu_baseline_figures(workers, cpu_batch, cpu_rate, efficiency),
        f"{key}.cpu_mujoco_median_joint_difference_rad": dj,
        f"{key}.stages_s_per_candidate": {
            "init": t_init, "refine_and_gpu_filter": 1.0 / refined,
            "cpu_validation": (1.0 / val_per_s) if n_validated else float("nan"), "io": t_io},
        f"{key}.settings": {"iterations": args.iterations, "substeps": args.substeps,
                            "hull_vertices": cfg.objects.gpu_max_hull_vertices,
                            "solver_iterations": cfg.scene.opt_solver_iterations,
                            "ls_iterations": cfg.scene.opt_ls_iterations,
                            "overrides": list(args.set)},
    }
    if key == "gpu":
        figures["gpu_over_cpu_ratio"] = refined / cpu_rate
    return figures


def cpu_only(args, cfg, case, base, workers) -> dict:
    """``--cpu-only``: the CPU-MuJoCo rate and parallel efficiency alone (``cpu<N>.*``)."""
    rate, efficiency, _ = cpu_mujoco_rate(case, cfg, base, None, [], args.cpu_per_worker,
                                          workers)
    figures = cpu_baseline_figures(workers, workers * args.cpu_per_worker, rate, efficiency)
    print("wrote", write_results("throughput", f"cpu{workers}", figures, "cpu"))
    return figures


def main(argv=None):
    args = parse_args(argv)
    args.cache_dir = args.cache_dir or tempfile.mkdtemp(prefix="throughput_jaxcache_")
    # Before anything compiles: the cache this run writes and its --first-batch child reads.
    jax.config.update("jax_compilation_cache_dir", args.cache_dir)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    backend = jax.default_backend()
    gpu = backend == "gpu"
    batches = args.batches or ([1024, 4096, 16384] if gpu else [32])
    workers = args.workers or default_workers()
    cfg = load_config(None, [f"admm.iterations={args.iterations}",
                             f"admm.substeps={args.substeps}", *args.set])
    case = mug_case(cfg)
    if args.first_batch:
        return first_batch(cfg, case, args.first_batch)
    base, t_init = timed_initialisation(case, cfg)
    if args.cpu_only:
        return cpu_only(args, cfg, case, base, workers)
    refiner = admm.Refiner(case.hand, cfg)
    by_batch, pass_frac, compile_s, res_best = refine_rates(refiner, case, base, batches,
                                                            backend)
    best = max(by_batch, key=by_batch.get)
    # issue 16's compile figures at B = 4,096 (else the largest B measured)
    at = "4096" if "4096" in compile_s else max(compile_s, key=int)
    starts = {f"{backend}.compile_s": compile_s[at], f"{backend}.compile_batch": int(at),
              f"{backend}.cached_start_s": cached_start_seconds(args, int(at))}
    print(starts, flush=True)
    write_results("throughput", backend, starts, backend)
    # CPU validation rate and success fraction on a sample of the survivors
    validation = validation_rate(res_best, case, cfg, args.validate)
    # I/O: one object-size file of B_best candidates
    t_io = io_seconds_per_candidate(res_best, int(best))
    # the same algorithm on CPU MuJoCo, all cores of this machine
    cpu_rate, efficiency, dj = cpu_mujoco_rate(case, cfg, base, refiner, batches,
                                               args.cpu_per_worker, workers)
    figures = throughput_figures(backend, args, cfg, by_batch, pass_frac, validation, t_init,
                                 t_io, (workers, workers * args.cpu_per_worker, cpu_rate,
                                        efficiency, dj))
    figures.update(starts)
    for k, v in figures.items():
        print(k, v)
    print("wrote", write_results("throughput", backend, figures, backend))


if __name__ == "__main__":
    main()
