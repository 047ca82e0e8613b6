"""GraspADMM on MJX: B candidates vmapped through K ADMM iterations in one jitted ``lax.scan``.

Per iteration and candidate (the GraspADMM paper, Alg. 1; one function per step, as MJX's
``forward`` is a list of stage calls: :func:`object_step`, :func:`hand_step`, :func:`dual_step`):

1. object step: ``e^2(p_o, n(p_o))`` from the warm-started batched QP (loop friction) plus
   ``rho/2 |p_h - p_o' + lam|^2``, its gradient projected on the surface tangent plane, one step
   of size ``alpha``, then re-projection onto the surface (exact closest point, barycentric
   normal); ``p_o' = p_o - cdist * n_o`` is the target 1 mm outside the surface (MJX rejects geom
   margins on meshes, so the contact distance lives in the targets);
2. hand step: the target ``t = p_o' - lam`` is re-projected onto the contact's link primitive (the
   hand point slides on its link), springs ``k_f (t - p_h)`` become joint torques through the
   point Jacobians (``qfrc_applied``), actuator targets are set to the current joints,
   velocities zeroed, and ``S`` substeps of ``mjx.step`` run with exact hand-object collision
   (through :mod:`mjx_graspadmm.mjx_collision`'s exact broadphase);
3. dual step: ``lam <- lam + (p_h - p_o')``, and with annealing any contact whose ``|lam|``
   exceeded ``lambda_reset`` (``palm_lambda_reset`` on the root body) before the update is
   reset to 0.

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

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from mjx_graspadmm import geometry, mjx_collision, quality
from mjx_graspadmm.assets.hands import HandAsset
from mjx_graspadmm.assets.pieces import inflate_hull
from mjx_graspadmm.config import Config
from mjx_graspadmm.gpu_filter import gpu_filter
from mjx_graspadmm.program_cache import DiskProgram
from mjx_graspadmm.hand_model import HandStatic, hand_world, link_closest, mjx, mjx_penetration
from mjx_graspadmm.mjx_pieces import object_model
from mjx_graspadmm.scene import build_optimisation_scene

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


@partial(jax.tree_util.register_dataclass,
         data_fields=["rho", "annealing", "baseline", "iterations", "filter_mu",
                      "contact_distance", "hold_springs"], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class AdmmParams:
    """The refinement mode as traced values, so every mode shares one compiled program.

    Each field is a scalar (one mode for the batch) or has shape (B,) (a mode per candidate, so
    a benchmark can refine several methods in one batch):
    rho: penalty (``inf`` freezes the object targets, 0 leaves the hand in place);
    annealing: dual reset on/off; baseline: Dexonomy's fixed-contact refinement;
    iterations: iterations actually run (<= the compiled scan length);
    filter_mu: tangential friction of the GPU filter's QP (the low-friction benchmark varies it);
    contact_distance: hand target offset from the object surface (m); hold_springs: spring
    torques held over a hand step's substeps (``admm.spring_update = "step"``).
    """

    rho: jax.Array
    annealing: jax.Array
    baseline: jax.Array
    iterations: jax.Array
    filter_mu: jax.Array
    contact_distance: jax.Array
    hold_springs: jax.Array

    @staticmethod
    def from_config(cfg: Config) -> "AdmmParams":
        a = cfg.admm
        baseline = a.mode == "fixed_contact"
        iters = a.baseline_iterations if baseline else a.iterations
        return AdmmParams(rho=jnp.float32(a.rho), annealing=jnp.bool_(a.annealing),
                          baseline=jnp.bool_(baseline), iterations=jnp.int32(iters),
                          filter_mu=jnp.float32(cfg.quality.filter_mu),
                          contact_distance=jnp.float32(a.contact_distance),
                          hold_springs=jnp.bool_(a.spring_update == "step"))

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
    ``e + rho/2 |p_h - p_o' + lam|^2`` (``e^2`` for ``admm.objective = "e2"``) and
    re-projection onto the surface (shapes (m, 3), (m, 3), (m, K)); unchanged for rho = inf
    and the baseline. Shared with the CPU-MuJoCo implementation of the same algorithm
    (bench/throughput.py)."""
    a, q = cfg.admm, cfg.quality
    rho_inf = jnp.isinf(params.rho)
    rho = jnp.where(rho_inf, 0.0, params.rho)
    maskf = mask[:, None].astype(jnp.float32)

    def objective(p):
        hit = geometry.closest_point(tensors, p)
        e, x = quality.loop_metric(p, hit.normal, mask, center, q, x0=x_qp,
                                   squared=a.objective == "e2")
        target = p - params.contact_distance * jax.lax.stop_gradient(hit.normal)
        aug = 0.5 * rho * jnp.sum(maskf * (p_h - target + lam) ** 2)
        return e + aug, x

    grad, x_new = jax.grad(objective, has_aux=True)(p_o)
    grad = grad - jnp.sum(grad * n_o, -1, keepdims=True) * n_o   # tangent plane
    grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
    hit = geometry.closest_point(tensors, p_o - a.step_size * grad * maskf)
    move = (mask & ~rho_inf & ~params.baseline)[:, None]
    return jnp.where(move, hit.point, p_o), jnp.where(move, hit.normal, n_o), x_new


def hand_step(cfg: Config, st: HandStatic, mx, params: AdmmParams, body_index, mask,
              state: AdmmState, target, n_o):
    """Step 2 for one candidate: the hand pulled towards ``goal = target - lam`` (``target`` in
    the fixed-contact baseline) by virtual springs through the transposed point Jacobians, over
    ``admm.substeps`` steps of ``mjx.step`` with exact hand-object collision. Returns the new
    data, the hand points in their link frames (m, 3; they slide on their links except in the
    baseline) and the goal (m, 3); the state's own data and points for rho = 0."""
    a = cfg.admm
    baseline = params.baseline
    d = state.data
    maskf = mask[:, None].astype(jnp.float32)
    goal = jnp.where(baseline, target, target - state.lam)
    # The hand point slides on its link: the link point closest to the goal ...
    h = link_closest(st, mx.geom_size, d.geom_xpos, d.geom_xmat, body_index, goal)
    bid = jnp.asarray(st.hand_body_ids)[body_index]
    local = jnp.einsum("mji,mj->mi", d.xmat[bid], h - d.xpos[bid])
    slide = (mask & ~baseline)[:, None]                # ... except in the fixed-contact baseline
    p_h_local = jnp.where(slide, local, state.p_h_local)
    jq = jnp.asarray(st.joint_qpos_adr)
    moved = d.replace(qvel=jnp.zeros_like(d.qvel), ctrl=d.qpos[jq])

    def spring_torques(d):
        h = hand_world(st, d, body_index, p_h_local)
        delta = goal - h
        along = jnp.sum(delta * n_o, -1, keepdims=True) * n_o
        force = jnp.where(baseline,
                          a.baseline_normal_k * along + a.baseline_tangential_k * (delta - along),
                          a.spring_k * delta) * maskf
        jacp = jax.vmap(lambda pt, b: mjx.jac(mx, d, pt, b)[0])(h, bid)   # (m, nv, 3)
        return jnp.einsum("mvk,mk->v", jacp, force)

    # Held springs (Dexonomy): the torques of the hand step's start act over all its substeps,
    # so a finger stopped by the object keeps pressing with its initial spring force. The first
    # substep's torques are these in either mode, so they are computed once (the cond on the
    # unbatched substep index stays a branch under vmap).
    held = spring_torques(moved)
    budget = mjx_collision.PairBudget.from_config(cfg.scene)

    def substep(d, i):
        qfrc = jax.lax.cond(i == 0, lambda d: held, lambda d: jnp.where(
            params.hold_springs, held, spring_torques(d)), d)
        return mjx_collision.step(mx, d.replace(qfrc_applied=qfrc), budget), None

    moved, _ = jax.lax.scan(substep, moved, jnp.arange(a.substeps))
    moved = mjx.kinematics(mx, moved)
    hand_moves = baseline | (params.rho > 0)
    d = _select(hand_moves, moved, d)
    return d, jnp.where(hand_moves, p_h_local, state.p_h_local)


def dual_step(cfg: Config, st: HandStatic, params: AdmmParams, body_index, mask,
              state: AdmmState, d, p_h_local, target):
    """Step 3 for one candidate: ``lam <- lam + (p_h - p_o')``, annealed (a contact whose
    ``|lam|`` exceeded ``admm.lambda_reset``, ``admm.palm_lambda_reset`` on the hand's root
    body, restarts at 0; always 0 in the baseline). Returns the new dual (m, 3), the mean
    contact residual and the MJX penetration."""
    a = cfg.admm
    maskf = mask[:, None].astype(jnp.float32)
    p_h = hand_world(st, d, body_index, p_h_local)
    r = (p_h - target) * maskf
    reset_at = jnp.where(body_index == st.root_link, a.palm_lambda_reset, a.lambda_reset)
    big = (jnp.linalg.norm(state.lam, axis=-1) > reset_at)[:, None]
    lam = jnp.where(big & params.annealing, 0.0, state.lam + r)
    lam = jnp.where(params.baseline, 0.0, lam)
    dist = jnp.sum(jnp.linalg.norm(r, axis=-1)) / jnp.maximum(jnp.sum(mask), 1)
    return lam, dist, mjx_penetration(d, cfg.scene.mjx_object_inflation)


def admm_step(cfg: Config, st: HandStatic, mx, tensors, center, params: AdmmParams, body_index,
              mask, state: AdmmState, it):
    """One ADMM (or fixed-contact) iteration for one candidate: object, hand and dual steps,
    then Dexonomy's early stop (baseline) and the per-candidate iteration count. Returns the
    new state and the traces (mean residual, loop metric e, MJX penetration)."""
    a, q = cfg.admm, cfg.quality
    p_h = hand_world(st, state.data, body_index, state.p_h_local)
    p_o, n_o, x_qp = object_step(cfg, tensors, center, params, mask, p_h, state.p_o, state.n_o,
                                 state.lam, state.x_qp)
    target = p_o - params.contact_distance * n_o
    d, p_h_local = hand_step(cfg, st, mx, params, body_index, mask, state, target, n_o)
    lam, dist, pen = dual_step(cfg, st, params, body_index, mask, state, d, p_h_local, target)
    new = AdmmState(data=d, p_o=p_o, n_o=n_o, p_h_local=p_h_local, lam=lam, x_qp=x_qp,
                    frozen=state.frozen, last_dist=dist)
    # Dexonomy's early stop (baseline): no more improvement and nothing penetrates.
    stop = params.baseline & (state.last_dist - dist < a.baseline_tolerance) & (pen <= 0.0)
    active = ~state.frozen & (it < params.iterations)
    new = _select(active, new, state)
    new = dataclasses.replace(new, frozen=state.frozen | (active & stop))
    e2, _ = quality.metric_squared(new.p_o, new.n_o, mask, center, q.loop_mu, q.loop_mu_t,
                                   q.loop_lb, q.loop_iterations, q.num_edges, x0=new.x_qp)
    return new, (new.last_dist, jnp.sqrt(jnp.maximum(e2, 0.0)),
                 mjx_penetration(new.data, cfg.scene.mjx_object_inflation))


def _init_state(cfg: Config, st: HandStatic, mx, tensors, center, root_pos, root_quat, joints,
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


def _refine(cfg: Config, st: HandStatic, length: int, mx, tensors, center, params, root_pos,
            root_quat, joints, body_index, hand_points, object_points, mask, required):
    """jit(lax.scan(vmap(step))) over ``length`` iterations (``params.iterations`` of them
    active); returns final states, traces and the GPU filter."""
    init = jax.vmap(partial(_init_state, cfg, st, mx, tensors, center))
    state = init(root_pos, root_quat, joints, body_index, hand_points, object_points, mask)
    step = jax.vmap(lambda s, b, m, p, it: admm_step(cfg, st, mx, tensors, center, p, b, m, s, it),
                    in_axes=(0, 0, 0, 0, None))

    def body(s, it):
        return step(s, body_index, mask, params, it)

    state, traces = jax.lax.scan(body, state, jnp.arange(length))
    return state, traces, gpu_filter(cfg, st, mx, tensors, center, state, body_index, mask,
                                     required, params.filter_mu)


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
        self.base = mjx.put_model(self.scene.model, impl=cfg.scene.mjx_impl)
        self.static = HandStatic.build(hand, self.scene)
        self.group_names = tuple(hand.groups)
        # The scan length is the larger of the two modes' iteration counts, so ADMM variants
        # and the fixed-contact baseline share one compiled program.
        length = max(cfg.admm.iterations, cfg.admm.baseline_iterations)
        # Its traced program persists across runs: a second run skips tracing (program_cache).
        self._program = DiskProgram(jax.jit(partial(_refine, cfg, self.static, length)),
                                    "refine", (cfg, self.static, length))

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
