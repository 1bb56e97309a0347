"""The batched bilevel planner: every environment solved with its macro and generic samplers,
plans that replay to the goal in native MuJoCo, and clear failures for unsolvable input."""

import dataclasses

import jax
import numpy as np
import pytest

import envs
from envs.macros import reference_macro
from mjx_tamp.errors import ConfigError, PlanningError
from mjx_tamp.planner import (
    Failure,
    OpStats,
    Planner,
    PlannerConfig,
    next_skeleton,
    next_variant,
    success_estimate,
)
from mjx_tamp.playback import replay_plan, stands_without_the_arm, without_the_arm
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import abstract, basis_schemas, ground_op, hand_empty, on

CONFIG = PlannerConfig(particles=32, candidates=8, rounds=6, budget=4000, backend="mujoco",
                       max_skeletons=6, seed=0)


@pytest.mark.slow
@pytest.mark.parametrize("name", envs.ALL)
def test_each_environment_is_solved_with_its_macro_and_replays(name):
    problem = envs.make(name, None, 0)
    result = Planner(problem.scene, CONFIG).solve(problem.state, problem.goal,
                                                  [reference_macro(name)])
    assert result.success, result.message
    assert result.rolled_out <= CONFIG.budget
    replay = replay_plan(problem.scene, problem.state, result.steps)
    assert replay.reaches(problem.goal), sorted(map(str, replay.atoms))
    if hand_empty() in problem.goal:  # the goal outlasts the arm: take it away, let it settle
        atoms = abstract(problem.scene, without_the_arm(problem.scene, replay.end_state))[0]
        assert problem.goal <= atoms, sorted(map(str, atoms))
    # the accounting adds up
    acc = result.accounting[-1]
    assert sum(o.rolled_out for o in acc) <= result.rolled_out
    assert all(o.drawn >= o.sampler_rejected + o.ik_rejected for o in acc)


def test_a_goal_no_skeleton_reaches_fails_at_once():
    problem = envs.make("hook", None, 0)
    goal = frozenset({on("target", "l_stick"), on("l_stick", "target")})
    result = Planner(problem.scene, dataclasses.replace(CONFIG, max_skeleton_length=2)).solve(
        problem.state, goal)
    assert not result.success and result.failure is Failure.NO_SKELETON
    assert result.rolled_out == 0


def test_an_unreachable_target_ends_with_a_reason_not_a_hang():
    # basis operators only and a one-step bound: the target lies beyond the arm's reach, so no
    # grasp of it is applicable and no skeleton exists without the tool
    problem = envs.make("hook", None, 0)
    cfg = dataclasses.replace(CONFIG, max_skeleton_length=1, rounds=2, budget=200)
    result = Planner(problem.scene, cfg).solve(problem.state, problem.goal)
    assert not result.success
    assert result.failure is Failure.NO_SKELETON and result.rolled_out == 0
    assert "no skeleton" in result.message


def test_a_spent_budget_ends_with_the_operator_named():
    # the flat plate: the first skeleton pushes it toward graspability; one round and a budget
    # of 40 samples cannot finish it
    problem = envs.make("edge", None, 0)
    cfg = dataclasses.replace(CONFIG, max_skeleton_length=2, rounds=1, budget=40)
    result = Planner(problem.scene, cfg).solve(problem.state, problem.goal)
    assert not result.success
    assert result.failure in (Failure.EXHAUSTED, Failure.BUDGET)
    assert result.skeletons_tried[0] == ["push(plate, table)", "grasp(plate)"]
    assert "operator" in result.message


def test_a_fixed_pool_retries_its_skeletons_and_a_growing_one_adds_more():
    problem = envs.make("lever", None, 0)  # basis operators: more than one short skeleton
    cfg = dataclasses.replace(CONFIG, particles=8, max_skeleton_length=3, rounds=1, budget=60,
                              max_skeletons=1)
    tried = {}
    for grow in (False, True):
        result = Planner(problem.scene, dataclasses.replace(cfg, grow_skeletons=grow)).solve(
            problem.state, problem.goal)
        tried[grow] = [" -> ".join(s) for s in result.skeletons_tried]
    assert len(tried[False]) >= 3 and len(set(tried[False])) == 1, tried[False]
    assert len(set(tried[True])) >= 2, tried[True]


def test_a_skeletons_search_does_not_depend_on_samples_spent_before_it():
    # the same try of the same skeleton, once first and once after 1,000 samples spent on
    # others: a plan that depends on the others' spending makes unrelated skeletons (and any
    # change to their samplers) shift each other's outcome
    problem = envs.make("slope_blocker", None, 1)  # an instance whose first try succeeds
    macro = reference_macro("slope_blocker")
    r = problem.roles
    op = ground_op(macro.to_schema(basis_schemas()), (r["blocker"], r["object"], r["slope"]))
    planner = Planner(problem.scene, CONFIG)
    runs = [planner.solve_skeleton(problem.state, problem.goal, [op], [macro], attempt=0,
                                   budget=b) for b in (CONFIG.budget, CONFIG.budget - 1000)]
    assert all(run.success for run in runs), [run.message for run in runs]
    assert runs[0].rolled_out == runs[1].rolled_out
    assert [s.values for s in runs[0].steps] == [s.values for s in runs[1].steps]
    assert runs[0].accounting[0][0].survived > 1  # so the resampling had a choice to make


@dataclasses.dataclass
class RefusesFirstCalls:
    """A sampler whose first ``refuse`` calls give no valid candidate (a step that passes
    nothing from its first start states), and then the wrapped sampler's."""

    inner: object
    refuse: int
    calls: int = 0
    name: str = "refuses-first-calls"

    def __call__(self, key, scene, roles, states):
        self.calls += 1
        out = self.inner(key, scene, roles, states)
        return out if self.calls > self.refuse else out._replace(
            valid=jax.numpy.zeros_like(out.valid))


def test_a_step_that_passes_nothing_draws_the_step_before_it_again():
    from mjx_tamp.samplers import ContactSampler, GraspSampler, PlacementSampler
    from mjx_tamp.symbolic import SlotKind

    problem = envs.make("center_of_mass", None, 0)
    macro = reference_macro("center_of_mass")
    op = ground_op(macro.to_schema(basis_schemas()), (problem.roles["object"],
                                                      problem.roles["block"]))
    results = {}
    for backtracks in (0, 1):
        cfg = dataclasses.replace(CONFIG, particles=8, rounds=3, first_batch=2, survivors=1,
                                  backtracks=backtracks)
        place = RefusesFirstCalls(PlacementSampler(n=8), refuse=cfg.rounds)
        generic = {SlotKind.GRASP: GraspSampler(n=8), SlotKind.PLACEMENT: place,
                   SlotKind.CONTACT: ContactSampler(n=8)}
        planner = Planner(problem.scene, cfg, {"generic": generic})
        results[backtracks] = planner.solve_skeleton(problem.state, problem.goal, [op], [macro])
    assert not results[0].success  # the try ends where the placement passed nothing
    result = results[1]
    assert result.success, result.message
    grasp, placement = result.accounting[0]
    assert placement.failed_runs == 1 and placement.rounds > 3  # 3 refused, then passed
    assert placement.runs == 2 and grasp.runs == 2 and grasp.failed_runs == 0
    assert grasp.rounds >= 2  # drawn again after the failure
    assert replay_plan(problem.scene, problem.state, result.steps).reaches(problem.goal)
    with pytest.raises(ConfigError, match="backtracks"):
        PlannerConfig(backtracks=-1)


def _try(*survived):
    return [OpStats(f"step{k}", "generic", survived=n) for k, n in enumerate(survived)]


def test_a_first_batch_rolls_out_few_and_doubles_up_to_the_particles():
    problem = envs.make("center_of_mass", None, 0)
    macro = reference_macro("center_of_mass")
    cfg = dataclasses.replace(CONFIG, particles=8, max_skeletons=1, grow_skeletons=False)
    runs = {}
    for first in (None, 2):
        result = Planner(problem.scene, dataclasses.replace(cfg, first_batch=first)).solve(
            problem.state, problem.goal, [macro])
        assert result.success, result.message
        replay = replay_plan(problem.scene, problem.state, result.steps)
        assert replay.reaches(problem.goal), sorted(map(str, replay.atoms))
        runs[first] = [op for attempt in result.accounting for op in attempt]
    for first, ops in runs.items():
        widths = [8 if first is None else min(8, first << r) for r in range(6)]
        for op in ops:
            assert 0 < op.rolled_out <= sum(widths[:op.rounds]), (first, op)
    # on this instance the whole solve rolls out fewer (12 against 37 when written); a single
    # operator may not: its two rounds of 2 and 4 can roll out more than 5 of a round of 8
    assert sum(op.rolled_out for op in runs[2]) < sum(op.rolled_out for op in runs[None])


def test_an_operator_stops_at_its_survivors():
    problem = envs.make("center_of_mass", None, 0)
    cfg = dataclasses.replace(CONFIG, particles=8, max_skeletons=1, grow_skeletons=False,
                              first_batch=2, survivors=1)
    result = Planner(problem.scene, cfg).solve(problem.state, problem.goal,
                                               [reference_macro("center_of_mass")])
    assert result.success, result.message
    assert replay_plan(problem.scene, problem.state, result.steps).reaches(problem.goal)
    for op in result.accounting[-1]:
        # rounds stop at the first that passes one: the earlier rounds passed none
        assert 1 <= op.survived <= min(8, 2 << (op.rounds - 1)), op


def test_a_skeletons_tries_keep_the_variant_that_got_furthest():
    untried = success_estimate([], 4)
    assert untried == pytest.approx(1 / 16)
    # failed at its first or second step: another variant is worth a try first
    assert success_estimate([_try(0)], 4) < untried
    assert success_estimate([_try(5, 0)], 4) < untried
    # failed at its third or last step: try it again
    assert success_estimate([_try(5, 3, 0)], 4) > untried
    assert success_estimate([_try(8, 4, 4, 0)], 4) > success_estimate([_try(8, 4, 0)], 4)
    # ever more tries that fail at the last step wear it down below an untried variant
    assert success_estimate([_try(8, 4, 4, 0)] * 12, 4) < untried


def test_a_variant_keeps_the_next_try_only_after_failing_at_its_last_step():
    assert next_variant([[], [], []], 4, None) == 0  # the first try: the skeleton as found
    near_miss, early = _try(8, 4, 4, 0), _try(8, 0)
    assert next_variant([[near_miss], [], []], 4, 0) == 0
    # failed before its last step: the best of the others, even though its own estimate
    # (it got far once) is higher than theirs
    tries = [[near_miss, early], [], []]
    assert success_estimate(tries[0], 4) > success_estimate([], 4)
    assert next_variant(tries, 4, 0) == 1
    assert next_variant([[near_miss, early], [early], []], 4, 1) == 0
    assert next_variant([[early]], 4, 0) == 0  # a skeleton with one variant keeps it


def test_a_skeleton_that_lost_a_later_step_is_tried_again_before_new_or_failing_ones():
    # the edge_lever case: a 6-step composition passed its push and lost the grasp after it;
    # two 3-step skeletons failed at their first step, one is untried
    lost_late, early = _try(3, 0), _try(0)
    tries, n_steps, untrained = [[lost_late], [early], [early], []], [6, 3, 3, 3], [0] * 4
    assert next_skeleton(tries, n_steps, untrained) == (0, True)
    # tried again, it got no further: now the untried one, then the one failed least often
    tries[0].append(_try(2, 0))
    assert next_skeleton(tries, n_steps, untrained) == (3, True)
    tries[3].append(_try(0))
    tries[1].append(_try(0))
    assert next_skeleton(tries, n_steps, untrained) == (0, False)  # passed a step: best odds
    tries[0].append(_try(0))
    assert next_skeleton(tries, n_steps, untrained) == (2, False)
    # among untried skeletons, the fewest untrained steps first, then the order found
    assert next_skeleton([[], [], []], [3, 3, 3], [1, 0, 0]) == (1, True)
    # the one retried got further this time: it keeps the next try
    assert next_skeleton([[_try(2, 0), _try(2, 2, 0)], []], [4, 4], [0, 0]) == (0, True)


def test_bad_input_is_refused():
    with pytest.raises(ConfigError, match="particles"):
        PlannerConfig(particles=0)
    for bad in (0, 9, 2.0, True):
        with pytest.raises(ConfigError, match="first_batch"):
            PlannerConfig(particles=8, first_batch=bad)
        with pytest.raises(ConfigError, match="survivors"):
            PlannerConfig(particles=8, survivors=bad)
    problem = envs.make("hook", None, 0)
    planner = Planner(problem.scene, CONFIG)
    with pytest.raises(PlanningError, match="qpos"):
        planner.solve(type(problem.state)(problem.state.qpos[:5], problem.state.qvel),
                      problem.goal)


def test_a_state_the_arm_holds_up_does_not_stand_without_it():
    """The slope teacher's end state (stick across the slope, cube against it, hand empty)
    stands by itself; with the stick moved off to the table the same cube slides down once the
    arm is gone, so its on(cube, slope) does not count, even though nothing touches the hand."""
    from envs.teachers import demonstrate

    _, run = demonstrate("slope_blocker")
    scene, end = run.problem.scene, run.state
    atoms = abstract(scene, end)[0]
    assert hand_empty() in atoms and on("cube", "slope") in atoms
    assert stands_without_the_arm(scene, end, atoms)
    qpos = np.array(end.qpos)
    adr = scene.object_qpos_adr[scene.object_index("wooden_stick")]
    qpos[adr:adr + 3] = (0.3, -0.4, 0.05)  # on the table, far from the slope
    qpos[adr + 3:adr + 7] = (1.0, 0.0, 0.0, 0.0)
    alone = State(qpos, np.zeros_like(np.asarray(end.qvel)))
    assert on("cube", "slope") in abstract(scene, alone)[0]  # at this instant it still rests
    assert not stands_without_the_arm(scene, alone, abstract(scene, alone)[0])


def test_a_push_must_leave_its_target_graspable_with_the_hand_free():
    """The check behind a push's claim graspable(target): the cube in the tunnel has no valid
    grasp; pushed out of the far mouth it has; a held tool lying across it blocks every grasp
    unless it is named as held (it will be put down first)."""
    from mjx_tamp.samplers import GraspSampler

    problem = envs.make("poke", "wooden_stick", 0)
    scene = problem.scene
    planner = Planner(scene, CONFIG)
    out = problem.state.qpos.copy()
    for name, pos in (("target", (0.55, 0.32, 0.025)), ("wooden_stick", (0.55, 0.32, 0.058))):
        adr = scene.object_qpos_adr[scene.object_index(name)]
        out[adr:adr + 7] = (*pos, 1.0, 0.0, 0.0, 0.0)
    across = out.copy()  # the stick (along x) lies across the cube's top
    clear = out.copy()
    adr = scene.object_qpos_adr[scene.object_index("wooden_stick")]
    clear[adr:adr + 3] = problem.state.qpos[adr:adr + 3]
    qpos = np.stack([problem.state.qpos, clear, across, across])
    home = problem.state.qpos[scene.arm_qpos_adr]
    sampler = GraspSampler(n=32)
    states = State(qpos, np.zeros((4, scene.nv)))
    key = jax.random.PRNGKey(0)
    free = planner.proposer.graspable_in(key, states, "target", sampler, home)
    held = planner.proposer.graspable_in(key, states, "target", sampler, home,
                                         ("wooden_stick",))
    assert free.tolist()[:3] == [False, True, False]
    assert held.tolist() == [False, True, True, True]
