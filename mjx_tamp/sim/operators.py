"""Batched execution specs of the basis operations: parameters -> controller programs.

Each builder takes a batch of start states and the operation's joint-space parameters, checks
them (shapes, joint limits) and returns an :class:`OperatorCall`: the start states, one
:class:`~mjx_tamp.robot.control.Program` per sample, and the bodies the gripper may touch. The
rollout backends (:mod:`mjx_tamp.sim.rollout`) execute it and settle the result.

Parameterisation (all joint-space; IK and path planning happen in the samplers). Every program
starts at the sample's current arm configuration; ``path`` (B, W, 7) is a joint-space path whose
first waypoint may equal the start (a zero-length segment costs nothing). Free-motion segments
are timed at ``Timing.speed``, approach/retreat/push segments at their slower speeds.

- ``move(path, grip)``: follow ``path`` with the fingers commanded to ``grip`` (B,) throughout
  (``OPEN`` with the hand empty, ``CLOSED`` while holding something).
- ``grasp(obj, path, grasp, lift)``: open; follow ``path`` to the pre-grasp configuration (its last
  waypoint); approach to ``grasp`` (B, 7); close and dwell ``close_s``; lift to ``lift`` (B, 7).
- ``place(obj, path, retreat)``: closed; follow ``path`` whose last waypoint is the release
  configuration; open and dwell ``open_s``; retreat to ``retreat`` (B, 7).
- ``push(path, push, grip, touch)`` (move-with-contact): fingers at ``grip``; follow ``path`` to the
  pre-contact configuration, then ``push`` (B, P, 7): the IK waypoints of the straight Cartesian
  push, at the push speed; the gripper may touch ``touch`` (the held tool and the target, or the
  target alone when the gripper is the tool).

After the last waypoint the arm holds ``hold_s``; then the rollout goes on until every object is at
rest or ``settle_max_s`` has passed ("briefly dynamic").
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjx_tamp.errors import ConfigError, ParameterError
from mjx_tamp.robot.control import (
    CLOSED,
    OPEN,
    Program,
    check_grip,
    check_joints,
    segment_times,
)
from mjx_tamp.robot.panda import JOINT_LIMITS
from mjx_tamp.sim.scene import GRIPPER, Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic.operators import OpKind

WAYPOINT_BUCKET = 8
"""Programs are padded to a multiple of this many waypoints, so nearby lengths share a compile."""


@dataclasses.dataclass(frozen=True)
class Timing:
    """Speeds (rad/s, peak joint speed) and dwell times (s) of the operator programs."""

    speed: float = 1.0
    approach_speed: float = 0.4
    push_speed: float = 0.3
    close_s: float = 0.4
    open_s: float = 0.3
    hold_s: float = 0.2
    settle_max_s: float = 1.0

    def __post_init__(self):
        for f in ("speed", "approach_speed", "push_speed"):
            if not 0 < getattr(self, f) <= 3.0:
                raise ConfigError(f"Timing.{f} must be in (0, 3] rad/s, got {getattr(self, f)}")
        for f in ("close_s", "open_s", "hold_s", "settle_max_s"):
            if not 0 <= getattr(self, f) <= 10.0:
                raise ConfigError(f"Timing.{f} must be in [0, 10] s, got {getattr(self, f)}")


@dataclasses.dataclass(frozen=True, eq=False)
class OperatorCall:
    """A batch of one basis operation, ready to roll out.

    ``start``: State (B, nq)/(B, nv); ``program``: Program (B, W, ...) numpy; ``touch``: bodies the
    gripper may touch (others, and the static world, count as collisions); ``obj``: the operated
    object (or None).
    """

    kind: OpKind
    start: State
    program: Program
    touch: tuple[str, ...]
    obj: str | None
    timing: Timing

    @property
    def batch(self) -> int:
        return int(np.shape(self.start.qpos)[0])


def _start(scene: Scene, start: State) -> tuple[State, int]:
    qpos = np.asarray(start.qpos, dtype=np.float64)
    qvel = np.asarray(start.qvel, dtype=np.float64)
    if qpos.ndim == 1:
        qpos, qvel = qpos[None], qvel[None]
    if qpos.ndim != 2 or qpos.shape[1] != scene.nq or qvel.shape != (qpos.shape[0], scene.nv):
        raise ParameterError(f"start states must be qpos (B, {scene.nq}) and qvel (B, {scene.nv}),"
                             f" got {qpos.shape} and {qvel.shape}")
    return State(qpos, qvel), qpos.shape[0]


def _batched(name: str, q, b: int, waypoints: bool) -> np.ndarray:
    """Checks joint parameters: (B, W, 7) when ``waypoints`` else (B, 7); broadcasts B = 1."""
    q = check_joints(name, q)
    want = 3 if waypoints else 2
    if q.ndim == want - 1:
        q = q[None]
    if q.ndim != want:
        shape = "(B, W, 7)" if waypoints else "(B, 7)"
        raise ParameterError(f"{name} must have shape {shape}, got {q.shape}")
    if q.shape[0] == 1 and b > 1:
        q = np.broadcast_to(q, (b,) + q.shape[1:])
    if q.shape[0] != b:
        raise ParameterError(f"{name} has batch size {q.shape[0]} but there are {b} start states")
    if waypoints and q.shape[1] < 1:
        raise ParameterError(f"{name} needs at least one waypoint")
    return q


def _grip(name: str, g, b: int) -> np.ndarray:
    g = check_grip(name, g)
    g = np.broadcast_to(g, (b,)) if g.ndim == 0 or g.shape == (1,) else g
    if g.shape != (b,):
        raise ParameterError(f"{name} must be a scalar or shape ({b},), got {g.shape}")
    return g


def _touch(scene: Scene, names) -> tuple[str, ...]:
    names = tuple(names)
    for n in names:
        scene.body_index(n)  # raises UnknownNameError
    if GRIPPER in names:
        raise ParameterError("touch lists bodies the gripper may touch; 'gripper' itself is not "
                             "one")
    return names


def assemble(q: np.ndarray, grip: np.ndarray, speeds: np.ndarray, hold_s: float,
             dwell: dict[int, float] | None = None) -> Program:
    """A padded Program from waypoints q (B, W, 7), commands grip (B, W) and per-segment speeds
    (W - 1,); ``dwell`` maps a segment index to a fixed duration (a pause at one configuration)."""
    b, w = q.shape[:2]
    dur = np.stack([segment_times(q[:, i:i + 2], speeds[i])[:, 0] for i in range(w - 1)], -1) \
        if w > 1 else np.zeros((b, 0))
    for i, s in (dwell or {}).items():
        dur[:, i] = s
    t = np.concatenate([np.zeros((b, 1)), np.cumsum(dur, -1)], -1)
    end = t[:, -1] + hold_s
    return Program(q, t, grip, end).padded(w + -w % WAYPOINT_BUCKET)


def _arm(scene: Scene, start: State) -> np.ndarray:
    """The start arm configurations (B, 1, 7), clipped into the joint limits."""
    q = start.qpos[:, scene.arm_qpos_adr]
    return np.clip(q, JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])[:, None]


def move(scene: Scene, start: State, path, grip=OPEN, touch=(), timing: Timing = Timing()
         ) -> OperatorCall:
    """Free motion along ``path`` (B, W, 7) with the fingers at ``grip`` (scalar or (B,))."""
    start, b = _start(scene, start)
    path = _batched("move path", path, b, True)
    g = _grip("move grip", grip, b)
    q = np.concatenate([_arm(scene, start), path], 1)
    speeds = np.full(q.shape[1] - 1, timing.speed)
    prog = assemble(q, np.repeat(g[:, None], q.shape[1], 1), speeds, timing.hold_s)
    return OperatorCall(OpKind.MOVE, start, prog, _touch(scene, touch), None, timing)


def grasp(scene: Scene, start: State, obj: str, path, grasp_q, lift, timing: Timing = Timing()
          ) -> OperatorCall:
    """Open, follow ``path`` (B, W, 7) to pre-grasp, approach ``grasp_q`` (B, 7), close, lift to
    ``lift`` (B, 7)."""
    scene.object_index(obj)
    start, b = _start(scene, start)
    path = _batched("grasp path", path, b, True)
    gq = _batched("grasp configuration", grasp_q, b, False)[:, None]
    lq = _batched("lift configuration", lift, b, False)[:, None]
    q = np.concatenate([_arm(scene, start), path, gq, gq, lq], 1)
    w = q.shape[1]
    grip = np.full((b, w), OPEN)
    grip[:, w - 3:] = CLOSED  # from the arrival at the grasp configuration on
    speeds = np.full(w - 1, timing.speed)
    speeds[w - 4] = timing.approach_speed  # pre-grasp -> grasp
    speeds[w - 2] = timing.approach_speed  # grasp -> lift
    prog = assemble(q, grip, speeds, timing.hold_s, {w - 3: timing.close_s})
    return OperatorCall(OpKind.GRASP, start, prog, _touch(scene, (obj,)), obj, timing)


def place(scene: Scene, start: State, obj: str, path, retreat, timing: Timing = Timing()
          ) -> OperatorCall:
    """Closed, follow ``path`` (B, W, 7) to the release configuration (its last waypoint), open,
    retreat to ``retreat`` (B, 7)."""
    scene.object_index(obj)
    start, b = _start(scene, start)
    path = _batched("place path", path, b, True)
    rq = _batched("retreat configuration", retreat, b, False)[:, None]
    q = np.concatenate([_arm(scene, start), path, path[:, -1:], rq], 1)
    w = q.shape[1]
    grip = np.full((b, w), CLOSED)
    grip[:, w - 3:] = OPEN  # from the arrival at the release configuration on
    speeds = np.full(w - 1, timing.speed)
    speeds[w - 4] = min(timing.speed, timing.approach_speed * 2)  # last segment: descend gently
    speeds[w - 2] = timing.approach_speed
    prog = assemble(q, grip, speeds, timing.hold_s, {w - 3: timing.open_s})
    return OperatorCall(OpKind.PLACE, start, prog, _touch(scene, (obj,)), obj, timing)


def push(scene: Scene, start: State, path, push_path, grip=CLOSED, touch=(),
         timing: Timing = Timing(), retreat=None, fast_retreat: bool = False) -> OperatorCall:
    """Move-with-contact: follow ``path`` (B, W, 7) to pre-contact, then ``push_path`` (B, P, 7) at
    the push speed, fingers at ``grip``, then ``retreat`` (B, R, 7; none when None) at the push
    speed, or the free-motion speed if ``fast_retreat``; the gripper may touch ``touch``."""
    start, b = _start(scene, start)
    path = _batched("push approach path", path, b, True)
    pp = _batched("push path", push_path, b, True)
    n_back = 0
    if retreat is not None:
        back = _batched("push retreat", retreat, b, True)
        n_back = back.shape[1]
        pp = np.concatenate([pp, back], 1)
    g = _grip("push grip", grip, b)
    q = np.concatenate([_arm(scene, start), path, pp], 1)
    w = q.shape[1]
    speeds = np.full(w - 1, timing.speed)
    speeds[path.shape[1]:] = timing.push_speed
    if n_back and fast_retreat:
        speeds[w - 1 - n_back:] = timing.speed
    prog = assemble(q, np.repeat(g[:, None], w, 1), speeds, timing.hold_s)
    return OperatorCall(OpKind.MOVE_WITH_CONTACT, start, prog, _touch(scene, touch), None, timing)


__all__ = ["WAYPOINT_BUCKET", "OperatorCall", "Timing", "assemble", "grasp", "move",
           "place", "push"]
