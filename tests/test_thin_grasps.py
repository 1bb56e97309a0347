"""Thin tools lying on the table: G's raised grasps, and that they hold in simulation.

A grasp at its antipodal pair's midpoint puts the finger tips TIP_REACH (5 mm) below the pair,
so no midpoint grasp of a flat bar thinner than about 12 mm clears the table. A raised grasp
backs the TCP off along the approach while the pads still hold MIN_GRIP_DEPTH of the object:
bars from CLEARANCE + MIN_GRIP_DEPTH (7 mm) up become graspable, thinner ones (the 6 mm caliper,
whose ungraspability the edge mechanism rests on) stay not.
"""

from __future__ import annotations

import mjx_tamp  # noqa: F401  (first: it chooses MuJoCo's GL backend)

# isort: split

import jax
import numpy as np
import pytest

import envs
from mjx_tamp.geometry import GeomKind, Shape, box, capsule
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.probe import SURVIVED, parse_steps, probe_steps
from mjx_tamp.samplers import grasp
from mjx_tamp.sim import State


def bar(thickness: float) -> Shape:
    """A 30 x 3 cm bar, like a steel ruler."""
    return Shape("bar", (box((0.15, 0.015, thickness / 2)),), mass=0.1, friction=0.5)


def valid_grasps(thickness: float, config: grasp.GraspConfig = grasp.GraspConfig()) -> int:
    return valid_grasps_of(bar(thickness), "bar", config)


def valid_grasps_of(obj, name: str, config: grasp.GraspConfig = grasp.GraspConfig(),
                    seed: int = 0) -> int:
    """Valid G candidates of 2,048 for ``obj`` lying where the poke puts its tool."""
    problem = envs.make("poke", obj, seed)
    states = State(problem.state.qpos[None], problem.state.qvel[None])
    return int(np.asarray(grasp.grasp_object(jax.random.PRNGKey(0), problem.scene, name,
                                             states, 2048, config).valid).sum())


def test_raised_grasps_reach_bars_from_7_mm_and_not_thinner():
    assert grasp.CLEARANCE + grasp.MIN_GRIP_DEPTH == pytest.approx(0.007)
    raised = valid_grasps(0.008)
    assert raised >= 5
    assert raised > 3 * valid_grasps(0.008, grasp.GraspConfig(raise_max=0.0))
    assert valid_grasps(0.006) == 0


def test_raised_grasps_of_a_thin_bar_hold_it_when_lifted():
    problem = envs.make("poke", bar(0.008), 0)
    planner = Planner(problem.scene, PlannerConfig(particles=16, candidates=64, seed=0))
    probe, = probe_steps(planner, problem.state, parse_steps("grasp(bar)", problem.scene), 0, 16)
    assert len(probe.outcomes) >= 4
    held = np.mean([o == SURVIVED for o in probe.outcomes])
    assert held >= 0.8, probe.outcomes


def test_round_rods_lying_down_are_graspable():
    """Antipodal pairs close along the faces' normals: a rod needs faces at its sides, or
    every closing line tilts and the lower finger meets the table (see docs/design-notes.md)."""
    dowel = Shape("dowel", (capsule(0.013, 0.15, euler=(0.0, np.pi / 2, 0.0)),), mass=0.1)
    assert valid_grasps_of(dowel, "dowel") >= 10
    def is_rod(seed: int) -> bool:  # the family's one kind made of a single convex mesh
        parts = envs.make("poke", "poke_tool", seed).scene.shape("poke_tool").parts
        return len(parts) == 1 and parts[0].kind is GeomKind.MESH

    rod_seed = next(s for s in range(100, 120) if is_rod(s))
    assert valid_grasps_of("poke_tool", "poke_tool", seed=rod_seed) >= 10
