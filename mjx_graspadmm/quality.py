"""Force-closure grasp-quality QP (the metric ``e`` of the GraspADMM paper), batched in JAX.

Problem, for one grasp with contacts i = 1..m (padded to ``m_max`` with a mask) and K
generators per contact::

    minimise   f(x) = || sum_i sum_k G_ik x_ik + w_ext ||^2
    subject to x_ik >= lb                 (real contacts)
               sum_k x_ik <= 1            (each real contact)
               sum_i sum_k x_ik >= 1      (real contacts only; the paper's lambda_min = 1)
               x_ik = 0                   (padded contacts)

and ``e = sqrt(f(x*))``.  Wrenches are ``[force (3), torque (3)]`` with torque in N·m for unit
forces, i.e. ``(p - center) x f`` in metres (not normalised).

Generators (rows of ``grasp_matrix``), each with unit normal force:

* friction edges ``n + mu (cos a_k d + sin a_k c)``, ``a_k = 2 pi k / E`` for ``E = num_edges``
  (4 or 8).  With E = 4 these are ``n + mu d, n + mu c, n - mu d, n - mu c``;
* when torsional friction is on (``mu_t > 0``), two more: force ``n`` with torque
  ``(p - center) x n +/- mu_t n``.

Tangent-basis convention (the 4-edge pyramid depends on it): for the unit inward normal
``n`` we use the branch-free orthonormal basis of Duff et al. (2017), ``s = sign(n_z)``
(``+1`` at ``n_z = 0``), ``a = -1 / (s + n_z)``, ``b = n_x n_y a``::

    d = (1 + s n_x^2 a,  s b,          -s n_x)
    c = (b,              s + n_y^2 a,  -n_y)

so that ``(d, c, n)`` is right-handed: ``d x c = n``.  It is smooth in ``n`` except on the
plane ``n_z = 0``, where it flips.  Normals are normalised inside :func:`grasp_matrix`.

Solver: accelerated projected gradient (FISTA) with gradient-based adaptive restart, step
``1 / L`` where ``L = 2 lambda_max(A A^T)`` comes from a guaranteed upper bound of the largest
eigenvalue of the 6x6 matrix ``A A^T`` (repeated squaring, within 3 %), so the objective is
never changed by preconditioning.  The projection onto the feasible set is exact (no inner
iterations): see :func:`project`.  Iteration counts are static; everything is pure, jit- and
vmap-friendly and float32-capable.

Gradients of ``e`` (and ``e^2``) w.r.t. contact points and normals hold the solution ``x*``
fixed (``stop_gradient``, Danskin / envelope theorem).
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "QPSolution", "num_generators", "tangent_basis", "grasp_matrix", "project", "lipschitz",
    "solve_qp", "torque_weight", "sample_problems", "metric", "metric_squared", "loop_metric", "filter_metric", "reference_metric",
]


class QPSolution(NamedTuple):
    """Solution of one QP (add leading batch axes under vmap).

    x: (m, K) generator weights (zero on padded contacts), feasible.
    e: () residual norm ``|| A x + w_ext ||`` in the original units (torque in metres).
    """

    x: jax.Array
    e: jax.Array


def _torsional(mu_t, torsional: Optional[bool]) -> bool:
    if torsional is not None:
        return bool(torsional)
    try:
        return float(mu_t) > 0.0
    except (TypeError, jax.errors.ConcretizationTypeError) as exc:  # traced mu_t
        raise ValueError("mu_t is traced: pass torsional=True/False explicitly") from exc


def num_generators(num_edges: int = 4, torsional: bool = False) -> int:
    """K, the number of generators per contact."""
    return int(num_edges) + (2 if torsional else 0)


def _safe_normalize(v: jax.Array) -> jax.Array:
    sq = jnp.sum(v * v, axis=-1, keepdims=True)
    ok = sq > 1e-30
    return v * jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, sq, 1.0)), 0.0)


def tangent_basis(n: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Tangent vectors ``(d, c)`` of unit normals ``n`` (..., 3) with ``d x c = n``."""
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    s = jnp.where(nz >= 0, 1.0, -1.0).astype(n.dtype)
    a = -1.0 / (s + nz)
    b = nx * ny * a
    d = jnp.stack([1.0 + s * nx * nx * a, s * b, -s * nx], axis=-1)
    c = jnp.stack([b, s + ny * ny * a, -ny], axis=-1)
    return d, c


def grasp_matrix(points: jax.Array, normals: jax.Array, center: jax.Array, mu, mu_t=0.0,
                 num_edges: int = 4, torsional: Optional[bool] = None) -> jax.Array:
    """Generator wrenches ``(m, K, 6)`` = ``[force, torque]`` for one grasp.

    points (m, 3) contact points on the object [m]; normals (m, 3) inward object normals
    (normalised here); center (3,) object centre of mass; mu tangential friction; mu_t
    torsional friction [m].  ``torsional`` (static) adds the two torsional generators; by
    default it is ``mu_t > 0`` (mu_t must then be a concrete number).  ``K = num_edges (+2)``.
    Reshape to ``A = G.reshape(m*K, 6).T`` for the 6 x (m K) grasp matrix.
    """
    tors = _torsional(mu_t, torsional)
    if num_edges not in (4, 8):
        raise ValueError(f"num_edges must be 4 or 8, got {num_edges}")
    n = _safe_normalize(normals)
    d, c = tangent_basis(n)
    ang = 2.0 * np.pi * np.arange(num_edges) / num_edges
    ca = jnp.asarray(np.round(np.cos(ang), 15), dtype=n.dtype)
    sa = jnp.asarray(np.round(np.sin(ang), 15), dtype=n.dtype)
    f = (n[:, None, :] + mu * (ca[None, :, None] * d[:, None, :]
                               + sa[None, :, None] * c[:, None, :]))  # (m, E, 3)
    r = (points - center)[:, None, :]
    tau = jnp.cross(jnp.broadcast_to(r, f.shape), f)
    gens = [jnp.concatenate([f, tau], axis=-1)]
    if tors:
        tn = jnp.cross(r[:, 0, :], n)  # (m, 3)
        t_plus = tn + mu_t * n
        t_minus = tn - mu_t * n
        g_t = jnp.stack([jnp.concatenate([n, t_plus], -1), jnp.concatenate([n, t_minus], -1)],
                        axis=1)
        gens.append(g_t)
    return jnp.concatenate(gens, axis=1)


# --------------------------------------------------------------------------- projection

def _simplex_threshold(v: jax.Array, r) -> jax.Array:
    """tau (m,) with sum_k max(v_ik - tau_i, 0) = r (r > 0), sort-free (pairwise, K^2).

    Uses tau = max_j (S_j - r) / j over the prefixes of v sorted descending; ties are handled
    by taking, for each element, the prefix that ends with its tie group.
    """
    ge = (v[..., None, :] >= v[..., :, None]).astype(v.dtype)  # [i, j, k] = v_k >= v_j
    cnt = jnp.sum(ge, axis=-1)
    s = jnp.sum(ge * v[..., None, :], axis=-1)
    return jnp.max((s - r) / cnt, axis=-1)


def project(y: jax.Array, mask: jax.Array, lb) -> jax.Array:
    """Exact Euclidean projection of y (m, K) onto the feasible set (see module docstring).

    KKT: ``x = P_C(y + nu 1)`` where C is the product of the per-contact sets
    ``{x >= lb, sum <= 1}`` and ``nu >= 0`` is the multiplier of the total constraint.  For one
    contact, ``P(y_i + nu)`` is ``max(y_i + nu, lb)`` if that sums to <= 1, else the projection
    of ``y_i`` onto ``{x >= lb, sum = 1}`` (shift-invariant, so independent of nu).  Hence the
    total ``s(nu) = sum_i min(K lb + sum_k max(y_ik - lb + nu, 0), 1)`` is piecewise linear and
    nondecreasing with breakpoints ``lb - y_ik`` and ``-tau_i`` (contact i saturates); we
    evaluate s at all breakpoints, take the two consecutive ones that bracket s = 1 and
    interpolate exactly.  Needs ``K lb < 1`` and ``K lb * m_real <= 1``; padded contacts -> 0.
    """
    m, K = y.shape
    mask = mask.astype(bool)
    maskf = mask.astype(y.dtype)
    v = y - lb
    r = 1.0 - K * lb
    tau = _simplex_threshold(v, r)  # (m,)

    def total(nu):  # nu (B,) -> (B,)
        g = K * lb + jnp.sum(jnp.maximum(v[None] + nu[:, None, None], 0.0), axis=-1)
        return jnp.sum(maskf[None] * jnp.minimum(g, 1.0), axis=-1)

    bp = jnp.concatenate([-v.reshape(-1), -tau])
    valid = jnp.concatenate([jnp.repeat(mask, K), mask])
    s_bp = total(bp)
    s0 = total(jnp.zeros((1,), y.dtype))[0]
    lo_ok = valid & (s_bp <= 1.0)
    hi_ok = valid & (s_bp > 1.0)
    i_lo = jnp.argmax(jnp.where(lo_ok, bp, -jnp.inf))
    i_hi = jnp.argmin(jnp.where(hi_ok, bp, jnp.inf))
    b_lo, s_lo = bp[i_lo], s_bp[i_lo]
    b_hi, s_hi = bp[i_hi], s_bp[i_hi]
    has_lo, has_hi = jnp.any(lo_ok), jnp.any(hi_ok)
    denom = jnp.where(has_hi & has_lo, s_hi - s_lo, 1.0)
    nu_interp = b_lo + (1.0 - s_lo) * (b_hi - b_lo) / denom
    nu = jnp.where(has_lo, jnp.where(has_hi, nu_interp, b_lo), b_hi)
    nu = jnp.where(s0 >= 1.0, 0.0, nu)
    z = jnp.maximum(v + nu, 0.0)
    capped = (K * lb + jnp.sum(z, axis=-1)) > 1.0
    u = jnp.where(capped[:, None], jnp.maximum(v - tau[:, None], 0.0), z)
    return jnp.where(mask[:, None], lb + u, 0.0)


# --------------------------------------------------------------------------- solver

def lipschitz(A: jax.Array, squarings: int = 5) -> jax.Array:
    """Upper bound of lambda_max(A A^T) (A: 6 x N), tight to a factor 6^(1/2^(squarings+1))."""
    M = A @ A.T
    log_c = jnp.zeros((), A.dtype)
    for _ in range(squarings):
        nb = jnp.sqrt(jnp.sum(M * M)) + 1e-30
        M = M / nb
        log_c = 2.0 * (log_c + jnp.log(nb))
        M = M @ M
    nb = jnp.sqrt(jnp.sum(M * M)) + 1e-30
    return jnp.exp((log_c + jnp.log(nb)) / (2.0 ** squarings))


def _initial_x(mask: jax.Array, K: int, lb, dtype) -> jax.Array:
    m_real = jnp.maximum(jnp.sum(mask.astype(dtype)), 1.0)
    x = jnp.maximum(1.0 / (m_real * K), lb) * jnp.ones((mask.shape[0], K), dtype)
    return jnp.where(mask[:, None], x, 0.0)


def _fista(A: jax.Array, w: jax.Array, mask: jax.Array, lb, x: jax.Array,
           iterations: int) -> jax.Array:
    """FISTA with gradient restart on ``||A x + w||^2`` over the feasible set, from feasible x."""
    m, K = x.shape
    if iterations <= 0:
        return x
    L = 2.0 * lipschitz(A)
    step = 1.0 / jnp.maximum(L, 1e-12)

    def body(_, state):
        x, x_prev, t = state
        t_next = 0.5 * (1.0 + jnp.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_next
        y = x + beta * (x - x_prev)
        res = A @ y.reshape(-1) + w
        grad = 2.0 * (A.T @ res).reshape(m, K)
        x_new = project(y - step * grad, mask, lb)
        # O'Donoghue & Candes gradient restart: momentum points uphill -> drop it.
        restart = jnp.sum((y - x_new) * (x_new - x)) > 0.0
        t_next = jnp.where(restart, 1.0, t_next)
        x_prev = jnp.where(restart, x_new, x)
        return x_new, x_prev, t_next

    x, _, _ = jax.lax.fori_loop(0, iterations, body, (x, x, jnp.ones((), x.dtype)))
    return x


def torque_weight(A: jax.Array) -> jax.Array:
    """Row weight s for the torque rows that equalises their energy with the force rows.

    ``s = sqrt(||A_force||_F^2 / ||A_torque||_F^2)`` clipped to [1, 1e3]: about one over the
    characteristic lever arm.  Used only by the warm-up phase of :func:`solve_qp`.
    """
    f2 = jnp.sum(A[:3] ** 2)
    t2 = jnp.sum(A[3:] ** 2)
    return jnp.clip(jnp.sqrt(f2 / jnp.maximum(t2, 1e-30)), 1.0, 1e3)


def solve_qp(G: jax.Array, mask: jax.Array, lb, iterations: int, x0: Optional[jax.Array] = None,
             w_ext: Optional[jax.Array] = None, warmup_iterations: int = 0) -> QPSolution:
    """Solve one QP by FISTA with adaptive (gradient) restart; vmap for batches.

    G: (m, K, 6) generators (from :func:`grasp_matrix`); mask: (m,) bool, real contacts;
    lb: lower bound on real-contact weights (needs ``m_real K lb <= 1``); iterations: static
    total iteration count; x0: (m, K) warm start (projected onto the feasible set first),
    default uniform ``max(lb, 1 / (m_real K))``; w_ext: (6,) external wrench, default 0.

    warmup_iterations (static, <= iterations): the first iterations run on the
    torque-reweighted objective ``||W (A x + w)||^2``, ``W = diag(1,1,1,s,s,s)`` with
    ``s = torque_weight(A)`` (~ 1 / lever arm), which is much better conditioned and has the same
    minimisers whenever ``e* = 0``; it only supplies a starting point.  The remaining
    ``iterations - warmup_iterations`` iterations run on the exact objective (torque in metres)
    from that point with momentum reset, and ``e`` is always evaluated on the exact objective.

    Returns :class:`QPSolution` (x (m, K), e ()).  No gradients flow through the solver (use
    :func:`metric`).  Cost per iteration ~ (12 m K + 3 (m K)^2-free projection) flops.
    """
    if not 0 <= warmup_iterations <= iterations:
        raise ValueError("need 0 <= warmup_iterations <= iterations")
    G = jax.lax.stop_gradient(G)
    m, K, _ = G.shape
    dtype = G.dtype
    mask = mask.astype(bool)
    G = jnp.where(mask[:, None, None], G, 0.0)
    A = G.reshape(m * K, 6).T  # (6, N)
    w = jnp.zeros((6,), dtype) if w_ext is None else jax.lax.stop_gradient(
        jnp.asarray(w_ext, dtype))
    if x0 is None:
        x = _initial_x(mask, K, lb, dtype)
    else:
        x = project(jax.lax.stop_gradient(jnp.asarray(x0, dtype)), mask, lb)
    if warmup_iterations > 0:
        s = torque_weight(A)
        W = jnp.concatenate([jnp.ones((3,), dtype), jnp.full((3,), s, dtype)])
        x = _fista(W[:, None] * A, W * w, mask, lb, x, warmup_iterations)
    x = _fista(A, w, mask, lb, x, iterations - warmup_iterations)
    e = jnp.linalg.norm(A @ x.reshape(-1) + w)
    return QPSolution(x=x, e=e)


# --------------------------------------------------------------------------- metric

def _residual(points, normals, mask, center, mu, mu_t, num_edges, torsional, x, w_ext):
    G = grasp_matrix(points, normals, center, mu, mu_t, num_edges, torsional)
    G = jnp.where(mask.astype(bool)[:, None, None], G, 0.0)
    wr = jnp.einsum("mkj,mk->j", G, x)
    if w_ext is not None:
        wr = wr + w_ext
    return wr


def metric_squared(points, normals, mask, center, mu, mu_t, lb, iterations: int,
                   num_edges: int = 4, x0=None, w_ext=None, torsional: Optional[bool] = None,
                   warmup_iterations: int = 0):
    """``(e^2, x)`` for one grasp; ``e^2`` differentiable in points/normals (x held fixed).

    points, normals (m, 3); mask (m,) bool; center (3,); returns (() , (m, K)).
    """
    tors = _torsional(mu_t, torsional)
    G = grasp_matrix(points, normals, center, mu, mu_t, num_edges, tors)
    sol = solve_qp(G, mask, lb, iterations, x0=x0, w_ext=w_ext,
                   warmup_iterations=warmup_iterations)
    x = jax.lax.stop_gradient(sol.x)
    wr = _residual(points, normals, mask, center, mu, mu_t, num_edges, tors, x, w_ext)
    return jnp.sum(wr * wr), x


def metric(points, normals, mask, center, mu, mu_t, lb, iterations: int, num_edges: int = 4,
           x0=None, w_ext=None, torsional: Optional[bool] = None, warmup_iterations: int = 0):
    """``(e, x)`` for one grasp; ``e`` differentiable in points/normals (x held fixed).

    Same arguments as :func:`metric_squared`.  The gradient at ``e = 0`` is defined as 0.
    """
    e2, x = metric_squared(points, normals, mask, center, mu, mu_t, lb, iterations, num_edges,
                           x0, w_ext, torsional, warmup_iterations)
    ok = e2 > 1e-30
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, e2, 1.0)), 0.0), x


def loop_metric(points, normals, mask, center, cfg, x0=None, w_ext=None, squared: bool = True):
    """Metric with the ADMM-loop settings of ``cfg`` (a QualityConfig): ``(e^2 or e, x)``."""
    fn = metric_squared if squared else metric
    return fn(points, normals, mask, center, cfg.loop_mu, cfg.loop_mu_t, cfg.loop_lb,
              cfg.loop_iterations, cfg.num_edges, x0, w_ext,
              warmup_iterations=cfg.loop_warmup_iterations)


def filter_metric(points, normals, mask, center, cfg, x0=None, w_ext=None, mu=None):
    """Metric with the post-filter settings of ``cfg``: ``(e, x, accepted)``; ``mu`` (may be
    traced) replaces ``cfg.filter_mu``."""
    e, x = metric(points, normals, mask, center, cfg.filter_mu if mu is None else mu,
                  cfg.filter_mu_t, cfg.filter_lb, cfg.filter_iterations, cfg.num_edges, x0, w_ext,
                  warmup_iterations=cfg.filter_warmup_iterations)
    return e, x, e <= cfg.filter_threshold


# --------------------------------------------------------------------------- reference

def grasp_matrix_np(points, normals, center, mu, mu_t, num_edges, torsional_pair=False):
    """float64 numpy twin of :func:`grasp_matrix` (same conventions), for the reference.
    ``torsional_pair``: the two torsional generators also at ``mu_t = 0`` (pure normal force
    then), as Dexonomy's QP always builds its 6 generators per contact; e is the same, but the
    interior-point solution (the centre of the optimal set) depends on the generators."""
    n = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
    s = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (s + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    d = np.stack([1.0 + s * n[:, 0] ** 2 * a, s * b, -s * n[:, 0]], -1)
    c = np.stack([b, s + n[:, 1] ** 2 * a, -n[:, 1]], -1)
    ang = 2.0 * np.pi * np.arange(num_edges) / num_edges
    f = n[:, None] + mu * (np.cos(ang)[None, :, None] * d[:, None]
                           + np.sin(ang)[None, :, None] * c[:, None])
    r = (points - center)[:, None, :]
    gens = [np.concatenate([f, np.cross(np.broadcast_to(r, f.shape), f)], -1)]
    if mu_t > 0 or torsional_pair:
        tn = np.cross(r[:, 0], n)
        gens.append(np.stack([np.concatenate([n, tn + mu_t * n], -1),
                              np.concatenate([n, tn - mu_t * n], -1)], 1))
    return np.concatenate(gens, 1)


def reference_metric(points, normals, center, mu, mu_t, lb, num_edges: int = 4, w_ext=None,
                     tol: float = 1e-12, torsional_pair: bool = False):
    """Float64 CPU reference by Clarabel (interior point); real contacts only, no mask.

    Builds ``min 1/2 x^T (2 A^T A) x + (2 A^T w)^T x`` s.t. the constraints of the module
    docstring, with ``A`` the 6 x (m K) grasp matrix in float64.  Returns ``(e, x)`` with
    e a float and x (m, K) numpy arrays.  Raises RuntimeError if Clarabel fails.
    ``tol``: Clarabel's gap and feasibility tolerances (its default is 1e-8);
    ``torsional_pair``: see :func:`grasp_matrix_np`.
    """
    import clarabel
    from scipy import sparse

    points = np.asarray(points, np.float64)
    normals = np.asarray(normals, np.float64)
    center = np.asarray(center, np.float64)
    G = grasp_matrix_np(points, normals, center, float(mu), float(mu_t), num_edges,
                        torsional_pair)
    m, K, _ = G.shape
    N = m * K
    A = G.reshape(N, 6).T
    w = np.zeros(6) if w_ext is None else np.asarray(w_ext, np.float64)
    P = sparse.csc_matrix(np.triu(2.0 * A.T @ A))
    q = 2.0 * A.T @ w
    rows = [-np.eye(N), np.kron(np.eye(m), np.ones((1, K))), -np.ones((1, N))]
    Acon = sparse.csc_matrix(np.vstack(rows))
    b = np.concatenate([-lb * np.ones(N), np.ones(m), -np.ones(1)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = tol
    settings.tol_gap_rel = tol
    settings.tol_feas = tol
    settings.max_iter = 200
    solver = clarabel.DefaultSolver(P, q, Acon, b, [clarabel.NonnegativeConeT(N + m + 1)],
                                    settings)
    sol = solver.solve()
    status = str(sol.status)
    if "Solved" not in status:  # Solved or AlmostSolved
        raise RuntimeError(f"Clarabel failed: {status}")
    x = np.asarray(sol.x).reshape(m, K)
    e = float(np.linalg.norm(A @ x.reshape(-1) + w))
    return e, x


# --------------------------------------------------------------------------- test problems

def sample_problems(rng: np.random.Generator, n: int, m_max: int = 5, m_min: int = 2,
                    radius=(0.05, 0.20), max_tilt_deg: float = 45.0):
    """Random grasp-like QP inputs (numpy, float64) for tests and benchmarks.

    Objects of radius ``R ~ U(radius)`` centred at a random point; m ~ U{m_min..m_max} contacts
    at ``c + R s u`` (u uniform on the sphere, s ~ U(0.6, 1) for non-spherical objects) with
    inward normals ``-u`` tilted by up to ``max_tilt_deg``.  Returns dict with points,
    normals (n, m_max, 3), mask (n, m_max) bool, center (n, 3), m (n,).
    """
    R = rng.uniform(*radius, size=n)
    center = rng.uniform(-0.1, 0.1, size=(n, 3))
    m = rng.integers(m_min, m_max + 1, size=n)
    u = rng.normal(size=(n, m_max, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    s = rng.uniform(0.6, 1.0, size=(n, m_max, 1))
    points = center[:, None] + R[:, None, None] * s * u
    # tilt: rotate -u towards a random perpendicular direction by angle in [0, max_tilt]
    t = rng.normal(size=(n, m_max, 3))
    t -= np.sum(t * u, -1, keepdims=True) * u
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    ang = np.deg2rad(max_tilt_deg) * np.sqrt(rng.uniform(size=(n, m_max, 1)))
    normals = -np.cos(ang) * u + np.sin(ang) * t
    mask = np.arange(m_max)[None] < m[:, None]
    points = np.where(mask[..., None], points, 0.0)
    normals = np.where(mask[..., None], normals, np.array([0.0, 0.0, 1.0]))
    return dict(points=points, normals=normals, mask=mask, center=center, m=m)
