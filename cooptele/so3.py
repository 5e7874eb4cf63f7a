"""Rotation helpers on SO(3), written for one sample (vmap from outside).

Quaternions are MuJoCo's (w, x, y, z). Rotation matrices map body to world.
"""

from __future__ import annotations

import jax.numpy as jnp


def skew(v):
    """S(v) of the paper: skew(v) @ u == cross(v, u). (3,) -> (3, 3)."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = jnp.zeros_like(x)
    return jnp.stack(
        [jnp.stack([o, -z, y], -1), jnp.stack([z, o, -x], -1), jnp.stack([-y, x, o], -1)], -2
    )


def vee(m):
    """S^-1 of the paper: the vector of a skew-symmetric matrix. (3, 3) -> (3,)."""
    return jnp.stack([m[..., 2, 1], m[..., 0, 2], m[..., 1, 0]], -1)


def quat_to_mat(q):
    """(w, x, y, z) -> (3, 3); q need not be exactly unit."""
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def mat_to_quat(r):
    """(3, 3) -> (w, x, y, z), numerically safe branch-free (Shepperd via max trace term)."""
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    t = jnp.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = jnp.argmax(t, axis=-1)
    s = 0.5 / jnp.sqrt(jnp.maximum(jnp.take_along_axis(t, k[..., None], -1)[..., 0], 1e-30))
    q0 = jnp.stack([0.25 / s, (r[..., 2, 1] - r[..., 1, 2]) * s, (r[..., 0, 2] - r[..., 2, 0]) * s, (r[..., 1, 0] - r[..., 0, 1]) * s], -1)
    q1 = jnp.stack([(r[..., 2, 1] - r[..., 1, 2]) * s, 0.25 / s, (r[..., 0, 1] + r[..., 1, 0]) * s, (r[..., 0, 2] + r[..., 2, 0]) * s], -1)
    q2 = jnp.stack([(r[..., 0, 2] - r[..., 2, 0]) * s, (r[..., 0, 1] + r[..., 1, 0]) * s, 0.25 / s, (r[..., 1, 2] + r[..., 2, 1]) * s], -1)
    q3 = jnp.stack([(r[..., 1, 0] - r[..., 0, 1]) * s, (r[..., 0, 2] + r[..., 2, 0]) * s, (r[..., 1, 2] + r[..., 2, 1]) * s, 0.25 / s], -1)
    q = jnp.select([k[..., None] == 0, k[..., None] == 1, k[..., None] == 2], [q0, q1, q2], q3)
    q = q * jnp.where(q[..., :1] < 0, -1.0, 1.0)
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def rot_z(psi):
    c, s = jnp.cos(psi), jnp.sin(psi)
    o, i = jnp.zeros_like(psi), jnp.ones_like(psi)
    return jnp.stack([jnp.stack([c, -s, o], -1), jnp.stack([s, c, o], -1), jnp.stack([o, o, i], -1)], -2)


def rot_axis_angle(axis, angle):
    """Rodrigues: rotation by ``angle`` (rad) about unit ``axis``."""
    k = skew(axis)
    return jnp.eye(3) + jnp.sin(angle) * k + (1 - jnp.cos(angle)) * (k @ k)


def attitude_error(r, r_d):
    """e_R of (18): 0.5 vee(R_d^T R - R^T R_d), body frame, (3,)."""
    return 0.5 * vee(r_d.T @ r - r.T @ r_d)


def rotation_angle(r):
    """Angle (rad) of a rotation matrix, safe at 0 and pi."""
    c = jnp.clip((jnp.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    s = jnp.linalg.norm(vee(r - r.T)) / 2.0
    return jnp.arctan2(s, c)


def rpy(r):
    """Roll, pitch, yaw (rad) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll = jnp.arctan2(r[2, 1], r[2, 2])
    pitch = jnp.arcsin(jnp.clip(-r[2, 0], -1.0, 1.0))
    yaw = jnp.arctan2(r[1, 0], r[0, 0])
    return jnp.stack([roll, pitch, yaw])


def safe_norm(v, eps=1e-12, axis=-1):
    """Norm with a finite gradient at 0."""
    return jnp.sqrt(jnp.sum(v * v, axis=axis) + eps * eps)


def exp(phi):
    """Rotation matrix of the rotation vector ``phi`` (3,) rad (Rodrigues), smooth at 0."""
    th2 = jnp.sum(phi * phi)
    small = th2 < 1e-12
    th2s = jnp.where(small, 1.0, th2)
    th = jnp.sqrt(th2s)
    a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / th2s)
    k = skew(phi)
    return jnp.eye(3, dtype=phi.dtype) + a * k + b * (k @ k)


def log(r):
    """Rotation vector (3,) rad of R (angle below pi), smooth at the identity."""
    v = vee(r - r.T) / 2.0  # sin(theta) axis
    s2 = jnp.sum(v * v)
    small = s2 < 1e-12
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    c = (jnp.trace(r) - 1.0) / 2.0
    f = jnp.where(small, 1.0 + s2 / 6.0, jnp.arctan2(s, c) / s)
    return f * v
