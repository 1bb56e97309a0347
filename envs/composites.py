"""Composite tasks: each needs two of the six mechanisms (and basis operations) in one plan.

They reuse the fixtures of the mechanism environments, rearranged so that one mechanism's result
is the next one's starting point. The planner gets no composite-specific help: it plans with the
basis operators and all six mechanisms induced from their single demonstrations.

- ``edge_lever`` (edge, lever): the only weight for the lever is a flat object, which cannot be
  grasped lying on the table. Pushed to overhang the table edge it can; put on the board's
  raised far end, it tips the board, whose near end can then be grasped.
- ``hook_center_of_mass`` (hook, center_of_mass): a cube lies beyond the arm's reach. A tool
  pulls it within reach; then it must rest on the small block after release.
- ``poke_slope_blocker`` (poke, slope_blocker): a slippery cube sits in a tunnel, and must end
  resting on the slope. The tool pokes it out, and then serves as the blocker on the slope.

Together they use every mechanism once. (A tool can also be a lever's weight, so the lever is
paired with the one mechanism that needs no tool.)
"""

from __future__ import annotations

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from envs.center_of_mass import BLOCK_HALF, pillar
from envs.edge import edge_config
from envs.hook import TARGET_X
from envs.lever import lever_rig
from envs.poke import TUNNEL_XY, tunnel_with_target
from envs.slope_blocker import slope_at
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import hand_empty, holding, on


class EdgeLeverEnv(MechanismEnv):
    name = "edge_lever"
    # Flat weights that fit between the board's guides (a plate, 20 cm across, rests on them)
    variants = ("calculator", "caliper")
    variant_role = "weight"
    description = "push a flat weight over the edge, tip the lever with it, grasp the board"
    mechanisms = ("edge", "lever")

    @classmethod
    def default_config(cls) -> EnvConfig:
        return edge_config()

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        # Unguided, a push slides the board off its rig. The rig stands where the lever
        # environment has it: the learned lever's contexts (the board's pose in the robot's
        # frame) come from that place only, and its placements on the board hold far less
        # often on a rig moved elsewhere.
        board, rig = lever_rig(0.0, guided=True)
        slots = (board, Slot(variant, variant, xy=(0.48, 0.31)))
        return Layout(slots, rig, frozenset({holding("board")}),
                      {"weight": variant, "board": "board"})


class HookCenterOfMassEnv(MechanismEnv):
    name = "hook_center_of_mass"
    variants = ("l_stick", "hammer", "ladle")
    variant_role = "tool"
    description = "pull an out-of-reach cube closer with a tool, place it on the small block"
    mechanisms = ("hook", "center_of_mass")

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        slots = (Slot(variant, variant, xy=(0.55, -0.12)),
                 Slot("target", "cube", xy=(TARGET_X, 0.05)))
        block = Placed("block", pillar("block", BLOCK_HALF), (0.45, 0.3, BLOCK_HALF[2]))
        return Layout(slots, (block,), frozenset({on("target", "block"), hand_empty()}),
                      {"tool": variant, "target": "target", "block": "block"})


class PokeSlopeBlockerEnv(MechanismEnv):
    name = "poke_slope_blocker"
    variants = ("wooden_stick", "spoon")
    variant_role = "tool"
    description = "poke a slippery cube out of a tunnel, then block the slope with the tool"
    mechanisms = ("poke", "slope_blocker")

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        target, tunnel = tunnel_with_target(TUNNEL_XY, model="slider")
        # The tool lies where the poke environment has it: from a pose nearer the tunnel the
        # pokes fail (the stick slips from the fingers, or the cube does not move). The slope
        # stands clear of the lane the poke needs (the arm pushes along +y into the tunnel's
        # near mouth), where pushes would collide with it.
        slots = (Slot(variant, variant, xy=(0.42, -0.25)), target)
        return Layout(slots, (tunnel, slope_at((0.3, 0.38))),
                      frozenset({on("target", "slope"), hand_empty()}),
                      {"tool": variant, "target": "target"})


COMPOSITES = (EdgeLeverEnv, HookCenterOfMassEnv, PokeSlopeBlockerEnv)
