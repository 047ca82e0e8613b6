"""Closest-point throughput and accuracy on the current JAX backend.

    python bench/geometry.py [--object PATH] [--queries 65536] [--size 0.1] [--repeats 20]

Uses a built-in object by default (no external data needed). Prints queries/s (compile excluded:
warm-up, block_until_ready, median of repeats) and the max distance error against trimesh on a
sample, and merges ``{platform}.queries_per_s`` and ``max_distance_error_m`` into
``bench/results/geometry.json`` (other platforms' figures are kept).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
        return out or "uncommitted"
    except Exception:
        return "uncommitted"


def _hardware(jax) -> str:
    devs = jax.devices()
    kinds = sorted({d.device_kind for d in devs})
    return f"{len(devs)} x {', '.join(kinds)} ({jax.default_backend()}); host {platform.machine()}, " \
           f"{os.cpu_count()} cpus"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--object", default=None, help="mesh file or object folder (default: builtin mug)")
    ap.add_argument("--queries", type=int, default=65536)
    ap.add_argument("--size", type=float, default=0.1)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--check", type=int, default=4096, help="queries checked against trimesh")
    ap.add_argument("--cache-dir", default="", help="object cache (default ~/.cache/mjx_graspadmm)")
    ap.add_argument("--output", default=str(ROOT / "bench" / "results" / "geometry.json"))
    args = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import trimesh

    from mjx_graspadmm import geometry as G
    from mjx_graspadmm.config import ObjectConfig
    from mjx_graspadmm.assets.objects import load_object
    from mjx_graspadmm.assets.procedural import builtin_object

    cfg = ObjectConfig(cache_dir=args.cache_dir)
    asset = load_object(args.object, cfg) if args.object else builtin_object("mug", cfg)
    mt = jax.tree_util.tree_map(jnp.asarray, asset.mesh_tensors(args.size))
    n = int(asset.tensors.face_mask.sum())
    tri = np.asarray(asset.tensors.triangles[:n], np.float64) * args.size
    mesh = trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3), process=False)
    rng = np.random.default_rng(0)
    pts, _ = trimesh.sample.sample_surface(mesh, args.queries, seed=0)
    d = rng.normal(size=pts.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = pts + d * rng.uniform(0, 0.03, (len(pts), 1))
    q = jnp.asarray(pts, jnp.float32)

    @jax.jit
    def kernel(mt, q):
        h = G.closest_point(mt, q)
        return h.point, h.normal, h.distance

    jax.block_until_ready(kernel(mt, q))  # compile + warm-up
    jax.block_until_ready(kernel(mt, q))
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(kernel(mt, q))
        times.append(time.perf_counter() - t0)
    qps = args.queries / float(np.median(times))

    m = min(args.check, args.queries)
    _, _, dist = kernel(mt, q[:m])
    _, d_tm, _ = trimesh.proximity.closest_point(mesh, pts[:m])
    err = np.abs(np.asarray(dist, np.float64) - d_tm)
    # trimesh's own candidate search occasionally misses by a little: arbitrate exhaustively
    tris = np.asarray(mesh.triangles)
    for i in np.nonzero(err > 1e-6)[0]:
        qq = trimesh.triangles.closest_point(tris, np.repeat(pts[i:i + 1], len(tris), 0))
        err[i] = abs(float(dist[i]) - np.linalg.norm(qq - pts[i], axis=1).min())
    backend = jax.default_backend()
    plat = "gpu" if backend in ("gpu", "cuda", "rocm") else backend
    print(f"backend {backend}: {qps:,.0f} closest-point queries/s "
          f"({args.queries} queries, {asset.name}, {n} faces, size {args.size} m)")
    print(f"max distance error vs trimesh/exhaustive on {m} queries: {err.max():.3e} m")

    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        res = json.loads(out.read_text()) if out.exists() else {}
    except ValueError:
        res = {}
    figures = res.get("figures", {})
    figures[f"{plat}.queries_per_s"] = qps
    figures["max_distance_error_m"] = float(err.max())
    figures[f"{plat}.hardware"] = _hardware(jax)
    res.update({"command": "python bench/geometry.py " + " ".join(argv or sys.argv[1:]),
                "commit": _commit(),
                "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                "hardware": _hardware(jax), "figures": figures})
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(res, indent=2) + "\n")
    os.replace(tmp, out)
    return res


if __name__ == "__main__":
    main()
