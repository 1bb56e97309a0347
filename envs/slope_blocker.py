"""slope_blocker: an object released on a slope slides off; first place a blocker across the
slope, then place the object against it."""

from __future__ import annotations

import numpy as np

from mjx_tamp.geometry import Shape, box
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import hand_empty, on

from envs.base import EnvConfig, Layout, MechanismEnv, Slot

SLOPE_DEG = 22.0  # steeper than the object's friction allows (tan 22 deg = 0.40 > 0.25)
SLOPE_HALF = (0.13, 0.15, 0.01)
SLOPE_XY = (0.55, 0.2)
OBJECT_FRICTION = 0.25


def slope() -> Shape:
    """A plank rising toward +x (away from the robot), its low edge on the table."""
    a = np.deg2rad(SLOPE_DEG)
    hx, hy, hz = SLOPE_HALF
    rise = hx * np.sin(a)
    post_h = 2 * rise
    return Shape("slope", (
        box(SLOPE_HALF, euler=(0.0, -a, 0.0)),
        box((0.01, hy * 0.8, post_h / 2 - 0.01), pos=(hx * np.cos(a) - 0.02, 0.0,
                                                     -post_h / 2 + rise - 0.012)),
    ), mass=2.0, friction=OBJECT_FRICTION, rgba=(0.5, 0.55, 0.65, 1.0))


def slope_centre_z() -> float:
    a = np.deg2rad(SLOPE_DEG)
    return SLOPE_HALF[0] * np.sin(a) + SLOPE_HALF[2] * np.cos(a)


class SlopeBlockerEnv(MechanismEnv):
    name = "slope_blocker"
    variants = ("wooden_stick", "l_stick", "spoon")
    variant_role = "blocker"
    description = "place a blocker on the slope, then place the object against it"

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        slots = (
            Slot(variant, variant, xy=(0.35, -0.28)),
            Slot("cube", "slider", xy=(0.55, -0.2)),
        )
        fixtures = (Placed("slope", slope(), (*SLOPE_XY, slope_centre_z())),)
        return Layout(slots, fixtures, frozenset({on("cube", "slope"), hand_empty()}),
                      {"blocker": variant, "object": "cube", "slope": "slope"})
