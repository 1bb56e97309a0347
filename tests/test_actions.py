"""The proposer's cheap checks and programs: the span pre-check, the retreats of a gripper push
and of a held tool's push."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from mjx_tamp.actions import Motion, Proposer
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.robot import ik
from mjx_tamp.robot.control import segment_times
from mjx_tamp.samplers import ContactSampler, GraspSampler
from mjx_tamp.samplers.base import SampleCounter, Samples
from mjx_tamp.sim.collision import collision_scene
from mjx_tamp.sim.operators import Timing
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import SlotKind, basis_schemas, ground_op


@pytest.fixture(scope="module")
def edge():
    problem = envs.make("edge", "plate", seed=0)
    return problem, Proposer(problem.scene, collision_scene(problem.scene))


def _states(problem, n):
    return State(np.repeat(problem.state.qpos[None], n, 0), np.zeros((n, problem.scene.nv)))


def _states_at(state, n):
    return State(np.repeat(np.asarray(state.qpos)[None], n, 0),
                 np.repeat(np.asarray(state.qvel)[None], n, 0))


def _grasp_stats(problem, proposer, obj, qpos):
    op = ground_op(basis_schemas()["grasp"], (obj,))
    prop = proposer.propose(jax.random.PRNGKey(0), op,
                            _states_at(State(qpos, problem.state.qvel), 4),
                            {SlotKind.GRASP: GraspSampler(n=64)}, SampleCounter(), 8)
    st = prop.stats
    return prop, st, st["drawn"] - st["sampler_rejected"]


def test_grasps_beyond_the_span_are_rejected_before_ik(edge):
    """The plate moved 1.5 m out (off the table, so that grasps of it are valid): every valid
    grasp is beyond the arm's span and counted as having no IK, also those beyond the
    4 x max_out that IK would have been tried on."""
    problem, proposer = edge
    far = problem.state.qpos.copy()
    far[problem.scene.object_qpos_adr[problem.scene.object_index("plate")]] += 1.5
    prop, st, valid = _grasp_stats(problem, proposer, "plate", far)
    assert prop.call is None and valid > 4 * 8 and st["ik_rejected"] == valid, st


def test_grasps_within_the_span_get_ik():
    """The hook's stick where it lies, within reach: the span check passes its valid grasps on
    to IK, and some are rolled out."""
    problem = envs.make("hook", "l_stick", seed=0)
    proposer = Proposer(problem.scene, collision_scene(problem.scene))
    prop, st, valid = _grasp_stats(problem, proposer, "l_stick", problem.state.qpos)
    assert valid > 0 and prop.call is not None and st["ik_rejected"] < valid, st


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


@dataclasses.dataclass(frozen=True)
class _FixedLength:
    """C's contacts with the push length chosen (as a learned contact sampler chooses it)."""

    length: float
    base: ContactSampler = ContactSampler(n=64)
    name: str = "fixed-length"

    @property
    def kind(self):
        return self.base.kind

    @property
    def roles(self):
        return self.base.roles

    def __call__(self, key, scene, roles, states):
        s = self.base(key, scene, roles, states)
        return Samples(dataclasses.replace(s.params, distance=jnp.full(s.valid.shape,
                                                                       self.length)), s.valid)


def test_a_push_length_chosen_with_the_contact_is_the_one_pushed(edge):
    """Where the contact sampler gives the push length, the push line is that long (the
    recorded value's last number, which self-play learns from); else it is drawn."""
    problem, proposer = edge
    op = ground_op(basis_schemas()["push"], ("plate", "table"))
    lengths = []
    for sampler in (_FixedLength(0.17), ContactSampler(n=64)):
        prop = proposer.propose(jax.random.PRNGKey(1), op, _states(problem, 8),
                                {SlotKind.CONTACT: sampler}, SampleCounter(), 8)
        assert prop.call is not None, prop.stats
        lengths.append(prop.values["contact"][:, 10])
    np.testing.assert_allclose(lengths[0], 0.17, atol=1e-5)
    assert np.ptp(lengths[1]) > 0.02, lengths[1]


def test_a_held_tools_push_goes_back_along_its_line_to_where_it_began():
    """After a poke the stick retraces the push line's waypoints in reverse, at the free-motion
    speed, so that it leaves the tunnel before the next motion."""
    problem = envs.make("poke", "wooden_stick", seed=0)
    planner = Planner(problem.scene, PlannerConfig(particles=8, backend="mujoco"))
    held = planner.solve_skeleton(problem.state, frozenset(),
                                  [ground_op(basis_schemas()["grasp"], ("wooden_stick",))])
    assert held.success, held.message
    op = ground_op(basis_schemas()["move-with-contact"], ("wooden_stick", "target", "table"))
    prop = planner.proposer.propose(jax.random.PRNGKey(0), op, _states_at(held.end_state, 8),
                                    {SlotKind.CONTACT: ContactSampler(n=64)}, SampleCounter(), 8)
    assert prop.call is not None, prop.stats
    m = Motion()
    line = 1 + m.path_waypoints
    pushed = line + m.push.waypoints
    program = prop.call.program
    q = np.asarray(program.q)
    np.testing.assert_array_equal(q[:, pushed:pushed + m.push.waypoints - 1],
                                  q[:, pushed - 2:line - 1:-1])
    t = np.asarray(program.t)
    back = q[:, pushed - 1:pushed + m.push.waypoints - 1]
    np.testing.assert_allclose(np.diff(t[:, pushed - 1:pushed + m.push.waypoints - 1], axis=1),
                               segment_times(back, Timing().speed), atol=1e-9)
    assert Timing().speed > Timing().push_speed


@dataclasses.dataclass(frozen=True)
class _Scored:
    """A generic grasp sampler whose candidates score by their height in the object frame
    (``calls`` keeps every batch of scores it gave)."""

    inner: GraspSampler
    calls: list = dataclasses.field(default_factory=list)
    scored: bool = True

    name = "scored"
    kind = property(lambda self: self.inner.kind)
    roles = property(lambda self: self.inner.roles)

    def __call__(self, key, scene, roles, states):
        return self.inner(key, scene, roles, states)

    def score(self, scene, roles, qpos, values):
        s = np.asarray(values)[:, 2]
        self.calls.append(s)
        return s


def test_a_scored_sampler_rolls_out_its_best_candidates():
    problem = envs.make("hook", None, 0)
    proposer = Proposer(problem.scene, collision_scene(problem.scene))
    op = ground_op(basis_schemas()["grasp"], ("l_stick",))
    sampler = _Scored(GraspSampler(n=64))
    prop = proposer.propose(jax.random.PRNGKey(0), op, _states(problem, 4),
                            {SlotKind.GRASP: sampler}, SampleCounter(), 3)
    (scores,) = sampler.calls
    assert len(scores) > 3 * 4  # a pool beyond 4 x the 3 rolled out was ranked
    chosen = np.sort(prop.values["grasp"][:, 2])[::-1]
    if prop.stats["path_rejected"] == 0:
        np.testing.assert_allclose(chosen, np.sort(scores)[::-1][:len(chosen)])
    assert len(chosen) == 3 and chosen.min() >= np.median(scores)
