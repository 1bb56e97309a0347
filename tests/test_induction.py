"""Mechanism induction from the shipped demonstrations, refusal of inconsistent recordings, and a
fresh teacher run that still reaches its goal."""

from __future__ import annotations

import mjx_tamp  # noqa: F401  (first: it chooses MuJoCo's GL backend)

# isort: split

import dataclasses

import numpy as np
import pytest

import envs
from envs import demos, teachers
from envs.macros import reference_macro
from learn import induction
from learn.induction import InductionError
from mjx_tamp.robot.control import CLOSED
from mjx_tamp.sim.recording import Recording
from mjx_tamp.symbolic import abstract

STRIDE = 2


@pytest.fixture(scope="module", params=envs.ALL)
def shipped(request):
    name = request.param
    if not demos.demo_path(name).exists():
        pytest.fail(f"no shipped demonstration for {name}: run `python -m envs.demos {name}`")
    rec, problem = demos.load(name)
    return name, rec, problem


def test_shipped_demo_is_small_and_labelled(shipped):
    name, rec, problem = shipped
    assert demos.demo_path(name).stat().st_size < 2_000_000
    assert rec.qpos.dtype == np.float32 and rec.qpos.shape[1] == problem.scene.nq
    assert {k: rec.header[k] for k in ("env", "variant", "seed", "jitter")} == {
        "env": name, "variant": envs.variants(name)[0], "seed": 0, "jitter": 0}


def test_shipped_demo_reaches_the_goal(shipped):
    name, rec, problem = shipped
    final = abstract(problem.scene, _state(rec, -1))[0]
    assert problem.goal <= final, f"{name}: the demonstration ends in {sorted(map(str, final))}"


def test_induction_recovers_the_reference_macro(shipped):
    name, rec, problem = shipped
    ops = induction.segment(problem.scene, rec, STRIDE)
    macro = induction.lift(name, problem.scene, ops)
    assert induction.canonical(macro) == induction.canonical(reference_macro(name)), \
        f"{name}: induced {[(o, a) for o, a, _ in ops]}"
    # it names the environment's own objects in their roles
    roles = {a for _, args, _ in ops for a in args}
    assert set(problem.roles.values()) & roles


def test_induced_macro_round_trips_through_json(tmp_path):
    rec, problem = demos.load("edge")
    macro = induction.induce("edge", problem.scene, rec)
    back = induction.load_macro(induction.save_macro(macro, tmp_path / "edge.json"))
    assert back == macro


def _state(rec: Recording, i: int):
    from mjx_tamp.sim.state import State

    return State(np.asarray(rec.qpos[i], np.float64), np.asarray(rec.qvel[i], np.float64))


def _with(rec: Recording, **fields) -> Recording:
    return dataclasses.replace(rec, **fields)


def test_shuffled_frames_are_refused():
    rec, problem = demos.load("edge")
    order = np.random.default_rng(0).permutation(len(rec))
    bad = _with(rec, qpos=rec.qpos[order], qvel=rec.qvel[order], grip=rec.grip[order])
    with pytest.raises(InductionError, match="not consecutive"):
        induction.induce("edge", problem.scene, bad)


def test_recording_where_nothing_happens_is_refused():
    rec, problem = demos.load("edge")
    n = 100  # the arm leaving home: no contact yet
    bad = _with(rec, qpos=rec.qpos[:n], qvel=rec.qvel[:n], grip=rec.grip[:n])
    with pytest.raises(InductionError, match="no contact-mode change"):
        induction.induce("edge", problem.scene, bad)
    with pytest.raises(InductionError, match="fewer than two frames"):
        induction.induce("edge", problem.scene, _with(rec, qpos=rec.qpos[:1],
                                                       qvel=rec.qvel[:1], grip=rec.grip[:1]))


def test_object_leaving_a_closed_gripper_is_refused():
    rec, problem = demos.load("center_of_mass")
    grip = rec.grip.copy()
    first_closed = int(np.argmax(grip < induction.CLOSED_BELOW))
    grip[first_closed:] = CLOSED  # the command never opens, yet the plate ends on the block
    with pytest.raises(InductionError, match="left the gripper while it was commanded closed"):
        induction.induce("center_of_mass", problem.scene, _with(rec, grip=grip))


def test_object_vanishing_from_a_closed_gripper_is_refused():
    rec, problem = demos.load("hook")
    qpos = rec.qpos.copy()
    k = int(np.argmax(rec.grip < induction.CLOSED_BELOW)) + 300  # the tool in the hand
    adr = problem.scene.object_qpos_adr[problem.scene.object_index("l_stick")]
    qpos[k:, adr] += 0.5  # gone from the gripper between two frames
    with pytest.raises(InductionError, match="l_stick moves at .* m/s"):
        induction.induce("hook", problem.scene, _with(rec, qpos=qpos))


def test_recording_from_another_scene_is_refused():
    rec, _ = demos.load("hook")
    edge = demos.load("edge")[1]
    with pytest.raises(InductionError, match="another scene"):
        induction.induce("hook", edge.scene, rec)


def test_fresh_teacher_run_reaches_the_goal():
    rec, run = teachers.demonstrate("edge")
    problem = run.problem
    assert problem.goal <= run.atoms()
    macro = induction.induce("edge", problem.scene, rec)
    assert induction.canonical(macro) == induction.canonical(reference_macro("edge"))
