"""slope_blocker: an object released on a slope slides off; first place a blocker across the
slope, then place the object against it. The slope is a plank on a pedestal, its low edge above
the object's height, so an object that slid off cannot rest against the plank.

The numbers are chosen so that both halves of the fact hold with margin in MuJoCo's soft-contact
model: the slippery cube (friction 0.1, 100 g) slides on the 12 degree plank (tan 12 = 0.21 > 0.1),
while every blocker (friction 0.5-0.6, 60-120 g) holds itself and the cube: the pyramidal friction
cone only guarantees mu / sqrt(2) in the worst tangent direction, so a blocker needs
m_b (0.42 cos a - sin a) > m_c (sin a - 0.1 cos a), which holds 2x for the 60 g wooden stick.
The stacked contact (cube on blocker on slope) needs more than 4 solver iterations to converge
(with 4 the cube is launched off the blocker); the project's default of 10 suffices.
"""

from __future__ import annotations

import numpy as np

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from envs.objects import SLIPPERY
from mjx_tamp.geometry import Shape, box
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import hand_empty, on

SLOPE_DEG = 12.0  # steeper than the object's friction allows (tan 12 deg = 0.21 > 0.1)
SLOPE_HALF = (0.13, 0.15, 0.01)
SLOPE_XY = (0.55, 0.2)
RAISE = 0.08
"""Height (m) of the plank's low edge above the table, on a pedestal: above the cube's 5 cm, so a
cube that slides off lands on the table clear of the plank. (With the edge on the table, a cube
resting against it would touch plank and table at once, and that satisfies on(cube, slope).)"""
PEDESTAL = 0.03
"""Depth (m) of the pedestal under the low edge; its front face is flush with the edge."""
OBJECT_FRICTION = SLIPPERY  # the plank's surface: MuJoCo takes the larger of two frictions


def slope_centre_z() -> float:
    """Height of the plank's centre when its low bottom edge is :data:`RAISE` above the table."""
    a = np.deg2rad(SLOPE_DEG)
    return float(RAISE + SLOPE_HALF[0] * np.sin(a) + SLOPE_HALF[2] * np.cos(a))


def slope() -> Shape:
    """A plank rising toward +x (away from the robot), its low edge :data:`RAISE` above the
    table on a pedestal (front face flush with the edge), propped up by a post under its high
    end. One rigid body: the supports may overlap the plank."""
    a = np.deg2rad(SLOPE_DEG)
    hx, hy, hz = SLOPE_HALF
    zc = slope_centre_z()

    def underside(x: float) -> float:  # the plank's underside at x, table height 0
        return zc - hz / np.cos(a) + x * np.tan(a)

    x_post = hx * np.cos(a) - 0.02
    top = underside(x_post)
    x_edge = -hx * np.cos(a) + hz * np.sin(a)  # the bottom of the low edge
    ped = underside(x_edge + PEDESTAL)
    return Shape("slope", (
        box(SLOPE_HALF, euler=(0.0, -a, 0.0)),
        box((0.01, hy * 0.8, top / 2), pos=(x_post, 0.0, top / 2 - zc)),
        box((PEDESTAL / 2, hy, ped / 2), pos=(x_edge + PEDESTAL / 2, 0.0, ped / 2 - zc)),
    ), mass=2.0, friction=OBJECT_FRICTION, rgba=(0.5, 0.55, 0.65, 1.0))


def slope_at(xy: tuple[float, float]) -> Placed:
    return Placed("slope", slope(), (*xy, slope_centre_z()))


class SlopeBlockerEnv(MechanismEnv):
    name = "slope_blocker"
    variants = ("wooden_stick", "l_stick", "spoon")
    training_variants = ("blocker",)
    variant_role = "blocker"
    description = "place a blocker on the slope, then place the object against it"

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        slots = (
            Slot(variant, variant, xy=(0.35, -0.28)),
            Slot("cube", "slider", xy=(0.55, -0.2)),
        )
        fixtures = (slope_at(SLOPE_XY),)
        return Layout(slots, fixtures, frozenset({on("cube", "slope"), hand_empty()}),
                      {"blocker": variant, "object": "cube", "slope": "slope"})
