"""Closest-point throughput and accuracy on the current JAX backend.

    python bench/geometry.py [--object PATH] [--queries 65536] [--size 0.1] [--repeats 20]

Uses a built-in object by default (no external data needed). Prints queries/s (compile excluded:
warm-up, block_until_ready, median of repeats) and the max distance error against trimesh on a
sample, and merges ``{platform}.queries_per_s`` and ``max_distance_error_m`` into
``bench/results/geometry.json`` (other platforms' figures are kept).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.common import write_results  # noqa: E402


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--object", default=None,
                    help="mesh file or object folder (default: builtin mug)")
    ap.add_argument("--queries", type=int, default=65536)
    ap.add_argument("--size", type=float, default=0.1)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--check", type=int, default=4096, help="queries checked against trimesh")
    ap.add_argument("--cache-dir", default="", help="object cache (default ~/.cache/mjx_graspadmm)")
    return ap.parse_args(argv)


def load_case(args):
    """(asset, its mesh tensors at ``args.size``, face count, the same faces as a trimesh)."""
    import jax
    import jax.numpy as jnp
    import trimesh

    from mjx_graspadmm.assets.objects import load_object
    from mjx_graspadmm.assets.procedural import builtin_object
    from mjx_graspadmm.config import ObjectConfig

    cfg = ObjectConfig(cache_dir=args.cache_dir)
    asset = load_object(args.object, cfg) if args.object else builtin_object("mug", cfg)
    mt = jax.tree_util.tree_map(jnp.asarray, asset.mesh_tensors(args.size))
    n = int(asset.tensors.face_mask.sum())
    tri = np.asarray(asset.tensors.triangles[:n], np.float64) * args.size
    mesh = trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3), process=False)
    return asset, mt, n, mesh


def query_points(mesh, queries):
    """``queries`` surface samples of ``mesh`` moved up to 3 cm in random directions (seed 0)."""
    import trimesh

    rng = np.random.default_rng(0)
    pts, _ = trimesh.sample.sample_surface(mesh, queries, seed=0)
    d = rng.normal(size=pts.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return pts + d * rng.uniform(0, 0.03, (len(pts), 1))


def closest_point_kernel():
    """Jitted (point, normal, distance) of the closest surface point of queries ``q`` on mesh
    tensors ``mt``."""
    import jax

    from mjx_graspadmm import geometry as G

    @jax.jit
    def kernel(mt, q):
        h = G.closest_point(mt, q)
        return h.point, h.normal, h.distance
    return kernel


def queries_per_s(kernel, mt, q, queries, repeats):
    """Queries/s: ``queries`` over the median time of ``repeats`` calls, after a compile +
    warm-up call and one more untimed call."""
    import jax

    jax.block_until_ready(kernel(mt, q))  # compile + warm-up
    jax.block_until_ready(kernel(mt, q))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(kernel(mt, q))
        times.append(time.perf_counter() - t0)
    return queries / float(np.median(times))


def distance_errors(kernel, mt, q, mesh, pts, m):
    """|kernel distance - trimesh distance| (m) on the first ``m`` queries, the trimesh one
    re-checked against every triangle where the two differ by more than 1e-6 m."""
    import trimesh

    _, _, dist = kernel(mt, q[:m])
    _, d_tm, _ = trimesh.proximity.closest_point(mesh, pts[:m])
    err = np.abs(np.asarray(dist, np.float64) - d_tm)
    # trimesh's own candidate search occasionally misses by a little: arbitrate exhaustively
    tris = np.asarray(mesh.triangles)
    for i in np.nonzero(err > 1e-6)[0]:
        qq = trimesh.triangles.closest_point(tris, np.repeat(pts[i:i + 1], len(tris), 0))
        err[i] = abs(float(dist[i]) - np.linalg.norm(qq - pts[i], axis=1).min())
    return err


def main(argv=None) -> dict:
    args = parse_args(argv)

    import jax
    import jax.numpy as jnp

    asset, mt, n, mesh = load_case(args)
    pts = query_points(mesh, args.queries)
    q = jnp.asarray(pts, jnp.float32)
    kernel = closest_point_kernel()
    qps = queries_per_s(kernel, mt, q, args.queries, args.repeats)
    m = min(args.check, args.queries)
    err = distance_errors(kernel, mt, q, mesh, pts, m)
    backend = jax.default_backend()
    plat = "gpu" if backend in ("gpu", "cuda", "rocm") else backend
    print(f"backend {backend}: {qps:,.0f} closest-point queries/s "
          f"({args.queries} queries, {asset.name}, {n} faces, size {args.size} m)")
    print(f"max distance error vs trimesh/exhaustive on {m} queries: {err.max():.3e} m")

    figures = {f"{plat}.queries_per_s": qps, "max_distance_error_m": float(err.max())}
    print("wrote", write_results("geometry", plat, figures, backend))
    return figures


if __name__ == "__main__":
    main()
