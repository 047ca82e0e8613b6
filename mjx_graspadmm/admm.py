"""GraspADMM on MJX: B candidates vmapped through K ADMM iterations in one jitted ``lax.scan``.

Per iteration and candidate (PROTOCOL §2, paper Alg. 1):

1. object step: ``e^2(p_o, n(p_o))`` from the warm-started batched QP (loop friction) plus
   ``rho/2 |p_h - p_o' + lam|^2``, its gradient projected on the surface tangent plane, one step
   of size ``alpha``, then re-projection onto the surface (exact closest point, barycentric
   normal); ``p_o' = p_o - cdist * n_o`` is the target 1 mm outside the surface (MJX rejects geom
   margins on meshes, so the contact distance lives in the targets);
2. hand step: the target ``t = p_o' - lam`` is re-projected onto the contact's link primitive (the
   hand point slides on its link), springs ``k_f (t - p_h)`` become joint torques through the
   point Jacobians (``qfrc_applied``), actuator targets are set to the current joints,
   velocities zeroed, and ``S`` substeps of ``mjx.step`` run with exact hand-object collision;
3. dual step: ``lam <- lam + (p_h - p_o')``, and with annealing any contact whose ``|lam|``
   exceeded ``lambda_reset`` before the update is reset to 0.

Modes are configuration: ``rho = inf`` freezes the object targets (object step off), ``rho = 0``
leaves the hand where it started (hand step off), ``annealing`` on/off, and
``mode = fixed_contact`` is Dexonomy's refinement (targets and hand points fixed, springs 500
along / 100 across the normal, ``baseline_iterations`` iterations, early stop per candidate).

One compiled program per hand serves every object: the MJX model is built once from a template
object, and each object only swaps the values of its convex pieces (fixed-shape, padded hull
arrays with coplanar faces merged, as MJX's colliders need), piece frames and bounding radii;
see :mod:`mjx_graspadmm.mjx_pieces`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
from functools import partial

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_graspadmm import geometry, quality
from mjx_graspadmm.assets.hands import HandAsset, geom_spheres, is_collision_geom
from mjx_graspadmm.assets.objects import inflate_hull
from mjx_graspadmm.config import Config
from mjx_graspadmm.mjx_pieces import object_model
from mjx_graspadmm.scene import build_optimisation_scene

log = logging.getLogger(__name__)


def _import_mjx():
    """``mujoco.mjx``, whose optional warp backend prints "Failed to import warp" on stdout
    when warp-lang is absent: the lines go to this module's log at DEBUG instead."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        from mujoco import mjx as module
    for line in buf.getvalue().splitlines():
        log.debug("mujoco.mjx: %s", line)
    return module


mjx = _import_mjx()

_KIND_CODES = {int(mujoco.mjtGeom.mjGEOM_SPHERE): 0, int(mujoco.mjtGeom.mjGEOM_CAPSULE): 1,
               int(mujoco.mjtGeom.mjGEOM_CYLINDER): 2, int(mujoco.mjtGeom.mjGEOM_BOX): 3}
_KINDS = (geometry.SPHERE, geometry.CAPSULE, geometry.CYLINDER, geometry.BOX)


# Why the GPU filter rejected a candidate (bits of ``RefineResult.gpu_cause``; 0 = passed).
GPU_MJX_PENETRATION = 1     # MJX hand-object penetration > admm.gpu_max_penetration
GPU_SPHERE_PENETRATION = 2  # covering-sphere penetration > admm.gpu_max_sphere_penetration
GPU_GROUP_DISTANCE = 4      # a required group farther than validate.contact_tolerance
GPU_METRIC = 8              # QP metric e > quality.filter_threshold
GPU_NOT_FINITE = 16         # non-finite pose or metric
GPU_CAUSES = {GPU_MJX_PENETRATION: "mjx_penetration", GPU_SPHERE_PENETRATION: "sphere_penetration",
              GPU_GROUP_DISTANCE: "group_distance", GPU_METRIC: "metric",
              GPU_NOT_FINITE: "not_finite"}

# ---------------------------------------------------------------------------------------------
# state and results


@partial(jax.tree_util.register_dataclass,
         data_fields=["data", "p_o", "n_o", "p_h_local", "lam", "x_qp", "frozen", "last_dist"],
         meta_fields=[])
@dataclasses.dataclass(frozen=True)
class AdmmState:
    """One candidate's ADMM state (vmapped: every field gains a leading B axis).

    data: mjx.Data of the hand in the optimisation scene; p_o, n_o (m, 3): object target points
    on the surface and inward normals; p_h_local (m, 3): hand points in their link frames;
    lam (m, 3): scaled dual; x_qp (m, K): QP warm start; frozen (): early-stopped (baseline);
    last_dist (): previous mean contact residual (baseline early stop).
    """

    data: mjx.Data
    p_o: jax.Array
    n_o: jax.Array
    p_h_local: jax.Array
    lam: jax.Array
    x_qp: jax.Array
    frozen: jax.Array
    last_dist: jax.Array


@dataclasses.dataclass(frozen=True)
class RefineResult:
    """Refined candidates (numpy, leading axis B) and per-iteration traces (K, B)."""

    root_pos: np.ndarray
    root_quat: np.ndarray
    joints: np.ndarray
    hand_points: np.ndarray
    object_points: np.ndarray
    object_normals: np.ndarray
    mask: np.ndarray
    body_index: np.ndarray
    template: np.ndarray
    metric: np.ndarray
    penetration: np.ndarray
    groups_ok: np.ndarray
    gpu_pass: np.ndarray
    gpu_cause: np.ndarray
    residual_trace: np.ndarray
    metric_trace: np.ndarray
    penetration_trace: np.ndarray


@dataclasses.dataclass(frozen=True)
class _Static:
    """Hashable per-hand constants of the compiled program."""

    root_qpos_adr: int
    joint_qpos_adr: tuple
    mocap_id: int
    hand_body_ids: tuple          # hand.body_names order -> mjx body id
    link_geom: tuple              # hand.body_names order -> primary collision geom id
    link_kind: tuple              # kind code of that geom
    body_group: tuple             # hand.body_names order -> group index (-1: none)
    num_groups: int
    sphere_geom: tuple = ()       # covering spheres of the hand's collision geoms: geom id,
    sphere_centre: tuple = ()     # centre in the geom frame (3 floats),
    sphere_radius: tuple = ()     # radius,
    sphere_group: tuple = ()      # group index of its body (-1: none),
    sphere_slack: tuple = ()      # how far the geom's surface can stand out of the spheres (m)
    object_geoms: tuple = ()      # the object's piece geoms and
    object_meshes: tuple = ()     # their convex meshes (index into mesh_convex)


# ---------------------------------------------------------------------------------------------
# the step


def _link_closest(st: _Static, mx: mjx.Model, d: mjx.Data, body_index, targets):
    """Closest points on each contact's link primitive to ``targets`` (m, 3), world frame."""
    geom = jnp.asarray(st.link_geom)[body_index]
    kind = jnp.asarray(st.link_kind)[body_index]
    pos, rot, size = d.geom_xpos[geom], d.geom_xmat[geom], mx.geom_size[geom]

    def one(t, p, r, s, k):
        cands = [geometry.closest_point_primitive(name, t, p, r, s)[0] for name in _KINDS]
        return jnp.select([k == i for i in range(len(_KINDS))], cands, cands[1])

    return jax.vmap(one)(targets, pos, rot, size, kind)


def _hand_world(st: _Static, d: mjx.Data, body_index, local):
    bid = jnp.asarray(st.hand_body_ids)[body_index]
    return d.xpos[bid] + jnp.einsum("mij,mj->mi", d.xmat[bid], local)


def _penetration(d: mjx.Data, inflation: float):
    """Deepest hand-object penetration (m) into the real pieces: MJX collides against hulls
    inflated by ``inflation`` (see :func:`inflate_hull`), and marks separated pairs with a
    positive dist."""
    dist = d._impl.contact.dist
    return jnp.maximum(-jnp.min(dist) - inflation, 0.0) if dist.shape[0] else jnp.zeros(())


@partial(jax.tree_util.register_dataclass,
         data_fields=["rho", "annealing", "baseline", "iterations", "filter_mu"], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class AdmmParams:
    """The refinement mode as traced values, so every mode shares one compiled program.

    Each field is a scalar (one mode for the batch) or has shape (B,) (a mode per candidate, so
    a benchmark can refine several methods in one batch):
    rho: penalty (``inf`` freezes the object targets, 0 leaves the hand in place);
    annealing: dual reset on/off; baseline: Dexonomy's fixed-contact refinement;
    iterations: iterations actually run (<= the compiled scan length);
    filter_mu: tangential friction of the GPU filter's QP (the low-friction benchmark varies it).
    """

    rho: jax.Array
    annealing: jax.Array
    baseline: jax.Array
    iterations: jax.Array
    filter_mu: jax.Array

    @staticmethod
    def from_config(cfg: Config) -> "AdmmParams":
        a = cfg.admm
        baseline = a.mode == "fixed_contact"
        iters = a.baseline_iterations if baseline else a.iterations
        return AdmmParams(rho=jnp.float32(a.rho), annealing=jnp.bool_(a.annealing),
                          baseline=jnp.bool_(baseline), iterations=jnp.int32(iters),
                          filter_mu=jnp.float32(cfg.quality.filter_mu))

    @staticmethod
    def stack(params: "list[AdmmParams]", counts) -> "AdmmParams":
        """Per-candidate params: ``counts[i]`` candidates in mode ``params[i]``, in order."""
        return jax.tree_util.tree_map(
            lambda *xs: jnp.concatenate([jnp.broadcast_to(jnp.asarray(x), (int(c),))
                                         for x, c in zip(xs, counts)]), *params)

    def per_candidate(self, n: int) -> "AdmmParams":
        return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x), (n,)), self)


def _select(flag, new, old):
    return jax.tree_util.tree_map(lambda n, o: jnp.where(flag, n, o), new, old)


def object_step(cfg: Config, tensors, center, params: AdmmParams, mask, p_h, p_o, n_o, lam,
                x_qp):
    """Step 1 for one candidate: (p_o, n_o, x_qp) after one projected-gradient step of
    ``e^2 + rho/2 |p_h - p_o' + lam|^2`` and re-projection onto the surface (shapes (m, 3),
    (m, 3), (m, K)); unchanged for rho = inf and the baseline. Shared with the CPU-MuJoCo
    implementation of the same algorithm (bench/throughput.py)."""
    a, q = cfg.admm, cfg.quality
    rho_inf = jnp.isinf(params.rho)
    rho = jnp.where(rho_inf, 0.0, params.rho)
    maskf = mask[:, None].astype(jnp.float32)

    def objective(p):
        hit = geometry.closest_point(tensors, p)
        e2, x = quality.metric_squared(p, hit.normal, mask, center, q.loop_mu, q.loop_mu_t,
                                       q.loop_lb, q.loop_iterations, q.num_edges,
                                       x0=x_qp, warmup_iterations=q.loop_warmup_iterations)
        target = p - a.contact_distance * jax.lax.stop_gradient(hit.normal)
        aug = 0.5 * rho * jnp.sum(maskf * (p_h - target + lam) ** 2)
        return e2 + aug, x

    grad, x_new = jax.grad(objective, has_aux=True)(p_o)
    grad = grad - jnp.sum(grad * n_o, -1, keepdims=True) * n_o   # tangent plane
    grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
    hit = geometry.closest_point(tensors, p_o - a.step_size * grad * maskf)
    move = (mask & ~rho_inf & ~params.baseline)[:, None]
    return jnp.where(move, hit.point, p_o), jnp.where(move, hit.normal, n_o), x_new


def _step(cfg: Config, st: _Static, mx, tensors, center, params: AdmmParams, body_index, mask,
          state: AdmmState, it):
    """One ADMM (or fixed-contact) iteration for one candidate."""
    a, q = cfg.admm, cfg.quality
    baseline = params.baseline
    d = state.data
    maskf = mask[:, None].astype(jnp.float32)
    p_h = _hand_world(st, d, body_index, state.p_h_local)

    # -- step 1: object targets (off for rho = inf and for the baseline) ---------------------
    p_o, n_o, x_qp = object_step(cfg, tensors, center, params, mask, p_h, state.p_o, state.n_o,
                                 state.lam, state.x_qp)
    target = p_o - a.contact_distance * n_o

    # -- step 2: hand (off for rho = 0) ------------------------------------------------------
    goal = jnp.where(baseline, target, target - state.lam)
    h = _link_closest(st, mx, d, body_index, goal)    # the hand point slides on its link ...
    bid = jnp.asarray(st.hand_body_ids)[body_index]
    local = jnp.einsum("mji,mj->mi", d.xmat[bid], h - d.xpos[bid])
    slide = (mask & ~baseline)[:, None]                # ... except in the fixed-contact baseline
    p_h_local = jnp.where(slide, local, state.p_h_local)
    jq = jnp.asarray(st.joint_qpos_adr)
    moved = d.replace(qvel=jnp.zeros_like(d.qvel), ctrl=d.qpos[jq])

    def substep(d, _):
        h = _hand_world(st, d, body_index, p_h_local)
        delta = goal - h
        along = jnp.sum(delta * n_o, -1, keepdims=True) * n_o
        force = jnp.where(baseline,
                          a.baseline_normal_k * along + a.baseline_tangential_k * (delta - along),
                          a.spring_k * delta) * maskf
        jacp = jax.vmap(lambda pt, b: mjx.jac(mx, d, pt, b)[0])(h, bid)   # (m, nv, 3)
        qfrc = jnp.einsum("mvk,mk->v", jacp, force)
        return mjx.step(mx, d.replace(qfrc_applied=qfrc)), None

    moved, _ = jax.lax.scan(substep, moved, None, length=a.substeps)
    moved = mjx.kinematics(mx, moved)
    hand_moves = baseline | (params.rho > 0)
    d = _select(hand_moves, moved, d)
    p_h_local = jnp.where(hand_moves, p_h_local, state.p_h_local)

    # -- step 3: dual (annealed) -------------------------------------------------------------
    p_h = _hand_world(st, d, body_index, p_h_local)
    r = (p_h - target) * maskf
    big = jnp.linalg.norm(state.lam, axis=-1, keepdims=True) > a.lambda_reset
    lam = jnp.where(big & params.annealing, 0.0, state.lam + r)
    lam = jnp.where(baseline, 0.0, lam)
    dist = jnp.sum(jnp.linalg.norm(r, axis=-1)) / jnp.maximum(jnp.sum(mask), 1)
    pen = _penetration(d, cfg.scene.mjx_object_inflation)
    new = AdmmState(data=d, p_o=p_o, n_o=n_o, p_h_local=p_h_local, lam=lam, x_qp=x_qp,
                    frozen=state.frozen, last_dist=dist)
    # Dexonomy's early stop (baseline): no more improvement and nothing penetrates.
    stop = baseline & (state.last_dist - dist < a.baseline_tolerance) & (pen <= 0.0)
    active = ~state.frozen & (it < params.iterations)
    new = _select(active, new, state)
    new = dataclasses.replace(new, frozen=state.frozen | (active & stop))
    e2, _ = quality.metric_squared(new.p_o, new.n_o, mask, center, q.loop_mu, q.loop_mu_t,
                                   q.loop_lb, q.loop_iterations, q.num_edges, x0=new.x_qp)
    return new, (new.last_dist, jnp.sqrt(jnp.maximum(e2, 0.0)),
                 _penetration(new.data, cfg.scene.mjx_object_inflation))


def _init_state(cfg: Config, st: _Static, mx, tensors, center, root_pos, root_quat, joints,
                body_index, hand_points, object_points, mask):
    d = mjx.make_data(mx)
    r = st.root_qpos_adr
    qpos = d.qpos.at[r:r + 3].set(root_pos).at[r + 3:r + 7].set(root_quat)
    qpos = qpos.at[jnp.asarray(st.joint_qpos_adr)].set(joints)
    d = d.replace(qpos=qpos, ctrl=joints,
                  mocap_pos=d.mocap_pos.at[st.mocap_id].set(root_pos),
                  mocap_quat=d.mocap_quat.at[st.mocap_id].set(root_quat))
    d = mjx.forward(mx, d)
    hit = geometry.closest_point(tensors, object_points)
    # Cold-start QP once with the filter budget so the in-loop warm starts are accurate.
    _, x0 = quality.metric_squared(hit.point, hit.normal, mask, center, cfg.quality.loop_mu,
                                   cfg.quality.loop_mu_t, cfg.quality.loop_lb,
                                   cfg.quality.filter_iterations, cfg.quality.num_edges,
                                   warmup_iterations=cfg.quality.filter_warmup_iterations)
    return AdmmState(data=d, p_o=hit.point, n_o=hit.normal, p_h_local=hand_points,
                     lam=jnp.zeros_like(hand_points), x_qp=x0, frozen=jnp.zeros((), bool),
                     last_dist=jnp.full((), jnp.inf))


def _refine(cfg: Config, st: _Static, length: int, mx, tensors, center, params, root_pos,
            root_quat, joints, body_index, hand_points, object_points, mask, required):
    """jit(lax.scan(vmap(step))) over ``length`` iterations (``params.iterations`` of them
    active); returns final states, traces and the GPU filter."""
    init = jax.vmap(partial(_init_state, cfg, st, mx, tensors, center))
    state = init(root_pos, root_quat, joints, body_index, hand_points, object_points, mask)
    step = jax.vmap(lambda s, b, m, p, it: _step(cfg, st, mx, tensors, center, p, b, m, s, it),
                    in_axes=(0, 0, 0, 0, None))

    def body(s, it):
        return step(s, body_index, mask, params, it)

    state, traces = jax.lax.scan(body, state, jnp.arange(length))
    return state, traces, _gpu_filter(cfg, st, mx, tensors, center, state, body_index, mask,
                                      required, params.filter_mu)


def _sphere_slack(m: mujoco.MjModel, g: int, centres: np.ndarray, radii: np.ndarray) -> float:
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


def _covering_spheres(m: mujoco.MjModel, hand_geoms, body_group: dict,
                      spacing: float = 0.008) -> dict:
    """Spheres covering the hand's primitive collision geoms (as in the initialisation's
    penetration filter), with each sphere's finger group (``body_group``: body id -> group
    index) and its geom's slack (:func:`_sphere_slack`), as hashable tuples for
    :class:`_Static`."""
    geom, centre, radius, group, slack = [], [], [], [], []
    for g in hand_geoms:
        if not is_collision_geom(m, int(g)):
            continue
        c, r = geom_spheres(m, int(g), spacing)
        geom += [int(g)] * len(r)
        centre += [tuple(float(x) for x in row) for row in c]
        radius += [float(x) for x in r]
        group += [body_group.get(int(m.geom_bodyid[g]), -1)] * len(r)
        slack += [_sphere_slack(m, int(g), c, r)] * len(r)
    return {"sphere_geom": tuple(geom), "sphere_centre": tuple(centre),
            "sphere_radius": tuple(radius), "sphere_group": tuple(group),
            "sphere_slack": tuple(slack)}


def _sphere_centres(st: _Static, d: mjx.Data):
    """World centres (S, 3) of the hand's covering spheres."""
    g = jnp.asarray(st.sphere_geom)
    return d.geom_xpos[g] + jnp.einsum("sij,sj->si", d.geom_xmat[g],
                                       jnp.asarray(st.sphere_centre, jnp.float32))


def _piece_distance(st: _Static, mx: mjx.Model, d: mjx.Data, points):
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


def _group_distances(st: _Static, sphere_dist):
    """Lower bound (m) of each finger group's distance to the object, shape (G,): its nearest
    sphere minus the geom's slack (inf for a group without spheres)."""
    group = jnp.asarray(st.sphere_group)
    lower = sphere_dist - jnp.asarray(st.sphere_slack, jnp.float32)
    return jnp.stack([jnp.min(jnp.where(group == k, lower, jnp.inf))
                      for k in range(st.num_groups)])


def _gpu_filter(cfg: Config, st: _Static, mx, tensors, center, state, body_index, mask,
                required, filter_mu):
    """Cheap plausibility checks before CPU validation, each a superset of the CPU check it
    screens for: MJX penetration depth, the covering spheres' penetration into the surface
    mesh, every required group having a link within the contact tolerance of the object pieces
    (MJX reports distances only for touching pairs, and mesh margins are not supported, so the
    pieces' face planes measure it), and the QP metric with the filter's friction at the
    realised contacts."""
    def one(s, b, m, req, mu):
        d = s.data
        pen = _penetration(d, cfg.scene.mjx_object_inflation)
        p_h = _hand_world(st, d, b, s.p_h_local)
        hit = geometry.closest_point(tensors, p_h)
        # A required finger touches when any of its links is within the contact tolerance of
        # the pieces, as in the CPU validation (a sliding hand point may end off the patch).
        if st.sphere_geom:
            # Covering spheres: their penetration into the surface mesh (independent of MJX's
            # collision budget and exact for capsules, so it catches links that MJX's narrow
            # phase dropped or lost), and their distance to the pieces for the contact check.
            x, r = _sphere_centres(st, d), jnp.asarray(st.sphere_radius, jnp.float32)
            deep = geometry.sphere_penetration(tensors, x, r)
            to_pieces = _piece_distance(st, mx, d, x) - r
            touched = _group_distances(st, to_pieces) <= cfg.validate.contact_tolerance
        else:
            near = m & (hit.distance <= cfg.validate.contact_tolerance)
            group = jnp.asarray(st.body_group)[b]
            touched = jnp.stack([jnp.any(near & (group == g)) for g in range(st.num_groups)])
            deep = jnp.zeros(())
        groups_ok = jnp.all(jnp.where(req, touched, True))
        e, _, ok = quality.filter_metric(hit.point, hit.normal, m, center, cfg.quality, mu=mu)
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


# ---------------------------------------------------------------------------------------------
# the refiner


class Refiner:
    """Compiles the ADMM program once per hand (and batch shape) and refines any object.

    ``refine(obj, cands, required)`` takes a :class:`~mjx_graspadmm.assets.objects.ScaledObject`
    (its ``gpu_pieces`` and ``tensors``), :class:`~mjx_graspadmm.init.Candidates` and the
    (B, G) required-group mask; returns a :class:`RefineResult`.
    """

    def __init__(self, hand: HandAsset, cfg: Config, template_pieces=None):
        self.hand, self.cfg = hand, cfg
        if template_pieces is None:  # any object works: a cube in P pieces
            cube = np.array([[x, y, z] for x in (-.03, .03) for y in (-.03, .03)
                             for z in (-.03, .03)])
            template_pieces = [cube * (1 - 0.01 * i) for i in range(cfg.objects.num_pieces)]
        self.scene = build_optimisation_scene(hand, template_pieces, cfg.scene,
                                              cfg.objects.gpu_max_hull_vertices)
        m = self.scene.model
        self.base = mjx.put_model(m, impl=cfg.scene.mjx_impl)
        group_names = tuple(hand.groups)
        stand_in = set(int(g) for g in self.scene.mjx_spheres)   # MJX-only sphere chains
        link_geom, link_kind = [], []
        for b in hand.body_names:
            bid = m.body(b).id
            geoms = [g for g in np.nonzero(m.geom_bodyid == bid)[0] if is_collision_geom(m, g)
                     and int(m.geom_type[g]) in _KIND_CODES and g not in stand_in]
            g = geoms[0] if geoms else int(self.scene.hand_geoms[0])
            link_geom.append(int(g))
            link_kind.append(_KIND_CODES.get(int(m.geom_type[g]), 1))
        body_group = [group_names.index(hand.group_of_body(b))
                      if hand.group_of_body(b) is not None else -1 for b in hand.body_names]
        self.static = _Static(
            root_qpos_adr=self.scene.root_qpos_adr,
            joint_qpos_adr=tuple(int(i) for i in self.scene.joint_qpos_adr),
            mocap_id=self.scene.mocap_id,
            hand_body_ids=tuple(int(m.body(b).id) for b in hand.body_names),
            link_geom=tuple(link_geom), link_kind=tuple(link_kind),
            body_group=tuple(body_group), num_groups=len(group_names),
            object_geoms=tuple(int(g) for g in self.scene.object_geoms),
            object_meshes=tuple(int(m.geom_dataid[g]) for g in self.scene.object_geoms),
            **_covering_spheres(m, self.scene.hand_geoms,
                                {int(m.body(b).id): g for b, g in zip(hand.body_names,
                                                                      body_group)}))
        self.group_names = group_names
        # The scan length is the larger of the two modes' iteration counts, so ADMM variants
        # and the fixed-contact baseline share one compiled program.
        length = max(cfg.admm.iterations, cfg.admm.baseline_iterations)
        self._program = jax.jit(partial(_refine, cfg, self.static, length))

    def model_for(self, obj) -> mjx.Model:
        # Padded pieces (mask False) are tiny tetrahedra inside the object: harmless to collide.
        infl = self.cfg.scene.mjx_object_inflation
        pieces = [inflate_hull(p, infl) if real else np.asarray(p)
                  for p, real in zip(obj.gpu_pieces, obj.gpu_piece_mask)]
        return object_model(self.base, self.scene.object_geoms, pieces,
                            self.cfg.objects.gpu_max_hull_vertices)

    def refine(self, obj, cands, required, params: AdmmParams | None = None,
               sharding=None) -> RefineResult:
        """Refine ``cands`` on ``obj``; ``params`` overrides the mode (default: the config's).

        ``sharding``: a NamedSharding of the candidate axis over a device mesh (default: the
        candidates' own, when they are sharded). The per-candidate inputs are placed with it and
        the model, mesh tensors and centre are replicated over its mesh, so GSPMD splits the
        batch over the devices."""
        from jax.sharding import NamedSharding, PartitionSpec

        params = AdmmParams.from_config(self.cfg) if params is None else params
        params = params.per_candidate(len(cands.root_pos))
        mx = self.model_for(obj)
        tensors = obj.tensors.to_jax()
        center = jnp.asarray(obj.center_of_mass, jnp.float32)
        sh = sharding if sharding is not None else getattr(cands.root_pos, "sharding", None)
        if isinstance(sh, NamedSharding) and sh.mesh.size > 1:
            rep = NamedSharding(sh.mesh, PartitionSpec())
            mx, tensors, center = jax.device_put((mx, tensors, center), rep)
            cands = jax.device_put(cands, sh)
            params = jax.device_put(params, sh)
            required = jax.device_put(jnp.asarray(required, bool), sh)
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        state, traces, filt = self._program(
            mx, tensors, center, params, f32(cands.root_pos), f32(cands.root_quat), f32(cands.joints),
            jnp.asarray(cands.body_index, jnp.int32), f32(cands.hand_points),
            f32(cands.object_points), jnp.asarray(cands.mask, bool), jnp.asarray(required, bool))
        e, pen, groups_ok, gpu_pass, cause = (np.asarray(x) for x in filt)
        d = state.data
        r = self.static.root_qpos_adr
        qpos = np.asarray(d.qpos)
        return RefineResult(
            root_pos=qpos[:, r:r + 3], root_quat=qpos[:, r + 3:r + 7],
            joints=qpos[:, list(self.static.joint_qpos_adr)],
            hand_points=np.asarray(state.p_h_local), object_points=np.asarray(state.p_o),
            object_normals=np.asarray(state.n_o), mask=np.asarray(cands.mask),
            body_index=np.asarray(cands.body_index), template=np.asarray(cands.template),
            metric=e, penetration=pen, groups_ok=groups_ok, gpu_pass=gpu_pass, gpu_cause=cause,
            residual_trace=np.asarray(traces[0]), metric_trace=np.asarray(traces[1]),
            penetration_trace=np.asarray(traces[2]))
