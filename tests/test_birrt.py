"""Collision checking and BiRRT: collision-free paths (re-checked finely), exact end points,
reproducible from the seed, failures within the time budget, allowed bodies, bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from mjx_tamp.errors import ConfigError, ParameterError, UnknownNameError
from mjx_tamp.geometry import Pose
from mjx_tamp.robot import ik, panda
from mjx_tamp.robot.birrt import BiRRTConfig, PlanStatus, plan_birrt, resample, shortcut
from mjx_tamp.samplers import plan_to_pose
from mjx_tamp.sim import collision

FINE = 0.005  # rad: the re-check resolution, four times finer than the planner's
DOWN = np.stack([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]], 1)  # top-down TCP (columns x, y, z)


def solve(pos, rot=DOWN) -> np.ndarray:
    """IK configurations (n, 7) for TCP positions (n, 3) at one orientation; all must solve."""
    pos = np.atleast_2d(np.asarray(pos, np.float64))
    target = Pose.from_rotation_translation(jnp.asarray(np.tile(rot, (len(pos), 1, 1))),
                                            jnp.asarray(pos, jnp.float32))
    res = ik.solve_ik(jax.random.PRNGKey(0), target)
    assert np.all(np.asarray(res.ok))
    return np.clip(np.asarray(res.q, np.float64), *panda.JOINT_LIMITS.T)


@pytest.fixture(scope="module")
def poke():
    """The poke scene's checker and a start/goal pair on either side of the tunnel, low."""
    problem = envs.make("poke", "wooden_stick", seed=0)
    checker = collision.make_checker(problem.scene, np.asarray(problem.state.qpos))
    start, goal = solve([[0.55, -0.06, 0.04], [0.55, 0.31, 0.04]])
    return problem, checker, start, goal


def test_checker_sees_the_table_and_ignores_allowed_objects():
    problem = envs.make("lever", "box", seed=0)
    qpos = np.asarray(problem.state.qpos)
    checker = collision.make_checker(problem.scene, qpos)
    assert not checker.collides(panda.HOME)
    (cx, cy, _), _ = problem.scene.object_pose(qpos, "box")
    into_table = solve([[0.45, 0.15, -0.02]])[0]
    assert checker.collides(into_table)
    # open fingers straddle the 6 cm box, the hand 7 mm into its top, fingertips clear the table
    into_box = solve([[cx, cy, 0.008]])[0]
    assert checker.collides(into_box)
    allowed = collision.make_checker(problem.scene, qpos, allowed=("box",))
    assert not allowed.collides(into_box)
    assert allowed.collides(into_table)


def test_birrt_path_is_collision_free_with_exact_end_points(poke):
    _, checker, start, goal = poke
    assert not checker.segment_free(start, goal), "the straight line should be blocked"
    plan = plan_birrt(checker, start, goal, seed=0)
    assert plan.success, plan.status
    assert plan.waypoints.shape == (32, 7)
    np.testing.assert_array_equal(plan.waypoints[0], start)
    np.testing.assert_array_equal(plan.waypoints[-1], goal)
    np.testing.assert_array_equal(plan.path[0], start)
    np.testing.assert_array_equal(plan.path[-1], goal)
    assert checker.path_free(plan.waypoints, FINE)
    assert checker.path_free(plan.path, FINE)
    lo, hi = panda.JOINT_LIMITS.T
    assert np.all(plan.waypoints >= lo - 1e-9) and np.all(plan.waypoints <= hi + 1e-9)


def test_birrt_is_reproducible_from_the_seed(poke):
    _, checker, start, goal = poke
    a, b = plan_birrt(checker, start, goal, seed=5), plan_birrt(checker, start, goal, seed=5)
    assert a.success and b.success
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert a.iterations == b.iterations


def test_blocked_goal_fails_within_the_budget(poke):
    _, checker, start, _ = poke
    blocked = solve([[0.45, -0.1, -0.03]])[0]  # fingers and hand in the table
    config = BiRRTConfig(time_budget=0.5)
    plan = plan_birrt(checker, start, blocked, seed=0, config=config)
    assert plan.status is PlanStatus.GOAL_IN_COLLISION and not plan.success
    assert plan.waypoints is None and plan.seconds <= config.time_budget
    plan = plan_birrt(checker, blocked, start, seed=0, config=config)
    assert plan.status is PlanStatus.START_IN_COLLISION


def test_search_stops_at_its_time_budget(poke):
    _, checker, start, goal = poke
    config = BiRRTConfig(time_budget=1e-4)
    plan = plan_birrt(checker, start, goal, seed=0, config=config)
    assert plan.status is PlanStatus.TIMEOUT
    assert plan.seconds < 0.1


def test_unreachable_pose_is_reported():
    problem = envs.make("hook", "l_stick", seed=0)
    qpos = np.asarray(problem.state.qpos)
    pos, _ = problem.scene.object_pose(qpos, "target")
    checker = collision.make_checker(problem.scene, qpos, allowed=("target",))
    target = Pose.from_rotation_translation(jnp.asarray(DOWN[None]),
                                            jnp.asarray(pos[None], jnp.float32))
    plan = plan_to_pose(jax.random.PRNGKey(0), checker, panda.HOME, target)
    assert plan.status is PlanStatus.GOAL_UNREACHABLE


class FreeSpace:
    """A stand-in checker for an empty world."""

    def collides(self, q) -> bool:
        return False

    def segment_free(self, a, b, resolution=0.02) -> bool:
        return True


def test_shortcut_and_resample_keep_the_end_points():
    rng = np.random.default_rng(0)
    path = np.cumsum(rng.normal(size=(10, 7)) * 0.1, axis=0)
    short = shortcut(FreeSpace(), path, rng, 50)
    np.testing.assert_array_equal(short[[0, -1]], path[[0, -1]])
    assert len(short) == 2  # free space: one straight segment
    way = resample(path, 32)
    assert way.shape == (32, 7)
    np.testing.assert_array_equal(way[[0, -1]], path[[0, -1]])
    for v in path:  # every vertex is kept, so the resampled polyline is the same path
        assert np.min(np.abs(way - v).max(1)) < 1e-12
    long = resample(np.cumsum(rng.normal(size=(50, 7)), axis=0), 32)
    assert long.shape == (32, 7)


def test_bad_input_raises(poke):
    problem, checker, start, goal = poke
    with pytest.raises(ParameterError):
        plan_birrt(checker, start[:6], goal)
    with pytest.raises(ParameterError):
        plan_birrt(checker, start, np.full(7, 5.0))
    with pytest.raises(UnknownNameError):
        collision.make_checker(problem.scene, np.asarray(problem.state.qpos), allowed=("teapot",))
    with pytest.raises(ParameterError):
        collision.make_checker(problem.scene, np.zeros(3))
    with pytest.raises(ConfigError):
        BiRRTConfig(step=0.0)
    with pytest.raises(ParameterError):
        resample(start[None], 1)
