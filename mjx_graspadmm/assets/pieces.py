"""Convex pieces of an object: hulls, their simplification, merging, inflation and union.

Two budgets (see :mod:`mjx_graspadmm.assets.objects` for where they are used):

* CPU validation pieces (:func:`cpu_pieces`): every input piece, re-hulled and simplified to
  ≤ ``cpu_max_hull_vertices`` vertices;
* MJX pieces (:func:`gpu_piece_arrays`: (P, V, 3) + mask (P,)): exactly P = ``num_pieces``
  pieces of ≤ V = ``gpu_max_hull_vertices`` vertices. More than P input pieces are merged
  greedily (the pair whose merged hull adds the least volume); fewer are padded with masked
  tiny tetrahedra (edge 1e-4, normalised units) at the centre of the largest piece, which a hand
  never reaches. Vertex lists shorter than V are padded by repeating their first vertex (this
  leaves the hull unchanged).

Hull simplification keeps a subset of the hull's vertices chosen greedily (start from the
extreme points along ±x, ±y, ±z; repeatedly add the vertex farthest outside the current hull).
The simplified hull lies inside the original, and its Hausdorff distance to it is the largest
distance of a dropped vertex from it (returned as the deviation, normalised units).

CoACD (only for objects without pieces) runs with ``threshold = ObjectConfig.coacd_threshold``
(0.05, CoACD's default concavity threshold, the value Dexonomy/BODex use), ``max_ch_vertex =
cpu_max_hull_vertices``, ``preprocess_mode="auto"``, ``resolution=2000``, MCTS defaults and
``seed=0``.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from ..config import ObjectConfig
from .meshtensor import MeshTensors


def _hull(points: np.ndarray):
    from scipy.spatial import ConvexHull

    return ConvexHull(np.asarray(points, np.float64))


def hull_vertices(points: np.ndarray) -> np.ndarray | None:
    """Vertices of the convex hull of ``points``; None when the hull has no volume."""
    try:
        h = _hull(points)
    except Exception:
        return None
    if h.volume <= 1e-15:
        return None
    return np.asarray(points, np.float64)[h.vertices]


def simplify_hull(points: np.ndarray, max_vertices: int) -> tuple[np.ndarray, float]:
    """≤ max_vertices hull vertices (greedy farthest-outside subset) and the Hausdorff deviation."""
    hv = hull_vertices(points)
    if hv is None:
        raise ValueError("degenerate hull")
    if len(hv) <= max_vertices:
        return hv, 0.0
    sel = []
    for ax in range(3):
        sel += [int(np.argmin(hv[:, ax])), int(np.argmax(hv[:, ax]))]
    sel = list(dict.fromkeys(sel))
    c = hv.mean(0)
    while len(sel) < 4:  # pragma: no cover - needs a very flat hull
        d = np.linalg.norm(hv - c, axis=1)
        d[sel] = -1
        sel.append(int(np.argmax(d)))
    sel = sel[:max_vertices]
    while len(sel) < max_vertices:
        try:
            eq = _hull(hv[sel]).equations
        except Exception:
            d = np.linalg.norm(hv - hv[sel].mean(0), axis=1)
            d[sel] = -1
            sel.append(int(np.argmax(d)))
            continue
        out = (hv @ eq[:, :3].T + eq[:, 3]).max(1)
        out[sel] = -np.inf
        k = int(np.argmax(out))
        if out[k] <= 1e-12:
            break
        sel.append(k)
    keep = hv[sel]
    return keep, _hull_deviation(hv, keep)


def _hull_deviation(full: np.ndarray, keep: np.ndarray) -> float:
    """Max distance of ``full`` points from the convex hull of ``keep`` (exact, via trimesh)."""
    import trimesh

    h = _hull(keep)
    eq = h.equations
    outside = (full @ eq[:, :3].T + eq[:, 3]).max(1) > 1e-12
    if not outside.any():
        return 0.0
    mesh = trimesh.Trimesh(keep, h.simplices, process=False)
    _, d, _ = trimesh.proximity.closest_point(mesh, full[outside])
    return float(d.max())


def merge_pieces(pieces: list[np.ndarray], target: int) -> list[np.ndarray]:
    """Greedily merge convex pieces (hull of the union) to at most ``target`` pieces."""
    pieces = [np.asarray(p, np.float64) for p in pieces]
    vols = [_hull(p).volume for p in pieces]
    cache: dict[tuple[int, int], float] = {}
    ids = list(range(len(pieces)))
    store = dict(zip(ids, pieces))
    vol = dict(zip(ids, vols))
    nxt = len(pieces)
    while len(store) > target:
        keys = sorted(store)
        best, best_cost = None, np.inf
        for i_, i in enumerate(keys):
            for j in keys[i_ + 1:]:
                if (i, j) not in cache:
                    cache[(i, j)] = _hull(np.concatenate([store[i], store[j]])).volume
                cost = cache[(i, j)] - vol[i] - vol[j]
                if cost < best_cost:
                    best, best_cost = (i, j), cost
        i, j = best
        merged = hull_vertices(np.concatenate([store.pop(i), store.pop(j)]))
        vol[nxt] = cache[(i, j)]
        store[nxt] = merged
        nxt += 1
    return [store[k] for k in sorted(store)]


def piece_mesh_deviation(tensors: MeshTensors, pieces: Sequence[np.ndarray],
                         samples: int = 400) -> float:
    """How far the pieces stand out of the surface of ``tensors``: the 90th percentile of the
    signed distance (normalised units, > 0 outside) of points sampled evenly on the pieces'
    hull surfaces (seeded, deterministic). Faces shared by adjacent pieces lie inside the
    object and count as negative."""
    import jax.numpy as jnp
    import trimesh

    from mjx_graspadmm import geometry

    rng = np.random.default_rng(0)
    pts = []
    for p in pieces:
        h = _hull(p)
        pts.append(trimesh.sample.sample_surface(
            trimesh.Trimesh(np.asarray(p), h.simplices, process=False),
            samples, seed=rng)[0])
    pts = np.concatenate(pts).astype(np.float32)
    n = len(pts)
    padded = np.concatenate([pts, np.repeat(pts[:1], -n % _DEVIATION_CHUNK, 0)])
    fn = _signed_distance_program()
    signed = np.concatenate([np.asarray(fn(tensors, jnp.asarray(padded[s:s + _DEVIATION_CHUNK])))
                             for s in range(0, len(padded), _DEVIATION_CHUNK)])[:n]
    return float(np.percentile(signed, 90))


# Points per call of the compiled signed distance: one shape serves every object (eager vmap
# dispatched ~70 small programs per object and compiled them anew for each point count: 2.6 s
# of the ~4 s an object took to load).
_DEVIATION_CHUNK = 4096


@functools.lru_cache(maxsize=1)
def _signed_distance_program():
    """jit of points (n, 3) -> signed distance to the surface of ``tensors`` (> 0 outside):
    ``geometry.sphere_distance`` of zero-radius spheres."""
    import jax
    import jax.numpy as jnp

    from mjx_graspadmm import geometry

    return jax.jit(lambda tensors, points: geometry.sphere_distance(
        tensors, points, jnp.zeros(points.shape[:-1])))


def inflate_hull(vertices: np.ndarray, distance: float) -> np.ndarray:
    """Hull vertices moved out so that every face plane moves out by ``distance`` (m).

    MJX rejects geom margins on meshes; inflating the collision hulls by the contact distance
    plays the margin's part: the soft contact settles ``distance`` outside the true piece, so the
    small penetration a soft contact needs stays outside the object of the CPU validation.
    Each hull vertex moves by the least-squares solution ``delta`` of ``n_f . delta = distance``
    over the distinct face planes ``f`` it lies on (exact where three planes meet; the minimum-
    norm solution along an edge of two), capped at 4x ``distance`` for needle-sharp vertices.
    The vertex count is unchanged (an exact mitred offset splits every vertex of more than three
    planes: 3-4x the vertices). A mean face normal scaled for the least-aligned face, as before,
    moved the faces of rounded box edges by up to 3.7 mm for 1 mm on the YCB cans (median
    1.5 mm), so fingers resting on the inflated hull missed the 2 mm contact tolerance of the
    validation; the least-squares offset keeps 98 % of the surface within 1.00 +- 0.05 mm
    (``tests/test_objects.py``).
    """
    pts = np.asarray(vertices, np.float64)
    if distance <= 0:
        return pts
    out = []
    for p, faces in _hull_vertex_normals(pts):
        planes = _distinct(faces)
        delta = np.linalg.lstsq(planes, np.full(len(planes), distance), rcond=1e-3)[0]
        size = np.linalg.norm(delta)
        out.append(p + delta * min(1.0, 4.0 * distance / max(size, 1e-300)))
    return np.asarray(out)


def _hull_vertex_normals(points: np.ndarray):
    """(vertex, unit normals (k, 3) of the hull triangles it lies on) for each hull vertex."""
    hull = _hull(points)
    normals = hull.equations[:, :3]
    return [(hull.points[v], normals[np.any(hull.simplices == v, axis=1)])
            for v in hull.vertices]


def _distinct(normals: np.ndarray, cos: float = 1.0 - 1e-9) -> np.ndarray:
    """The unit ``normals`` (k, 3) with near-duplicates (the triangles of one facet) dropped,
    so a facet counts once however it is triangulated."""
    keep = []
    for n in normals:
        if not any(float(n @ k) > cos for k in keep):
            keep.append(n)
    return np.asarray(keep)


# Pieces are grown by this much (normalised units; 0.1 mm at 0.1 m) before their union, so
# pieces that only touch (shared faces, as procedural and CoACD decompositions have) fuse into
# one shell instead of leaving coincident inner sheets.
UNION_SEAM = 1e-3


def _seam_growth(vertices: np.ndarray, distance: float) -> np.ndarray:
    """Hull vertices moved along the mean normal of their triangles, scaled so the least-aligned
    one moves by ``distance`` (faces move by at least ``distance``): the union's seam growth.
    The union only needs the pieces to overlap; with :func:`inflate_hull`'s exact offset the
    unions of 011_banana and scissors came out with faces the closest-point grid answered
    2-4e-5 m off (``tests/test_geometry.py`` bounds 1e-5), with this growth 1e-6."""
    out = []
    for p, faces in _hull_vertex_normals(np.asarray(vertices, np.float64)):
        n = faces.sum(0) / np.linalg.norm(faces.sum(0))
        out.append(p + n * distance / float(np.clip((faces @ n).min(), 0.25, 1.0)))
    return np.asarray(out)


def pieces_union(pieces: Sequence[np.ndarray]):
    """(vertices, faces) of the outer surface of the union of convex pieces, or None when the
    boolean union fails (manifold3d, trimesh's exact and robust boolean engine)."""
    import trimesh

    try:
        hulls = [trimesh.convex.convex_hull(_seam_growth(p, UNION_SEAM)) for p in pieces]
        u = hulls[0] if len(hulls) == 1 else trimesh.boolean.union(hulls, engine="manifold")
    except Exception:  # noqa: BLE001 - any failure keeps the mesh (recorded in info)
        return None
    if len(u.faces) == 0 or not u.is_watertight:
        return None
    return np.asarray(u.vertices, np.float64), np.asarray(u.faces, np.int64)


def coacd_pieces(vertices: np.ndarray, faces: np.ndarray, cfg: ObjectConfig) -> list[np.ndarray]:
    """Convex decomposition with CoACD (parameters: see the module docstring)."""
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(vertices, np.float64),
                                       np.asarray(faces, np.int64)),
                            threshold=cfg.coacd_threshold, max_convex_hull=-1,
                            preprocess_mode="auto", resolution=2000,
                            max_ch_vertex=cfg.cpu_max_hull_vertices, seed=0)
    return [np.asarray(v, np.float64) for v, _ in parts]


def cpu_pieces(hulls: Sequence[np.ndarray], max_vertices: int) -> tuple[list[np.ndarray], float]:
    """The CPU validation pieces: each hull simplified to ≤ ``max_vertices`` vertices, and the
    largest Hausdorff deviation of a simplification (normalised units)."""
    cpu, cdev = [], 0.0
    for h in hulls:
        s, d = simplify_hull(h, max_vertices)
        cpu.append(s)
        cdev = max(cdev, d)
    return cpu, cdev


def gpu_piece_arrays(pieces: list[np.ndarray], cfg: ObjectConfig):
    """The MJX pieces as fixed-shape arrays (see the module docstring) →
    (pieces (P, V, 3), mask (P,), largest simplification deviation, number of real pieces)."""
    P, V = cfg.num_pieces, cfg.gpu_max_hull_vertices
    merged = merge_pieces(pieces, P) if len(pieces) > P else list(pieces)
    out = np.zeros((P, V, 3))
    mask = np.zeros(P, bool)
    dev = 0.0
    for i, pc in enumerate(merged):
        hv, d = simplify_hull(pc, V)
        dev = max(dev, d)
        out[i, :len(hv)] = hv
        out[i, len(hv):] = hv[0]   # repeating a vertex leaves the hull unchanged
        mask[i] = True
    if len(merged) < P:
        # masked padding: a tiny tetrahedron inside the largest piece, which no hand reaches
        big = max(merged, key=lambda q: _hull(q).volume)
        c = big.mean(0)
        tet = c + 1e-4 * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) / np.sqrt(8)
        for i in range(len(merged), P):
            out[i, :4] = tet
            out[i, 4:] = tet[0]
    return out, mask, dev, len(merged)


__all__ = ["UNION_SEAM", "coacd_pieces", "cpu_pieces", "gpu_piece_arrays", "hull_vertices",
           "inflate_hull", "merge_pieces", "piece_mesh_deviation", "pieces_union", "simplify_hull"]
