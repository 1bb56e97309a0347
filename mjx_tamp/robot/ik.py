"""Batched damped-least-squares inverse kinematics for the arm's TCP, in JAX.

Forward kinematics follows :data:`panda.DH` (modified Denavit-Hartenberg) exactly as
:func:`panda.forward_kinematics_np` does, so the JAX path, the NumPy reference and MuJoCo's
``tcp`` site agree. :func:`solve_ik` runs several restarts per target (the caller's seed
configuration first, then uniform draws within the joint limits), a fixed number of damped
least-squares steps each, and keeps per target the reachable restart closest to the seed. With
:attr:`IKConfig.seed_first` (the default) the seed alone is tried first and only the targets it
does not reach get the restarts: on 1024 random reachable targets seeded at home this solved
774 targets/s against 226 with all 16 restarts for every target, both reaching 0.998-0.999 of
them (``python benchmarks/samplers.py --ik-only``).

Shapes barely depend on data: targets are padded to a multiple of :attr:`IKConfig.chunk` (with
``seed_first``, a small batch to the next power of two), so a few compiles per configuration
serve every batch size.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_tamp.arrays import f32
from mjx_tamp.batching import bucket_size, pad_rows
from mjx_tamp.errors import ConfigError, ParameterError
from mjx_tamp.geometry.pose import Pose, array_namespace, matrix_to_quat, quat_to_matrix
from mjx_tamp.persistent import persistent_jit
from mjx_tamp.robot import panda

Array = jax.Array

POS_TOL = 1e-3
"""A solution is reachable when its TCP position error is below this (m) ..."""
ROT_TOL = float(np.deg2rad(1.0))
"""... and its orientation error below this (rad)."""


@dataclasses.dataclass(frozen=True)
class IKConfig:
    """Solver settings (static: one compile per distinct value).

    ``restarts`` seeds per target (the first is the caller's seed); ``iterations`` damped
    least-squares steps per seed; ``damping`` lambda; ``max_step`` the largest joint change per
    step (rad); ``rot_weight`` metres per radian when mixing position and orientation errors;
    ``chunk`` targets per compiled call; ``limit_margin`` keeps random seeds off the limits (rad);
    ``seed_first``: solve from the seed alone first and restart only the targets it misses (a
    target the seed reaches keeps the seed's solution, not the closest of all restarts).
    """

    restarts: int = 16
    iterations: int = 35
    damping: float = 0.03
    max_step: float = 0.5
    rot_weight: float = 0.2
    chunk: int = 128
    limit_margin: float = 0.1
    pos_tol: float = POS_TOL
    rot_tol: float = ROT_TOL
    seed_first: bool = True

    def __post_init__(self):
        if self.restarts < 1 or self.iterations < 1 or self.chunk < 1:
            raise ConfigError(f"restarts, iterations and chunk must be >= 1, got "
                              f"{self.restarts}, {self.iterations}, {self.chunk}")
        if not (0 < self.damping < 1 and 0 < self.max_step <= 1 and self.rot_weight > 0):
            raise ConfigError("damping must be in (0, 1), max_step in (0, 1] rad and rot_weight "
                              f"> 0; got {self.damping}, {self.max_step}, {self.rot_weight}")
        if not (self.pos_tol > 0 and self.rot_tol > 0):
            raise ConfigError("pos_tol and rot_tol must be positive")


class IKResult(NamedTuple):
    """``q`` (B, 7) joint angles, ``ok`` (B,) reachable within tolerance, ``pos_err`` (B,) m,
    ``rot_err`` (B,) rad."""

    q: Array
    ok: Array
    pos_err: Array
    rot_err: Array


_DH = f32(panda.DH)
_DH_NP = np.asarray(panda.DH, np.float32)
_LO = f32(panda.JOINT_LIMITS[:, 0])
_HI = f32(panda.JOINT_LIMITS[:, 1])


def _dh_matrix(a: Array, d: Array, alpha: Array, theta: Array) -> Array:
    """Modified DH transform (..., 4, 4): RotX(alpha) TransX(a) RotZ(theta) TransZ(d)."""
    xp = array_namespace(theta)
    ca, sa, ct, st = xp.cos(alpha), xp.sin(alpha), xp.cos(theta), xp.sin(theta)
    z, o = xp.zeros_like(ct), xp.ones_like(ct)
    ca, sa = ca * o, sa * o
    rows = [
        [ct, -st, z, a * o],
        [st * ca, ct * ca, -sa, -sa * d],
        [st * sa, ct * sa, ca, ca * d],
        [z, z, z, o],
    ]
    return xp.stack([xp.stack(r, -1) for r in rows], -2)


def _tail(xp=jnp) -> Array:
    ch, sh = np.cos(panda.HAND_YAW), np.sin(panda.HAND_YAW)
    return xp.asarray([[ch, -sh, 0, 0], [sh, ch, 0, 0],
                       [0, 0, 1, panda.FLANGE_D + panda.TCP_OFFSET], [0, 0, 0, 1]], xp.float32)


def joint_frames(q: Array, base_pos: Array | None = None) -> tuple[Array, Array]:
    """Joint frames (..., 7, 4, 4) (joint i's axis is the z column) and the TCP pose (..., 4, 4),
    world frame, for joint angles ``q`` (..., 7). In NumPy for NumPy input (host-side poses
    compile nothing), in JAX otherwise."""
    xp = array_namespace(q, base_pos)
    q = xp.asarray(q, xp.float32)
    dh = _DH if xp is jnp else _DH_NP
    mat = xp.broadcast_to(xp.eye(4, dtype=xp.float32), q.shape[:-1] + (4, 4))
    if base_pos is not None:
        base = xp.broadcast_to(xp.asarray(base_pos, xp.float32), q.shape[:-1] + (3,))
        if xp is jnp:
            mat = mat.at[..., :3, 3].set(base)
        else:
            mat = mat.copy()
            mat[..., :3, 3] = base
    frames = []
    for i in range(panda.N_ARM):
        mat = mat @ _dh_matrix(dh[i, 0], dh[i, 1], dh[i, 2], q[..., i])
        frames.append(mat)
    return xp.stack(frames, -3), mat @ _tail(xp)


def fk(q: Array, base_pos: Array | None = None) -> Array:
    """TCP pose (..., 4, 4) in the world for joint angles ``q`` (..., 7)."""
    return joint_frames(q, base_pos)[1]


def fk_pose(q: Array, base_pos: Array | None = None) -> Pose:
    """TCP poses as a :class:`Pose` with batch shape ``q.shape[:-1]``."""
    return Pose.from_matrix(fk(q, base_pos))


def jacobian(q: Array, base_pos: Array | None = None) -> tuple[Array, Array]:
    """Geometric Jacobian (..., 6, 7) (rows: linear, angular velocity of the TCP) and the TCP
    pose (..., 4, 4)."""
    frames, tcp = joint_frames(q, base_pos)
    axes = frames[..., :3, 2]  # (..., 7, 3)
    origins = frames[..., :3, 3]
    lin = jnp.cross(axes, tcp[..., None, :3, 3] - origins)
    return jnp.concatenate([jnp.swapaxes(lin, -1, -2), jnp.swapaxes(axes, -1, -2)], -2), tcp


def rotation_error(rot: Array, target: Array) -> Array:
    """The rotation vector (..., 3) that takes ``rot`` to ``target`` (both (..., 3, 3)), world
    frame: ``exp(hat(e)) @ rot = target``."""
    qe = matrix_to_quat(target @ jnp.swapaxes(rot, -1, -2))
    v = qe[..., 1:]
    s = jnp.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * jnp.arctan2(s, qe[..., :1])
    return jnp.where(s > 1e-9, v * angle / jnp.maximum(s, 1e-12), 2.0 * v)


def pose_errors(tcp: Array, target_pos: Array, target_rot: Array) -> tuple[Array, Array]:
    """(position error (...,) m, orientation error (...,) rad) of TCP poses (..., 4, 4)."""
    dp = jnp.linalg.norm(target_pos - tcp[..., :3, 3], axis=-1)
    dr = jnp.linalg.norm(rotation_error(tcp[..., :3, :3], target_rot), axis=-1)
    return dp, dr


def dls_refine(q0: Array, target_pos: Array, target_rot: Array, iterations: int,
               config: IKConfig = IKConfig(), base_pos: Array | None = None) -> Array:
    """``iterations`` damped least-squares steps from ``q0`` (7,) toward the TCP target
    (pos (3,), rot (3, 3)); joint limits are enforced after every step. Returns q (7,)."""
    w = jnp.array([1.0, 1.0, 1.0] + [config.rot_weight] * 3, jnp.float32)
    lam2 = config.damping ** 2

    def step(_, q):
        jac, tcp = jacobian(q, base_pos)
        err = jnp.concatenate([target_pos - tcp[:3, 3], rotation_error(tcp[:3, :3], target_rot)])
        jw, ew = jac * w[:, None], err * w
        dq = jw.T @ jnp.linalg.solve(jw @ jw.T + lam2 * jnp.eye(6), ew)
        # Joints pinned at a limit and pushed past it drop out; the rest take up their share.
        pinned = ((q <= _LO + 1e-4) & (dq < 0)) | ((q >= _HI - 1e-4) & (dq > 0))
        jw = jnp.where(pinned[None, :], 0.0, jw)
        dq = jw.T @ jnp.linalg.solve(jw @ jw.T + lam2 * jnp.eye(6), ew)
        scale = jnp.minimum(1.0, config.max_step / (jnp.max(jnp.abs(dq)) + 1e-12))
        return jnp.clip(q + scale * dq, _LO, _HI)

    return jax.lax.fori_loop(0, iterations, step, jnp.asarray(q0, jnp.float32))


@persistent_jit(static_argnames=("config",))
def _solve_chunk(key: Array, pos: Array, quat: Array, seed: Array, base_pos: Array,
                 iterations: Array, config: IKConfig) -> IKResult:
    """One chunk: pos (C, 3), quat (C, 4), seed (C, 7) -> IKResult with leading C.

    ``iterations`` is an argument, not part of the static ``config``: configurations that
    differ only in it (the planner's first and follow-up solves) share one compiled program."""
    c, r = pos.shape[0], config.restarts
    rot = quat_to_matrix(quat / jnp.linalg.norm(quat, axis=-1, keepdims=True))
    lo, hi = _LO + config.limit_margin, _HI - config.limit_margin
    rand = jax.random.uniform(key, (c, r - 1, panda.N_ARM), minval=lo, maxval=hi)
    q0 = jnp.concatenate([seed[:, None], rand], 1)  # (C, R, 7)
    refine = jax.vmap(jax.vmap(lambda q, p, m: dls_refine(q, p, m, iterations, config,
                                                          base_pos),
                               in_axes=(0, None, None)))
    q = refine(q0, pos, rot)
    tcp = fk(q, base_pos)
    dp, dr = pose_errors(tcp, pos[:, None], rot[:, None])
    ok = (dp < config.pos_tol) & (dr < config.rot_tol)
    dist = jnp.sum((q - seed[:, None]) ** 2, -1)
    score = jnp.where(ok, dist, 1e6 + dp + config.rot_weight * dr)
    best = jnp.argmin(score, -1)
    take = lambda x: jnp.take_along_axis(x, best[:, None], 1)[:, 0]  # noqa: E731
    return IKResult(jnp.take_along_axis(q, best[:, None, None], 1)[:, 0], take(ok), take(dp),
                    take(dr))


def solve_ik(key: Array, target: Pose, q_seed: Array | np.ndarray | None = None,
             config: IKConfig = IKConfig(), base_pos=(0.0, 0.0, 0.0)) -> IKResult:
    """Joint configurations placing the TCP at ``target`` (a Pose with batch shape (B,)).

    ``q_seed``: (7,) or (B, 7), the first restart of every target and the configuration
    solutions are kept close to (default :data:`panda.HOME`). Returns an :class:`IKResult` of
    leading size B. Raises :class:`ParameterError` for an empty or malformed batch.
    """
    pos = np.asarray(target.pos, np.float32)
    quat = np.asarray(target.quat, np.float32)
    if pos.ndim != 2 or pos.shape[-1] != 3 or quat.shape != pos.shape[:1] + (4,):
        raise ParameterError(f"IK targets must be a Pose of batch shape (B,), got pos "
                             f"{pos.shape} and quat {quat.shape}")
    b = pos.shape[0]
    if b == 0:
        raise ParameterError("IK needs at least one target; got an empty batch")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))
            and np.all(np.linalg.norm(quat, axis=-1) > 0.5)):
        raise ParameterError("IK targets must be finite with unit quaternions")
    seed = np.asarray(panda.HOME if q_seed is None else q_seed, np.float32)
    if seed.shape not in ((panda.N_ARM,), (b, panda.N_ARM)):
        raise ParameterError(f"q_seed must have shape (7,) or ({b}, 7), got {seed.shape}")
    lo, hi = panda.JOINT_LIMITS.T
    seed = np.clip(np.broadcast_to(seed, (b, panda.N_ARM)), lo, hi).astype(np.float32)
    base = np.asarray(base_pos, np.float32)
    # with the seed alone nothing is random, so the chunk (the padding) cannot change a result
    seed_only = dataclasses.replace(config, restarts=1, chunk=padded_size(b, config.chunk))
    if config.restarts == 1:
        return _solve_padded(key, pos, quat, seed, base, seed_only)
    if not config.seed_first:
        return _solve_padded(key, pos, quat, seed, base, config)
    first = _solve_padded(key, pos, quat, seed, base, seed_only)
    miss = np.flatnonzero(~np.asarray(first.ok))
    if miss.size == 0:
        return first
    second = _solve_padded(jax.random.fold_in(key, 1), pos[miss], quat[miss], seed[miss], base,
                           dataclasses.replace(config, chunk=padded_size(miss.size, config.chunk)))
    merged = []
    for a, b2 in zip(first, second, strict=True):
        a = np.array(a)  # a NumPy scatter: a jnp one compiles for every number of misses
        a[miss] = np.asarray(b2)
        merged.append(jax.device_put(a))
    return IKResult(*merged)


def padded_size(b: int, cap: int) -> int:
    """The size to pad ``b`` items to: the next power of two (>= 8), at most ``cap``, so that a
    small batch is not padded to a large one and few shapes are compiled."""
    return bucket_size(b, cap)


def _solve_padded(key: Array, pos: np.ndarray, quat: np.ndarray, seed: np.ndarray,
                  base: np.ndarray, config: IKConfig) -> IKResult:
    """Targets padded to a multiple of ``config.chunk``, solved chunk by chunk."""
    b = pos.shape[0]
    n = -(-b // config.chunk) * config.chunk
    pos, quat, seed = (pad_rows(x, n) for x in (pos, quat, seed))
    keys = jax.random.split(key, n // config.chunk)
    iterations = np.int32(config.iterations)
    shared = dataclasses.replace(config, iterations=1, seed_first=True)  # not read by a chunk
    parts = [
        _solve_chunk(keys[i], pos[s:s + config.chunk], quat[s:s + config.chunk],
                     seed[s:s + config.chunk], base, iterations, shared)
        for i, s in enumerate(range(0, n, config.chunk))
    ]
    # Joined and cut in NumPy, put on the device without jnp: a jnp slice (or jnp.asarray's
    # staging of a NumPy array) compiles anew for every batch size b.
    return IKResult(*(jax.device_put(np.concatenate([np.asarray(p) for p in x])[:b])
                      for x in zip(*parts, strict=True)))
