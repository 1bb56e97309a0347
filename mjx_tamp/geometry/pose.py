"""SE(3) poses as immutable JAX pytrees.

A :class:`Pose` holds a translation ``pos`` (..., 3) and a unit quaternion ``quat`` (..., 4) in
MuJoCo's (w, x, y, z) order. Leading dimensions are batch dimensions, so one value can hold a
single pose or thousands, and every method works under ``jit`` and ``vmap``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

Array = jax.Array


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product of quaternions (..., 4) in (w, x, y, z) order."""
    aw, ax, ay, az = jnp.moveaxis(a, -1, 0)
    bw, bx, by, bz = jnp.moveaxis(b, -1, 0)
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: Array) -> Array:
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def quat_rotate(q: Array, v: Array) -> Array:
    """Rotates vectors v (..., 3) by unit quaternions q (..., 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * jnp.cross(u, v)
    return v + w * t + jnp.cross(u, t)


def quat_to_matrix(q: Array) -> Array:
    """Unit quaternions (..., 4) -> rotation matrices (..., 3, 3)."""
    w, x, y, z = jnp.moveaxis(q, -1, 0)
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(m: Array) -> Array:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) with w >= 0.

    Branch-free (Shepperd's method evaluated for all four pivots, the best one selected), so it is
    safe under ``jit`` and ``vmap``.
    """
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    cands = jnp.stack(
        [
            jnp.stack([1 + m00 + m11 + m22, m[..., 2, 1] - m[..., 1, 2],
                       m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            jnp.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m00 - m11 - m22,
                       m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            jnp.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                       1 - m00 + m11 - m22, m[..., 1, 2] + m[..., 2, 1]], -1),
            jnp.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                       m[..., 1, 2] + m[..., 2, 1], 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )
    diag = jnp.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22,
                      1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = jnp.argmax(diag, axis=-1)
    q = jnp.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    return jnp.where(q[..., :1] < 0, -q, q)


def axis_angle_to_quat(axis: Array, angle: Array) -> Array:
    """Unit axes (..., 3) and angles (...) in radians -> quaternions (..., 4)."""
    half = 0.5 * jnp.asarray(angle)[..., None]
    return jnp.concatenate([jnp.cos(half), jnp.sin(half) * axis], axis=-1)


def yaw_to_quat(yaw: Array) -> Array:
    """Rotations about +z by ``yaw`` (...) radians -> quaternions (..., 4)."""
    yaw = jnp.asarray(yaw, dtype=jnp.float32)
    return axis_angle_to_quat(jnp.broadcast_to(jnp.array([0.0, 0.0, 1.0]), yaw.shape + (3,)), yaw)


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
        return Pose(jnp.asarray(trans, dtype=jnp.float32), matrix_to_quat(jnp.asarray(rot)))

    @staticmethod
    def from_matrix(mat: Array) -> Pose:
        """From homogeneous matrices (..., 4, 4)."""
        mat = jnp.asarray(mat)
        return Pose.from_rotation_translation(mat[..., :3, :3], mat[..., :3, 3])

    @staticmethod
    def from_xyz_yaw(xyz: Array, yaw: Array = 0.0) -> Pose:
        xyz = jnp.asarray(xyz, dtype=jnp.float32)
        return Pose(xyz, yaw_to_quat(jnp.broadcast_to(yaw, xyz.shape[:-1])))

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(self.pos.shape[:-1])

    def rotation(self) -> Array:
        """Rotation matrices (..., 3, 3)."""
        return quat_to_matrix(self.quat)

    def to_matrix(self) -> Array:
        """Homogeneous matrices (..., 4, 4)."""
        top = jnp.concatenate([self.rotation(), self.pos[..., None]], axis=-1)
        bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0]), top.shape[:-2] + (1, 4))
        return jnp.concatenate([top, bottom], axis=-2)

    def __matmul__(self, other: Pose) -> Pose:
        quat = quat_mul(self.quat, other.quat)
        quat = quat / jnp.linalg.norm(quat, axis=-1, keepdims=True)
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
