"""The hand as the compiled programs see it: hashable per-hand tables and MJX-data kinematics.

:class:`HandStatic` holds what the jitted refinement and GPU filter need to know about the hand
in the optimisation scene (qpos addresses, the primary collision primitive of every link, finger
groups, covering spheres, the object's piece geoms), as tuples so it can be a static argument
of ``jax.jit``. The functions below read hand points and penetration off ``mjx.Data``; they are
shared by the MJX refiner (:mod:`mjx_graspadmm.admm`), the GPU filter
(:mod:`mjx_graspadmm.gpu_filter`) and the CPU-MuJoCo baseline of ``bench/throughput.py``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_graspadmm import geometry
from mjx_graspadmm.assets.geom_primitives import geom_spheres, is_collision_geom
from mjx_graspadmm.assets.hands import HandAsset

log = logging.getLogger(__name__)


def import_mjx():
    """``mujoco.mjx``, whose optional warp backend prints "Failed to import warp" on stdout
    when warp-lang is absent: the lines go to this module's log at DEBUG instead."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        from mujoco import mjx as module
    for line in buf.getvalue().splitlines():
        log.debug("mujoco.mjx: %s", line)
    return module


mjx = import_mjx()

# Link primitives the hand step can slide a hand point on, by MuJoCo geom type.
KIND_CODES = {int(mujoco.mjtGeom.mjGEOM_SPHERE): 0, int(mujoco.mjtGeom.mjGEOM_CAPSULE): 1,
              int(mujoco.mjtGeom.mjGEOM_CYLINDER): 2, int(mujoco.mjtGeom.mjGEOM_BOX): 3}
KINDS = (geometry.SPHERE, geometry.CAPSULE, geometry.CYLINDER, geometry.BOX)

# Spacing (m) of the covering spheres of the hand's primitive geoms, as in the initialisation's
# penetration filter.
SPHERE_SPACING = 0.008


@dataclasses.dataclass(frozen=True)
class HandStatic:
    """Hashable per-hand constants of the compiled programs (all tuples)."""

    root_qpos_adr: int
    joint_qpos_adr: tuple
    mocap_id: int
    hand_body_ids: tuple          # hand.body_names order -> mjx body id
    link_geom: tuple              # hand.body_names order -> primary collision geom id
    link_kind: tuple              # kind code of that geom
    body_group: tuple             # hand.body_names order -> group index (-1: none)
    num_groups: int
    root_link: int                # hand.body_names index of the root body (the palm)
    sphere_geom: tuple = ()       # covering spheres of the hand's collision geoms: geom id,
    sphere_centre: tuple = ()     # centre in the geom frame (3 floats),
    sphere_radius: tuple = ()     # radius,
    sphere_group: tuple = ()      # group index of its body (-1: none),
    sphere_slack: tuple = ()      # how far the geom's surface can stand out of the spheres (m)
    object_geoms: tuple = ()      # the object's piece geoms and
    object_meshes: tuple = ()     # their convex meshes (index into mesh_convex)

    @staticmethod
    def build(hand: HandAsset, scene) -> "HandStatic":
        """The tables of ``hand`` in its optimisation scene (:class:`~mjx_graspadmm.scene.Scene`).
        A link's primary geom is its first primitive collision geom, never an MJX-only capsule
        stand-in sphere (``scene.mjx_spheres``)."""
        m = scene.model
        group_names = tuple(hand.groups)
        stand_in = set(int(g) for g in scene.mjx_spheres)
        link_geom, link_kind = [], []
        for b in hand.body_names:
            bid = m.body(b).id
            geoms = [g for g in np.nonzero(m.geom_bodyid == bid)[0] if is_collision_geom(m, g)
                     and int(m.geom_type[g]) in KIND_CODES and g not in stand_in]
            g = geoms[0] if geoms else int(scene.hand_geoms[0])
            link_geom.append(int(g))
            link_kind.append(KIND_CODES.get(int(m.geom_type[g]), 1))
        body_group = hand.body_groups(group_names)
        return HandStatic(
            root_qpos_adr=scene.root_qpos_adr,
            joint_qpos_adr=tuple(int(i) for i in scene.joint_qpos_adr),
            mocap_id=scene.mocap_id,
            hand_body_ids=tuple(int(m.body(b).id) for b in hand.body_names),
            link_geom=tuple(link_geom), link_kind=tuple(link_kind),
            body_group=tuple(body_group), num_groups=len(group_names),
            root_link=hand.body_names.index(hand.root_body),
            object_geoms=tuple(int(g) for g in scene.object_geoms),
            object_meshes=tuple(int(m.geom_dataid[g]) for g in scene.object_geoms),
            **covering_spheres(m, scene.hand_geoms,
                               {int(m.body(b).id): g for b, g in zip(hand.body_names,
                                                                     body_group)}))


def sphere_slack(m: mujoco.MjModel, g: int, centres: np.ndarray, radii: np.ndarray) -> float:
    """Largest distance from a point of geom ``g``'s surface to the union of its covering
    spheres (m): the spheres lie inside the geom, so a geom within ``tol`` of the object has a
    sphere within ``tol + slack`` of it."""
    if len(radii) == 0:
        return 0.0
    t, size = int(m.geom_type[g]), m.geom_size[g]
    G = mujoco.mjtGeom
    if t in (int(G.mjGEOM_CAPSULE), int(G.mjGEOM_CYLINDER)):
        r = float(size[0])
        gap = float(np.max(np.diff(np.sort(centres[:, 2])))) if len(radii) > 1 else 0.0
        bulge = r - np.sqrt(max(r * r - (gap / 2) ** 2, 0.0))
        # a cylinder's rim stands out of its end spheres by r (sqrt 2 - 1)
        return float(bulge + (r * (np.sqrt(2) - 1) if t == int(G.mjGEOM_CYLINDER) else 0.0))
    if t == int(G.mjGEOM_BOX):
        # sampled surface points against the sphere union (corners are the worst case)
        h = size[:3]
        grid = np.stack(np.meshgrid(*[np.linspace(-x, x, 9) for x in h], indexing="ij"),
                        -1).reshape(-1, 3)
        on_surface = grid[np.any(np.isclose(np.abs(grid), h), axis=1)]
        d = np.linalg.norm(on_surface[:, None] - centres[None], axis=-1) - radii[None]
        return float(np.max(np.min(d, axis=1)))
    return 0.0


def covering_spheres(m: mujoco.MjModel, hand_geoms, body_group: dict,
                     spacing: float = SPHERE_SPACING) -> dict:
    """Spheres covering the hand's primitive collision geoms, with each sphere's finger group
    (``body_group``: body id -> group index) and its geom's slack (:func:`sphere_slack`), as
    the hashable tuple fields of :class:`HandStatic`."""
    geom, centre, radius, group, slack = [], [], [], [], []
    for g in hand_geoms:
        if not is_collision_geom(m, int(g)):
            continue
        c, r = geom_spheres(m, int(g), spacing)
        geom += [int(g)] * len(r)
        centre += [tuple(float(x) for x in row) for row in c]
        radius += [float(x) for x in r]
        group += [body_group.get(int(m.geom_bodyid[g]), -1)] * len(r)
        slack += [sphere_slack(m, int(g), c, r)] * len(r)
    return {"sphere_geom": tuple(geom), "sphere_centre": tuple(centre),
            "sphere_radius": tuple(radius), "sphere_group": tuple(group),
            "sphere_slack": tuple(slack)}


# ---------------------------------------------------------------------------------------------
# kinematics on mjx.Data (one candidate; vmapped by the callers)


def link_closest(st: HandStatic, geom_size, geom_xpos, geom_xmat, body_index, targets):
    """Closest points (m, 3, world frame) to ``targets`` (m, 3) on each contact's link
    primitive; ``geom_size`` (ngeom, 3) of the model, ``geom_xpos`` (ngeom, 3) and
    ``geom_xmat`` (ngeom, 3, 3) of the data, ``body_index`` (m,) into ``hand.body_names``."""
    geom = jnp.asarray(st.link_geom)[body_index]
    kind = jnp.asarray(st.link_kind)[body_index]
    pos, rot, size = geom_xpos[geom], geom_xmat[geom], geom_size[geom]

    def one(t, p, r, s, k):
        cands = [geometry.closest_point_primitive(name, t, p, r, s)[0] for name in KINDS]
        return jnp.select([k == i for i in range(len(KINDS))], cands, cands[1])

    return jax.vmap(one)(targets, pos, rot, size, kind)


def hand_world(st: HandStatic, d, body_index, local):
    """World positions (m, 3) of hand points given in their links' frames (m, 3)."""
    bid = jnp.asarray(st.hand_body_ids)[body_index]
    return d.xpos[bid] + jnp.einsum("mij,mj->mi", d.xmat[bid], local)


def mjx_penetration(d, inflation: float):
    """Deepest hand-object penetration (m) into the real pieces: MJX collides against hulls
    inflated by ``inflation`` (see :func:`~mjx_graspadmm.assets.objects.inflate_hull`), and
    marks separated pairs with a positive dist."""
    dist = d._impl.contact.dist
    return jnp.maximum(-jnp.min(dist) - inflation, 0.0) if dist.shape[0] else jnp.zeros(())
