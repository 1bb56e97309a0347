"""SE(3) poses as immutable JAX pytrees.

A :class:`Pose` holds a translation ``pos`` (..., 3) and a unit quaternion ``quat`` (..., 4) in
MuJoCo's (w, x, y, z) order. Leading dimensions are batch dimensions, so one value can hold a
single pose or thousands, and every method works under ``jit`` and ``vmap``.

Every function computes with NumPy when all its array inputs are NumPy arrays (or Python
numbers) and with ``jax.numpy`` otherwise: host-side pose math (the planner's candidate
targets, feature contexts) then runs without tracing and compiling a small XLA program for
every new batch shape, and the same code traces as usual under ``jit``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


def array_namespace(*xs):
    """``numpy`` when none of ``xs`` is a JAX array or tracer, else ``jax.numpy``."""
    return jnp if any(isinstance(x, jax.Array) for x in xs) else np


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product of quaternions (..., 4) in (w, x, y, z) order."""
    xp = array_namespace(a, b)
    aw, ax, ay, az = xp.moveaxis(a, -1, 0)
    bw, bx, by, bz = xp.moveaxis(b, -1, 0)
    return xp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: Array) -> Array:
    xp = array_namespace(q)
    return q * xp.asarray([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_rotate(q: Array, v: Array) -> Array:
    """Rotates vectors v (..., 3) by unit quaternions q (..., 4)."""
    xp = array_namespace(q, v)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * xp.cross(u, v)
    return v + w * t + xp.cross(u, t)


def quat_to_matrix(q: Array) -> Array:
    """Unit quaternions (..., 4) -> rotation matrices (..., 3, 3)."""
    xp = array_namespace(q)
    w, x, y, z = xp.moveaxis(q, -1, 0)
    return xp.stack(
        [
            xp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            xp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            xp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(m: Array) -> Array:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) with w >= 0.

    Branch-free (Shepperd's method evaluated for all four pivots, the best one selected), so it is
    safe under ``jit`` and ``vmap``.
    """
    xp = array_namespace(m)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    cands = xp.stack(
        [
            xp.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2],
                       m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            xp.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22,
                       m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            xp.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                       1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            xp.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                       m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    diag = xp.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                      1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = xp.argmax(diag, axis=-1)
    q = xp.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    q = q / xp.linalg.norm(q, axis=-1, keepdims=True)
    return xp.where(q[..., :1] < 0, -q, q)


def axis_angle_to_quat(axis: Array, angle: Array) -> Array:
    """Unit axes (..., 3) and angles (...) in radians -> quaternions (..., 4)."""
    xp = array_namespace(axis, angle)
    half = 0.5 * xp.asarray(angle)[..., None]
    return xp.concatenate([xp.cos(half), xp.sin(half) * axis], axis=-1)


def yaw_to_quat(yaw: Array) -> Array:
    """Rotations about +z by ``yaw`` (...) radians -> quaternions (..., 4)."""
    xp = array_namespace(yaw)
    yaw = xp.asarray(yaw, dtype=xp.float32)
    return axis_angle_to_quat(xp.broadcast_to(xp.asarray([0.0, 0.0, 1.0], xp.float32),
                                              yaw.shape + (3,)), yaw)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Pose:
    """A batch of rigid transforms: ``pos`` (..., 3), ``quat`` (..., 4) unit (w, x, y, z).

    ``a @ b`` composes (apply ``b`` first, then ``a``); ``a.inverse() @ a`` is the identity.
    """

    pos: Array
    quat: Array

    @staticmethod
    def identity(batch_shape: tuple[int, ...] = ()) -> Pose:
        return Pose(
            jnp.zeros(batch_shape + (3,)),
            jnp.broadcast_to(jnp.array([1.0, 0.0, 0.0, 0.0]), batch_shape + (4,)),
        )

    @staticmethod
    def from_rotation_translation(rot: Array, trans: Array) -> Pose:
        """From rotation matrices (..., 3, 3) and translations (..., 3)."""
        xp = array_namespace(rot, trans)
        return Pose(xp.asarray(trans, dtype=xp.float32), matrix_to_quat(xp.asarray(rot)))

    @staticmethod
    def from_matrix(mat: Array) -> Pose:
        """From homogeneous matrices (..., 4, 4)."""
        return Pose.from_rotation_translation(mat[..., :3, :3], mat[..., :3, 3])

    @staticmethod
    def from_xyz_yaw(xyz: Array, yaw: Array = 0.0) -> Pose:
        xp = array_namespace(xyz, yaw)
        xyz = xp.asarray(xyz, dtype=xp.float32)
        return Pose(xyz, yaw_to_quat(xp.broadcast_to(yaw, xyz.shape[:-1])))

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(self.pos.shape[:-1])

    def rotation(self) -> Array:
        """Rotation matrices (..., 3, 3)."""
        return quat_to_matrix(self.quat)

    def to_matrix(self) -> Array:
        """Homogeneous matrices (..., 4, 4)."""
        xp = array_namespace(self.pos, self.quat)
        top = xp.concatenate([self.rotation(), self.pos[..., None]], axis=-1)
        bottom = xp.broadcast_to(xp.asarray([0.0, 0.0, 0.0, 1.0], top.dtype),
                                 top.shape[:-2] + (1, 4))
        return xp.concatenate([top, bottom], axis=-2)

    def __matmul__(self, other: Pose) -> Pose:
        quat = quat_mul(self.quat, other.quat)
        quat = quat / array_namespace(quat).linalg.norm(quat, axis=-1, keepdims=True)
        return Pose(self.pos + quat_rotate(self.quat, other.pos), quat)

    def inverse(self) -> Pose:
        qi = quat_conj(self.quat)
        return Pose(-quat_rotate(qi, self.pos), qi)

    def apply(self, points: Array) -> Array:
        """Transforms points (..., 3); the pose broadcasts against the points' leading axes."""
        return quat_rotate(self.quat, points) + self.pos

    def rotate(self, vectors: Array) -> Array:
        """Rotates direction vectors or normals (..., 3) without translating them."""
        return quat_rotate(self.quat, vectors)

    def __getitem__(self, idx) -> Pose:
        return Pose(self.pos[idx], self.quat[idx])

    def numpy(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.pos), np.asarray(self.quat)
