"""lever: a thin board rests across a fulcrum; a heavy object on its raised end tips it so the
other end lifts clear of the table, where it can be grasped.

The fulcrum is a low post with a round ridge (the pivot) along y at ``FULCRUM_X``; a sharp convex
edge cut into the thin board in MuJoCo, a capsule ridge gives two clean contacts. The board's near (robot-side, -x) end rests on the table and its bottom face on the pivot, so it rises
toward +x; its centre of mass lies ``BOARD_OFFSET`` on the near side of the pivot, which keeps it
resting that way. The board is light (a balsa-like 40 g) so that even the lightest weight, a 20 g
walnut, outweighs it on the far arm: 20 g x ~8 cm = 1.6e-3 kg m against at most 40 g x 2 cm =
0.8e-3 kg m with the board's x jitter. Tipped, the board's far end rests on the table and the near
end is ``lift_height()`` (about 5.6 cm) up: room for a finger under it.
"""

from __future__ import annotations

import numpy as np

from mjx_tamp.geometry import Shape, box, capsule
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import holding

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from envs.objects import BOARD_HALF

FULCRUM_X = 0.58
FULCRUM_HEIGHT = 0.025  # the pivot edge's height above the table
FULCRUM_BASE = 0.015  # half width of the post along x
FULCRUM_RIDGE = 0.006  # radius of the round ridge on top (the pivot; primitives collide well)
FULCRUM_LENGTH = 0.09  # half length along y
BOARD_OFFSET = 0.015  # the board's centre of mass lies this far on the near side of the pivot
BOARD_JITTER_X = 0.005  # keeps the offset within 1-2 cm
BOARD_JITTER_Y = 0.04


def fulcrum() -> Shape:
    """A post with a round ridge (the pivot) along y on top, ``FULCRUM_HEIGHT`` high."""
    b, r, h, ln = FULCRUM_BASE, FULCRUM_RIDGE, FULCRUM_HEIGHT, FULCRUM_LENGTH
    post_h = (h - r) / 2
    return Shape("fulcrum", (
        box((b, ln, post_h), pos=(0.0, 0.0, post_h)),
        capsule(r, ln - r, pos=(0.0, 0.0, h - r), euler=(np.pi / 2, 0.0, 0.0)),
    ), mass=1.0, friction=0.8, rgba=(0.35, 0.35, 0.4, 1.0))


def pivot_distance() -> float:
    """Distance along the board's bottom face from its near end to the pivot."""
    return BOARD_HALF[0] + BOARD_OFFSET


def rest_pitch() -> float:
    """The board's initial inclination (rad, raising +x) with its near end on the table."""
    return float(np.arcsin(FULCRUM_HEIGHT / pivot_distance()))


def lift_height() -> float:
    """Height of the near end's bottom edge once the far end is pushed down to the table."""
    far = 2 * BOARD_HALF[0] - pivot_distance()
    return FULCRUM_HEIGHT * (1 + pivot_distance() / far)


def board_pose() -> tuple[float, float]:
    """(x, z) of the board's centre at rest (bottom face on the pivot, near edge on the table)."""
    a = rest_pitch()
    hx, _, hz = BOARD_HALF
    x0 = FULCRUM_X - pivot_distance() * np.cos(a)  # the near bottom edge
    return (float(x0 + hx * np.cos(a) - hz * np.sin(a)),
            float(hx * np.sin(a) + hz * np.cos(a)))


class LeverEnv(MechanismEnv):
    name = "lever"
    variants = ("box", "spoon", "dipper", "walnut")
    variant_role = "weight"
    description = "place a heavy object on the board's raised end so the other end lifts clear"

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        bx, bz = board_pose()
        # A negative pitch raises the board's far (+x) end.
        slots = (
            Slot("board", "board", xy=(bx, 0.0), tilt=(0.0, -rest_pitch()), z=bz + 0.0005,
                 jitter_xy=(BOARD_JITTER_X, BOARD_JITTER_Y)),
            Slot(variant, variant, xy=(0.4, -0.3)),
        )
        fixtures = (Placed("fulcrum", fulcrum(), (FULCRUM_X, 0.0, 0.0)),)
        return Layout(slots, fixtures, frozenset({holding("board")}),
                      {"board": "board", "weight": variant, "fulcrum": "fulcrum"})
