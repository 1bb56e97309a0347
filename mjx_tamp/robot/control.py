"""Joint-space position control along a timed waypoint trajectory, plus gripper commands.

A :class:`Program` is what the controller follows: ``W`` arm waypoints (B, W, 7) with arrival
times (B, W) and a gripper command per waypoint (B, W). The arm reference is the piecewise-linear
interpolation of the waypoints in time (held at the last one afterwards); the gripper command of
waypoint ``k`` (finger position per finger, 0 = closed, ``FINGER_TRAVEL`` = open) applies from
waypoint ``k``'s arrival time until waypoint ``k + 1``'s. Programs of different lengths are padded
to a fixed ``W`` by repeating their last waypoint at the same time, so every sample of a batch has
the same shapes and one compiled rollout serves all.

:func:`reference` is one function for both backends: it takes the array namespace ``xp`` (``numpy``
or ``jax.numpy``), so the MJX backend evaluates it inside ``lax.scan`` at each control step and the
native backend evaluates it for all steps at once to build ``mujoco.rollout``'s control array.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from mjx_tamp.errors import ParameterError
from mjx_tamp.robot.panda import FINGER_TRAVEL, JOINT_LIMITS, N_ARM

OPEN = FINGER_TRAVEL
"""Finger command of an open gripper (m per finger)."""
CLOSED = 0.0
"""Finger command of a closing gripper: the fingers squeeze with their force limit."""
MAX_JOINT_SPEED = 1.0
"""Default peak joint speed (rad/s) used to time waypoint segments."""
MIN_SEGMENT_S = 0.1
"""Shortest time a segment between two distinct waypoints takes (s)."""
LIMIT_TOL = 1e-6


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Program:
    """A batch of timed controller programs.

    ``q`` (B, W, 7) arm waypoints (rad); ``t`` (B, W) arrival times (s), non-decreasing along W;
    ``grip`` (B, W) finger commands in [0, 0.04]; ``end`` (B,) the time the motion ends (the last
    real waypoint's time plus any final dwell). Leading axes may be absent for a single program.
    """

    q: np.ndarray | jax.Array
    t: np.ndarray | jax.Array
    grip: np.ndarray | jax.Array
    end: np.ndarray | jax.Array

    @property
    def n_waypoints(self) -> int:
        return int(np.shape(self.t)[-1])

    def __getitem__(self, idx) -> Program:
        return Program(self.q[idx], self.t[idx], self.grip[idx], self.end[idx])

    def padded(self, n_waypoints: int) -> Program:
        """The same programs (batched, NumPy) with ``n_waypoints`` waypoints: the last one is
        held, which changes neither the reference nor the end time."""
        k = n_waypoints - self.n_waypoints
        if k < 0:
            raise ParameterError(f"cannot pad {self.n_waypoints} waypoints to {n_waypoints}")
        if k == 0:
            return self
        hold = lambda a: np.concatenate([a, np.repeat(a[:, -1:], k, 1)], 1)  # noqa: E731
        return Program(hold(self.q), hold(self.t), hold(self.grip), self.end)


def reference(program: Program, time, xp=np):
    """The controller's reference at ``time``.

    ``program`` fields without batch axes (q (W, 7), t (W,), grip (W,)) and ``time`` scalar or
    (T,); returns (arm ctrl (..., 7), finger ctrl (..., 2)) with ``...`` = time's shape. Pure and
    jittable with ``xp = jax.numpy``; with ``xp = numpy`` the same numbers in float64.
    """
    q, t, grip = program.q, program.t, program.grip
    time = xp.asarray(time)
    tt = time[..., None]  # (..., 1)
    w = t.shape[-1]
    # Index of the segment start: the last waypoint whose time is <= time.
    k = xp.clip(xp.sum(tt >= t, axis=-1) - 1, 0, w - 1)  # (...,)
    k1 = xp.minimum(k + 1, w - 1)
    t0, t1 = xp.take(t, k), xp.take(t, k1)
    span = t1 - t0
    alpha = xp.where(span > 1e-9, (time - t0) / xp.where(span > 1e-9, span, 1.0), 1.0)
    alpha = xp.clip(alpha, 0.0, 1.0)[..., None]
    q0, q1 = xp.take(q, k, axis=0), xp.take(q, k1, axis=0)
    arm = q0 + alpha * (q1 - q0)
    # Before the first waypoint's time the gripper follows waypoint 0 as well.
    g = xp.take(grip, k)
    fingers = xp.stack([g, g], axis=-1)
    return arm, fingers


def reference_ctrl(program: Program, time, xp=np):
    """The full actuator vector (..., 9): arm targets then the two finger targets."""
    arm, fingers = reference(program, time, xp)
    return xp.concatenate([arm, fingers], axis=-1)


def control_sequence(program: Program, n_steps: int, dt: float) -> np.ndarray:
    """Controls (B, n_steps, 9) for ``mujoco.rollout``: step ``i`` uses the reference at
    ``i * dt``; ``program`` batched (B, W, ...)."""
    times = np.arange(n_steps) * dt
    return np.stack([reference_ctrl(program[b], times) for b in range(len(program.t))])


def segment_times(q: np.ndarray, speed: float = MAX_JOINT_SPEED,
                  min_segment: float = MIN_SEGMENT_S) -> np.ndarray:
    """Durations (..., W - 1) of the segments between consecutive waypoints q (..., W, 7): the
    largest joint change over ``speed``, at least ``min_segment`` unless the waypoints coincide."""
    dq = np.abs(np.diff(q, axis=-2)).max(-1)
    return np.where(dq > 1e-9, np.maximum(dq / speed, min_segment), 0.0)


def check_joints(name: str, q, n_trailing: int = 1) -> np.ndarray:
    """``q`` as float64 (..., 7) checked for finiteness and the joint limits; raises
    :class:`ParameterError` naming ``name``, the offending joint and the allowed range."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim < n_trailing or q.shape[-1] != N_ARM:
        raise ParameterError(f"{name} must have shape (..., {N_ARM}) joint angles, got shape "
                             f"{q.shape}")
    if not np.all(np.isfinite(q)):
        raise ParameterError(f"{name} contains non-finite joint angles")
    lo, hi = JOINT_LIMITS[:, 0] - LIMIT_TOL, JOINT_LIMITS[:, 1] + LIMIT_TOL
    bad = (q < lo) | (q > hi)
    if bad.any():
        idx = np.argwhere(bad)[0]
        j = int(idx[-1])
        raise ParameterError(
            f"{name}{tuple(int(i) for i in idx[:-1])} joint{j + 1} = {q[tuple(idx)]:.4f} rad is "
            f"outside its limits [{JOINT_LIMITS[j, 0]}, {JOINT_LIMITS[j, 1]}]")
    return q


def check_grip(name: str, g) -> np.ndarray:
    """Finger commands as float64, each within [0, FINGER_TRAVEL]."""
    g = np.asarray(g, dtype=np.float64)
    if not np.all(np.isfinite(g)) or (g < -LIMIT_TOL).any() or (g > OPEN + LIMIT_TOL).any():
        raise ParameterError(f"{name} must be finger positions in [0, {OPEN}] m "
                             f"(0 = closed, {OPEN} = open), got values in "
                             f"[{np.nanmin(g):.4g}, {np.nanmax(g):.4g}]")
    return g


__all__ = ["CLOSED", "MAX_JOINT_SPEED", "MIN_SEGMENT_S", "OPEN", "Program", "check_grip",
           "check_joints", "control_sequence", "reference", "reference_ctrl", "segment_times"]
