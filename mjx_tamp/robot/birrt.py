"""Bidirectional RRT (RRT-Connect) in the arm's joint space, with shortcutting and a fixed-length
resampling for the batched rollout evaluator.

Collision tests come from a :class:`~mjx_tamp.robot.collision.CollisionChecker` (native MuJoCo),
so "collision-free" means free of everything but the checker's allowed bodies. Everything random
comes from ``numpy.random.default_rng(seed)``: a plan that finishes within its budget is the same
for the same seed. The time budget is checked once per iteration.
"""

from __future__ import annotations

import dataclasses
import enum
import time

import numpy as np

from mjx_tamp.errors import ConfigError, ParameterError
from mjx_tamp.robot import panda
from mjx_tamp.robot.collision import CollisionChecker


class PlanStatus(enum.Enum):
    SUCCESS = "success"
    START_IN_COLLISION = "start_in_collision"
    GOAL_IN_COLLISION = "goal_in_collision"
    TIMEOUT = "timeout"
    ITERATION_LIMIT = "iteration_limit"
    GOAL_UNREACHABLE = "goal_unreachable"  # no IK solution for the goal pose


@dataclasses.dataclass(frozen=True)
class BiRRTConfig:
    """``step``: the largest tree extension (rad, Euclidean in joint space); ``resolution``: edge
    checks every this many rad of the largest joint change; ``time_budget`` (s);
    ``max_iterations``; ``shortcut_iterations``; ``waypoints``: the length of the resampled
    path."""

    step: float = 0.4
    resolution: float = 0.02
    time_budget: float = 5.0
    max_iterations: int = 20000
    shortcut_iterations: int = 100
    waypoints: int = 32

    def __post_init__(self):
        if not (0 < self.resolution <= self.step and self.time_budget > 0):
            raise ConfigError(f"need 0 < resolution <= step and time_budget > 0, got "
                              f"{self.resolution}, {self.step}, {self.time_budget}")
        if self.max_iterations < 1 or self.shortcut_iterations < 0 or self.waypoints < 2:
            raise ConfigError("need max_iterations >= 1, shortcut_iterations >= 0, "
                              "waypoints >= 2")


@dataclasses.dataclass(frozen=True)
class MotionPlan:
    """``path`` (m, 7): the shortcut path's vertices, start and goal exact; ``waypoints``
    (config.waypoints, 7): the same path resampled (every vertex kept when m <= waypoints);
    both None unless ``status`` is SUCCESS. ``iterations`` and ``seconds`` spent planning."""

    status: PlanStatus
    path: np.ndarray | None
    waypoints: np.ndarray | None
    iterations: int
    seconds: float

    @property
    def success(self) -> bool:
        return self.status is PlanStatus.SUCCESS


class _Tree:
    def __init__(self, root: np.ndarray, capacity: int):
        self.q = np.empty((capacity, panda.N_ARM))
        self.parent = np.empty(capacity, np.int64)
        self.q[0], self.parent[0], self.n = root, -1, 1

    def add(self, q: np.ndarray, parent: int) -> int:
        if self.n == len(self.q):
            self.q = np.concatenate([self.q, np.empty_like(self.q)])
            self.parent = np.concatenate([self.parent, np.empty_like(self.parent)])
        self.q[self.n], self.parent[self.n] = q, parent
        self.n += 1
        return self.n - 1

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.sum((self.q[: self.n] - q) ** 2, axis=1)))

    def branch(self, i: int) -> list[np.ndarray]:
        """Nodes from node ``i`` up to the root."""
        out = []
        while i >= 0:
            out.append(self.q[i])
            i = int(self.parent[i])
        return out


def _check_q(q, what: str) -> np.ndarray:
    q = np.asarray(q, np.float64)
    if q.shape != (panda.N_ARM,) or not np.all(np.isfinite(q)):
        raise ParameterError(f"{what} must be a finite joint vector of shape (7,), got {q.shape}")
    lo, hi = panda.JOINT_LIMITS.T
    if np.any(q < lo - 1e-6) or np.any(q > hi + 1e-6):
        raise ParameterError(f"{what} is outside the joint limits {panda.JOINT_LIMITS.tolist()}")
    return q


def plan_birrt(checker: CollisionChecker, q_start, q_goal, seed: int = 0,
          config: BiRRTConfig = BiRRTConfig()) -> MotionPlan:
    """A collision-free joint path from ``q_start`` to ``q_goal`` (both (7,)), shortcut and
    resampled; failure statuses say why there is none."""
    t0 = time.perf_counter()
    start, goal = _check_q(q_start, "q_start"), _check_q(q_goal, "q_goal")
    fail = lambda s, it=0: MotionPlan(s, None, None, it, time.perf_counter() - t0)  # noqa: E731
    if checker.collides(start):
        return fail(PlanStatus.START_IN_COLLISION)
    if checker.collides(goal):
        return fail(PlanStatus.GOAL_IN_COLLISION)
    rng = np.random.default_rng(seed)
    res = config.resolution
    if checker.segment_free(start, goal, res):
        return _finish(checker, [start, goal], rng, config, 0, t0)
    lo, hi = panda.JOINT_LIMITS.T
    trees = [_Tree(start, 1024), _Tree(goal, 1024)]

    def extend(tree: _Tree, target: np.ndarray) -> tuple[int, bool]:
        """(new node or -1 when trapped, reached the target)."""
        near = tree.nearest(target)
        d = target - tree.q[near]
        dist = np.linalg.norm(d)
        reached = dist <= config.step
        new = target if reached else tree.q[near] + d * (config.step / dist)
        if not checker.segment_free(tree.q[near], new, res):
            return -1, False
        return tree.add(new, near), reached

    for it in range(1, config.max_iterations + 1):
        if time.perf_counter() - t0 > config.time_budget:
            return fail(PlanStatus.TIMEOUT, it)
        a, b = trees[(it + 1) % 2], trees[it % 2]
        node_a, _ = extend(a, rng.uniform(lo, hi))
        if node_a < 0:
            continue
        target = a.q[node_a]
        while True:  # connect: grow the other tree toward the new node until blocked
            node_b, reached = extend(b, target)
            if node_b < 0:
                break
            if reached:
                half_a, half_b = a.branch(node_a)[::-1], b.branch(node_b)[1:]
                path = half_a + half_b
                if a is trees[1]:
                    path = path[::-1]
                return _finish(checker, path, rng, config, it, t0)
    return fail(PlanStatus.ITERATION_LIMIT, config.max_iterations)


def _finish(checker: CollisionChecker, path: list[np.ndarray], rng: np.random.Generator,
            config: BiRRTConfig, iterations: int, t0: float) -> MotionPlan:
    short = shortcut(checker, np.array(path), rng, config.shortcut_iterations, config.resolution)
    way = resample(short, config.waypoints)
    if len(short) > config.waypoints and not checker.path_free(way, config.resolution):
        # more vertices than waypoints, and the resampled chords cut a corner into an obstacle
        return MotionPlan(PlanStatus.ITERATION_LIMIT, None, None, iterations,
                          time.perf_counter() - t0)
    return MotionPlan(PlanStatus.SUCCESS, short, way, iterations, time.perf_counter() - t0)


def shortcut(checker: CollisionChecker, path: np.ndarray, rng: np.random.Generator,
             iterations: int, resolution: float = 0.02) -> np.ndarray:
    """Repeatedly replaces the part between two random vertices of ``path`` (m, 7) by a straight
    segment when that is free; end points stay exact."""
    path = np.asarray(path)
    for _ in range(iterations):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i > 1 and checker.segment_free(path[i], path[j], resolution):
            path = np.concatenate([path[: i + 1], path[j:]])
    return path


def resample(path: np.ndarray, n: int) -> np.ndarray:
    """``path`` (m, 7) as exactly ``n`` waypoints (n, 7) on its segments: every vertex kept when
    m <= n and the extra points spread over the segments by length (so the resampled path is
    the same polyline); evenly by arc length otherwise. First and last points exact."""
    path = np.asarray(path, np.float64)
    if n < 2:
        raise ParameterError(f"resampling needs at least 2 waypoints, got {n}")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    m = len(path)
    if m > n or seg.sum() == 0:
        s = np.concatenate([[0.0], np.cumsum(seg)])
        t = np.linspace(0.0, s[-1], n)
        return np.stack([np.interp(t, s, path[:, k]) for k in range(path.shape[1])], 1)
    extra = n - m
    share = seg / seg.sum() * extra
    counts = np.floor(share).astype(int)
    for k in np.argsort(-(share - counts))[: extra - counts.sum()]:
        counts[k] += 1
    out = [path[0]]
    for k in range(m - 1):
        for t in np.linspace(0.0, 1.0, counts[k] + 2)[1:]:
            out.append(path[k] + t * (path[k + 1] - path[k]))
    return np.array(out)
