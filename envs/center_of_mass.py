"""center_of_mass: place an object on a small block so that it stays there after release."""

from __future__ import annotations

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from mjx_tamp.geometry import Shape, box
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import hand_empty, on

BLOCK_XY = (0.55, 0.2)
# A 4 cm x 4 cm top, 15 cm tall: taller than any object's overhang (<= 16 cm) reaches steeper
# than 60 degrees, so an object released off-centre cannot lean between the block and the table
# (where the abstraction would still read "on block") but falls off.
BLOCK_HALF = (0.02, 0.02, 0.075)
STAND_XY = (0.45, -0.22)
# The object starts on this stand, overhanging it all round. 12 cm tall: a hand closing
# vertically on a thin object spans 10 cm below it (the hand is 20 cm along its fingers'
# axis), so on a 10 cm stand no grasp of the 3 mm document clears the table.
STAND_HALF = (0.025, 0.025, 0.06)


def pillar(name: str, half) -> Shape:
    return Shape(name, (box(half),), mass=1.0, friction=0.7, rgba=(0.35, 0.35, 0.4, 1.0))


def block_and_stand(variant: str, block_xy, stand_xy) -> tuple[Slot, tuple[Placed, ...]]:
    """The small block, the stand, and the slot of the object on the stand."""
    top = 2 * STAND_HALF[2]
    # On the stand the object may only shift as far as keeps its centre of mass over it.
    obj = Slot(variant, variant, xy=stand_xy, support_z=top, jitter_xy=(0.01, 0.01),
               com_at_xy=True)
    return obj, (Placed("block", pillar("block", BLOCK_HALF), (*block_xy, BLOCK_HALF[2])),
                 Placed("stand", pillar("stand", STAND_HALF), (*stand_xy, STAND_HALF[2])))


class CenterOfMassEnv(MechanismEnv):
    name = "center_of_mass"
    variants = ("plate", "calculator", "document")
    training_variants = ("flat_object",)
    variant_role = "object"
    description = "place an object on a small block so it stays after release"

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        obj, fixtures = block_and_stand(variant, BLOCK_XY, STAND_XY)
        slots = (obj,)
        return Layout(slots, fixtures, frozenset({on(variant, "block"), hand_empty()}),
                      {"object": variant, "block": "block"})
