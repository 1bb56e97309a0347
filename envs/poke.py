"""poke: a target sits inside a tunnel the gripper cannot enter; poke it out with a tool."""

from __future__ import annotations

import numpy as np

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from mjx_tamp.geometry import Shape, box
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import holding

TUNNEL_XY = (0.55, 0.12)
# Half extents of the opening: x (width), y (length), z (height). The 5 cm cube leaves 1 cm beside
# it and 5 mm above it, less than a finger's 1.8 cm x 2.2 cm section, so no grasp fits; 16 cm long,
# so that every tool (25-30 cm) reaches through it to push the cube out of the far mouth.
INNER = (0.035, 0.08, 0.0275)
WALL = 0.01


def tunnel() -> Shape:
    """Two walls and a roof, open along y: 7 cm wide, 5.5 cm high, 16 cm long inside."""
    w, ln, h = INNER
    return Shape("tunnel", (
        box((WALL / 2, ln, h), pos=(-(w + WALL / 2), 0.0, h)),
        box((WALL / 2, ln, h), pos=(w + WALL / 2, 0.0, h)),
        box((w + WALL, ln, WALL / 2), pos=(0.0, 0.0, 2 * h + WALL / 2)),
    ), mass=2.0, friction=0.5, rgba=(0.45, 0.6, 0.45, 1.0))


def tunnel_with_target(xy: tuple[float, float], model: str = "cube") -> tuple[Slot, Placed]:
    """The tunnel at ``xy`` and the slot of the 5 cm cube ``target`` (object ``model``) inside
    it."""
    # Inside the tunnel the cube can only move as far as the walls allow: turned by 10 degrees
    # and shifted by 5 mm its corners stay 1 mm clear of them.
    target = Slot("target", model, xy=xy, jitter_xy=(0.005, 0.02),
                  jitter_yaw=float(np.deg2rad(10.0)))
    return target, Placed("tunnel", tunnel(), (xy[0], xy[1], 0.0))


class PokeEnv(MechanismEnv):
    name = "poke"
    variants = ("wooden_stick", "spatula", "spoon")
    training_variants = ("poke_tool",)
    variant_role = "tool"
    description = "poke a target out of a tunnel with a tool, then grasp it"

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        target, tunnel_ = tunnel_with_target(TUNNEL_XY)
        slots = (Slot(variant, variant, xy=(0.42, -0.25)), target)
        fixtures = (tunnel_,)
        return Layout(slots, fixtures, frozenset({holding("target")}),
                      {"tool": variant, "target": "target", "tunnel": "tunnel"})
