"""Trajectory samplers: straight Cartesian pushes through IK waypoints (move-with-contact) and
IK + BiRRT joint paths (move, grasp, place).

Push: a distance d ~ U[PUSH_RANGE] along the unit push direction (the contact's T n1); the TCP
keeps its orientation and follows ``waypoints`` evenly spaced points of the straight line from
its start; each waypoint's configuration is refined by damped least squares from the previous
one (one compiled ``lax.scan``). A push is valid when every waypoint is within the IK tolerances
(so the TCP stays within ``ik.POS_TOL`` of the line at every waypoint) and no joint moves more
than ``max_joint_step`` between consecutive waypoints.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_tamp.arrays import f32
from mjx_tamp.errors import ConfigError, ParameterError
from mjx_tamp.geometry import Pose, quat_to_matrix
from mjx_tamp.persistent import persistent_jit
from mjx_tamp.robot import ik, panda
from mjx_tamp.robot.birrt import BiRRTConfig, MotionPlan, PlanStatus, plan_birrt
from mjx_tamp.robot.collision import CollisionChecker
from mjx_tamp.samplers.base import check_unit

Array = jax.Array

PUSH_RANGE = (0.05, 0.25)


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """``distance``: (min, max) push length (m); ``waypoints`` along the line (start included);
    ``iterations`` DLS steps per waypoint; ``max_joint_step`` (rad) between waypoints."""

    distance: tuple[float, float] = PUSH_RANGE
    waypoints: int = 16
    iterations: int = 25
    max_joint_step: float = 0.35
    ik: ik.IKConfig = ik.IKConfig()

    def __post_init__(self):
        lo, hi = self.distance
        if not 0 < lo <= hi:
            raise ConfigError(f"push distance range must satisfy 0 < min <= max, got "
                              f"{self.distance}")
        if self.waypoints < 2 or self.iterations < 1 or self.max_joint_step <= 0:
            raise ConfigError("need waypoints >= 2, iterations >= 1 and max_joint_step > 0")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PushTrajectory:
    """``q`` (B, K, 7) joint waypoints; ``tcp`` (B, K, 3) the straight line's points (the
    targets); ``distance`` (B,) m; ``direction`` (B, 3); ``pos_err`` (B, K) m."""

    q: Array
    tcp: Array
    distance: Array
    direction: Array
    pos_err: Array


@persistent_jit(static_argnames=("config",))
def _follow(q0: Array, start: Array, rot: Array, direction: Array, distance: Array,
            base_pos: Array, config: PushConfig) -> tuple[PushTrajectory, Array]:
    k = config.waypoints
    frac = jnp.linspace(0.0, 1.0, k)
    line = start[:, None] + frac[None, :, None] * (distance[:, None, None] * direction[:, None])

    def one(q_init, pts, r):
        def step(q, p):
            q = ik.dls_refine(q, p, r, config.iterations, config.ik, base_pos)
            return q, q

        _, qs = jax.lax.scan(step, q_init, pts)
        return qs

    qs = jax.vmap(one)(q0, line, rot)
    tcp = ik.fk(qs, base_pos)
    dp, dr = ik.pose_errors(tcp, line, rot[:, None])
    jump = jnp.max(jnp.abs(jnp.diff(jnp.concatenate([q0[:, None], qs], 1), axis=1)), (-1, -2))
    valid = (jnp.all(dp < config.ik.pos_tol, -1) & jnp.all(dr < config.ik.rot_tol, -1)
             & (jump <= config.max_joint_step))
    return PushTrajectory(qs, line, distance, direction, dp), valid


def sample_push(key: Array, q_start, tcp_start: Pose, direction, config: PushConfig = PushConfig(),
                base_pos=(0.0, 0.0, 0.0), distance=None) -> tuple[PushTrajectory, Array]:
    """Straight pushes for B starts: ``q_start`` (B, 7) joint configurations at (or near) the
    TCP poses ``tcp_start`` (Pose (B,)), unit ``direction`` (B, 3) world. Lengths are drawn
    from ``config.distance``, except where ``distance`` (B,) gives a finite one (clipped to
    that range). Returns (PushTrajectory, valid (B,)). Raises :class:`ParameterError` on bad
    shapes or non-unit directions."""
    q0 = f32(q_start)
    if q0.ndim != 2 or q0.shape[1] != panda.N_ARM or q0.shape[0] == 0:
        raise ParameterError(f"q_start must have shape (B>=1, 7), got {tuple(q0.shape)}")
    b = q0.shape[0]
    d = check_unit(direction, "push direction")
    if d.shape != (b, 3) or tuple(tcp_start.pos.shape) != (b, 3):
        raise ParameterError(f"direction and tcp_start must lead with the batch size {b}, got "
                             f"{d.shape} and {tuple(tcp_start.pos.shape)}")
    lo, hi = config.distance
    dist = jax.random.uniform(key, (b,), minval=lo, maxval=hi)
    if distance is not None:
        given = np.asarray(distance, np.float32)
        if given.shape != (b,):
            raise ParameterError(f"distance must have shape ({b},), got {tuple(given.shape)}")
        dist = f32(np.where(np.isfinite(given), np.clip(given, lo, hi), np.asarray(dist)))
    # host-side conversions and pose maths in NumPy: no device program per shape
    return _follow(q0, f32(tcp_start.pos),
                   f32(quat_to_matrix(np.asarray(tcp_start.quat, np.float32))),
                   f32(d), dist, f32(base_pos), config)


def plan_to_pose(key: Array, checker: CollisionChecker, q_start, target: Pose, seed: int = 0,
                 birrt_config: BiRRTConfig | None = None, ik_config: ik.IKConfig | None = None,
                 base_pos=(0.0, 0.0, 0.0)) -> MotionPlan:
    """The trajectory sampler T for move/grasp/place: IK for the single TCP ``target`` (Pose of
    batch shape (1,)) seeded at ``q_start``, then BiRRT from ``q_start``. An unreachable target
    gives status GOAL_IN_COLLISION's sibling ITERATION_LIMIT with no iterations."""
    q_start = np.asarray(q_start, np.float64)
    res = ik.solve_ik(key, target, q_start, ik_config or ik.IKConfig(), base_pos)
    if not bool(res.ok[0]):
        return MotionPlan(PlanStatus.GOAL_UNREACHABLE, None, None, 0, 0.0)
    goal = np.clip(np.asarray(res.q[0], np.float64), *panda.JOINT_LIMITS.T)
    return plan_birrt(checker, q_start, goal, seed, birrt_config or BiRRTConfig())
