"""Force-closure QP (mjx_graspadmm.quality) against the Clarabel float64 reference.

All JAX work runs in float32 (the default) through one jitted, vmapped call per setting.
"""

from __future__ import annotations

import numpy as np
import pytest

import jax
import jax.numpy as jnp

from mjx_graspadmm import quality as Q
from mjx_graspadmm.config import QualityConfig

CFG = QualityConfig()
N_PROBLEMS = 1000
M_MAX = 5


def _batched_solver(iterations, warmup, num_edges=4, mu_t=0.0, with_x0=False):
    tors = mu_t > 0

    def one(p, n, mask, c, mu, lb, x0, w):
        G = Q.grasp_matrix(p, n, c, mu, mu_t, num_edges, torsional=tors)
        return Q.solve_qp(G, mask, lb, iterations, x0=x0 if with_x0 else None, w_ext=w,
                          warmup_iterations=warmup)

    return jax.jit(jax.vmap(one))


def _f32(a):
    return jnp.asarray(a, jnp.float32)


def _settings(n):
    idx = np.arange(n)
    mus = np.where(idx % 2 == 0, 0.1, 0.6)
    lbs = np.where((idx // 2) % 2 == 0, 0.0, 0.01)
    return mus, lbs


def _reference(P, i, mu, lb, mu_t=0.0, num_edges=4, w_ext=None):
    mk = P["mask"][i]
    return Q.reference_metric(P["points"][i][mk], P["normals"][i][mk], P["center"][i], mu, mu_t,
                              lb, num_edges, w_ext)


@pytest.fixture(scope="module")
def batch():
    rng = np.random.default_rng(1234)
    P = Q.sample_problems(rng, N_PROBLEMS, M_MAX)
    mus, lbs = _settings(N_PROBLEMS)
    solve = _batched_solver(CFG.filter_iterations, CFG.filter_warmup_iterations)
    sol = solve(_f32(P["points"]), _f32(P["normals"]), jnp.asarray(P["mask"]), _f32(P["center"]),
                _f32(mus), _f32(lbs), jnp.zeros((N_PROBLEMS, M_MAX, 4), jnp.float32),
                jnp.zeros((N_PROBLEMS, 6), jnp.float32))
    refs = [_reference(P, i, mus[i], lbs[i]) for i in range(N_PROBLEMS)]
    e_ref = np.array([r[0] for r in refs])
    return dict(P=P, mus=mus, lbs=lbs, e=np.asarray(sol.e, np.float64), x=np.asarray(sol.x),
                e_ref=e_ref, x_ref=[r[1] for r in refs])


def test_accuracy_vs_clarabel(batch):
    """1,000 problems, filter budget: median |e - e_ref| <= 1e-4 and 95th pct <= 5e-4."""
    err = np.abs(batch["e"] - batch["e_ref"])
    med, p95 = np.median(err), np.percentile(err, 95)
    print(f"\nmedian |e-e_ref| = {med:.3g}, p95 = {p95:.3g}, max = {err.max():.3g}, "
          f"fraction e_ref<=1e-3: {np.mean(batch['e_ref'] <= 1e-3):.3f}")
    assert med <= 1e-4
    assert p95 <= 5e-4


def test_pass_fail_agreement(batch):
    """Agreement of e <= 1e-3 with Clarabel >= 99 %, nothing with e_ref > 2e-3 accepted."""
    acc = batch["e"] <= CFG.filter_threshold
    acc_ref = batch["e_ref"] <= CFG.filter_threshold
    agree = np.mean(acc == acc_ref)
    false_accept = int(np.sum(acc & (batch["e_ref"] > 2e-3)))
    print(f"\nagreement at 1e-3 = {agree:.4f}, accepted with e_ref > 2e-3: {false_accept}")
    assert agree >= 0.99
    assert false_accept == 0


def test_feasible(batch):
    """Returned x: lb, per-contact sum <= 1, total >= 1, padded = 0, violation <= 1e-6."""
    x, mask, lbs = batch["x"], batch["P"]["mask"], batch["lbs"]
    viol_lb = np.max(np.where(mask[..., None], lbs[:, None, None] - x, 0.0))
    viol_cap = np.max(np.where(mask, x.sum(-1) - 1.0, 0.0))
    viol_tot = np.max(1.0 - x.sum((-1, -2)))
    pad = np.max(np.abs(np.where(mask[..., None], 0.0, x)))
    worst = max(viol_lb, viol_cap, viol_tot, pad)
    print(f"\nmax violation: lb {viol_lb:.2g} cap {viol_cap:.2g} total {viol_tot:.2g} pad {pad:.2g}")
    assert worst <= 1e-6


def _clarabel_projection(y, lb):
    import clarabel
    from scipy import sparse

    m, K = y.shape
    N = m * K
    A = np.vstack([-np.eye(N), np.kron(np.eye(m), np.ones((1, K))), -np.ones((1, N))])
    b = np.concatenate([-lb * np.ones(N), np.ones(m), -np.ones(1)])
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = 1e-12
    sol = clarabel.DefaultSolver(sparse.csc_matrix(np.eye(N)), -y.reshape(-1),
                                 sparse.csc_matrix(A), b, [clarabel.NonnegativeConeT(N + m + 1)],
                                 s).solve()
    return np.asarray(sol.x).reshape(m, K)


def test_projection_exact():
    """Exact projection: 300 random points (mixed scales, masks) within 2e-6 of Clarabel's."""
    rng = np.random.default_rng(7)
    n, m, K = 300, 5, 4
    scale = rng.choice([0.05, 0.3, 1.0, 3.0], size=(n, 1, 1))
    y = rng.normal(size=(n, m, K)) * scale + rng.choice([-0.5, 0.0, 0.3], size=(n, 1, 1))
    mreal = rng.integers(1, m + 1, size=n)
    mask = np.arange(m)[None] < mreal[:, None]
    lbs = rng.choice([0.0, 0.01], size=n)
    xp = np.asarray(jax.jit(jax.vmap(Q.project))(_f32(y), jnp.asarray(mask), _f32(lbs)))
    err = 0.0
    for i in range(n):
        ref = _clarabel_projection(y[i][mask[i]], lbs[i])
        err = max(err, np.max(np.abs(xp[i][mask[i]] - ref)))
        assert np.all(xp[i][~mask[i]] == 0.0)
    print(f"\nmax |P(y) - P_ref(y)| = {err:.2g}")
    assert err <= 2e-6


def test_gradients_match_finite_differences(batch):
    """d e / d(points, normals) within 5 % (relative norm) of central FD of the reference."""
    P, e_ref = batch["P"], batch["e_ref"]
    mus, lbs = batch["mus"], batch["lbs"]
    cand = [i for i in range(N_PROBLEMS) if 0.02 < e_ref[i] < 0.5 and mus[i] == 0.6][:40]

    def e_of(p, n, mk, c, mu, lb):
        return Q.metric(p, n, mk, c, mu, 0.0, lb, CFG.filter_iterations,
                        warmup_iterations=CFG.filter_warmup_iterations)[0]

    grad = jax.jit(jax.vmap(jax.grad(e_of, argnums=(0, 1))))
    idx = np.array(cand)
    gp, gn = grad(_f32(P["points"][idx]), _f32(P["normals"][idx]), jnp.asarray(P["mask"][idx]),
                  _f32(P["center"][idx]), _f32(mus[idx]), _f32(lbs[idx]))
    gp, gn = np.asarray(gp), np.asarray(gn)

    def fd(i, which, h):
        mk = P["mask"][i]
        base = [P["points"][i][mk].copy(), P["normals"][i][mk].copy()]
        g = np.zeros_like(base[which])
        for j in np.ndindex(*g.shape):
            plus = [b.copy() for b in base]
            minus = [b.copy() for b in base]
            plus[which][j] += h
            minus[which][j] -= h
            ep = Q.reference_metric(plus[0], plus[1], P["center"][i], mus[i], 0.0, lbs[i])[0]
            em = Q.reference_metric(minus[0], minus[1], P["center"][i], mus[i], 0.0, lbs[i])[0]
            g[j] = (ep - em) / (2 * h)
        return g

    checked, rel_errs = 0, []
    for k, i in enumerate(cand):
        mk = P["mask"][i]
        for which, ours in ((0, gp[k][mk]), (1, gn[k][mk])):
            g1, g2 = fd(i, which, 1e-6), fd(i, which, 2e-6)
            if np.linalg.norm(g1 - g2) > 1e-3 * np.linalg.norm(g1):
                continue  # active set changes within the FD stencil
            rel_errs.append(np.linalg.norm(ours - g1) / np.linalg.norm(g1))
        checked += 1
        if len(rel_errs) >= 30:
            break
    rel_errs = np.array(rel_errs)
    print(f"\n{len(rel_errs)} gradients, max relative error {rel_errs.max():.3g}, "
          f"median {np.median(rel_errs):.3g}")
    assert len(rel_errs) >= 20
    assert np.all(rel_errs <= 0.05)


def _sphere_grasp(dirs, R=0.1, center=(0.02, -0.01, 0.3)):
    dirs = np.asarray(dirs, np.float64)
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    c = np.asarray(center)
    return c + R * dirs, -dirs, c


@pytest.mark.parametrize("mu,lb", [(0.6, 0.0), (0.1, 0.01)])
def test_clear_force_closure_and_single_contact(mu, lb):
    """Tetrahedral 4-contact and 120-degree 3-contact grasps: e < 1e-5; one contact: e > 0.5."""
    tet = [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
    ang = 2 * np.pi * np.arange(3) / 3
    tri = np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], -1)
    out = {}
    for name, dirs in (("tetra", tet), ("tri", tri), ("single", [[0.3, 0.2, 1.0]])):
        p, n, c = _sphere_grasp(dirs)
        m = len(p)
        pp = np.zeros((M_MAX, 3))
        nn = np.tile([0.0, 0.0, 1.0], (M_MAX, 1))
        pp[:m], nn[:m] = p, n
        mask = np.arange(M_MAX) < m
        e, x = jax.jit(lambda a, b, mk, cc: Q.metric(
            a, b, mk, cc, mu, 0.0, lb, CFG.filter_iterations,
            warmup_iterations=CFG.filter_warmup_iterations))(_f32(pp), _f32(nn),
                                                              jnp.asarray(mask), _f32(c))
        e_ref = Q.reference_metric(p, n, c, mu, 0.0, lb)[0]
        out[name] = (float(e), e_ref)
    print("\n", {k: (f"{a:.2g}", f"{b:.2g}") for k, (a, b) in out.items()})
    assert out["tetra"][0] < 1e-5 and out["tetra"][1] < 1e-6
    assert out["tri"][0] < 1e-5 and out["tri"][1] < 1e-6
    # one contact: total normal force >= 1 cannot be cancelled: e >= 1/sqrt(1+mu^2)-ish.
    assert out["single"][0] > 0.5 and abs(out["single"][0] - out["single"][1]) < 1e-4


def test_warm_start():
    """ADMM-like step (1 mm, 0.02 normal noise), loop settings: warm start with 50 iterations
    reaches median |e-e_ref| <= 1e-6 while a cold start with 50 needs 1,500 (filter budget)."""
    rng = np.random.default_rng(5)
    n = 300
    P = Q.sample_problems(rng, n, M_MAX)
    mu, lb = CFG.loop_mu, CFG.loop_lb
    mus, lbs = np.full(n, mu), np.full(n, lb)
    zeros_w = jnp.zeros((n, 6), jnp.float32)
    x_dummy = jnp.zeros((n, M_MAX, 4), jnp.float32)
    cold_full = _batched_solver(CFG.filter_iterations, CFG.filter_warmup_iterations)
    s0 = cold_full(_f32(P["points"]), _f32(P["normals"]), jnp.asarray(P["mask"]),
                   _f32(P["center"]), _f32(mus), _f32(lbs), x_dummy, zeros_w)
    p2 = P["points"] + rng.normal(size=P["points"].shape) * 1e-3
    n2 = P["normals"] + rng.normal(size=P["normals"].shape) * 0.02
    P2 = dict(P, points=p2, normals=n2)
    e_ref = np.array([_reference(P2, i, mu, lb)[0] for i in range(n)])
    it = CFG.loop_iterations
    args = (_f32(p2), _f32(n2), jnp.asarray(P["mask"]), _f32(P["center"]), _f32(mus), _f32(lbs))
    warm = _batched_solver(it, 0, with_x0=True)(*args, s0.x, zeros_w)
    cold = _batched_solver(it, 0)(*args, x_dummy, zeros_w)
    err_w = np.abs(np.asarray(warm.e) - e_ref)
    err_c = np.abs(np.asarray(cold.e) - e_ref)
    print(f"\n{it} iterations: warm median {np.median(err_w):.2g} p90 "
          f"{np.percentile(err_w, 90):.2g}; cold median {np.median(err_c):.2g} p90 "
          f"{np.percentile(err_c, 90):.2g}")
    assert np.median(err_w) <= 1e-6
    assert np.median(err_c) >= 100 * np.median(err_w)


@pytest.mark.parametrize("num_edges,mu_t", [(8, 0.0), (4, 0.02)])
def test_variants_and_external_wrench(num_edges, mu_t):
    """8-edge pyramid / torsional edges and a nonzero w_ext on 200 problems: median error
    <= 1e-4, p95 <= 5e-4 (4 edges + torsion) / 1e-3 (8 edges: 40 variables, same budget)."""
    rng = np.random.default_rng(11)
    n = 200
    P = Q.sample_problems(rng, n, M_MAX)
    mus, lbs = _settings(n)
    w = rng.normal(size=(n, 6)) * np.array([0.3, 0.3, 0.3, 0.02, 0.02, 0.02])
    w[: n // 2] = 0.0
    K = Q.num_generators(num_edges, mu_t > 0)
    solve = _batched_solver(CFG.filter_iterations, CFG.filter_warmup_iterations, num_edges, mu_t)
    sol = solve(_f32(P["points"]), _f32(P["normals"]), jnp.asarray(P["mask"]), _f32(P["center"]),
                _f32(mus), _f32(lbs), jnp.zeros((n, M_MAX, K), jnp.float32), _f32(w))
    assert sol.x.shape == (n, M_MAX, K)
    e_ref = np.array([_reference(P, i, mus[i], lbs[i], mu_t, num_edges, w[i])[0]
                      for i in range(n)])
    err = np.abs(np.asarray(sol.e) - e_ref)
    print(f"\nedges {num_edges} mu_t {mu_t}: median {np.median(err):.2g} "
          f"p95 {np.percentile(err, 95):.2g}")
    assert np.median(err) <= 1e-4
    assert np.percentile(err, 95) <= (1e-3 if num_edges == 8 else 5e-4)


def test_tangent_basis_convention():
    """d, c orthonormal and d x c = n (right-handed) for random and axis-aligned normals."""
    rng = np.random.default_rng(0)
    n = rng.normal(size=(500, 3))
    n = np.concatenate([n, np.eye(3), -np.eye(3)])
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    d, c = (np.asarray(v) for v in Q.tangent_basis(_f32(n)))
    assert np.allclose(np.cross(d, c), n, atol=1e-5)
    assert np.allclose(np.sum(d * n, -1), 0, atol=1e-5)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1, atol=1e-5)
    G = np.asarray(Q.grasp_matrix(_f32(n[:2]), _f32(n[:2]), jnp.zeros(3), 0.5, 0.0, 4))
    # every generator carries unit normal force
    assert np.allclose(np.einsum("mkj,mj->mk", G[:, :, :3], n[:2]), 1.0, atol=1e-5)


def test_loop_and_filter_metric_api():
    """loop_metric returns (e^2, x) with a finite gradient; filter_metric returns a decision."""
    p, n, c = _sphere_grasp([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    pp = np.zeros((M_MAX, 3))
    nn = np.tile([0.0, 0.0, 1.0], (M_MAX, 1))
    pp[:4], nn[:4] = p + 0.01, n
    mask = np.arange(M_MAX) < 4
    args = (_f32(pp), _f32(nn), jnp.asarray(mask), _f32(c))
    g = jax.jit(jax.grad(lambda a, b, mk, cc: Q.loop_metric(a, b, mk, cc, CFG)[0],
                         argnums=(0, 1)))(*args)
    assert all(np.all(np.isfinite(np.asarray(v))) for v in g)
    assert np.all(np.asarray(g[0])[~mask] == 0)
    e, x, ok = jax.jit(lambda *a: Q.filter_metric(*a, CFG))(*args)
    assert x.shape == (M_MAX, 4) and ok.dtype == jnp.bool_
