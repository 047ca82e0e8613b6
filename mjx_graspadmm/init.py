"""Dexonomy-style sampling-based initialisation, batched and jitted (paper §III-A).

Per object-size:

1. hypotheses = evenly sampled surface points (inward normals) x in-plane rotations, each with a
   random template and a random anchor contact of that template (``init.selection`` =
   per_template or per_category: ``init.hypotheses`` for each template, as Dexonomy
   initialises every template on its own);
2. place the hand so the anchor contact sits on the surface point with its outward hand normal
   along the inward object normal (opposed normals), rotated about that normal by the in-plane
   angle;
3. with the joints fixed at the template pose, optimise the hand's rigid transform in the object
   frame (equivalently the object's) with Adam so every template contact reaches its closest
   surface point: loss ``1000 |dp / size|^2 + |dn|^2`` summed over contacts (normalised units);
4. filters in order: pose sanity (finite), alignment (mean contact distance, mean normal
   misalignment), penetration (:func:`hand_depths`, ``init.penetration_check``), QP metric
   (filter friction, loose threshold);
5. farthest-point selection of ``attempts`` candidates among those passing; when too few pass,
   rejected ones fill the remaining slots, as Dexonomy does, and are flagged ``valid = False``
   (per_template / per_category: every template / category gets its share so, :func:`select`).

Template contact points and the hand's covering spheres are fixed in the hand-root frame at the
template pose, so they are computed once on the CPU (MuJoCo forward kinematics) and the whole
stage is one jitted function of array inputs.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import trimesh

from mjx_graspadmm import geometry, quality, rotations
from mjx_graspadmm.assets.geom_primitives import geom_spheres, is_collision_geom
from mjx_graspadmm.assets.hands import HandAsset
from mjx_graspadmm.assets.templates import TemplateSet
from mjx_graspadmm.config import InitConfig, QualityConfig


@partial(jax.tree_util.register_dataclass,
         data_fields=["points", "normals", "body_index", "mask", "spheres", "sphere_radius",
                      "joints", "fill", "category"], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class TemplateFrames:
    """Template geometry in the hand-root frame at each template slot's joint pose.

    The T templates (grasp types) have B slots each, K = T * B in all, type t in slots
    [t * B, (t + 1) * B): slot t * B is the template itself, the others hold templates
    bootstrapped from its grasps (:mod:`mjx_graspadmm.template_library`; B = 1 without).
    points, normals (K, m, 3): contact points / outward normals; body_index, mask (K, m);
    spheres (K, S, 3): centres of spheres covering the hand's collision geoms; sphere_radius (S,);
    joints (K, nj); fill (T,): the filled slots of each type (the first ``fill[t]``);
    category (T,): each type's category as an index (its rank among the set's categories in
    order of appearance), which ``init.selection=per_category`` balances.
    """

    points: jax.Array
    normals: jax.Array
    body_index: jax.Array
    mask: jax.Array
    spheres: jax.Array
    sphere_radius: jax.Array
    joints: jax.Array
    fill: jax.Array
    category: jax.Array


def category_index(categories, count: int) -> np.ndarray:
    """(count,) int32: each template's category as its rank in order of first appearance (all
    0 when the set records no categories)."""
    if not categories:
        return np.zeros(count, np.int32)
    first = list(dict.fromkeys(categories))
    return np.array([first.index(c) for c in categories], np.int32)


@partial(jax.tree_util.register_dataclass,
         data_fields=["root_pos", "root_quat", "joints", "body_index", "hand_points",
                      "object_points", "object_normals", "mask", "template", "slot", "valid",
                      "contact_distance", "align_distance", "penetration", "metric"],
         meta_fields=[])
@dataclasses.dataclass(frozen=True)
class Candidates:
    """Initial grasp candidates (N per object-size), all in the object frame.

    root_pos (N, 3), root_quat (N, 4) wxyz: hand root pose; joints (N, nj);
    body_index (N, m): index into ``hand.body_names`` of each contact's link;
    hand_points (N, m, 3): contact points in their link frame;
    object_points, object_normals (N, m, 3): closest surface points / inward normals (targets);
    mask (N, m): real contacts; template (N,): template index (the grasp type); slot (N,): its
    template slot (:class:`TemplateFrames`; = template without bootstrapping);
    valid (N,): passed every filter; contact_distance (N, m): each contact's distance to the
    surface (m, 0 if padded); align_distance (N,): mean contact distance (m);
    penetration (N,): approximate deepest penetration (m); metric (N,): QP metric e.
    """

    root_pos: jax.Array
    root_quat: jax.Array
    joints: jax.Array
    body_index: jax.Array
    hand_points: jax.Array
    object_points: jax.Array
    object_normals: jax.Array
    mask: jax.Array
    template: jax.Array
    slot: jax.Array
    valid: jax.Array
    contact_distance: jax.Array
    align_distance: jax.Array
    penetration: jax.Array
    metric: jax.Array


def template_frames(hand: HandAsset, templates: TemplateSet,
                    sphere_spacing: float = 0.008) -> TemplateFrames:
    """Contact points and covering spheres in the hand-root frame at each template pose."""
    model = hand.model()
    data = mujoco.MjData(model)
    root = model.body(hand.root_body).id
    per_geom = [(g, *geom_spheres(model, g, sphere_spacing)) for g in range(model.ngeom)
                if is_collision_geom(model, g)]
    radius = np.concatenate([r for _, _, r in per_geom])
    T, m = templates.mask.shape
    pts = np.zeros((T, m, 3))
    nrm = np.zeros((T, m, 3))
    spheres = np.zeros((T, len(radius), 3))
    for i in range(T):
        hand.pose(model, data, templates.joints[i])
        R0, p0 = data.xmat[root].reshape(3, 3), data.xpos[root]
        for k in range(m):
            if not templates.mask[i, k]:
                continue
            b = model.body(hand.body_names[templates.body_index[i, k]]).id
            R = data.xmat[b].reshape(3, 3)
            pts[i, k] = R0.T @ (data.xpos[b] + R @ templates.points[i, k] - p0)
            nrm[i, k] = R0.T @ R @ templates.normals[i, k]
        out = []
        for g, c, _ in per_geom:
            Rg = data.geom_xmat[g].reshape(3, 3)
            out.append((c @ Rg.T + data.geom_xpos[g] - p0) @ R0)
        spheres[i] = np.concatenate(out)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return TemplateFrames(points=f32(pts), normals=f32(nrm),
                          body_index=jnp.asarray(templates.body_index),
                          mask=jnp.asarray(templates.mask), spheres=f32(spheres),
                          sphere_radius=f32(radius), joints=f32(templates.joints),
                          fill=jnp.ones(T, jnp.int32),
                          category=jnp.asarray(category_index(templates.categories, T)))


def sample_surface(vertices: np.ndarray, faces: np.ndarray, count: int, seed: int):
    """Evenly spread surface points with inward normals (count, 3) each (metres)."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    pts, face_idx = trimesh.sample.sample_surface_even(mesh, count, seed=seed)
    if len(pts) < count:  # even sampling may return fewer; top up uniformly
        extra, extra_idx = trimesh.sample.sample_surface(mesh, count - len(pts), seed=seed + 1)
        pts, face_idx = np.concatenate([pts, extra]), np.concatenate([face_idx, extra_idx])
    normals = -mesh.face_normals[face_idx]
    return jnp.asarray(pts, jnp.float32), jnp.asarray(normals, jnp.float32)


def hand_depths(tensors, frames: TemplateFrames, t, R, trans):
    """How deep the hand at template ``t``, posed at (R, trans) in the object frame, reaches into
    the object (m, >= 0): (its covering spheres: max of radius minus the centre's signed
    distance; its skeleton, as Dexonomy tests it: max of minus the centres' signed distance,
    so a link may dip in by up to its radius, 12 mm for the Allegro's finger capsules)."""
    centres = frames.spheres[t] @ R.T + trans
    signed = geometry.sphere_distance(tensors, centres, jnp.zeros(centres.shape[:-1]))
    return (jnp.maximum(jnp.max(frames.sphere_radius - signed), 0.0),
            jnp.maximum(jnp.max(-signed), 0.0))


def place(frames: TemplateFrames, surface_points, surface_normals, key, rotations_per_point: int,
          num_hypotheses: int, balanced: bool = False):
    """Step 1, H hypotheses: a template, one of its contacts (the anchor) and a surface point
    each, the anchor's normal turned onto the point's inward normal, then turned about it by one
    of ``rotations_per_point`` even angles. (surface point, angle) pairs cover S x R evenly;
    templates (``balanced``: template i mod T for hypothesis i), their filled slots and anchors
    are random. Returns (R (H, 3, 3), translation (H, 3), template (H,), slot (H,))."""
    H = num_hypotheses
    S = surface_points.shape[0]
    T = frames.fill.shape[0]
    B = frames.mask.shape[0] // T
    k_t, k_a, k_s = jax.random.split(key, 3)
    pair = jnp.arange(H) % (S * rotations_per_point)
    s_idx = jax.random.permutation(k_s, S)[pair // rotations_per_point]
    angle = 2 * jnp.pi * (pair % rotations_per_point) / rotations_per_point
    t_idx = jnp.arange(H) % T if balanced else jax.random.randint(k_t, (H,), 0, T)
    slot = t_idx
    if B > 1:  # a filled slot of the type, uniformly (Dexonomy samples its buffer uniformly)
        u = jax.random.uniform(jax.random.fold_in(k_t, 1), (H,))
        slot = t_idx * B + jnp.minimum(jnp.floor(u * frames.fill[t_idx]).astype(jnp.int32),
                                       frames.fill[t_idx] - 1)
    counts = jnp.sum(frames.mask, axis=1)
    a_idx = jnp.floor(jax.random.uniform(k_a, (H,)) * counts[slot]).astype(jnp.int32)

    def one(t, a, s, theta):
        p_a, n_a = frames.points[t, a], frames.normals[t, a]
        n_s = surface_normals[s]
        R = rotations.axis_angle_matrix(n_s * theta) @ rotations.rotation_between(n_a, n_s)
        return R, surface_points[s] - R @ p_a

    R0, t0 = jax.vmap(one)(slot, a_idx, s_idx, angle)
    return R0, t0, t_idx, slot


def _adam(grad_fn, params, lr: float, steps: int, b1=0.9, b2=0.999, eps=1e-8):
    """``steps`` Adam steps (Kingma & Ba's defaults) from ``params``; non-finite gradients
    count as 0."""
    def step(carry, i):
        params, mom, vel = carry
        g = grad_fn(params)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        mom = b1 * mom + (1 - b1) * g
        vel = b2 * vel + (1 - b2) * g * g
        k = i + 1.0
        mhat = mom / (1 - b1 ** k)
        vhat = vel / (1 - b2 ** k)
        return (params - lr * mhat / (jnp.sqrt(vhat) + eps), mom, vel), None

    zeros = jnp.zeros_like(params)
    (params, _, _), _ = jax.lax.scan(step, (params, zeros, zeros),
                                     jnp.arange(steps, dtype=jnp.float32))
    return params


# Hypotheses aligned at once (more run in sequence): the default 8,192 in one go.
ALIGN_CHUNK = 8192


def align(tensors, frames: TemplateFrames, t_idx, R0, t0, cfg: InitConfig):
    """Step 2: each hypothesis' rigid correction (axis-angle, translation / object size) that
    brings its contacts onto the surface with matching normals, by ``cfg.align_steps`` Adam
    steps of ``sum 1000 |dp / size|^2 + |dn|^2``. Returns (R (H, 3, 3), translation (H, 3))."""
    size = tensors.scale

    def loss_fn(params, t, R_init, t_init):
        R = rotations.axis_angle_matrix(params[:3]) @ R_init
        trans = t_init + params[3:] * size
        q = frames.points[t] @ R.T + trans
        n = frames.normals[t] @ R.T
        hit = geometry.closest_point(tensors, q)
        dp = (q - hit.point) / size
        dn = n - hit.normal
        per = 1000.0 * jnp.sum(dp * dp, -1) + jnp.sum(dn * dn, -1)
        return jnp.sum(jnp.where(frames.mask[t], per, 0.0))

    grad_fn = jax.vmap(jax.grad(loss_fn), in_axes=(0, 0, 0, 0))

    def run(t, R_init, t_init):
        zeros = jnp.zeros((t.shape[0], 6), jnp.float32)
        return _adam(lambda p: grad_fn(p, t, R_init, t_init), zeros, cfg.align_lr,
                     cfg.align_steps)

    H = t_idx.shape[0]
    if H <= ALIGN_CHUNK:
        params = run(t_idx, R0, t0)
    else:  # per-template runs: T x init.hypotheses at once would not fit a GPU's memory
        pad = -H % ALIGN_CHUNK
        chunks = [jnp.concatenate([x, jnp.repeat(x[:1], pad, 0)]).reshape(
            (-1, ALIGN_CHUNK, *x.shape[1:])) for x in (t_idx, R0, t0)]
        params = jax.lax.map(lambda a: run(*a), tuple(chunks)).reshape(-1, 6)[:H]
    R = jax.vmap(rotations.axis_angle_matrix)(params[:, :3]) @ R0
    return R, t0 + params[:, 3:] * size


def screen(tensors, frames: TemplateFrames, R, trans, t_idx, center, cfg: InitConfig,
           qcfg: QualityConfig) -> dict:
    """Step 3: Dexonomy's filters per aligned hypothesis (mean contact distance, normal
    misalignment, penetration, QP metric at ``cfg.qp_mu`` / ``qp_mu_t`` against
    ``qp_threshold``), the closest surface points and normals, ``valid``, a ranking ``loss``."""
    size = tensors.scale

    def evaluate(R, trans, t):
        mask = frames.mask[t]
        q = frames.points[t] @ R.T + trans
        n = frames.normals[t] @ R.T
        hit = geometry.closest_point(tensors, q)
        cnt = jnp.maximum(jnp.sum(mask), 1)
        dist = jnp.sum(jnp.where(mask, hit.distance, 0.0)) / cnt
        misalign = jnp.sum(jnp.where(mask, 1.0 - jnp.sum(n * hit.normal, -1), 0.0)) / cnt
        depth, core = hand_depths(tensors, frames, t, R, trans)
        e, _ = quality.metric(hit.point, hit.normal, mask, center, cfg.qp_mu, cfg.qp_mu_t,
                              qcfg.filter_lb, cfg.qp_iterations, qcfg.num_edges)
        return (hit.point, hit.normal, jnp.where(mask, hit.distance, 0.0), dist, misalign,
                depth, core, e)

    # Chunked: each hypothesis queries ~150 covering spheres x 256 candidate triangles, which
    # vmapped over 8,192 hypotheses at once would materialise ~28 GB.
    obj_p, obj_n, per_contact, dist, misalign, depth, core, e = jax.lax.map(
        lambda args: evaluate(*args), (R, trans, t_idx), batch_size=min(R.shape[0], 512))
    sane = jnp.all(jnp.isfinite(R), axis=(1, 2)) & jnp.all(jnp.isfinite(trans), axis=1)
    aligned = (dist <= cfg.max_alignment_distance) & (misalign <= cfg.max_normal_misalignment)
    free = core <= 0.0 if cfg.penetration_check == "skeleton" else depth <= cfg.max_penetration
    loss = jnp.where(sane, dist / size + misalign + depth / size, jnp.inf)
    return {"object_points": obj_p, "object_normals": obj_n, "contact_distance": per_contact,
            "align_distance": dist, "penetration": depth, "metric": e,
            "valid": sane & aligned & free & (e <= cfg.qp_threshold),
            "loss": jnp.where(jnp.isfinite(loss), loss, jnp.inf)}


def select(R, trans, valid, loss, size, count: int, template=None, num_templates: int = 1,
           category=None, backup=None):
    """Step 4: ``count`` hypothesis indices, farthest-point selection over (root position /
    size, 0.1 * rotation) among the valid ones from the lowest-loss valid one, then rejected
    hypotheses for any remaining slots: farthest points among ``backup`` (H,) first (the
    rejected ones of lowest loss, :func:`backup_pool`: Dexonomy's filters each keep at least
    their best half), then in hypothesis order.

    With ``template`` (H,) given, the picks go round-robin over the templates (each pick from a
    template with the fewest picks so far: the farthest of its valid hypotheses, or, when it has
    none left, a rejected one), so every template gets ``count / T`` attempts (+- 1), as
    Dexonomy, which initialises every template on its own and pads each with rejected
    hypotheses, gives every object-template pair its attempts. With ``category`` (T,) too, the
    round-robin goes over the categories first, then over the templates of the category whose
    turn it is, so each category gets ``count / C`` (``init.selection=per_category``).

    Pooled, the templates that align most easily take most of the attempts (2-finger pinches
    took 83 % of them on the shared objects), yet sharing measured 8.8 GSR points lower on 4
    shared objects with the fingertip templates (``bench/RESULTS.md``), so pooled is their
    default. Without ``backup`` the rejected fill-ins come in hypothesis order (random surface
    points), not by loss: ``-1e30 - loss`` rounds to ``-1e30`` in float32 (``init.fill``)."""
    H = R.shape[0]
    feat = jnp.concatenate([trans / size, 0.1 * R.reshape(H, 9)], axis=1)
    backup = jnp.zeros(H, bool) if backup is None else backup & ~valid
    first = jnp.where(jnp.any(valid), jnp.argmin(jnp.where(valid, loss, jnp.inf)),
                      jnp.argmin(jnp.where(backup, loss, jnp.inf)))
    tmpl = jnp.zeros(H, jnp.int32) if template is None else template.astype(jnp.int32)
    T = 1 if template is None else num_templates
    cat = jnp.zeros(T, jnp.int32) if category is None else jnp.asarray(category, jnp.int32)
    one_hot = jax.nn.one_hot(tmpl, T, dtype=jnp.int32)                      # (H, T)
    cat_hot = jax.nn.one_hot(cat, T, dtype=jnp.int32)                       # (T, C <= T)
    big = jnp.iinfo(jnp.int32).max

    def fps(carry, _):
        mind, chosen_mask, last, taken = carry
        d = jnp.sum((feat - feat[last]) ** 2, axis=1)
        mind = jnp.minimum(mind, d)
        left = ~chosen_mask
        has_left = jnp.any(one_hot * left[:, None], axis=0)                  # (T,)
        if template is None:
            in_turn = left
        else:
            cat_taken = taken @ cat_hot                                      # (C,) picks
            cat_left = (has_left.astype(jnp.int32) @ cat_hot) > 0
            turn_cat = cat_taken == jnp.min(jnp.where(cat_left, cat_taken, big))
            t_ok = has_left & turn_cat[cat]          # templates of the categories in turn
            fewest = jnp.min(jnp.where(t_ok, taken, big))
            in_turn = left & (t_ok & (taken == fewest))[tmpl]
        open_ = in_turn & valid
        tier = jnp.where(jnp.any(open_), open_, in_turn & backup)  # valid first, then backup
        score = jnp.where(tier, mind, -jnp.inf)
        fallback = jnp.where(in_turn, -loss, -jnp.inf) - 1e30
        pick = jnp.argmax(jnp.where(jnp.any(tier), score, fallback))
        taken = taken + one_hot[pick]                                 # (T,) picks so far
        return (mind, chosen_mask.at[pick].set(True), pick, taken), pick

    init_mask = jnp.zeros(H, bool).at[first].set(True)
    _, picks = jax.lax.scan(fps, (jnp.full(H, jnp.inf), init_mask, first, one_hot[first]), None,
                            length=count - 1)
    return jnp.concatenate([first[None], picks])


def backup_pool(valid, loss, size: int):
    """(H,) the ``size`` rejected hypotheses of lowest alignment loss (none for ``size`` 0)."""
    if size <= 0:
        return jnp.zeros_like(valid)
    order = jnp.argsort(jnp.where(valid, jnp.inf, loss))
    return ~valid & jnp.zeros_like(valid).at[order[:size]].set(True)


def selection_pool(valid, metric, loss, size: int, template=None, num_templates: int = 1):
    """(H,) the hypotheses the attempts are drawn from: every valid one for ``size`` 0, else the
    ``size`` valid ones of lowest screen QP residual (ties broken by the alignment loss). With
    ``template`` (H,) given, ``ceil(size / num_templates)`` of each template, so the templates
    that pass the QP screen most easily do not fill the whole pool."""
    if size <= 0 or size >= valid.shape[0]:
        return valid
    key = jnp.where(valid, metric, jnp.inf)
    if template is None:
        order = jnp.lexsort((loss, key))
        return valid & jnp.zeros_like(valid).at[order[:size]].set(True)
    order = jnp.lexsort((loss, key, template))            # by template, then by residual
    tmpl = template[order]
    first = jnp.searchsorted(tmpl, jnp.arange(num_templates))   # each template's first slot
    rank = jnp.arange(valid.shape[0]) - first[tmpl]
    keep = rank < -(-size // num_templates)
    return valid & jnp.zeros_like(valid).at[order].set(keep)


@partial(jax.jit, static_argnames=("cfg", "qcfg", "num_hypotheses"))
def initialise(tensors, frames: TemplateFrames, surface_points, surface_normals, center,
               key, cfg: InitConfig, qcfg: QualityConfig, num_hypotheses: int | None = None):
    """Candidates for one object-size: place -> align -> screen -> select (see the module
    docstring). ``tensors``: its MeshTensors (scaled); ``surface_points/normals`` (S, 3) from
    :func:`sample_surface`; ``center`` (3,) the centre of mass (metres)."""
    balanced = cfg.selection in ("per_template", "per_category")
    T = frames.fill.shape[0]
    H = (num_hypotheses or cfg.hypotheses) * (T if balanced else 1)
    m = frames.mask.shape[1]
    N = cfg.attempts
    R0, t0, t_idx, slot = place(frames, surface_points, surface_normals, key, cfg.rotations, H,
                                balanced)
    R, trans = align(tensors, frames, slot, R0, t0, cfg)
    s = screen(tensors, frames, R, trans, slot, center, cfg, qcfg)
    pool = selection_pool(s["valid"], s["metric"], s["loss"], round(cfg.selection_pool * N),
                          t_idx if balanced else None, T)
    backup = (backup_pool(s["valid"], s["loss"], round(max(cfg.selection_pool, 1.0) * N))
              if cfg.fill == "best" else None)
    sel = select(R, trans, pool, s["loss"], tensors.scale, N, t_idx if balanced else None, T,
                 frames.category if cfg.selection == "per_category" else None, backup)
    k_sel = slot[sel]
    return Candidates(
        root_pos=trans[sel], root_quat=rotations.mat_to_quat(R[sel]),
        joints=frames.joints[k_sel], body_index=frames.body_index[k_sel],
        hand_points=jnp.zeros((N, m, 3)),  # filled by with_hand_points (static per template)
        object_points=s["object_points"][sel], object_normals=s["object_normals"][sel],
        mask=frames.mask[k_sel], template=t_idx[sel], slot=k_sel, valid=s["valid"][sel],
        contact_distance=s["contact_distance"][sel], align_distance=s["align_distance"][sel],
        penetration=s["penetration"][sel], metric=s["metric"][sel])


def with_hand_points(cands: Candidates, templates: TemplateSet) -> Candidates:
    """Fill the link-frame hand contact points from the template set (one entry per slot:
    the run's templates, or a ``TemplateLibrary``'s ``slots``)."""
    return dataclasses.replace(
        cands, hand_points=jnp.asarray(templates.points, jnp.float32)[cands.slot])


@jax.jit
def random_hand_poses(tensors, cands: Candidates, center, key) -> Candidates:
    """The "no initialisation" ablation (paper Table IV): each candidate's hand turned about the
    object's centre by a uniformly random rotation, so it keeps its distance from the object and
    its template pre-shape but loses the sampled alignment; targets become the closest surface
    points of the rotated contacts. Shapes as ``cands``; ``valid`` is set True (no filter ran)."""
    n = cands.root_pos.shape[0]
    q = jax.random.normal(key, (n, 4))
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)           # uniform on SO(3)
    R = jax.vmap(rotations.quat_to_mat)(q)
    pos = center + jnp.einsum("nij,nj->ni", R, cands.root_pos - center)
    quat = jax.vmap(rotations.quat_mul)(q, cands.root_quat)
    moved = center + jnp.einsum("nij,nmj->nmi", R, cands.object_points - center)
    hit = geometry.closest_point(tensors, moved)
    return dataclasses.replace(cands, root_pos=pos, root_quat=quat, object_points=hit.point,
                               object_normals=hit.normal, valid=jnp.ones_like(cands.valid))
