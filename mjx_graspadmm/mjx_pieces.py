"""An object's convex pieces as fixed-shape MJX collision meshes.

One compiled refinement program serves every object: the MJX model is built once from a
template object, and each object only swaps the values of its pieces (:func:`object_model`),
so every piece must have the same array shapes whatever its hull looks like.

MJX's mesh colliders (``_sphere_convex``, ``_capsule_convex``, ``_convex_convex``) pick the face
of best support and clip against *that face's* side planes, so they expect coplanar triangles
merged into one polygon, as MJX's own ``mesh.convex`` does. Fed triangles, a capsule pressing a
flat face over the neighbouring triangle of the same plane gets no contact at all: 73 of 200
random 3 mm capsule contacts on a box's face were missed with triangles and 0 with merged
faces (``tests/test_mjx_pieces.py``), and on the built-in box the refined hands penetrated up
to 35 mm while MJX reported nothing. :func:`convex_piece` therefore merges coplanar hull
triangles into polygons of at most :data:`MAX_FACE_VERTICES` vertices (MJX's own limit; a
larger facet is split into a fan of such polygons, which keeps the facet's area exact, where
MJX subsamples its vertices).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.spatial import ConvexHull

# MJX's ``mesh._MAX_HULL_FACE_VERTICES``: the most vertices of one polygon face.
MAX_FACE_VERTICES = 20
# Triangles whose unit normals agree within COPLANAR_COS (1 - cos; 1.4e-5 rad, 1.4 um over
# 10 cm) and whose planes lie within COPLANAR_OFFSET (m) of each other form one facet.
COPLANAR_COS = 1e-10
COPLANAR_OFFSET = 1e-7


def _facets(hull: ConvexHull) -> list:
    """Groups of hull simplices that share a plane (connected through shared edges)."""
    n = len(hull.simplices)
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    eq = hull.equations
    for i, nbrs in enumerate(hull.neighbors):
        for j in nbrs:
            if (1.0 - eq[i, :3] @ eq[j, :3] < COPLANAR_COS
                    and abs(eq[i, 3] - eq[j, 3]) < COPLANAR_OFFSET):
                parent[root(i)] = root(int(j))
    groups: dict = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def _polygon(verts: np.ndarray, ids: np.ndarray, normal: np.ndarray) -> list:
    """The facet's boundary vertex ids (collinear ones kept, so neighbouring faces share
    their edges), counter-clockwise about its outward ``normal``."""
    pts = verts[ids]
    centre = pts.mean(0)
    u = pts[0] - centre
    u = u / np.linalg.norm(u)
    uv = (pts - centre) @ np.stack([u, np.cross(normal, u)], 1)
    if len(ids) > 3:  # drop vertices strictly inside the facet
        outline = ConvexHull(uv).equations      # (k, 3): a x + b y + c <= 0 inside
        on_edge = np.min(np.abs(uv @ outline[:, :2].T + outline[:, 2]), axis=1)
        keep = on_edge < 1e-9 + 1e-7 * np.abs(uv).max()
        ids, uv = ids[keep], uv[keep]
    return [int(i) for i in ids[np.argsort(np.arctan2(uv[:, 1], uv[:, 0]))]]


def _split(poly: list, limit: int) -> list:
    """A convex polygon as a fan of convex polygons of at most ``limit`` vertices."""
    if len(poly) <= limit:
        return [poly]
    out, start = [], 1
    while start < len(poly) - 1:
        end = min(start + limit - 2, len(poly) - 1)
        out.append([poly[0]] + poly[start:end + 1])
        start = end
    return out


def convex_piece(vertices: np.ndarray, max_vertices: int):
    """A piece's hull as fixed-shape MJX ``ConvexMesh`` arrays, relative to its centre.

    Returns (centre (3,), radius, ConvexMesh) with vert (V, 3); face (2V-4, P, 3): polygons of
    coplanar hull triangles, counter-clockwise about their outward normal, P =
    :data:`MAX_FACE_VERTICES`, a polygon with fewer vertices repeating its last one (as MJX
    pads); face_normal (2V-4, 3); edge (3V-6, 2) and edge_face_normal (3V-6, 2, 3): the polygon
    edges with the normals of their two faces. V = ``max_vertices``; 2V-4 and 3V-6 bound a
    hull's triangles and edges, and padding repeats the first entry, which leaves support
    functions and separating-axis tests unchanged.
    """
    from mujoco.mjx._src.types import ConvexMesh

    pts = np.asarray(vertices, np.float64)
    hull = ConvexHull(pts)
    verts = pts[hull.vertices]
    if len(verts) > max_vertices:
        raise ValueError(f"piece has {len(verts)} hull vertices > budget {max_vertices}")
    centre = 0.5 * (verts.min(0) + verts.max(0))
    verts = verts - centre
    remap = np.full(len(pts), -1)
    remap[hull.vertices] = np.arange(len(hull.vertices))
    faces, normals = [], []
    for group in _facets(hull):
        normal = hull.equations[group[0], :3]
        ids = np.unique(remap[hull.simplices[group]])
        for poly in _split(_polygon(verts, ids, normal), MAX_FACE_VERTICES):
            faces.append(poly + [poly[-1]] * (MAX_FACE_VERTICES - len(poly)))
            normals.append(normal)
    edges: dict = {}
    for k, poly in enumerate(faces):
        for a, b in zip(poly, np.roll(poly, -1)):
            if a != b:
                edges.setdefault(tuple(sorted((int(a), int(b)))), []).append(k)
    edge = np.array(list(edges))
    edge_fn = np.array([[normals[f[0]], normals[f[-1]]] for f in edges.values()])
    normals = np.array(normals)
    V, F, E = max_vertices, 2 * max_vertices - 4, 3 * max_vertices - 6

    def pad(x, n):
        return np.concatenate([x, np.repeat(x[:1], n - len(x), axis=0)])

    mesh = ConvexMesh(vert=jnp.asarray(pad(verts, V), jnp.float32),
                      face=jnp.asarray(pad(verts[np.array(faces)], F), jnp.float32),
                      face_normal=jnp.asarray(pad(normals, F), jnp.float32),
                      edge=jnp.asarray(pad(edge, E), jnp.int32),
                      edge_face_normal=jnp.asarray(pad(edge_fn, E), jnp.float32))
    return centre, float(np.linalg.norm(verts, axis=1).max()), mesh


def object_model(base, object_geoms: np.ndarray, pieces, max_vertices: int):
    """``base`` (an ``mjx.Model``) with its object pieces replaced by ``pieces`` (list of
    (V_i, 3) arrays, metres, object frame). Shapes never change, so jitted functions of the
    model do not recompile."""
    if len(pieces) != len(object_geoms):
        raise ValueError(f"object has {len(pieces)} pieces, the scene expects "
                         f"{len(object_geoms)}")
    meshes = list(base._impl.mesh_convex)
    pos, quat, rbound = base.geom_pos, base.geom_quat, base.geom_rbound
    aabb = base.geom_aabb
    for g, verts in zip(object_geoms, pieces):
        centre, radius, mesh = convex_piece(verts, max_vertices)
        meshes[int(base.geom_dataid[g])] = mesh
        pos = pos.at[g].set(jnp.asarray(centre, pos.dtype))
        quat = quat.at[g].set(jnp.array([1.0, 0, 0, 0], quat.dtype))
        rbound = rbound.at[g].set(radius)
        half = np.abs(np.asarray(mesh.vert)).max(0)
        aabb = aabb.at[g].set(jnp.asarray(np.concatenate([np.zeros(3), half]), aabb.dtype))
    impl = base._impl.replace(mesh_convex=tuple(meshes))
    return base.replace(geom_pos=pos, geom_quat=quat, geom_rbound=rbound, geom_aabb=aabb,
                        _impl=impl)
