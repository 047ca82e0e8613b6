"""Batched geometry in JAX: exact closest point on a padded object mesh and closest point on hand
link primitives (quaternions and rotation matrices: :mod:`mjx_graspadmm.rotations`).

Everything here is pure, float32, and jit/vmap friendly.

Closest point on the object mesh (:func:`closest_point`)
--------------------------------------------------------
``tensors`` is a :class:`mjx_graspadmm.assets.meshtensor.MeshTensors` (normalised units plus a
``scale`` scalar). A query point (object frame, metres) is divided by ``scale``, its voxel cell is
looked up (clamped to the grid), the cell's K candidate triangles are tested with a vectorised
point-triangle distance (Ericson's Voronoi-region method, computed relative to the triangle's
first vertex), the nearest is kept, and the winner is re-evaluated with gradients flowing through
the query point. Guarantee: the result is the exact closest point (up to float32 round-off)
whenever the query lies inside the grid and its distance to the surface is below the cell's
certified radius ``cell_radius`` (``+inf`` for most cells; see ``meshtensor``); the ``exact``
output says whether this holds for each query. By construction the grid covers the bounding box
plus ``ObjectConfig.grid_margin`` (normalised units; 0.3 = 3 cm at size 0.1 m) and the build
reports the smallest certified radius within that margin band.

Normals point INTO the object (the paper's convention). ``normal`` is the barycentric
interpolation of per-corner normals (smoothed across edges whose dihedral angle is below
``meshtensor.SMOOTH_ANGLE_DEG``, so flat faces of boxes stay flat), normalised; ``face_normal`` is
the winning triangle's geometric normal. ``inside`` uses angle-weighted pseudo-normals of the
closest feature (face / edge / vertex), which is exact for closed, consistently oriented meshes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

_TINY = 1e-30


def _dot(a, b):
    return jnp.sum(a * b, axis=-1)


def _safe_div(num, den):
    den_ok = jnp.where(den == 0, 1.0, den)
    return jnp.where(den == 0, 0.0, num / den_ok)


def safe_norm(x, axis=-1, keepdims=False):
    """Euclidean norm with a finite (zero) gradient at 0."""
    sq = jnp.sum(x * x, axis=axis, keepdims=keepdims)
    pos = sq > _TINY
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def safe_normalize(x, fallback=None, axis=-1):
    """x / |x| with a finite gradient; where |x| == 0 returns ``fallback`` (default +z)."""
    n = safe_norm(x, axis=axis, keepdims=True)
    if fallback is None:
        fallback = jnp.zeros_like(x).at[..., 2].set(1.0)
    ok = n > 0
    return jnp.where(ok, x / jnp.where(ok, n, 1.0), fallback)


# ---------------------------------------------------------------------------------------------
# point-triangle
# ---------------------------------------------------------------------------------------------

# Region codes of the closest feature (index into MeshTensors.feature_normals' second axis).
FACE, EDGE_AB, EDGE_BC, EDGE_CA, VERT_A, VERT_B, VERT_C = range(7)


def _triangle_terms(ap, ab, ac):
    """Ericson's dot products d1..d6 and signed areas va, vb, vc of ap = p - a."""
    d1 = _dot(ab, ap)
    d2 = _dot(ac, ap)
    bp = ap - ab
    d3 = _dot(ab, bp)
    d4 = _dot(ac, bp)
    cp = ap - ac
    d5 = _dot(ab, cp)
    d6 = _dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    return d1, d2, d3, d4, d5, d6, va, vb, vc


def closest_on_triangle(p, a, b, c):
    """Closest point on triangle (a, b, c) to p; all (..., 3), broadcasting.

    Returns ``(offset, bary, region)``: ``offset`` = closest point − a (relative to the
    triangle, for float32 accuracy), barycentric weights (..., 3) of (a, b, c), and the region
    code (FACE, EDGE_AB, ...). Differentiable in p; no NaNs for degenerate triangles.
    """
    ab = b - a
    ac = c - a
    d1, d2, d3, d4, d5, d6, va, vb, vc = _triangle_terms(p - a, ab, ac)

    one = jnp.ones_like(d1)
    zero = jnp.zeros_like(d1)
    # face interior
    denom = va + vb + vc
    v_f = _safe_div(vb, denom)
    w_f = _safe_div(vc, denom)
    u, v, w, reg = 1.0 - v_f - w_f, v_f, w_f, jnp.full(d1.shape, FACE, jnp.int32)
    e1, e2 = d4 - d3, d5 - d6
    t_bc = _safe_div(e1, e1 + e2)
    t_ac = _safe_div(d2, d2 - d6)
    t_ab = _safe_div(d1, d1 - d3)
    # Voronoi regions outside the face, in Ericson's order (a later region wins where two
    # tests overlap on degenerate triangles): (region, test, barycentric weights there).
    regions = (
        (EDGE_BC, (va <= 0) & (e1 >= 0) & (e2 >= 0), (zero, 1.0 - t_bc, t_bc)),
        (EDGE_CA, (vb <= 0) & (d2 >= 0) & (d6 <= 0), (1.0 - t_ac, zero, t_ac)),
        (VERT_C, (d6 >= 0) & (d5 <= d6), (zero, zero, one)),
        (EDGE_AB, (vc <= 0) & (d1 >= 0) & (d3 <= 0), (1.0 - t_ab, t_ab, zero)),
        (VERT_B, (d3 >= 0) & (d4 <= d3), (zero, one, zero)),
        (VERT_A, (d1 <= 0) & (d2 <= 0), (one, zero, zero)),
    )
    for code, m, (ur, vr, wr) in regions:
        u, v, w = jnp.where(m, ur, u), jnp.where(m, vr, v), jnp.where(m, wr, w)
        reg = jnp.where(m, code, reg)

    offset = v[..., None] * ab + w[..., None] * ac
    return offset, jnp.stack([u, v, w], axis=-1), reg


def point_triangle_sqdist(p, a, b, c):
    """Squared distance from p to triangle (a, b, c), broadcasting over leading axes."""
    off, _, _ = closest_on_triangle(p, a, b, c)
    d = (p - a) - off
    return _dot(d, d)


# Per-triangle table for the fast candidate distance (structure of arrays along the last axis of
# MeshTensors.tri_table): a (0:3), ab (3:6), ac (6:9), rows of inv([ab, ac, n]) (9:18),
# |n|² (18), 1/|ab|² (19), 1/|ac|² (20), 1/|bc|² (21).
TRI_TABLE_WIDTH = 22


def triangle_table(tri):
    """numpy (F, 3, 3) non-degenerate triangles → (F, 22) float32 table (see TRI_TABLE_WIDTH)."""
    import numpy as np

    tri = np.asarray(tri, np.float64)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, bc = b - a, c - a, c - b
    n = np.cross(ab, ac)
    m = np.linalg.inv(np.stack([ab, ac, n], axis=-1))        # rows map ap -> (v, w, s)
    inv = lambda e: 1.0 / np.maximum(np.sum(e * e, -1), 1e-30)  # noqa: E731
    return np.concatenate([a, ab, ac, m.reshape(-1, 9), np.sum(n * n, -1)[:, None],
                           inv(ab)[:, None], inv(ac)[:, None], inv(bc)[:, None]],
                          axis=-1).astype(np.float32)


def table_sqdist(p, t):
    """Squared point-triangle distance, fast branch-free form for candidate selection.

    p: (..., 3) broadcastable against the table columns t (..., 22) → (...). Accuracy matches
    :func:`point_triangle_sqdist` for non-degenerate triangles (the exact region of the winner is
    re-derived with :func:`closest_on_triangle`).
    """
    col = lambda i: t[..., i]  # noqa: E731
    apx, apy, apz = p[..., 0] - col(0), p[..., 1] - col(1), p[..., 2] - col(2)
    abx, aby, abz = col(3), col(4), col(5)
    acx, acy, acz = col(6), col(7), col(8)
    v = col(9) * apx + col(10) * apy + col(11) * apz
    w = col(12) * apx + col(13) * apy + col(14) * apz
    s = col(15) * apx + col(16) * apy + col(17) * apz
    inside = (v >= 0) & (w >= 0) & (v + w <= 1)
    plane2 = s * s * col(18)

    def seg(px, py, pz, ex, ey, ez, inv2):
        u = jnp.clip((px * ex + py * ey + pz * ez) * inv2, 0.0, 1.0)
        dx, dy, dz = px - u * ex, py - u * ey, pz - u * ez
        return dx * dx + dy * dy + dz * dz

    d_ab = seg(apx, apy, apz, abx, aby, abz, col(19))
    d_ac = seg(apx, apy, apz, acx, acy, acz, col(20))
    d_bc = seg(apx - abx, apy - aby, apz - abz, acx - abx, acy - aby, acz - abz, col(21))
    return jnp.where(inside, plane2, jnp.minimum(jnp.minimum(d_ab, d_ac), d_bc))


# ---------------------------------------------------------------------------------------------
# closest point on the object mesh
# ---------------------------------------------------------------------------------------------


class SurfaceHit(NamedTuple):
    """Result of :func:`closest_point`; every field has the query's leading shape ``(...)``.

    point (..., 3) closest surface point (metres, object frame); normal (..., 3) interpolated unit
    normal pointing INTO the object; distance (...) unsigned distance (metres); face (...) int32
    index of the closest triangle; face_normal (..., 3) its geometric normal (into the object);
    bary (..., 3) barycentric weights; region (...) closest feature code (FACE, EDGE_*, VERT_*);
    inside (...) bool, query inside the (closed) surface; exact (...) bool, the certified
    guarantee holds for this query (inside grid and distance below the cell radius).
    """

    point: jax.Array
    normal: jax.Array
    distance: jax.Array
    face: jax.Array
    face_normal: jax.Array
    bary: jax.Array
    region: jax.Array
    inside: jax.Array
    exact: jax.Array


def _cell_index(tensors, pn):
    res = tensors.cell_faces.shape[0]
    rel = (pn - tensors.grid_lo) * tensors.grid_inv_cell
    ijk = jnp.floor(rel).astype(jnp.int32)
    in_grid = jnp.all((ijk >= 0) & (ijk < res), axis=-1)
    ijk = jnp.clip(ijk, 0, res - 1)
    return (ijk[..., 0], ijk[..., 1], ijk[..., 2]), in_grid


def _closest_point_single(tensors, p):
    """One query point p (3,) in metres."""
    scale = tensors.scale
    pn = p / scale
    flat, in_grid = _cell_index(tensors, jax.lax.stop_gradient(pn))
    cand = tensors.cell_faces[flat]                      # (K,)
    table = tensors.tri_table[cand]                      # (K, 22)
    d2 = table_sqdist(jax.lax.stop_gradient(pn), table)
    k = jnp.argmin(d2)
    face = cand[k]
    a, b, c = tensors.triangles[face]
    off, bary, region = closest_on_triangle(pn, a, b, c)
    diff = (pn - a) - off
    dist_n = safe_norm(diff)
    point = (a + off) * scale
    cn = tensors.corner_normals[face]                    # (3, 3) inward
    normal = safe_normalize(bary @ cn, fallback=tensors.face_normals[face])
    fnorm = tensors.face_normals[face]
    pseudo = tensors.feature_normals[face, region]       # inward
    inside = _dot(jax.lax.stop_gradient(diff), pseudo) > 0
    exact = in_grid & (jax.lax.stop_gradient(dist_n) < tensors.cell_radius[flat])
    return SurfaceHit(point, normal, dist_n * scale, face, fnorm, bary, region, inside, exact)


def closest_point(tensors, points):
    """Exact closest point on the object surface for points (..., 3) in metres.

    Returns a :class:`SurfaceHit`. Differentiable w.r.t. ``points`` (point, normal and distance
    have finite gradients everywhere; the triangle choice is piecewise constant).
    """
    points = jnp.asarray(points, jnp.float32)
    tensors = jax.tree_util.tree_map(jnp.asarray, tensors)
    lead = points.shape[:-1]
    flat = points.reshape(-1, 3)
    hit = jax.vmap(_closest_point_single, in_axes=(None, 0))(tensors, flat)
    return jax.tree_util.tree_map(lambda x: x.reshape(lead + x.shape[1:]), hit)


def sphere_distance(tensors, centres, radii):
    """Signed distance (m) of each sphere (centres (S, 3), radii (S,)) to the object surface:
    the centre's signed distance (negative inside) minus the radius; shape (S,)."""
    hit = closest_point(tensors, centres)
    return jnp.where(hit.inside, -hit.distance, hit.distance) - radii


def sphere_penetration(tensors, centres, radii):
    """Deepest penetration (m, >= 0) of spheres (centres (S, 3), radii (S,)) into the object:
    max over spheres of radius minus the centre's signed distance (negative inside)."""
    return jnp.maximum(jnp.max(-sphere_distance(tensors, centres, radii)), 0.0)


# ---------------------------------------------------------------------------------------------
# hand link primitives (MuJoCo size conventions)
# ---------------------------------------------------------------------------------------------

SPHERE, CAPSULE, CYLINDER, BOX = "sphere", "capsule", "cylinder", "box"


def _to_local(p, pos, rot):
    return (p - pos) @ rot  # rot^T (p - pos), broadcasting over leading axes of p


def _to_world(x, pos, rot, is_dir=False):
    y = x @ rot.T
    return y if is_dir else y + pos


def _local_sphere(x, size):
    r = size[0]
    n = safe_normalize(x)
    return r * n, n


def _local_capsule(x, size):
    r, hl = size[0], size[1]
    s = jnp.clip(x[..., 2], -hl, hl)
    axis_pt = jnp.stack([jnp.zeros_like(s), jnp.zeros_like(s), s], -1)
    d = x - axis_pt
    # Fallback direction on the axis: +x radial (or ±z at the tips).
    fb = jnp.zeros_like(x).at[..., 0].set(1.0)
    n = safe_normalize(d, fallback=fb)
    return axis_pt + r * n, n


def _local_cylinder(x, size):
    r, hl = size[0], size[1]
    rho_vec = x[..., :2]
    rho = safe_norm(rho_vec)
    fb = jnp.zeros_like(rho_vec).at[..., 0].set(1.0)
    radial = safe_normalize(rho_vec, fallback=fb)
    z = x[..., 2]
    sz = jnp.where(z >= 0, 1.0, -1.0)
    # outside: clamp radially and axially
    rho_c = jnp.minimum(rho, r)
    z_c = jnp.clip(z, -hl, hl)
    q_out = jnp.concatenate([radial * rho_c[..., None], z_c[..., None]], -1)
    inside = (rho <= r) & (jnp.abs(z) <= hl)
    # inside: nearest of side wall or cap
    to_side = r - rho
    to_cap = hl - jnp.abs(z)
    side = to_side < to_cap
    q_side = jnp.concatenate([radial * r, z[..., None]], -1)
    q_cap = jnp.concatenate([rho_vec, (sz * hl)[..., None]], -1)
    n_side = jnp.concatenate([radial, jnp.zeros_like(z)[..., None]], -1)
    n_cap = jnp.zeros_like(x).at[..., 2].set(sz)
    q_in = jnp.where(side[..., None], q_side, q_cap)
    n_in = jnp.where(side[..., None], n_side, n_cap)
    # outside normal: direction to the point, or the feature normal when (nearly) on the surface
    n_feat = jnp.where((jnp.abs(z) > hl)[..., None], n_cap, n_side)
    n_out = safe_normalize(x - q_out, fallback=n_feat)
    q = jnp.where(inside[..., None], q_in, q_out)
    n = jnp.where(inside[..., None], n_in, n_out)
    return q, n


def _local_box(x, size):
    h = size[:3]
    q_out = jnp.clip(x, -h, h)
    inside = jnp.all(jnp.abs(x) <= h, axis=-1)
    gap = h - jnp.abs(x)                    # distance to each face pair (>= 0 inside)
    axis = jnp.argmin(gap, axis=-1)
    onehot = jax.nn.one_hot(axis, 3, dtype=x.dtype)
    sgn = jnp.where(x >= 0, 1.0, -1.0)
    q_in = jnp.where(onehot > 0, sgn * h, x)
    n_in = onehot * sgn
    n_out = safe_normalize(x - q_out, fallback=n_in)
    q = jnp.where(inside[..., None], q_in, q_out)
    n = jnp.where(inside[..., None], n_in, n_out)
    return q, n


_PRIMITIVES = {SPHERE: _local_sphere, CAPSULE: _local_capsule, CYLINDER: _local_cylinder,
               BOX: _local_box}


def closest_point_primitive(kind, points, pos, rot, size):
    """Closest surface point and OUTWARD unit normal on a primitive, for points inside or out.

    kind: "sphere" | "capsule" | "cylinder" | "box" (static). points (..., 3) world frame; pos (3,),
    rot (3, 3) body-to-world rotation matrix; size (3,) MuJoCo geom size (sphere r; capsule and
    cylinder r, half-length along local z; box half-extents). Returns (point (..., 3), normal
    (..., 3)). For points outside, the normal is the direction from the surface point to the
    query (the feature normal when the query is on the surface); inside, the normal of the
    nearest face / wall.
    """
    points = jnp.asarray(points, jnp.float32)
    x = _to_local(points, pos, rot)
    q, n = _PRIMITIVES[kind](x, jnp.asarray(size, jnp.float32))
    return _to_world(q, pos, rot), _to_world(n, pos, rot, is_dir=True)
