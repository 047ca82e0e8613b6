"""Multi-GPU scaling of the refinement on one host: the same B candidates sharded over 1, 2, 4
(and 8) local devices with a ``jax.sharding.Mesh`` (the pipeline's path: inputs placed with a
NamedSharding over the candidate axis, the jitted program partitioned by GSPMD).

Efficiency(N) = throughput(N) / (N x throughput(1)). Writes bench/results/scaling.json:
``efficiency_2gpu``, ``efficiency_4gpu``, ``efficiency_8gpu`` (where measured),
``device_kind``, ``<backend>.by_devices`` (N -> refined candidates/s).

    python bench/scaling.py [--batch 8192] [--devices 1 2 4 8]

On a CPU, ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` fakes N devices: that checks
the sharded path runs, not how it scales (the fake devices share the same cores).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from bench.common import mug_case, tile, write_results  # noqa: E402
from mjx_graspadmm import admm  # noqa: E402
from mjx_graspadmm.config import load_config  # noqa: E402
from mjx_graspadmm.run_config import make_mesh  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=8192, help="candidates (total, every N)")
    ap.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    from jax.sharding import NamedSharding, PartitionSpec

    backend = jax.default_backend()
    local = len(jax.local_devices())
    counts = [n for n in args.devices if n <= local]
    cfg = load_config(None, [f"admm.iterations={args.iterations}", *args.set])
    case = mug_case(cfg)
    hand, templates, obj = case.hand, case.templates, case.obj
    cands = tile(case.initialise(jax.random.PRNGKey(0)), args.batch)
    req = templates.required[np.asarray(cands.template)]
    refiner = admm.Refiner(hand, cfg)
    rate = {}
    for n in counts:
        mesh = make_mesh(n)
        batch = cands
        if mesh is not None:
            sh = NamedSharding(mesh, PartitionSpec("candidates"))
            batch = jax.device_put(cands, sh)
        t0 = time.perf_counter()
        refiner.refine(obj, batch, req)
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        refiner.refine(obj, batch, req)
        rate[str(n)] = args.batch / (time.perf_counter() - t0)
        print(f"{n} device(s): {rate[str(n)]:.1f} refined candidates/s "
              f"(compile + first run {compile_s:.0f} s)", flush=True)
    figures = {f"{backend}.by_devices": rate, f"{backend}.batch": args.batch,
               "device_kind": f"{jax.local_devices()[0].device_kind} x{local}"}
    for n in (2, 4, 8):
        if str(n) in rate and "1" in rate:
            key = f"efficiency_{n}gpu" if backend == "gpu" else f"{backend}.efficiency_{n}_fake"
            figures[key] = rate[str(n)] / (n * rate["1"])
    print(figures)
    print("wrote", write_results("scaling", backend, figures, backend))


if __name__ == "__main__":
    main()
