"""Quaternions and rotations, MuJoCo's convention (w, x, y, z; Hamilton product).

Two families, never mixed:

- JAX (float32, pure, jit/vmap friendly, normalise their input where noted):
  :func:`quat_to_mat`, :func:`mat_to_quat`, :func:`quat_mul`, :func:`quat_rotate`,
  :func:`rotation_between`, :func:`axis_angle_matrix`.
- numpy (float64, CPU side: validation, peer files, export, metrics), suffix ``_np``:
  :func:`quat_angle_deg_np`, :func:`slerp_np`, :func:`quat_conj_np`, :func:`quat_mul_np`,
  :func:`quat_rotate_np`, :func:`quat_to_mat_np`, :func:`axis_angle_np`.

:func:`quat_rotate_np` goes through ``mujoco.mju_quat2Mat`` while :func:`quat_to_mat_np` uses
the explicit ``1 - 2 (y^2 + z^2)`` form: the two round differently in the last bits, and each
keeps its callers' (grasp files; export) results unchanged.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mjx_graspadmm.geometry import safe_normalize

# ---------------------------------------------------------------------------------------------
# JAX
# ---------------------------------------------------------------------------------------------


def quat_to_mat(q):
    """Unit quaternion(s) (..., 4) wxyz → rotation matrices (..., 3, 3). Normalises q."""
    q = safe_normalize(q, fallback=jnp.zeros_like(q).at[..., 0].set(1.0))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def mat_to_quat(m):
    """Rotation matrices (..., 3, 3) → unit quaternions (..., 4) wxyz with w >= 0."""
    m = jnp.asarray(m)
    t = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = jnp.stack([
        jnp.stack([1 + t, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                   m[..., 1, 0] - m[..., 0, 1]], -1),
        jnp.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                   m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
        jnp.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                   1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]], -1),
        jnp.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                   m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1),
    ], -2)                                                  # (..., 4 candidates, 4)
    diag = jnp.stack([t, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    idx = jnp.argmax(diag, axis=-1)
    q = jnp.take_along_axis(cands, idx[..., None, None], axis=-2)[..., 0, :]
    q = safe_normalize(q, fallback=jnp.zeros_like(q).at[..., 0].set(1.0))
    return jnp.where(q[..., :1] < 0, -q, q)


def quat_mul(a, b):
    """Hamilton product a ⊗ b of wxyz quaternions (..., 4)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return jnp.stack([aw * bw - ax * bx - ay * by - az * bz,
                      aw * bx + ax * bw + ay * bz - az * by,
                      aw * by - ax * bz + ay * bw + az * bx,
                      aw * bz + ax * by - ay * bx + az * bw], -1)


def quat_rotate(q, v):
    """Rotate vectors v (..., 3) by wxyz quaternions q (..., 4)."""
    return jnp.einsum("...ij,...j->...i", quat_to_mat(q), v)


def rotation_between(a, b):
    """Rotation matrix taking unit vector a to unit vector b (robust near ±a)."""
    v = jnp.cross(a, b)
    c = jnp.dot(a, b)
    # For a ≈ -b rotate by pi about any axis orthogonal to a.
    helper = jnp.where(jnp.abs(a[0]) < 0.9, jnp.array([1.0, 0, 0]), jnp.array([0, 1.0, 0]))
    axis_pi = safe_normalize(jnp.cross(a, helper))
    K = jnp.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    R = jnp.eye(3) + K + K @ K / (1 + jnp.maximum(c, -1 + 1e-6))
    R_pi = 2 * jnp.outer(axis_pi, axis_pi) - jnp.eye(3)
    return jnp.where(c < -0.9999, R_pi, R)


def axis_angle_matrix(w):
    """Rotation matrix of an axis-angle vector (differentiable at 0)."""
    theta2 = jnp.sum(w * w)
    theta = jnp.sqrt(theta2 + 1e-20)
    K = jnp.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    small = theta2 < 1e-8
    s = jnp.where(small, 1 - theta2 / 6, jnp.sin(theta) / theta)
    c = jnp.where(small, 0.5 - theta2 / 24, (1 - jnp.cos(theta)) / (theta2 + 1e-20))
    return jnp.eye(3) + s * K + c * K @ K


# ---------------------------------------------------------------------------------------------
# numpy
# ---------------------------------------------------------------------------------------------


def quat_angle_deg_np(q: np.ndarray) -> float:
    """Rotation angle (degrees, in [0, 180]) of a wxyz quaternion (any norm)."""
    w = min(1.0, abs(float(q[0])) / max(np.linalg.norm(q), 1e-12))
    return float(np.degrees(2.0 * np.arccos(w)))


def slerp_np(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation q0 -> q1 at t in [0, 1] (shorter arc; linear when nearly equal)."""
    q0 = q0 / np.linalg.norm(q0)
    q1 = q1 / np.linalg.norm(q1)
    dot = float(np.dot(q0, q1))
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    th = np.arccos(dot)
    return (np.sin((1 - t) * th) * q0 + np.sin(t * th) * q1) / np.sin(th)


def quat_conj_np(q):
    """Conjugate (the inverse of a unit quaternion) of one wxyz quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_mul_np(a, b):
    """Hamilton product a ⊗ b of two wxyz quaternions (4,)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_rotate_np(q, v):
    """Rotate v (3,) by the wxyz quaternion q (normalised here), through ``mju_quat2Mat``."""
    import mujoco

    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, np.float64) / np.linalg.norm(q))
    return m.reshape(3, 3) @ v


def quat_to_mat_np(q):
    """One wxyz quaternion (normalised here) → (3, 3) rotation matrix."""
    w, x, y, z = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def axis_angle_np(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz -> (..., 3) rotation vectors (angle in [0, pi])."""
    q = np.asarray(quat_wxyz, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s > 1e-12, ang / np.maximum(s, 1e-12), 2.0)
    return q[..., 1:] * scale
