"""The geometry of single MuJoCo geoms: which collide, the spheres covering them, their signed
distance fields and triangle meshes. Shared by hand loading (candidate checks), the
initialisation's penetration filter, the GPU filter, the MJX scene's capsule chains and the
capsule fit of ``hand init --capsules``."""

from __future__ import annotations

import mujoco
import numpy as np
import trimesh

G = mujoco.mjtGeom


def is_collision_geom(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def geom_spheres(model: mujoco.MjModel, g: int, spacing: float):
    """Spheres (geom frame centres (n, 3), radii (n,)) covering one primitive geom: a sphere
    itself; a capsule or cylinder by spheres of its radius on its axis, end to end, at most
    ``spacing`` apart; a box by spheres of its smallest half-size on a grid; none for meshes.
    Shared by the initialisation's penetration filter, the GPU filter and the MJX scene's
    capsule chains."""
    t, s = int(model.geom_type[g]), model.geom_size[g]
    if t == int(G.mjGEOM_SPHERE):
        return np.zeros((1, 3)), np.array([s[0]])
    if t in (int(G.mjGEOM_CAPSULE), int(G.mjGEOM_CYLINDER)):
        n = max(2, int(np.ceil(2 * s[1] / spacing)) + 1)
        z = np.linspace(-s[1], s[1], n)
        return np.stack([np.zeros(n), np.zeros(n), z], 1), np.full(n, s[0])
    if t == int(G.mjGEOM_BOX):
        r = s[:3].min()
        axes = [np.linspace(-(h - r), h - r, max(1, int(np.ceil(2 * (h - r) / spacing)) + 1))
                for h in s[:3]]
        c = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        return c, np.full(len(c), r)
    # meshes and others: one sphere on the bounding radius would be far too coarse; skip.
    return np.zeros((0, 3)), np.zeros(0)


def primitive_sdf(model: mujoco.MjModel, g: int, x: np.ndarray) -> float:
    """Signed distance of a geom-frame point to geom ``g`` (exact for primitives; for meshes,
    the distance to the plane set of the convex hull, exact on faces, a lower bound near edges)."""
    t = int(model.geom_type[g])  # plain int: numpy ints and mjtGeom do not always compare
    s = model.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(np.linalg.norm(x) - s[0])
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(x[2], -s[1], s[1])
        return float(np.linalg.norm(x - np.array([0, 0, z])) - s[0])
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        dr = np.hypot(x[0], x[1]) - s[0]
        dz = abs(x[2]) - s[1]
        return float(min(max(dr, dz), 0.0) + np.hypot(max(dr, 0.0), max(dz, 0.0)))
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        q = np.abs(x) - s[:3]
        return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        k = np.linalg.norm(x / s[:3])
        return float((k - 1.0) * s[:3].min())
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        from scipy.spatial import ConvexHull
        mid = model.geom_dataid[g]
        start, n = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        verts = model.mesh_vert[start:start + n]
        eq = ConvexHull(verts).equations
        return float(np.max(eq[:, :3] @ x + eq[:, 3]))
    raise ValueError(f"geom {model.geom(g).name!r}: unsupported geom type {t} for contact points")


def geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    """Geom ``g``'s collision surface in its geom frame (None for planes, heightfields and
    other unbounded types)."""
    t, s = int(model.geom_type[g]), model.geom_size[g]
    if t == int(G.mjGEOM_SPHERE):
        return trimesh.creation.icosphere(subdivisions=3, radius=s[0])
    if t == int(G.mjGEOM_CAPSULE):
        return trimesh.creation.capsule(height=2 * s[1], radius=s[0], count=[32, 32])
    if t == int(G.mjGEOM_CYLINDER):
        return trimesh.creation.cylinder(radius=s[0], height=2 * s[1], sections=48)
    if t == int(G.mjGEOM_BOX):
        return trimesh.creation.box(extents=2 * s[:3])
    if t == int(G.mjGEOM_ELLIPSOID):
        m = trimesh.creation.icosphere(subdivisions=3)
        m.apply_scale(s[:3])
        return m
    if t == int(G.mjGEOM_MESH):
        mid = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        return trimesh.Trimesh(model.mesh_vert[v0:v0 + nv].astype(np.float64)).convex_hull
    return None


def geom_frame(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """(rotation (3, 3), position (3,)) of geom ``g`` in its body's frame."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    return rot.reshape(3, 3), model.geom_pos[g].copy()


def geom_sdf(model: mujoco.MjModel, g: int, x: np.ndarray) -> np.ndarray:
    """(n,) signed distance of geom-frame points (n, 3) to geom ``g`` (meshes: their convex
    hull's plane distance, exact on faces, a lower bound near edges)."""
    t, s = int(model.geom_type[g]), model.geom_size[g]
    if t == int(G.mjGEOM_SPHERE):
        return np.linalg.norm(x, axis=1) - s[0]
    if t == int(G.mjGEOM_CAPSULE):
        return capsule_sdf(x, s[0], s[1])
    if t == int(G.mjGEOM_CYLINDER):
        dr, dz = np.hypot(x[:, 0], x[:, 1]) - s[0], np.abs(x[:, 2]) - s[1]
        return np.minimum(np.maximum(dr, dz), 0) + np.hypot(np.maximum(dr, 0), np.maximum(dz, 0))
    if t == int(G.mjGEOM_BOX):
        return box_sdf(x, s[:3])
    m = geom_mesh(model, g)
    if m is None:
        return np.full(len(x), np.inf)
    eq = trimesh.Trimesh(m.vertices, m.faces).convex_hull
    return np.max(x @ eq.face_normals.T - np.sum(eq.face_normals * eq.triangles[:, 0], 1), 1)


def capsule_sdf(x: np.ndarray, r: float, h: float) -> np.ndarray:
    z = np.clip(x[:, 2], -h, h)
    return np.linalg.norm(x - np.stack([0 * z, 0 * z, z], 1), axis=1) - r


def box_sdf(x: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(x) - half
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(1), 0)
