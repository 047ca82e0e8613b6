"""The validation's QP stage: the force-closure metric ``e`` of the contacts MuJoCo finds, and
the contact forces ``f*`` the squeeze pose presses with.

``e`` (mu = 0.6, accept e <= 1e-3: GraspADMM's post-filter) is solved per grasp by the float64
Clarabel reference (``validate.qp_solver = "clarabel"``, default): about 1 ms a grasp on one CPU
core, where the batched projected gradient in JAX (:func:`mjx_graspadmm.quality.filter_metric`,
``qp_solver = "jax"``) took 45 ms a grasp on the 2-core CPU and 30 % of a validation's time.
With ``jax``, values within a factor ``validate.borderline_band`` of the threshold are solved
again by Clarabel, which decides.

``f*`` is not unique (any force-closing combination has ``e = 0``), and the solver's choice
decides how hard each finger presses in the squeeze. Projected gradient stops at the first
optimum it reaches, often a two-finger pinch with the other fingers idle and a total normal force
near the minimum of 1. Dexonomy's filter takes ``f*`` from Clarabel, an interior-point solver,
whose solution is the centre of the optimal set: every contact that can carry force carries some.
``validate.squeeze_forces = "clarabel"`` (default) solves ``f*`` as their filter does: 6
generators per contact (the torsional pair kept at mu_t = 0, pure normal force then) and
Clarabel's default tolerance 1e-8. On 26 real object-sizes (Allegro, ADMM), 43 of the 67 grasps
that slipped with the projected-gradient ``f*`` hold with Clarabel's.
"""

from __future__ import annotations

import numpy as np

from mjx_graspadmm import quality
from mjx_graspadmm.config import Config

_JAX_FNS: dict = {}


def solves_in_jax(vc) -> bool:
    """Whether the QP stage of ``vc`` (a ValidateConfig) runs the batched projected gradient in
    JAX (``qp_solver`` or ``squeeze_forces`` "jax"); else it is Clarabel alone, JAX-free unless
    Clarabel fails on a grasp."""
    return vc.qp_solver == "jax" or vc.squeeze_forces == "jax"


class ClarabelFailed(RuntimeError):
    """Clarabel failed on a grasp where the JAX fallback is not allowed (a forked worker)."""


def post_filter_qp(contacts, com, cfg: Config, jax_fallback: bool = True) -> list[tuple]:
    """Per grasp of ``contacts`` (a list of (points (m, 3), normals into the object (m, 3),
    distances (m,))): ``(e, forces (k, 3) into the object, decided_by_reference, order)`` with
    ``order`` the indices of the k <= ``validate.max_qp_contacts`` nearest contacts used.
    ``jax_fallback=False`` (no JAX in this process): a Clarabel failure raises ClarabelFailed
    where the projected gradient in JAX would decide."""
    qc, vc = cfg.quality, cfg.validate
    if not contacts:
        return []
    M, B = vc.max_qp_contacts, len(contacts)
    P = np.zeros((B, M, 3))
    N = np.tile([0.0, 0.0, 1.0], (B, M, 1))
    mask = np.zeros((B, M), bool)
    keep = []
    for b, (points, normals, dists) in enumerate(contacts):
        order = np.argsort(dists)[:M]
        keep.append(order)
        k = len(order)
        P[b, :k] = points[order]; N[b, :k] = normals[order]; mask[b, :k] = True
    by_jax = solves_in_jax(vc)
    # squeeze_forces=jax with e by Clarabel: the squeeze keeps the projected-gradient forces
    keep_pg_forces = vc.squeeze_forces == "jax" and vc.qp_solver == "clarabel"
    e, forces = (_jax_filter_metric(P, N, mask, com, qc) if by_jax
                 else (np.full(B, np.nan), np.zeros_like(P)))
    thr, band = qc.filter_threshold, vc.borderline_band
    out = []
    for b in range(B):
        k = len(keep[b])
        eb, fb, ref = float(e[b]), forces[b, :k], False
        if vc.qp_solver == "clarabel" or thr / band <= eb <= thr * band or not np.isfinite(eb):
            try:
                eb, f_ref = clarabel_forces(P[b, :k], N[b, :k], com, qc)
                ref = True
                fb = fb if keep_pg_forces else f_ref
            except RuntimeError:   # Clarabel failed: the projected gradient decides
                if not by_jax and not jax_fallback:
                    raise ClarabelFailed(f"Clarabel failed on grasp {b}") from None
                if not by_jax:
                    e1, f1 = _jax_filter_metric(P[b:b + 1], N[b:b + 1], mask[b:b + 1], com, qc)
                    eb, fb = float(e1[0]), f1[0, :k]
        if vc.squeeze_forces == "clarabel" and eb <= thr:
            try:
                fb = clarabel_forces(P[b, :k], N[b, :k], com, qc, squeeze=True)[1]
            except RuntimeError:
                pass
        out.append((eb, fb, ref, keep[b]))
    return out


def clarabel_forces(points, normals, com, qc, squeeze=False) -> tuple[float, np.ndarray]:
    """Clarabel's ``(e, contact forces (m, 3))`` at the post-filter friction of ``qc`` (the
    QualityConfig); ``squeeze``: solved as Dexonomy's filter (see the module docstring), else
    the float64 reference of ``e`` (tolerance 1e-12). Raises RuntimeError if Clarabel fails."""
    extra = dict(tol=1e-8, torsional_pair=True) if squeeze else {}
    er, x = quality.reference_metric(points, normals, com, qc.filter_mu, qc.filter_mu_t,
                                     qc.filter_lb, qc.num_edges, **extra)
    G = quality.grasp_matrix_np(points, normals, com, qc.filter_mu, qc.filter_mu_t,
                                qc.num_edges, squeeze)
    return er, np.einsum("mkj,mk->mj", G[..., :3], x)


def _jax_filter_metric(P, N, mask, com, qc):
    """Batched post-filter QP: (e (B,), contact forces (B, M, 3)) as numpy."""
    import jax
    import jax.numpy as jnp

    key = (qc, P.shape[1])
    fn = _JAX_FNS.get(key)
    if fn is None:
        def one(p, n, msk, c):
            e, x, _ = quality.filter_metric(p, n, msk, c, qc)
            G = quality.grasp_matrix(p, n, c, qc.filter_mu, qc.filter_mu_t, qc.num_edges)
            f = jnp.einsum("mkj,mk->mj", G[..., :3], x)
            return e, f
        fn = jax.jit(jax.vmap(one))
        _JAX_FNS[key] = fn
    B = P.shape[0]
    pad = 1 << max(0, int(np.ceil(np.log2(max(B, 1)))))  # few distinct batch shapes
    def padded(a, fill):
        out = np.broadcast_to(fill, (pad,) + a.shape[1:]).copy()
        out[:B] = a
        return out
    e, f = fn(jnp.asarray(padded(P, 0.0)), jnp.asarray(padded(N, np.array([0.0, 0.0, 1.0]))),
              jnp.asarray(padded(mask, False)), jnp.asarray(np.tile(com, (pad, 1))))
    return np.asarray(e)[:B], np.asarray(f)[:B]
