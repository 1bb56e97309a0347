"""Procedural object families: a new shape for every seed, one family per mechanism's varying role.

Self-play on a family shows a mechanism's samplers objects beyond the few named ones, so an
object a user brings lies nearer to something training saw. Each family spans the kinds of
shape a user may bring for its role, not only the named variants, within what the role's
environment allows (a poke tool fits through the tunnel, a hook tool reaches the target, a lever
weight is heavy enough to tip the board). Sizes are half extents in metres, masses in kg.

The held-out objects of ``benchmarks/objects/`` lie outside these ranges on purpose.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mjx_tamp.geometry import Part, Shape, box, convex, prism_vertices

WOOD = (0.72, 0.53, 0.32, 1.0)
STEEL = (0.7, 0.72, 0.75, 1.0)
PLASTIC = (0.2, 0.45, 0.75, 1.0)
RED = (0.8, 0.2, 0.2, 1.0)

THIN_TIMECONST = 0.01
"""Contact time constant (s) of flat objects thinner than :data:`THIN_HALF` (see
:class:`~mjx_tamp.geometry.Shape`: under the default 0.02 s the finger pads pass through a
3 mm sheet)."""
THIN_HALF = 0.003
OVERLAP = 0.01
"""Pieces of one object overlap by this much (m), so their union has no internal faces."""


def _rod(radius: float, half_length: float, pos=(0.0, 0.0, 0.0), sides: int = 12) -> Part:
    """A round bar along x: a ``sides``-gon prism (at most 32 hull vertices, so MJX collides
    it as a convex mesh), turned half a side about its axis so that, with ``sides`` a multiple
    of 4, it rests on a face and has vertical faces at its sides: a grasp closes across those
    (with a corner at the side, the closing line of every antipodal pair tilts by half a side
    and the lower finger meets the table)."""
    ring = prism_vertices(radius, half_length, sides)
    turn = np.pi / sides
    c, s = np.cos(turn), np.sin(turn)
    ring = ring @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return convex(ring[:, [2, 0, 1]], pos=pos)  # the prism's axis z -> x


def _colour(rng: np.random.Generator) -> tuple[float, float, float, float]:
    return (WOOD, STEEL, PLASTIC)[int(rng.integers(3))]


def hook_tool(rng: np.random.Generator) -> Shape:
    """A tool that can pull: a straight handle (26-38 cm, 1.6-3 cm wide, 1.6-2.6 cm thick) with
    a head at its far end, bent at a right angle to one side, angled (50-80 degrees) to one
    side, or a T across both sides (8-16 cm); 80-350 g."""
    hx = rng.uniform(0.13, 0.19)
    hy, hz = rng.uniform(0.008, 0.015), rng.uniform(0.008, 0.013)
    head = rng.uniform(0.04, 0.08)  # half length of the head
    kind = ("bent", "angled", "tee")[int(rng.integers(3))]
    handle = box((hx, hy, hz))
    if kind == "tee":
        head_part = box((hy, head, hz), pos=(hx - hy, 0.0, 0.0))
    elif kind == "bent":
        head_part = box((hy, head, hz), pos=(hx - hy, head - hy, 0.0))
    else:
        a = np.deg2rad(rng.uniform(50.0, 80.0))  # from the handle's axis, toward +y
        d = np.array([np.cos(a), np.sin(a)])
        centre = np.array([hx - hy, 0.0]) + (head - hy) * d
        head_part = box((head, hy, hz), pos=(*centre, 0.0), yaw=float(a))
    return Shape("hook_tool", (handle, head_part), mass=rng.uniform(0.08, 0.35),
                 friction=rng.uniform(0.5, 0.7), rgba=_colour(rng))


def poke_tool(rng: np.random.Generator) -> Shape:
    """A tool that fits through the poke's tunnel (7 cm wide, 5.5 cm high inside): a square
    bar, a round rod, a handle with a flat blade (2-5 mm thin, flush below) or a handle with a
    small head (at most 5 cm across), 24-32 cm long in all, 50-150 g."""
    length = rng.uniform(0.12, 0.16)  # half of the whole tool
    h = rng.uniform(0.008, 0.011)  # the handle's half section
    kind = ("bar", "rod", "blade", "headed")[int(rng.integers(4))]
    if kind == "bar":
        parts: tuple[Part, ...] = (box((length, h, h)),)
    elif kind == "rod":
        parts = (_rod(h * 1.1, length),)
    else:
        tip = rng.uniform(0.025, 0.045)  # half length of the blade or head
        hx = length - tip + OVERLAP / 2
        if kind == "blade":
            half_t = rng.uniform(0.001, 0.0025)
            tip_part = box((tip, rng.uniform(0.015, 0.025), half_t),
                           pos=(hx + tip - OVERLAP, 0.0, -h + half_t))
        else:
            tip_part = box((tip, rng.uniform(0.012, 0.025), h * rng.uniform(1.0, 1.4)),
                           pos=(hx + tip - OVERLAP, 0.0, 0.0))
        parts = (box((hx, h, h), pos=(0.0, 0.0, 0.0)), tip_part)
    return Shape("poke_tool", parts, mass=rng.uniform(0.05, 0.15),
                 friction=rng.uniform(0.5, 0.65), rgba=_colour(rng))


def lever_weight(rng: np.random.Generator) -> Shape:
    """A compact heavy object for the lever's raised end: a box (5-7 cm sides) or an upright
    cylinder (5-7 cm across, 4-8 cm tall), 300-600 g."""
    if rng.uniform() < 0.5:
        part = box(tuple(rng.uniform(0.025, 0.035, 3)))
    else:
        part = convex(prism_vertices(rng.uniform(0.025, 0.035), rng.uniform(0.02, 0.04), 12))
    return Shape("lever_weight", (part,), mass=rng.uniform(0.3, 0.6),
                 friction=rng.uniform(0.6, 0.8), rgba=RED)


def _irregular_outline(rng: np.random.Generator, radius: float, aspect: float) -> np.ndarray:
    """A convex polygon (k, 2) of 6-10 corners: a ``radius`` ellipse's points at jittered,
    roughly even angles and radii, centred on its area centroid (so the object's origin lies
    at its centre of mass, as the environments place objects by their origin)."""
    k = int(rng.integers(6, 11))
    ang = (np.arange(k) + rng.uniform(-0.3, 0.3, k)) * 2 * np.pi / k
    r = radius * rng.uniform(0.8, 1.0, k)
    ring = np.stack([r * np.cos(ang), aspect * r * np.sin(ang)], -1)
    x, y = ring[:, 0], ring[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    centroid = np.stack([((x + np.roll(x, -1)) * cross).sum(),
                         ((y + np.roll(y, -1)) * cross).sum()]) / (3 * cross.sum())
    return ring - centroid


def flat_object(rng: np.random.Generator) -> Shape:
    """A flat object for center_of_mass: a disc, a rectangle or an irregular convex outline,
    12-24 cm by 9-24 cm, 3-20 mm thick (the thinnest with stiff contacts), 50-400 g."""
    half_t = float(np.exp(rng.uniform(np.log(0.0015), np.log(0.01))))
    kind = ("disc", "rectangle", "irregular")[int(rng.integers(3))]
    aspect = rng.uniform(0.75, 1.0)
    if kind == "rectangle":
        hx = rng.uniform(0.06, 0.12)
        part = box((hx, hx * aspect, half_t))
    elif kind == "disc":
        part = convex(prism_vertices(rng.uniform(0.06, 0.12), half_t, 16,
                                     scale_xy=(1.0, aspect)))
    else:
        ring = _irregular_outline(rng, rng.uniform(0.075, 0.12), aspect)
        v = np.concatenate([np.c_[ring, np.full(len(ring), half_t)],
                            np.c_[ring, np.full(len(ring), -half_t)]])
        part = convex(v)
    return Shape("flat_object", (part,), mass=rng.uniform(0.05, 0.4),
                 friction=rng.uniform(0.45, 0.65), rgba=_colour(rng),
                 contact_timeconst=THIN_TIMECONST if half_t < THIN_HALF else None)


def blocker(rng: np.random.Generator) -> Shape:
    """A long object to wedge across the slope: a square bar, a flat strip (3-5 cm wide) or a
    bar with a bent end (5-14 cm), 22-32 cm long, 1.6-2.6 cm thick, 60-150 g, friction 0.5-0.65
    (enough to hold itself and the slippery cube on the 12 degree plank). No round rods: one
    rolls down the plank."""
    hx = rng.uniform(0.11, 0.16)
    h = rng.uniform(0.008, 0.013)
    kind = ("bar", "strip", "bent")[int(rng.integers(3))]
    if kind == "bar":
        parts: tuple[Part, ...] = (box((hx, h, h)),)
    elif kind == "strip":
        parts = (box((hx, rng.uniform(0.015, 0.025), h)),)
    else:
        head = rng.uniform(0.025, 0.07)
        parts = (box((hx, h, h)), box((h, head, h), pos=(hx - h, head - h, 0.0)))
    return Shape("blocker", parts, mass=rng.uniform(0.06, 0.15),
                 friction=rng.uniform(0.5, 0.65), rgba=WOOD)


FAMILIES: dict[str, Callable[[np.random.Generator], Shape]] = {
    "hook_tool": hook_tool,
    "poke_tool": poke_tool,
    "lever_weight": lever_weight,
    "flat_object": flat_object,
    "blocker": blocker,
}
"""Family name -> draw(rng) -> Shape; the name is also the drawn object's body name."""
