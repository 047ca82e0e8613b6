"""``mjx.step`` with an exact broadphase for the hand-object pairs of the optimisation scene.

MJX's collision driver runs every pair its filters allow, every substep: on the Allegro that is
each of the hand's 123 capsule stand-in spheres against each of the object's 16 convex pieces
(1,968 sphere-hull narrowphases) and the palm box against every piece by a separating-axis test
over all edge pairs (12 x up to 186 edges). On the CPU that was 96 % of a refinement step
(B = 64: collision 242 ms of a 252 ms step; the palm's 16 box-hull tests 136 ms of it), while
in a grasp only a few dozen of those pairs are anywhere near touching.

A pair can only touch when the hand geom reaches the piece's bounding box (in the piece frame;
the hull lies inside it): MJX's sphere-hull and hull-hull colliders report a negative distance
only for intersecting shapes, and a contact at a non-negative distance makes no force (the
optimisation scene has no margins, and the bound subtracts any: MJX's contact row is active
for ``dist - margin < 0``). So per candidate and per hand geom type (sphere, box), this
driver ranks the pairs by the distance from the hand geom's bounding sphere to the piece's box
(:func:`_gap`), keeps the ``budget`` closest and runs MJX's own narrowphase on those only.
Whenever no more than ``budget`` pairs reach their boxes, the contacts that make forces are
exactly MJX's driver's, and so is the step;
:func:`overflow` counts the pairs beyond the budget (``tests/test_admm.py`` checks it on refined
grasps). The remaining groups (finger self-collision) run as in MJX.

MJX's ``forward`` is a list of stage calls; :func:`forward` is the same list with this
collision in place of ``collision_driver.collision`` (mujoco-mjx 3.17.0, pinned).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx
from mujoco.mjx._src import (collision_driver, constraint, math, mesh, sensor, smooth,
                             solver)
from mujoco.mjx._src import forward as mjx_forward
from mujoco.mjx._src.collision_convex import _convex_convex, _sphere_convex
from mujoco.mjx._src.collision_types import ConvexInfo, GeomInfo
from mujoco.mjx._src.types import GeomType, IntegratorType

# Hand geom types whose pairs with the object's convex pieces are culled, with MJX's
# narrowphase for them and its number of contacts per pair.
_NARROWPHASE = {GeomType.SPHERE: (_sphere_convex, 1), GeomType.BOX: (_convex_convex, 4)}


@dataclasses.dataclass(frozen=True)
class PairBudget:
    """Pairs kept per candidate for each culled hand geom type against the object's pieces
    (``SceneConfig.mjx_sphere_pairs`` / ``mjx_box_pairs``); 0 = every pair (MJX's driver)."""

    spheres: int = 0
    boxes: int = 0

    @staticmethod
    def from_config(scene) -> "PairBudget":
        """The budget of a :class:`~mjx_graspadmm.config.SceneConfig`."""
        return PairBudget(scene.mjx_sphere_pairs, scene.mjx_box_pairs)

    def of(self, geom_type) -> int:
        return {GeomType.SPHERE: self.spheres, GeomType.BOX: self.boxes}.get(geom_type, 0)


def _buckets(m, groups: dict, budget: PairBudget) -> tuple[dict, dict]:
    """MJX's contact groups split into culled buckets ((hand geom type, condim) -> [group
    keys]) and the groups run as MJX runs them. A group is culled when it pairs a culled hand
    type with a mesh whose arrays have the same shapes as the bucket's others (the pieces)."""
    culled, plain = {}, {}
    for key, contact in groups.items():
        t1, t2 = (GeomType(int(t)) for t in key.types)
        if t2 == GeomType.MESH and budget.of(t1) > 0:
            shape = jax.tree_util.tree_map(jnp.shape, m._impl.mesh_convex[key.data_ids[1]])
            first = culled.get((t1, key.condim))
            if first is None or first[0] == shape:
                culled.setdefault((t1, key.condim), (shape, []))[1].append(key)
                continue
        plain[key] = contact
    return {t: keys for t, (_, keys) in culled.items()}, plain


def _gap(m, d, geom_type, g1, g2):
    """Per pair, a lower bound on the distance from hand geom g1 to piece g2 (<= 0 where g1
    may reach it): from g1's bounding sphere (a sphere: itself) to g2's bounding sphere or to
    g2's bounding box in g2's frame, whichever is farther; for a box g1, also the separation
    of the two boxes along their six face normals (a separating axis test without the edge
    axes: positive only where they are apart)."""
    offset = d.geom_xpos[g1] - d.geom_xpos[g2]
    local = jnp.einsum("pji,pj->pi", d.geom_xmat[g2], offset) - m.geom_aabb[g2, :3]
    half = m.geom_aabb[g2, 3:]
    to_box = jnp.linalg.norm(jnp.maximum(jnp.abs(local) - half, 0.0), axis=-1)
    to_sphere = jnp.linalg.norm(offset, axis=-1) - m.geom_rbound[g2]
    margin = m.geom_margin[g1] + m.geom_margin[g2]
    gap = jnp.maximum(to_box, to_sphere) - m.geom_rbound[g1] - margin
    if geom_type != GeomType.BOX:
        return gap
    rot = jnp.einsum("pji,pjk->pik", d.geom_xmat[g2], d.geom_xmat[g1])  # g1 axes in g2 frame
    size = m.geom_size[g1]
    along_piece = jnp.abs(local) - half - jnp.einsum("pik,pk->pi", jnp.abs(rot), size)
    along_box = (jnp.abs(jnp.einsum("pik,pi->pk", rot, local)) - size
                 - jnp.einsum("pik,pi->pk", jnp.abs(rot), half))
    return jnp.maximum(gap, jnp.maximum(along_piece.max(-1), along_box.max(-1)) - margin)


def _best_face_hulls(m, d, meshes, mesh_of, g1, g2):
    """Per sphere (g1) x piece (g2) pair, the piece as MJX's sphere-hull collider sees it, cut
    to its face of best support. The collider finds that face (support ``(c - n r - v0) . n``
    of the sphere centre c over the face planes), reports a separation iff its support is
    >= 0, and clips against that face only, so it returns the same contact from the one
    face; gathering one face per pair instead of the whole padded hull (2V-4 polygons of 20
    vertices) is what makes the culled pairs cheap (CPU: 41 -> 12 ms for 96 pairs, B = 64).
    The vertex and edge arrays, which that collider never reads, are left empty."""
    normal = jnp.stack([x.face_normal for x in meshes])[mesh_of]        # (k, F, 3)
    first = jnp.stack([x.face[:, 0] for x in meshes])[mesh_of]         # (k, F, 3)
    pos2, mat2 = d.geom_xpos[g2], d.geom_xmat[g2]
    centre = jnp.einsum("pji,pj->pi", mat2, d.geom_xpos[g1] - pos2)
    low = centre[:, None] - normal * m.geom_size[g1, 0][:, None, None]
    best = jnp.argmax(jnp.einsum("pfi,pfi->pf", low - first, normal), axis=-1)
    face = jnp.stack([x.face for x in meshes])[mesh_of, best]          # (k, P, 3)
    k = g1.shape[0]
    return ConvexInfo(pos=pos2, mat=mat2, size=m.geom_size[g2],
                      vert=jnp.zeros((k, 0, 3)), face=face[:, None],
                      face_normal=normal[jnp.arange(k), best][:, None],
                      edge=jnp.zeros((k, 0, 2), jnp.int32),
                      edge_face_normal=jnp.zeros((k, 0, 2, 3)))


def _cull_bucket(m, d, geom_type, keys, groups, k):
    """The bucket's ``k`` nearest pairs (by :func:`_gap`) through MJX's narrowphase: a
    Contact with dist, pos and frame filled in (k x the collider's contacts per pair)."""
    contact = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *[groups[q] for q in keys])
    mesh_of = jnp.concatenate([jnp.full(len(groups[q].geom), i) for i, q in enumerate(keys)])
    g1, g2 = contact.geom.T
    k = min(k, g1.shape[0])
    _, idx = jax.lax.top_k(-_gap(m, d, geom_type, g1, g2), k)
    contact = jax.tree_util.tree_map(lambda x: x[idx], contact)
    g1, g2, mesh_of = g1[idx], g2[idx], mesh_of[idx]
    meshes = [m._impl.mesh_convex[q.data_ids[1]] for q in keys]
    info1 = GeomInfo(d.geom_xpos[g1], d.geom_xmat[g1], m.geom_size[g1])
    axes1 = GeomInfo(0, 0, 0)
    if geom_type == GeomType.SPHERE:
        info2 = _best_face_hulls(m, d, meshes, mesh_of, g1, g2)
    else:
        stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x)[mesh_of], *meshes)
        info2 = ConvexInfo(pos=d.geom_xpos[g2], mat=d.geom_xmat[g2], size=m.geom_size[g2],
                           **{f: getattr(stacked, f) for f in
                              ("vert", "face", "face_normal", "edge", "edge_face_normal")})
        info1 = mesh.box(info1)  # as MJX's collider: one box shape, scaled per pair
        axes1 = jax.tree_util.tree_map(lambda x: None, info1).replace(
            pos=0, mat=0, size=0, face=0, vert=0)
    fn, ncon = _NARROWPHASE[geom_type]
    dist, pos, normal = jax.vmap(fn, in_axes=(axes1, 0))(info1, info2)
    if ncon > 1:
        frame = jax.vmap(jax.vmap(math.make_frame))(normal)
        contact = jax.tree_util.tree_map(lambda x: jnp.repeat(x, ncon, axis=0), contact)
        dist, pos, frame = dist.reshape(-1), pos.reshape(-1, 3), frame.reshape(-1, 3, 3)
    else:
        frame = jax.vmap(math.make_frame)(normal)
    return contact.replace(dist=dist, pos=pos, frame=frame)


def collision(m, d, budget: PairBudget):
    """``collision_driver.collision`` with the hand-object pairs culled by ``budget``."""
    if d._impl.ncon == 0:
        return d
    groups = collision_driver._contact_groups(m, d)
    culled, plain = _buckets(m, groups, budget)
    contacts = {}
    max_pairs = collision_driver._numeric(m, "max_geom_pairs")
    for key, contact in plain.items():  # as MJX: its own pair cull only where asked for
        if max_pairs > -1 and contact.geom.shape[0] > max_pairs:
            pos1, pos2 = d.geom_xpos[contact.geom.T]
            size1, size2 = m.geom_rbound[contact.geom.T]
            gap = jnp.linalg.norm(pos2 - pos1, axis=-1) - (size1 + size2)
            _, idx = jax.lax.top_k(-gap, k=max_pairs)
            contact = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], contact)
        func = collision_driver._COLLISION_FUNC[key.types]
        dist, pos, frame = func(m, d, key, contact.geom)
        if func.ncon > 1:
            contact = jax.tree_util.tree_map(lambda x, r=func.ncon: jnp.repeat(x, r, 0), contact)
        contacts.setdefault(key.condim, []).append(contact.replace(dist=dist, pos=pos,
                                                                    frame=frame))
    for (geom_type, condim), keys in culled.items():
        contact = _cull_bucket(m, d, geom_type, keys, groups, budget.of(geom_type))
        contacts.setdefault(condim, []).append(contact)
    return d.tree_replace({"_impl.contact": _limit(m, d, contacts)})


def _limit(m, d, by_condim: dict):
    """MJX's tail: each condim's contacts cut to ``max_contact_points`` (deepest first) and
    concatenated by condim; the count must be the one ``mjx.make_data`` allotted."""
    max_points = collision_driver._numeric(m, "max_contact_points")
    out = []
    for condim in sorted(by_condim):
        c = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *by_condim[condim])
        if max_points > -1 and c.geom.shape[0] > max_points:
            _, idx = jax.lax.top_k(-c.dist, k=max_points)
            c = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], c)
        out.append(c)
    contact = jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *out)
    expected = d._impl.contact.dist.shape[0]
    if contact.dist.shape[0] != expected:
        raise ValueError(f"pair budget leaves {contact.dist.shape[0]} contacts, the model "
                         f"allots {expected}: raise scene.mjx_sphere_pairs / mjx_box_pairs")
    return contact


def overflow(m, d, budget: PairBudget):
    """Per culled hand geom type, how many pairs reaching their piece's box the budget left
    out (0: this state's collision is exactly MJX's), at ``d``'s geom poses (after a step or
    ``mjx.kinematics``)."""
    groups = collision_driver._contact_groups(m, d)
    culled, _ = _buckets(m, groups, budget)
    out = {}
    for (geom_type, _), keys in culled.items():
        geom = jnp.concatenate([groups[q].geom for q in keys])
        reach = jnp.sum(_gap(m, d, geom_type, geom[:, 0], geom[:, 1]) <= 0.0)
        name = mujoco.mjtGeom(int(geom_type)).name
        out[name] = out.get(name, 0) + jnp.maximum(reach - budget.of(geom_type), 0)
    return out


def forward(m, d, budget: PairBudget):
    """``mjx.forward`` (its stage list, mujoco-mjx 3.17.0) with :func:`collision`."""
    for stage in (smooth.kinematics, smooth.com_pos, smooth.camlight, smooth.tendon,
                  smooth.crb, smooth.tendon_armature, smooth.factor_m):
        d = stage(m, d)
    d = collision(m, d, budget)
    for stage in (constraint.make_constraint, smooth.transmission, sensor.sensor_pos,
                  mjx_forward.fwd_velocity, sensor.sensor_vel, mjx_forward.fwd_actuation,
                  mjx_forward.fwd_acceleration):
        d = stage(m, d)
    if d._impl.efc_J.size == 0:
        return d.replace(qacc=d.qacc_smooth)
    return sensor.sensor_acc(m, solver.solve(m, d))


def step(m, d, budget: PairBudget):
    """``mjx.step`` with :func:`forward`; ``budget`` all zero is ``mjx.step`` itself."""
    if budget.spheres <= 0 and budget.boxes <= 0:
        return mjx.step(m, d)
    d = forward(m, d, budget)
    integrate = {IntegratorType.EULER: mjx_forward.euler,
                 IntegratorType.RK4: mjx_forward.rungekutta4,
                 IntegratorType.IMPLICITFAST: mjx_forward.implicit}.get(m.opt.integrator)
    if integrate is None:
        raise NotImplementedError(f"integrator {m.opt.integrator} not implemented")
    return integrate(m, d)
