"""Scenes, states and simulation."""

from mjx_tamp.sim.scene import GRIPPER, Placed, Scene, SceneSpec, SimOptions, Table, build_scene
from mjx_tamp.sim.state import State

__all__ = ["GRIPPER", "Placed", "Scene", "SceneSpec", "SimOptions", "State", "Table",
           "build_scene"]
