"""Fixed-shape, padded mesh tensors for JAX, with a voxel grid for exact closest-point queries.

Every object produces arrays of the same shapes for a given budget (``ObjectConfig.max_faces`` =
F, ``grid_resolution`` = G, ``max_faces_per_cell`` = K), so swapping objects (or sizes: the size
is the scalar ``scale`` field) never recompiles a jitted function.

Acceleration structure and its guarantee
----------------------------------------
The grid spans the mesh's bounding box grown by ``ObjectConfig.grid_margin`` (normalised units)
on every side, split into G×G×G cells. For a cell C with centre c and half-diagonal h:

* ``U_C = d(c, S) + h`` bounds the surface distance of every point of C from above;
* for each triangle t, ``lb(C, t) = max(d(c, t) − h, AABB gap, plane gap) ≤ dist(C, t)``
  bounds the cell-triangle distance from below (minus 1e-6 slack for float32 round-off);
* the cell keeps the K triangles with the smallest ``lb``. Let τ be the (K+1)-th smallest
  ``lb`` (∞ if there are ≤ K triangles). For a query x in C whose closest triangle is t*,
  ``lb(C, t*) ≤ d(x, S)``; so t* is in the list whenever ``d(x, S) < τ``, and for every x in C
  when ``τ > U_C``. ``cell_radius`` stores τ, or ∞ when ``τ > U_C``.

Hence: a query inside the grid is answered exactly (up to float32 round-off) whenever its
distance is below its cell's ``cell_radius``; ``geometry.closest_point`` returns this as the
``exact`` flag. Queries outside the grid are clamped to the border cell (a surface point is still
returned, but it is flagged inexact). ``build_mesh_tensors`` reports ``certified_margin``: the
smallest ``cell_radius`` over all cells that can contain points within ``grid_margin`` of the
surface, i.e. every query within ``min(grid_margin, certified_margin)`` of the surface (normalised
units; × size in metres) is exact.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..geometry import table_sqdist, triangle_table

# Corner normals are averaged over incident faces whose normal is within this angle of the
# corner's own face (so sharp box edges keep flat faces); pseudo-normals use all faces.
SMOOTH_ANGLE_DEG = 60.0
_LB_SLACK = 1e-6
_BIG = np.float32(1e30)
_CELL_CHUNK = 512


@partial(jax.tree_util.register_dataclass,
         data_fields=["triangles", "tri_table", "corner_normals", "face_normals", "feature_normals",
                      "face_mask", "grid_lo", "grid_inv_cell", "cell_faces", "cell_radius",
                      "scale"],
         meta_fields=[])
@dataclass(frozen=True)
class MeshTensors:
    """Padded surface mesh + closest-point grid, in normalised units (× ``scale`` = metres).

    Shapes (F = max_faces, G = grid_resolution, K = max_faces_per_cell):

    - triangles (F, 3, 3) float32: triangle vertices; padding repeats triangle 0.
    - tri_table (F, 22) float32: per-triangle precomputed table for the fast candidate distance
      (``geometry.TRI_TABLE_WIDTH``).
    - corner_normals (F, 3, 3) float32: unit per-corner normals (INTO the object) for
      barycentric interpolation.
    - face_normals (F, 3) float32: unit geometric face normals (into the object).
    - feature_normals (F, 7, 3) float32: angle-weighted pseudo-normals (into the object) of the
      face, edges ab, bc, ca and vertices a, b, c (order of ``geometry.FACE`` ...) for the
      inside test.
    - face_mask (F,) bool: real (True) or padding triangle.
    - grid_lo (3,) float32: grid origin; grid_inv_cell (3,) float32: 1 / cell size per axis.
    - cell_faces (G, G, G, K) int32: candidate triangles per cell (padded by repetition).
    - cell_radius (G, G, G) float32: certified exact radius per cell (1e30 = everywhere).
    - scale () float32: object size (metres per normalised unit).

    Leaves may be numpy (as built / cached) or jax arrays; pass the whole pytree to jit.
    """

    triangles: np.ndarray
    tri_table: np.ndarray
    corner_normals: np.ndarray
    face_normals: np.ndarray
    feature_normals: np.ndarray
    face_mask: np.ndarray
    grid_lo: np.ndarray
    grid_inv_cell: np.ndarray
    cell_faces: np.ndarray
    cell_radius: np.ndarray
    scale: np.ndarray

    def with_scale(self, size: float) -> "MeshTensors":
        """The same tensors for object size ``size`` (metres)."""
        return dataclasses.replace(self, scale=np.asarray(size, np.float32))

    def to_jax(self) -> "MeshTensors":
        return jax.tree_util.tree_map(jnp.asarray, self)

    def to_npz_dict(self, prefix: str = "mt_") -> dict[str, np.ndarray]:
        return {prefix + f.name: np.asarray(getattr(self, f.name))
                for f in dataclasses.fields(self)}

    @classmethod
    def from_npz_dict(cls, d, prefix: str = "mt_") -> "MeshTensors":
        return cls(**{f.name: np.asarray(d[prefix + f.name]) for f in dataclasses.fields(cls)})


# ---------------------------------------------------------------------------------------------
# mesh simplification
# ---------------------------------------------------------------------------------------------


def simplify_mesh(vertices: np.ndarray, faces: np.ndarray, max_faces: int):
    """Reduce a triangle mesh to at most ``max_faces`` faces.

    Uses quadric decimation (``fast_simplification`` through trimesh) and falls back to vertex
    clustering on a shrinking grid when that package is missing or fails.
    Returns (vertices, faces, method).
    """
    import trimesh

    if len(faces) <= max_faces:
        return vertices, faces, "none"
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    try:
        import fast_simplification  # noqa: F401

        target = max_faces
        for _ in range(8):
            out = mesh.simplify_quadric_decimation(face_count=target)
            if 0 < len(out.faces) <= max_faces:
                out.remove_unreferenced_vertices()
                return np.asarray(out.vertices), np.asarray(out.faces), "quadric"
            target = int(target * 0.9)
    except Exception as exc:  # ImportError or a decimation failure
        warnings.warn(f"quadric decimation unavailable ({exc}); using vertex clustering")
    return _cluster_simplify(np.asarray(mesh.vertices), np.asarray(mesh.faces), max_faces)


def _cluster_simplify(v, f, max_faces):
    ext = float(np.max(np.ptp(v, axis=0)))
    cell = ext / 256.0
    while True:
        key = np.floor((v - v.min(0)) / cell).astype(np.int64)
        _, inv = np.unique(key, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        nv = np.zeros((inv.max() + 1, 3))
        np.add.at(nv, inv, v)
        nv /= np.bincount(inv)[:, None]
        nf = inv[f]
        ok = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])
        nf = np.unique(np.sort(nf[ok], axis=1), axis=0, return_index=True)[1]
        nf = inv[f][ok][np.sort(nf)]
        if len(nf) <= max_faces:
            used = np.unique(nf)
            remap = np.full(len(nv), -1)
            remap[used] = np.arange(len(used))
            return nv[used], remap[nf], "cluster"
        cell *= 1.25


# ---------------------------------------------------------------------------------------------
# normals
# ---------------------------------------------------------------------------------------------


def _unit(x):
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return np.where(n > 0, x / np.where(n > 0, n, 1), 0)


def mesh_normals(v: np.ndarray, f: np.ndarray):
    """Outward face normals (F, 3), corner normals (F, 3, 3), feature pseudo-normals (F, 7, 3)."""
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fn = _unit(cross)
    # corner angles
    ang = np.zeros((len(f), 3))
    for k in range(3):
        e1 = _unit(tri[:, (k + 1) % 3] - tri[:, k])
        e2 = _unit(tri[:, (k + 2) % 3] - tri[:, k])
        ang[:, k] = np.arccos(np.clip(np.sum(e1 * e2, -1), -1, 1))
    # vertex pseudo-normals (angle weighted)
    vpn = np.zeros((len(v), 3))
    for k in range(3):
        np.add.at(vpn, f[:, k], ang[:, k, None] * fn)
    vpn = _unit(vpn)
    # edge pseudo-normals: sum of adjacent face normals
    edges = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], 1)   # (F, 3, 2): ab, bc, ca
    e_sorted = np.sort(edges.reshape(-1, 2), axis=1)
    _, einv = np.unique(e_sorted, axis=0, return_inverse=True)
    einv = einv.reshape(-1)
    epn = np.zeros((einv.max() + 1, 3))
    np.add.at(epn, einv, np.repeat(fn, 3, axis=0))
    epn = _unit(epn)[einv].reshape(len(f), 3, 3)
    feat = np.concatenate([fn[:, None], epn, vpn[f]], axis=1)           # (F, 7, 3)
    # corner normals: angle-weighted average over incident faces within SMOOTH_ANGLE_DEG
    order = np.argsort(f.reshape(-1), kind="stable")
    vid = f.reshape(-1)[order]
    counts = np.bincount(vid, minlength=len(v))
    deg = int(counts.max()) if len(counts) else 1
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(vid)) - start[vid]
    vf = np.full((len(v), deg), -1, np.int64)
    vf[vid, slot] = order // 3
    vk = np.zeros((len(v), deg), np.int64)
    vk[vid, slot] = order % 3
    inc = vf[f]                                   # (F, 3, deg)
    inck = vk[f]
    valid = inc >= 0
    incn = fn[np.maximum(inc, 0)]                 # (F, 3, deg, 3)
    w = ang[np.maximum(inc, 0), inck]
    cos_t = np.cos(np.radians(SMOOTH_ANGLE_DEG))
    keep = valid & (np.einsum("fkdi,fi->fkd", incn, fn) >= cos_t)
    cn = np.einsum("fkd,fkdi->fki", np.where(keep, w, 0), incn)
    cn = _unit(cn)
    bad = np.linalg.norm(cn, axis=-1) == 0
    cn[bad] = np.broadcast_to(fn[:, None], cn.shape)[bad]
    return fn, cn, feat


# ---------------------------------------------------------------------------------------------
# grid build
# ---------------------------------------------------------------------------------------------


@jax.jit
def _cell_lower_bounds(centers, half, h, table, tri_lo, tri_hi, fnorm, fn_dot_a, mask):
    """Cells (C, 3) with half sizes `half` (3,), half-diagonal h → (lb (C, F), upper (C,))."""
    p = centers[:, None, :]
    d = jnp.sqrt(jnp.maximum(table_sqdist(p, table[None]), 0.0))
    d = jnp.where(mask[None], d, jnp.inf)
    upper = jnp.min(d, axis=1) + h
    gap = jnp.maximum(0.0, jnp.maximum(tri_lo[None] - (p + half), (p - half) - tri_hi[None]))
    lb_box = jnp.sqrt(jnp.sum(gap * gap, -1))
    # |n·(c − a)| − support of the half box along n. Written as a matmul: XLA:CPU (jax 0.10.2)
    # miscompiles abs(sum(x[None] * (y[:, None] − z[None]), -1)) for large shapes.
    plane = jnp.abs(centers @ fnorm.T - fn_dot_a[None]) - (jnp.abs(fnorm) @ half)[None]
    lb = jnp.maximum(jnp.maximum(d - h, lb_box), plane) - _LB_SLACK
    lb = jnp.where(mask[None], lb, jnp.inf)
    return lb, upper + _LB_SLACK


def _simplified_surface(v0: np.ndarray, f0: np.ndarray, F: int):
    """The mesh within the face budget F without zero-area triangles, and the simplification
    statistics (``simplify_max_deviation``: distance of up to 2000 seeded samples of the
    original vertices from the simplified surface)."""
    import trimesh

    v, f, method = simplify_mesh(v0, f0, F)
    area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    f = f[area2 > 1e-12]
    if len(f) == 0:
        raise ValueError("mesh has no non-degenerate triangles")
    info = {"simplify": method, "num_faces": int(len(f)), "input_faces": int(len(f0))}
    if method != "none":
        sm = trimesh.Trimesh(v, f, process=False)
        sample = v0[np.random.default_rng(0).choice(len(v0), min(len(v0), 2000), replace=False)]
        _, dist, _ = trimesh.proximity.closest_point(sm, sample)
        info["simplify_max_deviation"] = float(dist.max())
    else:
        info["simplify_max_deviation"] = 0.0
    return v, f, info


def _padder(pad: int):
    """Pads a per-face array to the face budget by repeating its first row (padding triangles
    duplicate triangle 0, so they never change a closest point)."""
    def padded(x):
        return np.concatenate([x, np.repeat(x[:1], pad, axis=0)], 0) if pad else x
    return padded


def _grid_cells(v: np.ndarray, G: int, grid_margin: float):
    """The G×G×G grid over the bounding box grown by ``grid_margin``: (origin lo, cell size,
    half cell size, cell half-diagonal h, cell centres (G³, 3) in C order)."""
    lo = v.min(0) - grid_margin
    hi = v.max(0) + grid_margin
    cell = (hi - lo) / G
    half = cell / 2
    h = float(np.linalg.norm(half))
    axes = [lo[i] + cell[i] * (np.arange(G) + 0.5) for i in range(3)]
    centers = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return lo, cell, half, h, centers


def _cell_candidates(centers: np.ndarray, K: int, args: tuple):
    """Per cell: the K triangles of smallest lower bound, τ (the (K+1)-th bound) and the upper
    bound U_C. Cells go through :func:`_cell_lower_bounds` in chunks of _CELL_CHUNK (the last
    padded by repeating cell 0) so one compiled shape serves every grid."""
    nc = len(centers)
    ncp = -(-nc // _CELL_CHUNK) * _CELL_CHUNK
    centers_p = np.concatenate([centers, np.repeat(centers[:1], ncp - nc, 0)], 0)
    idx_l, tau_l, up_l = [], [], []
    rows = np.arange(_CELL_CHUNK)[:, None]
    for s in range(0, ncp, _CELL_CHUNK):
        lb, up = _cell_lower_bounds(jnp.asarray(centers_p[s:s + _CELL_CHUNK], jnp.float32), *args)
        lb = np.asarray(lb)
        part = np.argpartition(lb, K, axis=1)
        idx_l.append(part[:, :K])
        tau_l.append(lb[rows[:, 0], part[:, K]])
        up_l.append(np.asarray(up))
    idx = np.concatenate(idx_l)[:nc]
    tau = np.concatenate(tau_l)[:nc]
    up = np.concatenate(up_l)[:nc]
    return idx, tau, up


def build_mesh_tensors(vertices: np.ndarray, faces: np.ndarray, *, max_faces: int,
                       grid_resolution: int, max_faces_per_cell: int, grid_margin: float):
    """Build :class:`MeshTensors` (scale 1) from a normalised mesh; returns (tensors, info,
    (vertices, faces) of the simplified mesh).

    Meshes with more than ``max_faces`` triangles are simplified first. ``info`` holds
    ``num_faces``, ``simplify`` (method), ``simplify_max_deviation`` (max distance of the
    original vertices from the simplified surface, normalised units), ``certified_margin`` and
    ``overflow_cells`` (cells near the surface whose list was truncated).
    """
    F, G, K = int(max_faces), int(grid_resolution), int(max_faces_per_cell)
    if F < K + 1:
        raise ValueError(f"max_faces ({F}) must exceed max_faces_per_cell ({K})")
    v0 = np.asarray(vertices, np.float64)
    f0 = np.asarray(faces, np.int64)
    v, f, info = _simplified_surface(v0, f0, F)
    fn, cn, feat = mesh_normals(v, f)
    n = len(f)
    tri = v[f].astype(np.float32)
    padded = _padder(F - n)
    tri_p = padded(tri)
    table = padded(triangle_table(v[f]))
    mask = np.arange(F) < n

    lo, cell, half, h, centers = _grid_cells(v, G, grid_margin)
    fn_p = padded(fn)
    args = (jnp.asarray(half, jnp.float32), jnp.float32(h), jnp.asarray(table),
            jnp.asarray(tri_p.min(1)), jnp.asarray(tri_p.max(1)),
            jnp.asarray(fn_p, jnp.float32),
            jnp.asarray(np.sum(fn_p * tri_p[:, 0], -1), jnp.float32), jnp.asarray(mask))
    idx, tau, up = _cell_candidates(centers, K, args)
    # padding triangles (lb = inf) in a list are replaced by the list's first entry
    idx = np.where(idx < n, idx, idx[:, :1]).astype(np.int32)
    radius = np.where(tau > up, _BIG, tau).astype(np.float32)
    # cells that can hold points within grid_margin of the surface: d(c,S) - h <= margin
    near = (up - 2 * h) <= grid_margin
    near_r = radius[near]
    info["certified_margin"] = float(near_r.min()) if near_r.size else float("inf")
    info["overflow_cells"] = int(np.sum(near & (radius < _BIG)))
    info["near_cells"] = int(np.sum(near))
    info["grid_cell_size"] = cell.tolist()
    tensors = MeshTensors(
        triangles=tri_p,
        tri_table=table,
        corner_normals=padded(-cn).astype(np.float32),
        face_normals=padded(-fn).astype(np.float32),
        feature_normals=padded(-feat).astype(np.float32),
        face_mask=mask,
        grid_lo=lo.astype(np.float32),
        grid_inv_cell=(1.0 / cell).astype(np.float32),
        cell_faces=idx.reshape(G, G, G, K),
        cell_radius=radius.reshape(G, G, G),
        scale=np.asarray(1.0, np.float32),
    )
    return tensors, info, (v, f)
