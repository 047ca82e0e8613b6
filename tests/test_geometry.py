"""Closest point on object meshes (vs trimesh / brute force), gradients, primitives, rotations."""

from __future__ import annotations

import numpy as np
import pytest
import jax
import jax.numpy as jnp
import trimesh

from mjx_graspadmm import geometry as G
from mjx_graspadmm import rotations
from mjx_graspadmm.config import ObjectConfig
from mjx_graspadmm.assets.objects import load_object
from mjx_graspadmm.assets.procedural import builtin_objects

SIZE = 0.1
NQ = 10_000
REAL = ["ycb/025_mug", "ycb/011_banana", "contactdb/teapot", "contactdb/scissors",
        "dexgraspnet/sem_ToyFigure_a3087c9105fe0878d18a6b3b9816ca14"]

_closest = jax.jit(G.closest_point)


@pytest.fixture(scope="session")
def obj_cfg(tmp_path_factory):
    # one cache directory for the whole session (shared with test_objects.py)
    return ObjectConfig(cache_dir=str(tmp_path_factory.getbasetemp() / "objcache"))


@pytest.fixture(scope="session")
def builtins(obj_cfg):
    return builtin_objects(obj_cfg)


def _tensor_mesh(asset, size):
    mt = asset.tensors
    n = int(mt.face_mask.sum())
    tri = mt.triangles[:n].astype(np.float64) * size
    return trimesh.Trimesh(tri.reshape(-1, 3), np.arange(3 * n).reshape(-1, 3), process=False)


def _queries(mesh, n, max_d, seed=0):
    rng = np.random.default_rng(seed)
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    d = rng.normal(size=pts.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return pts + d * rng.uniform(0, max_d, (n, 1))


def check_against_trimesh(asset, size=SIZE, n=NQ, seed=0, signed_normals=True):
    """Returns max distance error (m), max face-normal angle (deg), exact fraction."""
    mesh = _tensor_mesh(asset, size)
    pts = _queries(mesh, n, 0.03, seed)
    hit = _closest(asset.mesh_tensors(size), jnp.asarray(pts, jnp.float32))
    q_tm, d_tm, tid = trimesh.proximity.closest_point(mesh, pts)
    d_ours = np.asarray(hit.distance, np.float64)
    # Arbitrate disagreements with an exhaustive float64 search (trimesh's candidate search
    # can miss the closest triangle by a little on some inputs).
    bad = np.nonzero(np.abs(d_ours - d_tm) > 1e-6)[0]
    ref = d_tm.copy()
    tris = np.asarray(mesh.triangles)
    for i in bad:
        qq = trimesh.triangles.closest_point(tris, np.repeat(pts[i:i + 1], len(tris), 0))
        dd = np.linalg.norm(qq - pts[i], axis=1)
        ref[i] = dd.min()
        q_tm[i] = qq[dd.argmin()]
        tid[i] = int(dd.argmin())
    err = np.abs(d_ours - ref)
    # Normal check: where our closest point is clearly inside a face and coincides with the
    # reference point (elsewhere equal distances are ties between distinct points), our face
    # normal equals the reference triangle's (trimesh's face normal, flipped inward).
    same = np.linalg.norm(np.asarray(hit.point) - q_tm, axis=1) < 1e-6
    face_int = (np.asarray(hit.region) == G.FACE) & (np.asarray(hit.bary).min(1) > 1e-3) & same
    cosang = np.sum(np.asarray(hit.face_normal) * -mesh.face_normals[tid], axis=1)
    if not signed_normals:  # scanned meshes hold duplicate faces of opposite winding
        cosang = np.abs(cosang)
    ang = np.degrees(np.arccos(np.clip(cosang[face_int], -1, 1)))
    assert face_int.sum() > n // 4
    return err.max(), (ang.max() if ang.size else 0.0), float(np.asarray(hit.exact).mean()), \
        len(bad)


def test_builtin_against_trimesh(builtins):
    for a in builtins:
        err, ang, exact, nbad = check_against_trimesh(a)
        print(f"{a.name}: max distance error {err:.2e} m, face-normal angle {ang:.3f} deg, "
              f"exact-flag {exact:.4f}, trimesh disagreements {nbad}")
        assert err <= 1e-5, a.name
        assert ang <= 1.0, a.name


@pytest.mark.parametrize("rel", REAL)
def test_real_against_trimesh(shared_data, obj_cfg, rel):
    a = load_object(shared_data / "objects" / rel, obj_cfg)
    err, ang, exact, nbad = check_against_trimesh(a, signed_normals=False)
    print(f"{rel}: max distance error {err:.2e} m, face-normal angle {ang:.3f} deg, "
          f"exact-flag {exact:.4f}, certified margin {a.info['tensor_certified_margin']:.3f}")
    assert err <= 1e-5
    assert ang <= 1.0


def test_inside_flag_and_normal_direction(builtins):
    sphere = next(a for a in builtins if a.name == "builtin_sphere")
    r = np.linalg.norm(sphere.vertices, axis=1).max() * SIZE
    rng = np.random.default_rng(1)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rad = rng.uniform(0.5, 1.4, (2000, 1)) * r
    hit = _closest(sphere.mesh_tensors(SIZE), jnp.asarray(d * rad, jnp.float32))
    inside = np.asarray(hit.inside)
    assert np.all(inside[rad[:, 0] < 0.97 * r]) and not np.any(inside[rad[:, 0] > 1.03 * r])
    # inward normals: close to -radial on a sphere
    assert np.min(np.sum(np.asarray(hit.normal) * -d, 1)) > 0.99


def test_flat_shaded_box_normals(builtins):
    """On a box, interpolated normals equal face normals (sharp edges are not smoothed)."""
    box = next(a for a in builtins if a.name == "builtin_box")
    pts = _queries(_tensor_mesh(box, SIZE), 3000, 0.01, seed=3)
    hit = _closest(box.mesh_tensors(SIZE), jnp.asarray(pts, jnp.float32))
    cos = np.sum(np.asarray(hit.normal) * np.asarray(hit.face_normal), 1)
    assert np.degrees(np.arccos(np.clip(cos.min(), -1, 1))) < 1.0


def test_gradients_match_finite_differences(builtins):
    obj = next(a for a in builtins if a.name == "builtin_torus")
    mt = obj.mesh_tensors(SIZE)
    pts = _queries(_tensor_mesh(obj, SIZE), 64, 0.01, seed=5)
    hit = _closest(mt, jnp.asarray(pts, jnp.float32))
    bary = np.asarray(hit.bary)
    keep = (np.asarray(hit.region) == G.FACE) & (bary.min(1) > 0.05) & \
        (np.asarray(hit.distance) > 1e-3)
    pts = pts[keep][:16]

    def f(p):
        h = G.closest_point(mt, p)
        return jnp.concatenate([h.normal, h.point, h.distance[None]])

    jac = jax.jit(jax.jacfwd(f))
    fj = jax.jit(f)
    eps = 2e-4
    worst = 0.0
    faces = jax.jit(lambda p: G.closest_point(mt, p).face)
    used = 0
    for p in pts:
        stencil = p + eps * np.concatenate([np.eye(3), -np.eye(3)])
        if len(set(np.asarray(faces(jnp.asarray(stencil, jnp.float32))).tolist())) > 1:
            continue  # the stencil crosses to another triangle: not "away from edges"
        used += 1
        J = np.asarray(jac(jnp.asarray(p, jnp.float32)))
        assert np.all(np.isfinite(J))
        fd = np.stack([(np.asarray(fj(jnp.asarray(p + eps * e, jnp.float32)), np.float64)
                        - np.asarray(fj(jnp.asarray(p - eps * e, jnp.float32)), np.float64))
                       / (2 * eps) for e in np.eye(3)], 1)
        worst = max(worst, np.abs(J - fd).max() / max(np.abs(fd).max(), 1e-12))
    print(f"max relative Jacobian error vs central differences: {worst:.2e} ({used} points)")
    assert used >= 10
    assert worst <= 1e-3


def test_gradient_finite_on_surface(builtins):
    obj = builtins[0]
    mt = obj.mesh_tensors(SIZE)
    p = jnp.asarray(obj.tensors.triangles[0, 0] * SIZE)  # exactly on a vertex
    g = jax.grad(lambda x: G.closest_point(mt, x).distance + G.closest_point(mt, x).normal.sum())(p)
    assert np.all(np.isfinite(np.asarray(g)))


def test_no_recompile_when_swapping_objects(builtins):
    traces = []

    @jax.jit
    def f(mt, p):
        traces.append(1)
        return G.closest_point(mt, p).distance

    p = jnp.zeros((16, 3)) + 0.01
    counts = {int(a.tensors.face_mask.sum()) for a in builtins}
    assert len(counts) > 1  # objects of different triangle counts
    for a in builtins:
        for s in (0.05, 0.2):
            f(a.mesh_tensors(s), p).block_until_ready()
    assert len(traces) == 1


# ---------------------------------------------------------------------------------------------
# primitives and rotations
# ---------------------------------------------------------------------------------------------


def _random_pose(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return rng.normal(size=3) * 0.1, np.asarray(rotations.quat_to_mat(jnp.asarray(q)))


def _sdf_box(x, h):
    q = np.abs(x) - h
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def _sdf(kind, x, size):
    r, hl = size[0], size[1]
    if kind == "sphere":
        return np.linalg.norm(x, axis=-1) - r
    if kind == "capsule":
        s = np.clip(x[:, 2], -hl, hl)
        return np.linalg.norm(x - np.stack([0 * s, 0 * s, s], -1), axis=-1) - r
    if kind == "cylinder":
        d = np.stack([np.linalg.norm(x[:, :2], axis=1) - r, np.abs(x[:, 2]) - hl], -1)
        return np.minimum(d.max(1), 0) + np.linalg.norm(np.maximum(d, 0), axis=1)
    return _sdf_box(x, size)


@pytest.mark.parametrize("kind", ["sphere", "capsule", "cylinder", "box"])
def test_primitive_closest_point(kind):
    rng = np.random.default_rng(0)
    pos, rot = _random_pose(rng)
    size = np.array([0.01, 0.02, 0.015])
    pts = pos + rng.normal(size=(4000, 3)) * 0.02
    q, n = jax.jit(G.closest_point_primitive, static_argnums=0)(kind, pts, pos, rot, size)
    q, n = np.asarray(q), np.asarray(n)
    x_loc = (pts - pos) @ rot
    q_loc = (q - pos) @ rot
    sdf = _sdf(kind, x_loc, size)
    # q lies on the surface, at the right distance, normal unit and outward
    assert np.abs(_sdf(kind, q_loc, size)).max() < 1e-6
    assert np.abs(np.linalg.norm(pts - q, axis=1) - np.abs(sdf)).max() < 1e-6
    assert np.abs(np.linalg.norm(n, axis=1) - 1).max() < 1e-5
    eps_out = _sdf(kind, (q + 1e-4 * n - pos) @ rot, size)
    assert eps_out.min() > 0
    assert (sdf < 0).any() and (sdf > 0).any()


def test_quaternion_roundtrip():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(100, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    m = rotations.quat_to_mat(jnp.asarray(q))
    assert np.abs(np.asarray(rotations.mat_to_quat(m)) - q).max() < 1e-5
    import mujoco

    for qi in q[:10]:
        ref = np.zeros(9)
        mujoco.mju_quat2Mat(ref, qi)
        assert np.abs(np.asarray(rotations.quat_to_mat(jnp.asarray(qi))).ravel() - ref).max() < 1e-6
    v = rng.normal(size=(100, 3))
    assert np.allclose(np.asarray(rotations.quat_rotate(jnp.asarray(q), jnp.asarray(v))),
                       np.einsum("nij,nj->ni", np.asarray(m), v), atol=1e-5)


def test_numpy_rotations_match_jax_and_mujoco():
    import mujoco

    rng = np.random.default_rng(1)
    q = rng.normal(size=(20, 4))
    v = rng.normal(size=3)
    for a, b in zip(q[:10], q[10:]):
        m = np.asarray(rotations.quat_to_mat(jnp.asarray(a, jnp.float32)))
        assert np.abs(rotations.quat_to_mat_np(a) - m).max() < 1e-6
        assert np.allclose(rotations.quat_rotate_np(a, v), rotations.quat_to_mat_np(a) @ v)
        ab = rotations.quat_mul_np(a, b)
        ref = np.zeros(4)
        mujoco.mju_mulQuat(ref, a, b)
        assert np.allclose(ab, ref)
        inv = rotations.quat_mul_np(rotations.quat_conj_np(a), a) / np.dot(a, a)
        assert np.allclose(inv, [1, 0, 0, 0])
        a1, b1 = a / np.linalg.norm(a), b / np.linalg.norm(b)
        assert np.allclose(rotations.slerp_np(a, b, 0.0), a1)
        assert np.allclose(np.abs(np.dot(rotations.slerp_np(a, b, 1.0), b1)), 1.0)
        half = rotations.quat_mul_np(rotations.quat_conj_np(a1), rotations.slerp_np(a, b, 0.5))
        full = rotations.quat_mul_np(rotations.quat_conj_np(a1), b1)
        assert rotations.quat_angle_deg_np(half) == pytest.approx(
            rotations.quat_angle_deg_np(full) / 2, abs=1e-6)
        aa = rotations.axis_angle_np(a)
        assert np.linalg.norm(aa) == pytest.approx(np.radians(rotations.quat_angle_deg_np(a)))
