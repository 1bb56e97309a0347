"""Composite tasks: their physical premises, the composition the skeleton search finds over all
six induced mechanisms, and (slow) a solve with the learned mechanisms that replays to the goal."""

import itertools

import numpy as np
import pytest

import envs
from learn.library import mechanism_macros
from mjx_tamp.planner import (
    Planner,
    PlannerConfig,
    _distinct,
    by_basis_steps,
    expand,
    sampler_variants,
    untrained_steps,
)
from mjx_tamp.playback import replay_plan
from mjx_tamp.symbolic import (
    Pred,
    basis_schemas,
    ground_all,
    macro_parts,
    object_types,
    skeletons,
    symbolic_state,
)

BASIS = basis_schemas()
CONFIG = PlannerConfig(particles=32, budget=8_000, backend="mujoco", seed=0)

# The composition each task needs, as its basis steps (schema and arguments).
EXPECTED = {
    "edge_lever": ["push(calculator, table)", "grasp(calculator)", "place(calculator, board)",
                   "grasp(board)"],
    "hook_center_of_mass": ["grasp(l_stick)", "move-with-contact(l_stick, target, table)",
                            "place(l_stick, table)", "grasp(target)", "place(target, block)"],
    "poke_slope_blocker": ["grasp(wooden_stick)",
                           "move-with-contact(wooden_stick, target, table)",
                           "place(wooden_stick, table)", "grasp(wooden_stick)",
                           "place(wooden_stick, slope)", "grasp(target)",
                           "place(target, slope)"],
}


@pytest.fixture(scope="module")
def problems():
    return {name: envs.make(name, None, 0) for name in envs.COMPOSITES}


@pytest.fixture(scope="module")
def initial(problems):
    return {name: Planner(p.scene, CONFIG).initial_atoms(p.state) for name, p in problems.items()}


def test_the_composites_use_every_mechanism():
    used = [m for name in envs.COMPOSITES for m in envs.mechanisms_of(name)]
    assert sorted(used) == sorted(envs.ALL)
    for name in envs.COMPOSITES:
        assert len(set(envs.mechanisms_of(name))) >= 2


def _held_back(atoms, obj):
    return {p for p in (Pred.REACHABLE, Pred.GRASPABLE)
            if not any(a.pred is p and a.args == (obj,) for a in atoms)}


def test_each_task_starts_where_no_single_mechanism_suffices(initial):
    # out of reach (hence not graspable) until a tool pulls it in
    assert _held_back(initial["hook_center_of_mass"], "target") == {Pred.REACHABLE,
                                                                   Pred.GRASPABLE}
    # within reach but inside the tunnel: no grasp passes the checks
    assert _held_back(initial["poke_slope_blocker"], "target") == {Pred.GRASPABLE}
    # the flat weight and the resting board: neither can be grasped
    assert _held_back(initial["edge_lever"], "calculator") == {Pred.GRASPABLE}
    assert _held_back(initial["edge_lever"], "board") == {Pred.GRASPABLE}
    # the tools themselves can be taken
    assert not _held_back(initial["hook_center_of_mass"], "l_stick")
    assert not _held_back(initial["poke_slope_blocker"], "wooden_stick")


def _compositions(p, macros, atoms):
    """(the distinct skeletons over the basis operators and ``macros`` with their parts, from
    ``atoms`` to ``p``'s goal, shortest first, each with its basis steps; those macros by name;
    the ground operators)."""
    macros = list(macros) + [q for m in macros for q in macro_parts(m, BASIS)]
    table = {m.name: m for m in macros}
    ops = ground_all(list(BASIS.values()) + [m.to_schema(BASIS) for m in macros],
                     object_types(p.scene))
    init = symbolic_state(atoms)
    gen = ((s, [str(op) for o in s for op, _ in expand(o, table, BASIS)])
           for s in _distinct(skeletons(init, p.goal, ops, 4), init, table, BASIS))
    return gen, table, ops


@pytest.mark.parametrize("name", envs.COMPOSITES)
def test_the_search_over_six_mechanisms_finds_the_composition(name, problems, initial):
    p = problems[name]
    macros, _ = mechanism_macros(name)
    assert {m.name for m in macros} == set(envs.ALL)
    gen, _, _ = _compositions(p, macros, initial[name])
    found, steps = zip(*itertools.islice(gen, CONFIG.max_skeletons), strict=True)
    assert EXPECTED[name] in steps, "\n".join(" -> ".join(map(str, s)) for s in found)
    hit = found[steps.index(EXPECTED[name])]
    mechanisms = {o.schema.name.split("[")[0] for o in hit} & set(envs.ALL)
    assert mechanisms, "the composition is made of the induced mechanisms"


@pytest.mark.parametrize("learned", [False, True])
def test_one_skeleton_carries_every_mechanism_with_its_steps(problems, initial, learned):
    # the poke's push out of the tunnel and the hook's pull are the same basis steps: with
    # learned samplers the composition's tries take both, as variants of one skeleton (not two
    # skeletons far apart in the search's order); with generic ones they are one and the same
    name = "poke_slope_blocker"
    p = problems[name]
    gen, table, ops = _compositions(p, mechanism_macros(name, learned=learned)[0],
                                    initial[name])
    hit = next(s for s, steps in gen if steps == EXPECTED[name])
    variants = sampler_variants(hit, by_basis_steps(ops, table, BASIS), table, BASIS)
    for v in variants:
        assert [str(op) for o in v for op, _ in expand(o, table, BASIS)] == EXPECTED[name]
    if learned:
        assert {"hook[:3]", "poke[:3]"} <= {v[0].schema.name for v in variants}, variants
    else:
        assert len(variants) == 1, variants


def test_a_suffix_needs_what_its_prefix_put_in_place():
    parts = {q.name: q for m in mechanism_macros("poke_slope_blocker")[0]
             for q in macro_parts(m, BASIS)}
    last = parts["slope_blocker[3:]"]
    assert [str(lit) for lit in last.context] == ["(on ?wooden_stick ?slope)"]
    assert "(on ?wooden_stick ?slope)" in map(str, last.to_schema(BASIS).pre)
    for name in ("hook[1:]", "poke[1:]", "lever[1:]", "center_of_mass[1:]", "slope_blocker[1:]"):
        assert parts[name].context == (), name  # after their first grasp: nothing put anywhere


def test_variants_apply_in_turn_and_count_objects_their_samplers_never_saw(problems, initial):
    name = "poke_slope_blocker"
    macros, samplers = mechanism_macros(name, learned=True)
    gen, table, ops = _compositions(problems[name], macros, initial[name])
    found = dict((tuple(steps), s) for s, steps in itertools.islice(gen, 8))
    # out of the tunnel, then onto the slope with no blocker there
    doomed = found[tuple(EXPECTED[name][:3]) + ("grasp(target)", "place(target, slope)")]
    by_steps, init = by_basis_steps(ops, table, BASIS), symbolic_state(initial[name])
    assert any(v[-1].schema.name == "slope_blocker[3:]"
               for v in sampler_variants(doomed, by_steps, table, BASIS))
    # ... but not where the stick is not yet on the slope
    variants = sampler_variants(doomed, by_steps, table, BASIS, samplers=samplers, init=init)
    assert "slope_blocker[3:]" not in {v[-1].schema.name for v in variants}, variants
    # the L-stick-trained hook on the wooden stick (grasp, pull, put down) and
    # center_of_mass's placement of the cube: objects their samplers never saw
    assert [str(o) for o in variants[0]][0].startswith("poke(")
    assert untrained_steps(variants[0], table, BASIS, samplers) == 1
    hooked = next(v for v in variants if v[0].schema.name == "hook")
    assert untrained_steps(hooked, table, BASIS, samplers) >= 3  # its grasp, pull, put-down
    composition = found[tuple(EXPECTED[name])]
    best = sampler_variants(composition, by_steps, table, BASIS, samplers=samplers,
                            init=init)[0]
    assert best[0].schema.name == "poke[:3]"
    assert untrained_steps(best, table, BASIS, samplers) == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", envs.COMPOSITES)
def test_a_composite_is_solved_with_learned_mechanisms_and_replays(name, problems):
    p = problems[name]
    macros, samplers = mechanism_macros(name, learned=True)
    result = Planner(p.scene, CONFIG, samplers).solve(p.state, p.goal, macros)
    assert result.success, result.message
    assert [s.op for s in result.steps] == EXPECTED[name], result.skeleton
    # found at the first or second try, before the skeletons whose learned steps meet
    # objects their samplers never saw
    assert result.skeletons_tried.index(result.skeleton) <= 1, result.skeletons_tried
    learned = {s.sampler for s in result.steps} - {"generic"}
    assert learned, "some step drew from a learned sampler"
    replay = replay_plan(p.scene, p.state, result.steps)
    assert replay.reaches(p.goal), sorted(map(str, replay.atoms))
    assert np.isfinite(replay.end_state.qpos).all()
