"""The MJX and native backends agree, operator by operator, in every environment.

The samples are the scripted teachers' steps (:mod:`envs.teachers`): each environment's
mechanism performed once, 2-6 operator calls of every basis kind among them, including the
contact-rich ones (the edge push, the hook's pull, the poke, the lever's weight drop). Each call
starts from the state the teacher's native run reached before it, so errors do not accumulate;
both backends roll it out (its program padded to the environment's longest, so one MJX compile
serves the environment) and must agree on the failure reason, on the end positions of all objects
within :data:`POS_TOL`, and on the contact-mode atoms.

The edge push differs most (the plate slides 20 cm over the table, float32 against float64):
it is what :data:`POS_TOL` leaves room for.
"""

import dataclasses
import functools

import numpy as np
import pytest

import envs
from envs.teachers import demonstrate
from mjx_tamp.sim.rollout import rollout
from mjx_tamp.symbolic.operators import OpKind

POS_TOL = 0.02  # m, as in test_rollout: float32 MJX vs float64 native after contact
KEY_PREDS = ("holding", "hand-empty", "on")
BASIS_KINDS = set(OpKind) - {OpKind.MACRO}


@functools.cache
def teacher_run(env: str):
    """The teacher's demonstration of ``env`` (simulated once per process, shared by tests)."""
    return demonstrate(env)[1]


def key_atoms(atoms) -> set:
    return {a for a in atoms if a.pred.value in KEY_PREDS}


@pytest.mark.slow
@pytest.mark.parametrize("env", envs.ALL)
def test_teacher_steps_agree_between_backends(env):
    run = teacher_run(env)
    scene = run.problem.scene
    n_wp = max(c.program.n_waypoints for c in run.calls)
    for i, call in enumerate(run.calls):
        call = dataclasses.replace(call, program=call.program.padded(n_wp))
        nat = rollout(scene, call, backend="mujoco")
        mjx_ = rollout(scene, call, backend="mjx", chunk=2, progress=False)
        step = f"{env} step {i} ({call.kind.name} {call.obj or ''})"
        assert nat.reasons() == mjx_.reasons(), (step, nat.reasons(), mjx_.reasons())
        assert nat.ok.all(), (step, nat.reasons())
        for obj in scene.object_names:
            a, _ = scene.object_pose(nat.state.qpos[0], obj)
            b, _ = scene.object_pose(mjx_.state.qpos[0], obj)
            assert np.abs(a - b).max() < POS_TOL, (step, obj, a, b)
        assert key_atoms(nat.atoms[0]) == key_atoms(mjx_.atoms[0]), (
            step, sorted(map(str, key_atoms(nat.atoms[0]) ^ key_atoms(mjx_.atoms[0]))))


@pytest.mark.slow
def test_the_teachers_cover_every_operator_kind():
    """The agreement tests compare every basis operator kind: the teachers use each."""
    seen = {call.kind for env in envs.ALL for call in teacher_run(env).calls}
    assert seen == BASIS_KINDS, sorted(k.name for k in BASIS_KINDS - seen)
