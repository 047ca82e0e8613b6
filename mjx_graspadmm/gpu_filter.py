"""The GPU filter: cheap plausibility checks on refined hands before CPU validation.

Each check is a superset of the CPU validation check it screens for (so it only drops
candidates the validation would reject, up to its tolerances):

- MJX hand-object penetration deeper than ``admm.gpu_max_penetration``;
- the hand's covering spheres penetrating the surface mesh deeper than
  ``admm.gpu_max_sphere_penetration`` (independent of MJX's narrow phase, exact for capsules);
- a required finger group with no link within ``validate.contact_tolerance`` of the object's
  convex pieces (MJX reports distances only for touching pairs and supports no mesh margins,
  so the pieces' face planes measure it, as a lower bound);
- the force-closure metric ``e`` at the hand points' surface projections above
  ``admm.gpu_max_metric`` (the filter's friction, 0.6; off by default): not a superset of the
  validation's QP check, which judges the contacts MuJoCo finds, so a bound at
  ``quality.filter_threshold`` also drops grasps the validation keeps (``e`` is still reported);
- a non-finite pose or metric.

The bits of ``GPU_CAUSES`` say which checks rejected a candidate (``RefineResult.gpu_cause``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_graspadmm import geometry, quality
from mjx_graspadmm.config import Config
from mjx_graspadmm.hand_model import HandStatic, hand_world, mjx_penetration

# Why the GPU filter rejected a candidate (bits of ``RefineResult.gpu_cause``; 0 = passed).
GPU_MJX_PENETRATION = 1     # MJX hand-object penetration > admm.gpu_max_penetration
GPU_SPHERE_PENETRATION = 2  # covering-sphere penetration > admm.gpu_max_sphere_penetration
GPU_GROUP_DISTANCE = 4      # a required group farther than validate.contact_tolerance
GPU_METRIC = 8              # QP metric e > admm.gpu_max_metric
GPU_NOT_FINITE = 16         # non-finite pose or metric
GPU_CAUSES = {GPU_MJX_PENETRATION: "mjx_penetration", GPU_SPHERE_PENETRATION: "sphere_penetration",
              GPU_GROUP_DISTANCE: "group_distance", GPU_METRIC: "metric",
              GPU_NOT_FINITE: "not_finite"}


def sphere_centres(st: HandStatic, d):
    """World centres (S, 3) of the hand's covering spheres."""
    g = jnp.asarray(st.sphere_geom)
    return d.geom_xpos[g] + jnp.einsum("sij,sj->si", d.geom_xmat[g],
                                       jnp.asarray(st.sphere_centre, jnp.float32))


def piece_distance(st: HandStatic, mx, d, points):
    """Lower bound (m) of the signed distance of ``points`` (S, 3) to the union of the MJX
    object pieces (the collision geometry the CPU validation shares, up to the 1 mm
    inflation), shape (S,): per piece the largest face-plane distance (exact inside and in
    face regions, an underestimate near edges), then the smallest over the pieces. Real objects
    often come with convex pieces that stand millimetres out of their surface mesh; contact is
    judged on the pieces, as the validation does."""
    out = []
    for g, k in zip(st.object_geoms, st.object_meshes):
        mesh = mx._impl.mesh_convex[k]
        R, c = d.geom_xmat[g], d.geom_xpos[g]
        local = (points - c) @ R                                   # (S, 3) in the geom frame
        offset = jnp.sum(mesh.face_normal * mesh.face[:, 0], -1)   # (F,)
        out.append(jnp.max(local @ mesh.face_normal.T - offset, axis=-1))
    return jnp.min(jnp.stack(out), axis=0)


def group_distances(st: HandStatic, sphere_dist):
    """Lower bound (m) of each finger group's distance to the object, shape (G,): its nearest
    sphere minus the geom's slack (inf for a group without spheres)."""
    group = jnp.asarray(st.sphere_group)
    lower = sphere_dist - jnp.asarray(st.sphere_slack, jnp.float32)
    return jnp.stack([jnp.min(jnp.where(group == k, lower, jnp.inf))
                      for k in range(st.num_groups)])


def _groups_touched(cfg: Config, st: HandStatic, mx, tensors, d, b, m, hit):
    """(G,) whether each finger group touches the object, and the covering spheres' deepest
    penetration into the surface mesh (0 without spheres)."""
    if st.sphere_geom:
        x, r = sphere_centres(st, d), jnp.asarray(st.sphere_radius, jnp.float32)
        deep = geometry.sphere_penetration(tensors, x, r)
        to_pieces = piece_distance(st, mx, d, x) - r
        return group_distances(st, to_pieces) <= cfg.validate.contact_tolerance, deep
    # Without spheres: a group touches when one of its hand points is within the tolerance.
    near = m & (hit.distance <= cfg.validate.contact_tolerance)
    group = jnp.asarray(st.body_group)[b]
    return jnp.stack([jnp.any(near & (group == g)) for g in range(st.num_groups)]), jnp.zeros(())


def gpu_filter(cfg: Config, st: HandStatic, mx, tensors, center, state, body_index, mask,
               required, filter_mu):
    """The checks above for a batch of final ADMM states (vmapped over B): returns
    ``(metric e, penetration, groups_ok, gpu_pass, gpu_cause)``, each of shape (B,)."""
    def one(s, b, m, req, mu):
        d = s.data
        pen = mjx_penetration(d, cfg.scene.mjx_object_inflation)
        p_h = hand_world(st, d, b, s.p_h_local)
        hit = geometry.closest_point(tensors, p_h)
        # A required finger touches when any of its links is within the contact tolerance of
        # the pieces, as in the CPU validation (a sliding hand point may end off the patch).
        touched, deep = _groups_touched(cfg, st, mx, tensors, d, b, m, hit)
        groups_ok = jnp.all(jnp.where(req, touched, True))
        e, _, _ = quality.filter_metric(hit.point, hit.normal, m, center, cfg.quality, mu=mu)
        ok = e <= cfg.admm.gpu_max_metric
        finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.isfinite(e)
        a = cfg.admm
        cause = (jnp.where(pen > a.gpu_max_penetration, GPU_MJX_PENETRATION, 0)
                 | jnp.where(deep > a.gpu_max_sphere_penetration, GPU_SPHERE_PENETRATION, 0)
                 | jnp.where(groups_ok, 0, GPU_GROUP_DISTANCE) | jnp.where(ok, 0, GPU_METRIC)
                 | jnp.where(finite, 0, GPU_NOT_FINITE)).astype(jnp.int32)
        gpu_pass = cause == 0
        sphere_deep = jnp.where(cause & GPU_SPHERE_PENETRATION, deep, 0.0)
        return e, jnp.maximum(pen, sphere_deep), groups_ok, gpu_pass, cause
    return jax.vmap(one)(state, body_index, mask, required, filter_mu)
