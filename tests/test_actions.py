"""The proposer's programs: the gripper push's retreat."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from mjx_tamp.actions import Motion, Proposer
from mjx_tamp.robot import ik
from mjx_tamp.robot.collision import collision_scene
from mjx_tamp.samplers import ContactSampler
from mjx_tamp.samplers.base import SampleCounter
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import SlotKind, basis_schemas, ground_op


@pytest.fixture(scope="module")
def edge():
    problem = envs.make("edge", "plate", seed=0)
    return problem, Proposer(problem.scene, collision_scene(problem.scene))


def _states(problem, n):
    return State(np.repeat(problem.state.qpos[None], n, 0), np.zeros((n, problem.scene.nv)))


def test_gripper_push_ends_backed_off_along_its_line(edge):
    """A gripper push's last waypoint is Motion.push_retreat back from where the push ended,
    against the push direction."""
    problem, proposer = edge
    op = ground_op(basis_schemas()["push"], ("plate", "table"))
    prop = proposer.propose(jax.random.PRNGKey(1), op, _states(problem, 8),
                            {SlotKind.CONTACT: ContactSampler(n=64)}, SampleCounter(), 8)
    assert prop.call is not None, prop.stats
    q = np.asarray(prop.call.program.q)  # start, approach path, push line, retreat, padding
    m = Motion()
    back = 1 + m.path_waypoints + m.push.waypoints
    np.testing.assert_array_equal(q[:, back + 1:], np.repeat(q[:, back:back + 1],
                                                            q.shape[1] - back - 1, 1))
    ends = np.asarray(ik.fk_pose(jnp.asarray(q[:, back - 1], jnp.float32)).pos)
    backs = np.asarray(ik.fk_pose(jnp.asarray(q[:, back], jnp.float32)).pos)
    direction = prop.values["contact"][:, 7:10]
    step = backs - ends
    along = np.sum(step * direction, -1)
    assert np.all(along < -m.push_retreat + 0.005), along
    assert np.all(along > -m.push_retreat - 0.025), along
    sideways = np.linalg.norm(step - along[:, None] * direction, axis=-1)
    assert np.all(sideways < 0.01), sideways
