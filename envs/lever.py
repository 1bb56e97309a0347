"""lever: a thin board rests across a fulcrum; a heavy object on its raised far end tips it so
its near end lifts well clear, where the hand can close across the board's thickness.

Three fixtures carry the board. The fulcrum (the pivot), a post with a round ridge along y on
top (a capsule: primitives give clean contacts), ``FULCRUM_HEIGHT`` (6.8 cm) high at
``FULCRUM_X``; a rest, a like ridge as high, under the board's near (robot-side, -x) part,
``REST_INSET`` in from its near end; and a stop, a low step under its far end with a fence just
beyond it. The board's centre of mass lies ``BOARD_OFFSET`` on the near side of the pivot, so it
rests level on the fulcrum and the rest, 7 cm up: every part of it then lies well below the
hand's half length along the fingers' closing axis (10 cm), so no grasp across its thickness
clears the table (and it is too wide, 12 cm, to grasp across). A weight on the far arm tips it
until its far edge lands on the step: the board then slopes ``TIPPED_PITCH`` (16 degrees, gentle
enough for every weight to stay put) and its near end stands ``lift_height()`` (11.5 cm) up,
high enough for the hand to close across it, approaching along the board. The rest sits far
enough in (7 cm) that the lower finger, 5 cm long, passes under the lifted near end without
reaching it; the step keeps the swing short, so that even the 400 g box does not slam the far
end down. MuJoCo's soft contacts let the tipped, loaded board creep down its slope (mm/s): the
fence ends the creep within about 2 cm and keeps a weight from sliding off the far end. (A
taller fulcrum with the far end landing on the table would tip the board 22 degrees, steep
enough for the box to slide off.)

The weights: a box, a spoon and a dipper lie on the table. The flat calculator and caliper, which
no grasp takes from the table, start overhanging its edge, as a push over it leaves them (and
as ``edge_lever`` hands them to the lever). The board lies free, without the rails
(``guides``) it has in ``edge_lever``: between them, self-play reaches the goal less often,
with every weight, than with the board free.

The board is light (a balsa-like 40 g) so that even a 20 g walnut outweighs it on the far arm:
20 g x ~9 cm = 1.8e-3 kg m against at most 40 g x 2.5 cm = 1.0e-3 kg m with the board's x
jitter. (The walnut is not one of the weights: the hand cannot take it from the table.)
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from envs.edge import EDGE_Y, edge_config
from envs.objects import BOARD_HALF
from mjx_tamp.geometry import Shape, box, capsule
from mjx_tamp.robot import panda
from mjx_tamp.sim import Placed
from mjx_tamp.symbolic import holding

FULCRUM_X = 0.58
FULCRUM_HEIGHT = 0.068  # the pivot ridge's top above the table
REST_INSET = 0.07  # the rest touches the board this far (along it) from its near end
REST_PITCH = 0.0  # the board's slope at rest (far end up): level, so that it does not creep
TIPPED_PITCH = float(np.deg2rad(16.0))  # its slope tipped onto the stop (near end up)
RIDGE_RADIUS = 0.006  # radius of the round ridge on top of each post
POST_HALF_X = 0.012  # half width of the posts along x
FULCRUM_LENGTH = 0.09  # half length of the ridges along y ...
REST_LENGTH = 0.11  # ... the rest's and the stop's longer: the yawed board's ends swing wider
BOARD_OFFSET = 0.02  # the board's centre of mass lies this far on the near side of the pivot
BOARD_JITTER_X = 0.005  # keeps the offset within 1.5-2.5 cm
BOARD_JITTER_Y = 0.04


def pivot_distance() -> float:
    """Distance along the board's bottom face from its near end to the pivot."""
    return BOARD_HALF[0] + BOARD_OFFSET


def rest_span() -> float:
    """Distance along the board between its contacts with the pivot and the rest."""
    return pivot_distance() - REST_INSET


# A board lying on two ridges of one radius is parallel to the line through their axes.
REST_HEIGHT = FULCRUM_HEIGHT - rest_span() * float(np.sin(REST_PITCH))


def ridge(name: str, height: float, half_length: float) -> Shape:
    """A post with a round ridge along y on top, ``height`` high (frame origin on the table)."""
    b, r, ln = POST_HALF_X, RIDGE_RADIUS, half_length
    post_h = (height - r) / 2
    return Shape(name, (
        box((b, ln, post_h), pos=(0.0, 0.0, post_h)),
        capsule(r, ln - r, pos=(0.0, 0.0, height - r), euler=(np.pi / 2, 0.0, 0.0)),
    ), mass=1.0, friction=0.8, rgba=(0.35, 0.35, 0.4, 1.0))


def fulcrum() -> Shape:
    return ridge("fulcrum", FULCRUM_HEIGHT, FULCRUM_LENGTH)


def rest() -> Shape:
    return ridge("rest", REST_HEIGHT, REST_LENGTH)


FENCE_GAP = 0.022  # the fence's inner face this far beyond the resting board's far end: more
# than the x jitter and the yawed board's corner (1.1 cm past the end at 15 degrees) together
FENCE_HALF_X = 0.006
FENCE_RISE = 0.02  # the fence's top this far above the tipped board's far end (top face)
STEP_DEPTH = 0.05  # how far in from the fence the stop's flat top reaches
FENCE_LEAN = float(np.deg2rad(12.0))  # the fence's lean away from the board (see ``stop``)


def _far_end_tipped() -> np.ndarray:
    """(x, z) of the tipped board's far end, bottom edge."""
    a = TIPPED_PITCH
    far = 2 * BOARD_HALF[0] - pivot_distance()
    return _contact(-a) + far * np.array([np.cos(a), -np.sin(a)])


def fence_x(gap: float = FENCE_GAP) -> float:
    """x of the fence's inner face."""
    far = 2 * BOARD_HALF[0] - pivot_distance()
    return float(_contact(REST_PITCH)[0] + far * np.cos(REST_PITCH) + gap)


def stop() -> Shape:
    """A step under the board's far end, on which its bottom edge lands when it tips, and, just
    beyond the end, a low fence (the frame's origin is on the table at the fence's inner face,
    at the step's height). MuJoCo's soft contacts let a loaded board creep down its slope
    (mm/s); the fence ends the creep, and keeps a weight from sliding off the far end.

    The fence leans out by ``FENCE_LEAN`` above the step. An upright fence locks a bare board
    whose near end a push has lifted and whose far edge it has slid against the fence: tipped
    back toward level about the fulcrum, the far edge moves out, into the upright fence, so the
    board stays tipped without a weight (even against a slippery fence), and the hand takes it
    without the lever. A fence leaning 10 degrees or more lets it fall back."""
    z = float(_far_end_tipped()[1])
    top = z + 2 * BOARD_HALF[2] + FENCE_RISE
    t, lean = FENCE_HALF_X, FENCE_LEAN
    h = (top - z) / 2 / np.cos(lean)  # the inner face rises from (0, z) to the height ``top``
    centre = (t * np.cos(lean) + h * np.sin(lean), 0.0, z - t * np.sin(lean) + h * np.cos(lean))
    return Shape("stop", (
        box((STEP_DEPTH / 2 + t, REST_LENGTH, z / 2), pos=(-STEP_DEPTH / 2 + t, 0.0, z / 2)),
        box((t, REST_LENGTH, h), pos=centre, euler=(0.0, lean, 0.0)),
    ), mass=1.0, friction=0.8, rgba=(0.35, 0.35, 0.4, 1.0))


def rest_pitch() -> float:
    """The board's initial inclination (rad, raising +x), on the fulcrum and the rest."""
    return REST_PITCH


def tipped_pitch() -> float:
    """The board's inclination (rad, raising its near end) tipped onto the stop."""
    return TIPPED_PITCH


def rest_x() -> float:
    """x of the rest's ridge axis."""
    return float(FULCRUM_X - rest_span() * np.cos(REST_PITCH))


def _contact(pitch: float) -> np.ndarray:
    """Where the board's bottom face touches the pivot ridge (x, z), the board pitched by
    ``pitch`` (rad, positive raising +x)."""
    r = RIDGE_RADIUS
    return np.array([FULCRUM_X - r * np.sin(pitch), FULCRUM_HEIGHT - r + r * np.cos(pitch)])


def lift_height() -> float:
    """Height of the near end's bottom edge once the board is tipped onto the stop (its far
    bottom edge on the stop's step)."""
    a = TIPPED_PITCH
    return float(_contact(-a)[1] + pivot_distance() * np.sin(a))


def rest_height_of_far_end() -> float:
    """Height of the far end's bottom edge at rest: the highest point of the resting board's
    bottom face."""
    a = REST_PITCH
    return float(_contact(a)[1] + (2 * BOARD_HALF[0] - pivot_distance()) * np.sin(a))


def board_pose() -> tuple[float, float]:
    """(x, z) of the board's centre at rest (bottom face on the pivot and the rest)."""
    a = REST_PITCH
    hx, _, hz = BOARD_HALF
    cx, cz = _contact(a)
    u, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    centre = np.array([cx, cz]) + (hx - pivot_distance()) * u + hz * n
    return float(centre[0]), float(centre[1])


GUIDE_GAP = 0.008  # between each side of the board and its guide
GUIDE_RISE = 0.03  # the guides' tops above the resting board's top face (see ``guides``)
GUIDE_HALF_Y = 0.005
GUIDE_OVERHANG = 0.01  # the rails begin this far before the board's near end
GUIDED_FENCE_GAP = 0.01  # less than a finger (1.8 cm): no push from behind the far end


def guides() -> Shape:
    """Two rails along the board's sides, from just before its near end to the fence (frame
    origin on the table midway between them, at the rest's x), ``GUIDE_RISE`` above its top:
    with a fence closer behind the far end, they keep a push from sliding or lifting the board
    off its rig. They run along the whole board because rails from the rest on (1.2 cm or
    3 cm high) let a push swing the overhanging near end sideways and the board climb onto
    them; the price is that the rails beside the tipped near end rule out about half of its
    generic grasps.

    Nothing stops a drag toward the robot: that moves the board's centre of mass further onto
    the near side, where it stays resting on the rest and the fulcrum, level and ungraspable,
    until the far end leaves the fulcrum 13 cm later. (A kerb just before the near end, as high
    as the rails, would stop the drag, but leaves almost no generic grasp of the tipped board
    valid.)"""
    bx, bz = board_pose()
    top = bz + BOARD_HALF[2] + GUIDE_RISE
    start = bx - BOARD_HALF[0] - GUIDE_OVERHANG - rest_x()  # frame x of the rails' near ends
    length = fence_x(GUIDED_FENCE_GAP) - rest_x() - start
    off = BOARD_HALF[1] + GUIDE_GAP + GUIDE_HALF_Y
    rails = tuple(box((length / 2, GUIDE_HALF_Y, top / 2),
                      pos=(start + length / 2, s * off, top / 2)) for s in (-1.0, 1.0))
    return Shape("guides", rails, mass=1.0, friction=0.8, rgba=(0.35, 0.35, 0.4, 1.0))


def lever_rig(y: float, guided: bool = False) -> tuple[Slot, tuple[Placed, ...]]:
    """The board's slot and the fulcrum, rest and stop, the rig centred on the line ``y``;
    ``guided`` adds side rails (and narrows the board's jitter to fit between them)."""
    bx, bz = board_pose()
    jitter = dict(jitter_xy=(BOARD_JITTER_X, BOARD_JITTER_Y))
    if guided:
        jitter = dict(jitter_xy=(BOARD_JITTER_X, 0.003), jitter_yaw=float(np.deg2rad(1.0)))
    # A negative pitch raises the board's far (+x) end.
    board = Slot("board", "board", xy=(bx, y), tilt=(0.0, -REST_PITCH), z=bz + 0.0005,
                 **jitter)
    gap = GUIDED_FENCE_GAP if guided else FENCE_GAP
    fixtures = (Placed("fulcrum", fulcrum(), (FULCRUM_X, y, 0.0)),
                Placed("rest", rest(), (rest_x(), y, 0.0)),
                Placed("stop", stop(), (fence_x(gap), y, 0.0)))
    if guided:
        fixtures += (Placed("guides", guides(), (rest_x(), y, 0.0)),)
    return board, fixtures


FLAT_WEIGHTS = ("calculator", "caliper")
"""The named weights :func:`is_flat` finds flat."""
FINGERTIP_PAST_TCP = panda.FINGER_BASE + 2 * panda.FINGER_HALF[2] - panda.TCP_OFFSET
FLAT_HEIGHT = 2 * FINGERTIP_PAST_TCP + 0.002
"""A weight lower than this (1.2 cm) is flat: a grasp from above, centred at its mid-height,
would put the fingertips (5 mm past the grasp point) within 1 mm of the table."""


def is_flat(shape: Shape) -> bool:
    """Whether a weight lying in its resting frame (z up) is too thin or too wide for any grasp
    from the table: lower than :data:`FLAT_HEIGHT`, or no piece of it narrow enough in some
    horizontal direction for the open gripper (``panda.MAX_OPENING``, 8 cm). The calculator
    (1.6 cm thin but 8.5 cm wide) and the caliper (6 mm thin) are; the box, spoon and dipper
    are not. A flat weight starts overhanging the table's edge, as a push leaves it."""
    lo, hi = shape.bounds
    if hi[2] - lo[2] < FLAT_HEIGHT:
        return True
    return all(_min_width(m.vertices[:, :2]) > panda.MAX_OPENING for m in shape.meshes)


def _min_width(xy: np.ndarray) -> float:
    """The smallest width of the points ``xy`` (n, 2) over all directions in the plane: that
    across one of its hull's edges (rotating calipers)."""
    ring = xy[ConvexHull(xy).vertices]
    edges = np.roll(ring, -1, axis=0) - ring
    normals = np.stack([-edges[:, 1], edges[:, 0]], 1) / np.linalg.norm(edges, axis=1)[:, None]
    proj = ring @ normals.T
    return float((proj.max(0) - proj.min(0)).min())


FLAT_INSET = (0.01, 0.02)
"""A flat weight's centre of mass lies this far inside the table's edge, at any yaw (a push over
the edge in ``edge_lever`` leaves the weight turned by an unpredictable, often large, angle)."""


class LeverEnv(MechanismEnv):
    name = "lever"
    # Not the walnut (20 g, 2.4 cm tall): no grasp of it lying on the table clears the table
    # (the fingers reach 2.5 cm past the grasp point).
    variants = ("box", "spoon", "dipper", *FLAT_WEIGHTS)
    training_variants = ("lever_weight",)
    variant_role = "weight"
    description = "place a heavy object on the board's raised end so the other end lifts clear"

    @classmethod
    def default_config(cls) -> EnvConfig:
        return edge_config()

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        board, fixtures = lever_rig(0.0)
        if is_flat(self.object_shape(variant)):
            weight = Slot(variant, variant, xy=(0.45, EDGE_Y), jitter_xy=(0.06, 0.0),
                          jitter_yaw=float(np.pi), edge_inset=FLAT_INSET)
        else:
            weight = Slot(variant, variant, xy=(0.4, -0.3))
        return Layout((board, weight), fixtures, frozenset({holding("board")}),
                      {"board": "board", "weight": variant, "fulcrum": "fulcrum"})
