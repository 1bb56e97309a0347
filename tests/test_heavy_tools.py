"""A heavy tool held near the end of its handle stays in the fingers through a pull.

MuJoCo's soft friction lets a contact under a steady tangential load creep. With the default
contact impedance on the finger pads, a 550 g hook held 16 cm from its centre of mass (the hook
needs its head out of reach of the hand) slid out of the fingers in every learned pull; the
pads' own impedance (``panda.PAD_SOLIMP``) keeps it (docs/simulation.md).
"""

from __future__ import annotations

import mjx_tamp  # noqa: F401  (first: it chooses MuJoCo's GL backend)

# isort: split

import numpy as np

import envs
from learn.library import mechanism_macros
from mjx_tamp.geometry import Shape, box
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.probe import SURVIVED, parse_skeleton, probe_steps
from mjx_tamp.robot import panda


def heavy_hook() -> Shape:
    """A steel hook: a 32 cm handle and a 12 cm head, 3.4 cm wide, 550 g."""
    return Shape("steel_hook", (
        box((0.16, 0.017, 0.012)),
        box((0.017, 0.06, 0.012), pos=(0.143, 0.043, 0.0)),
    ), mass=0.55, friction=0.55)


def test_the_pads_contacts_are_stiffer_than_the_default():
    problem = envs.make("hook", "l_stick", 0)
    m, scene = problem.scene.model, problem.scene
    for g in (scene.left_finger_geom, scene.right_finger_geom):
        assert tuple(m.geom_solimp[g, :3]) == panda.PAD_SOLIMP
        assert m.geom_solmix[g] == panda.PAD_SOLMIX


def test_a_heavy_hook_held_at_its_handle_stays_in_hand_through_the_pull():
    problem = envs.make("hook", heavy_hook(), 0)
    macros, samplers = mechanism_macros("hook", True, 64)
    expanded = parse_skeleton("hook(steel_hook, target, table)", problem.scene, macros)
    steps, names = [op for op, _ in expanded], [n for _, n in expanded]
    planner = Planner(problem.scene, PlannerConfig(particles=16, candidates=64, seed=0),
                      samplers)
    grasp, pull = probe_steps(planner, problem.state, steps[:2], 0, 24, names[:2])
    assert grasp.survived >= 4, grasp.outcomes
    assert len(pull.outcomes) >= 8
    # the pulls that did their job: the target came within reach, the tool still in hand
    # (with MuJoCo's default pad impedance: none of them)
    assert sum(o == SURVIVED for o in pull.outcomes) >= 3, pull.outcomes
    assert np.isfinite(pull.moved_m).all()
