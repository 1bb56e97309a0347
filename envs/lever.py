"""lever: a thin board rests across a fulcrum; a heavy object on its raised end tips it so the
other end lifts clear of the table, where it can be grasped."""

from __future__ import annotations

import numpy as np

from mjx_tamp.geometry import Shape, box
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import holding

from envs.base import EnvConfig, Layout, MechanismEnv, Slot

FULCRUM_X = 0.58
FULCRUM_HALF = (0.01, 0.09, 0.015)
BOARD_X = 0.55  # the board's centre of mass lies on the robot's side of the fulcrum


def fulcrum() -> Shape:
    return Shape("fulcrum", (box(FULCRUM_HALF),), mass=1.0, friction=0.8,
                 rgba=(0.35, 0.35, 0.4, 1.0))


class LeverEnv(MechanismEnv):
    name = "lever"
    variants = ("box", "spoon", "dipper", "walnut")
    variant_role = "weight"
    description = "place a heavy object on the board's raised end so the other end lifts clear"

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        # The near end rests on the table, the board on the fulcrum's top edge.
        near = BOARD_X - 0.13
        # A negative pitch raises the board's far (+x) end.
        pitch = -float(np.arcsin(2 * FULCRUM_HALF[2] / (FULCRUM_X - near)))
        slots = (
            Slot("board", "board", xy=(BOARD_X, 0.0), tilt=(0.0, pitch),
                 z=0.02, jitter_xy=(0.015, 0.04)),
            Slot(variant, variant, xy=(0.4, -0.3)),
        )
        fixtures = (Placed("fulcrum", fulcrum(), (FULCRUM_X, 0.0, FULCRUM_HALF[2])),)
        return Layout(slots, fixtures, frozenset({holding("board")}),
                      {"board": "board", "weight": variant, "fulcrum": "fulcrum"})
