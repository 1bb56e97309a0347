"""Operators, macros and skeleton search on toy and real problems."""

import itertools

import pytest

import envs
from envs.macros import REFERENCE_MACROS, reference_macro
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.symbolic import (
    Lit,
    Macro,
    ObjType,
    Pred,
    Step,
    basis_schemas,
    graspable,
    ground_all,
    h_add,
    h_max,
    h_zero,
    hand_empty,
    holding,
    object_types,
    on,
    reachable,
    skeletons,
    symbolic_state,
)

BASIS = basis_schemas()
TOY_OBJECTS = {ObjType.MOVABLE: ("a", "b"), ObjType.TOOL: ("a", "b"),
               ObjType.SUPPORT: ("table", "a", "b"), ObjType.GRIPPER: ("gripper",)}


def replay(init, path):
    state = init
    for op in path:
        assert op.applicable(state), f"{op} yielded while inapplicable"
        state = op.apply(state)
    return state


REACH = frozenset({reachable("a"), reachable("b"), graspable("a"), graspable("b")})


def test_strips_semantics_with_wildcard_deletes():
    ops = {str(o): o for o in ground_all(BASIS.values(), TOY_OBJECTS)}
    s0 = frozenset({hand_empty(), on("a", "table"), on("b", "table")}) | REACH
    grasp = ops["grasp(a)"]
    assert grasp.applicable(s0)
    s1 = grasp.apply(s0)
    assert s1 == frozenset({holding("a"), on("b", "table")}) | REACH
    assert not ops["grasp(b)"].applicable(s1)
    s2 = ops["place(a, b)"].apply(s1)
    assert s2 == frozenset({hand_empty(), on("a", "b"), on("b", "table")}) | REACH
    # no object is its own support, and grounding never binds two roles to one movable
    assert "place(a, a)" not in ops and "move-with-contact(a, a, table)" not in ops


@pytest.mark.parametrize("heuristic", [h_zero, h_max, h_add])
def test_toy_stack_finds_the_shortest_skeleton_first(heuristic):
    s0 = frozenset({hand_empty(), on("a", "table"), on("b", "table")}) | REACH
    goal = frozenset({on("a", "b"), hand_empty()})
    ops = ground_all([BASIS["grasp"], BASIS["place"]], TOY_OBJECTS)
    first = next(skeletons(s0, goal, ops, max_length=4, heuristic=heuristic))
    assert [str(o) for o in first] == ["grasp(a)", "place(a, b)"]


def test_skeletons_come_shortest_first_and_are_applicable():
    s0 = frozenset({hand_empty(), on("a", "table"), on("b", "table")}) | REACH
    goal = frozenset({on("a", "b"), on("b", "table")})
    ops = ground_all(BASIS.values(), TOY_OBJECTS)
    paths = list(itertools.islice(skeletons(s0, goal, ops, max_length=4), 50))
    assert paths and [len(p) for p in paths] == sorted(len(p) for p in paths)
    for p in paths:
        assert goal <= replay(s0, p)
    assert len(set(paths)) == len(paths)


def test_an_object_out_of_reach_is_first_pulled_in_with_a_tool():
    s0 = frozenset({hand_empty(), on("a", "table"), on("b", "table"), reachable("a"),
                    graspable("a")})
    goal = frozenset({holding("b")})
    ops = ground_all(BASIS.values(), TOY_OBJECTS)
    paths = list(itertools.islice(skeletons(s0, goal, ops, max_length=4), 20))
    assert [str(o) for o in paths[0]] == ["grasp(a)", "move-with-contact(a, b, table)",
                                          "place(a, table)", "grasp(b)"]
    assert all(len(p) == 4 for p in paths)  # nothing shorter grasps what is out of reach
    for p in paths:
        assert goal <= replay(s0, p)


def test_unreachable_goal_yields_nothing():
    s0 = frozenset({hand_empty(), on("a", "table")})
    goal = frozenset({on("a", "floor")})  # no operator can produce it
    ops = ground_all(BASIS.values(), TOY_OBJECTS)
    assert list(skeletons(s0, goal, ops, max_length=5)) == []
    with pytest.raises(ConfigError, match="max_length"):
        next(skeletons(s0, goal, ops, max_length=0))


def test_macro_composes_its_steps():
    hook = reference_macro("hook").to_schema(BASIS)
    assert set(map(str, hook.pre)) == {"(hand-empty)", "(on ?target ?support)",
                                       "(reachable ?tool)", "(graspable ?tool)"}
    assert set(map(str, hook.add)) == {"(on ?tool ?support)", "(holding ?target)",
                                       "(reachable ?target)", "(reachable ?tool)",
                                       "(graspable ?target)", "(graspable ?tool)"}
    # what the mechanism itself brings about is not asked of its user: the lever's board
    # need not be graspable beforehand, its weight must
    lever = reference_macro("lever").to_schema(BASIS)
    assert "(graspable ?weight)" in set(map(str, lever.pre))
    assert "(graspable ?board)" not in set(map(str, lever.pre))
    bad = Macro("bad", (("?o", ObjType.MOVABLE), ("?s", ObjType.SUPPORT)),
                (Step("grasp", ("?o",)), Step("push", ("?o", "?s"))))
    with pytest.raises(ConfigError, match="earlier step deletes"):
        bad.to_schema(BASIS)
    with pytest.raises(UnknownNameError, match="basis operator"):
        Macro("m", (), (Step("fly", ()),)).to_schema(BASIS)
    with pytest.raises(ConfigError, match="unbound"):
        type(hook)("x", hook.kind, (), (Lit(Pred.HOLDING, ("?o",)),), (), ())


# The macro skeleton each environment's mechanism needs, as the search must find it.
EXPECTED = {
    "edge": "edge(plate, table)",
    "hook": "hook(l_stick, target, table)",
    "lever": "lever(box, board)",
    "poke": "poke(wooden_stick, target, table)",
    "center_of_mass": "center_of_mass(plate, block)",
    "slope_blocker": "slope_blocker(wooden_stick, cube, slope)",
}
# The shortest skeleton of basis operators only: what the symbolic layer knows (a push may make
# its target graspable; a tool may bring its target within reach), not what physics allows.
EXPECTED_BASIS = {
    "edge": ["push(plate, table)", "grasp(plate)"],
    "hook": ["grasp(l_stick)", "move-with-contact(l_stick, target, table)",
             "place(l_stick, table)", "grasp(target)"],
    "lever": ["push(board, fulcrum)", "grasp(board)"],
    "poke": ["push(target, table)", "grasp(target)"],
    "center_of_mass": ["grasp(plate)", "place(plate, block)"],
    "slope_blocker": ["grasp(cube)", "place(cube, slope)"],
}


@pytest.fixture(scope="module")
def initial_atoms():
    from mjx_tamp.planner import Planner

    out = {}
    for name in envs.ALL:
        p = envs.make(name)
        out[name] = (p, symbolic_state(Planner(p.scene).initial_atoms(p.state)))
    return out


def test_graspable_holds_where_a_generic_grasp_passes_the_checks(initial_atoms):
    def held(name):
        return {a.args[0] for a in initial_atoms[name][1] if a.pred is Pred.GRASPABLE}

    assert held("edge") == set()  # flat on the table
    assert held("hook") == {"l_stick"}  # the target is out of reach
    assert held("lever") == {"box"}  # the resting board
    assert held("poke") == {"wooden_stick"}  # the cube in the tunnel
    assert held("center_of_mass") == {"plate"}
    assert held("slope_blocker") == {"wooden_stick", "cube"}


@pytest.mark.parametrize("name", envs.ALL)
def test_real_problems_yield_the_known_skeletons(name, initial_atoms):
    p, init = initial_atoms[name]
    objs = object_types(p.scene)
    basis_ops = ground_all(BASIS.values(), objs)
    first = next(skeletons(init, p.goal, basis_ops, max_length=4))
    assert [str(o) for o in first] == EXPECTED_BASIS[name]
    macro = REFERENCE_MACROS[name].to_schema(BASIS)
    ops = basis_ops + ground_all([macro], objs)
    shortest = [s for s in itertools.islice(skeletons(init, p.goal, ops, max_length=4), 10)
                if len(s) == 1]
    assert EXPECTED[name] in [str(s[0]) for s in shortest]
    for s in shortest:
        assert p.goal <= replay(init, s)


def test_an_object_touching_the_empty_hand_is_leaning_on_it():
    import numpy as np

    from mjx_tamp.planner import _effects_hold
    from mjx_tamp.sim.state import State
    from mjx_tamp.symbolic import in_contact, leaning_on_hand

    objects = ("cube", "wooden_stick")
    propped = frozenset({hand_empty(), on("cube", "slope"), in_contact("cube", "gripper"),
                         in_contact("gripper", "wooden_stick"), in_contact("gripper", "table"),
                         in_contact("gripper", "slope")})
    assert leaning_on_hand(propped, objects) == ("cube", "wooden_stick")  # not table or slope
    assert leaning_on_hand(propped - {in_contact("cube", "gripper"),
                                      in_contact("gripper", "wooden_stick")}, objects) == ()
    held = frozenset({holding("cube"), in_contact("cube", "gripper")})
    assert leaning_on_hand(held, objects) == ()  # a held object touches the hand by definition

    # The planner does not count a place whose object rests on the open hand.
    problem = envs.make("slope_blocker", None, 0)
    place = next(op for op in ground_all(list(basis_schemas().values()),
                                         object_types(problem.scene))
                 if str(op) == "place(cube, slope)")
    before = frozenset({holding("cube"), reachable("cube"), on("wooden_stick", "slope")})
    after = propped - {in_contact("gripper", "wooden_stick")} | {reachable("cube"),
                                                                 on("wooden_stick", "slope")}
    q = problem.state.qpos
    end = State(q, np.zeros(problem.scene.nv))
    assert not _effects_hold(place, before, after, q, end, problem.scene)
    # Without the contact nothing leans on the hand; then the claimed rest must survive the
    # arm's leaving, and in this state (the cube on the table) on(cube, slope) does not.
    assert not _effects_hold(place, before, after - {in_contact("cube", "gripper")}, q, end,
                             problem.scene)
