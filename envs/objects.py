"""The object models of the six mechanisms, at realistic sizes (m) and masses (kg).

Every model is built from MJX-collidable convex pieces. The object frame's origin is near the
object's middle; the z axis is "up" in the object's natural resting pose. Round things (plates,
bowls, walnuts) are convex prisms or hulls of at most 32 vertices.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from envs.families import FAMILIES
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry import (
    DESCRIPTION_SUFFIXES,
    MESH_SUFFIXES,
    Shape,
    box,
    convex,
    frustum_vertices,
    load_object,
    prism_vertices,
)

WOOD = (0.72, 0.53, 0.32, 1.0)
STEEL = (0.7, 0.72, 0.75, 1.0)
PLASTIC = (0.2, 0.45, 0.75, 1.0)
CERAMIC = (0.95, 0.95, 0.92, 1.0)
PAPER = (0.97, 0.97, 0.9, 1.0)
RED = (0.8, 0.2, 0.2, 1.0)


def _ellipsoid_vertices(rx: float, ry: float, rz: float, rings: int = 4, sectors: int = 7
                        ) -> np.ndarray:
    """A convex hull of ``rings * sectors + 2`` points on an ellipsoid (30 by default)."""
    lat = np.linspace(0, np.pi, rings + 2)[1:-1]
    lon = np.arange(sectors) * 2 * np.pi / sectors
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    pts = np.stack([np.sin(la) * np.cos(lo), np.sin(la) * np.sin(lo), np.cos(la)], -1)
    pts = pts.reshape(-1, 3)
    pts = np.concatenate([pts, [[0, 0, 1], [0, 0, -1]]]) * np.array([rx, ry, rz])
    return pts


def plate() -> Shape:
    """A flat dinner plate, 20 cm across: too wide to grasp across, too thin to grasp flat."""
    return Shape("plate", (convex(prism_vertices(0.1, 0.006, 16)),), mass=0.35, friction=0.5,
                 rgba=CERAMIC)


def calculator() -> Shape:
    return Shape("calculator", (box((0.08, 0.0425, 0.008)),), mass=0.15, friction=0.6,
                 rgba=(0.15, 0.15, 0.17, 1.0))


def caliper() -> Shape:
    """A vernier caliper lying flat: a 23 cm beam with two jaws at one end (they hook)."""
    return Shape("caliper", (
        box((0.115, 0.008, 0.003)),
        box((0.008, 0.024, 0.003), pos=(0.105, 0.028, 0.0)),
        box((0.008, 0.022, 0.003), pos=(0.07, 0.026, 0.0)),
    ), mass=0.15, friction=0.5, rgba=STEEL)


def document() -> Shape:
    """An A4 document in a stiff folder (3 mm): stiff contacts, or the fingers pass through."""
    return Shape("document", (box((0.1485, 0.105, 0.0015)),), mass=0.08, friction=0.5,
                 rgba=PAPER, contact_timeconst=0.01)


def l_stick() -> Shape:
    """A wooden L-shaped stick: a 32 cm handle with a 12 cm hook at its end."""
    return Shape("l_stick", (
        box((0.16, 0.012, 0.012)),
        box((0.012, 0.063, 0.012), pos=(0.148, 0.069, 0.0)),
    ), mass=0.12, friction=0.6, rgba=WOOD)


def ladle() -> Shape:
    """A soup ladle lying on its back: a 26 cm handle and a 9 cm bowl, open side up."""
    return Shape("ladle", (
        box((0.13, 0.008, 0.006)),
        convex(frustum_vertices(0.045, 0.03, 0.035, 12), pos=(0.155, 0.0, -0.006)),
    ), mass=0.15, friction=0.5, rgba=STEEL)


def hammer() -> Shape:
    return Shape("hammer", (
        box((0.14, 0.014, 0.012)),
        box((0.016, 0.055, 0.016), pos=(0.15, 0.0, 0.004)),
    ), mass=0.45, friction=0.6, rgba=(0.4, 0.3, 0.2, 1.0))


def spoon() -> Shape:
    """A 25 cm serving spoon: a 1.4 cm thick handle and an oval bowl, flush below. (A thinner
    handle, 8 mm, leaves only grasps on the bowl, where the spoon pivots in the fingers.)"""
    return Shape("spoon", (
        box((0.085, 0.008, 0.007)),
        convex(prism_vertices(0.022, 0.008, 12, scale_xy=(1.5, 1.0)), pos=(0.115, 0.0, 0.001)),
    ), mass=0.12, friction=0.5, rgba=STEEL)


def box_weight() -> Shape:
    """A 6 cm cube of 400 g: the lever's heavy object."""
    return Shape("box", (box((0.03, 0.03, 0.03)),), mass=0.4, friction=0.7, rgba=RED)


def dipper() -> Shape:
    """A water dipper: a handle and a deep cup."""
    return Shape("dipper", (
        box((0.08, 0.009, 0.008)),
        convex(frustum_vertices(0.04, 0.032, 0.055, 12), pos=(0.108, 0.0, -0.008)),
    ), mass=0.25, friction=0.6, rgba=(0.55, 0.4, 0.25, 1.0))


def walnut() -> Shape:
    """A walnut, 4 cm long: an ellipsoidal hull flattened on its underside (a walnut lies on the
    flank of its seam), so it rests without rolling away, even on the tipped lever board."""
    v = _ellipsoid_vertices(0.02, 0.017, 0.015)
    v[:, 2] = np.maximum(v[:, 2], -0.6 * 0.015)
    return Shape("walnut", (convex(v),), mass=0.02, friction=0.8, rgba=(0.55, 0.38, 0.2, 1.0))


def wooden_stick() -> Shape:
    return Shape("wooden_stick", (box((0.15, 0.01, 0.01)),), mass=0.06, friction=0.6, rgba=WOOD)


def spatula() -> Shape:
    """A kitchen spatula lying flat: a 20 cm handle 1.8 cm thick (a thinner one leaves the
    fingertips no room above the table) and an 8 cm x 6 cm blade, 4 mm thin, flush below."""
    return Shape("spatula", (
        box((0.1, 0.008, 0.009)),
        box((0.04, 0.03, 0.002), pos=(0.135, 0.0, -0.007)),
    ), mass=0.1, friction=0.5, rgba=(0.25, 0.25, 0.25, 1.0))


def cube(half: float = 0.025, mass: float = 0.1, name: str = "cube") -> Shape:
    """A small box to fetch (hook and poke targets, slope objects)."""
    return Shape(name, (box((half, half, half)),), mass=mass, friction=0.6, rgba=PLASTIC)


BOARD_HALF = (0.15, 0.06, 0.004)


def lever_plate() -> Shape:
    """A thin 30 cm x 12 cm x 8 mm balsa board (40 g): too thin to grasp while it lies low, too
    wide to grasp across, and light enough for a walnut to tip it on the lever's fulcrum."""
    return Shape("board", (box(BOARD_HALF),), mass=0.04, friction=0.7,
                 rgba=(0.85, 0.75, 0.55, 1.0))


LIBRARY = {
    "plate": plate,
    "calculator": calculator,
    "caliper": caliper,
    "document": document,
    "l_stick": l_stick,
    "ladle": ladle,
    "hammer": hammer,
    "spoon": spoon,
    "box": box_weight,
    "dipper": dipper,
    "walnut": walnut,
    "wooden_stick": wooden_stick,
    "spatula": spatula,
    "cube": cube,
    "board": lever_plate,
}


def random_flat(rng: np.random.Generator) -> Shape:
    """A flat object of random outline for the edge's self-play: a rectangle (8-30 cm by 8-21
    cm), a disc or an ellipse (12-24 cm across), 6-16 mm thick, 80-400 g. Trained on these as
    well as on the named targets, an edge sampler has seen outlines beyond the few it is
    evaluated on, so a held-out target is nearer to something it was trained on."""
    half_h = rng.uniform(0.003, 0.008)
    mass, friction = rng.uniform(0.08, 0.4), rng.uniform(0.45, 0.65)
    if rng.uniform() < 0.5:
        hx, hy = rng.uniform(0.04, 0.15), rng.uniform(0.04, 0.105)
        part = box((max(hx, hy), min(hx, hy), half_h))
    else:
        part = convex(prism_vertices(rng.uniform(0.06, 0.12), half_h, 16,
                                     scale_xy=(1.0, rng.uniform(0.6, 1.0))))
    return Shape("random_flat", (part,), mass=mass, friction=friction, rgba=PLASTIC)


PROCEDURAL = {"random_flat": random_flat, **FAMILIES}
"""Object models drawn anew for every seed (training objects; no two instances alike): the
edge's flat outlines and a family per varying role of the other mechanisms
(:mod:`envs.families`)."""


def make_object(name: str, seed: int | None = None) -> Shape:
    """The object model ``name`` (a procedural one is drawn from ``seed``); raises
    :class:`UnknownNameError` listing the models."""
    if name in PROCEDURAL:
        if seed is None:
            raise ConfigError(f"object model {name!r} is drawn anew for every instance: it "
                              f"needs a seed")
        return PROCEDURAL[name](np.random.default_rng([seed, 0x5A9E]))
    if name not in LIBRARY:
        raise UnknownNameError("object model", name, {**LIBRARY, **PROCEDURAL})
    return LIBRARY[name]()


SLIPPERY = 0.1
"""Friction of PTFE-like faces (the slope_blocker cube and plank)."""


def slider() -> Shape:
    """A 5 cm plastic cube of 100 g with slippery (PTFE-like) faces: released on the slope it
    slides down."""
    return Shape("slider", (box((0.025, 0.025, 0.025)),), mass=0.1, friction=SLIPPERY,
                 rgba=(0.85, 0.65, 0.15, 1.0))


LIBRARY["slider"] = slider


OBJECT_FILE_SUFFIXES = MESH_SUFFIXES + DESCRIPTION_SUFFIXES
"""Suffixes of the files :func:`resolve_object` loads (meshes and object descriptions)."""


def is_object_file(text: str) -> bool:
    """Whether ``text``, not a model's name, means an object file: it names an existing file or
    ends in a mesh or description suffix."""
    path = Path(text).expanduser()
    return path.suffix.lower() in OBJECT_FILE_SUFFIXES or path.is_file()


def resolve_object(obj: str | os.PathLike | Shape) -> tuple[str, Shape | None]:
    """What an environment's ``obj`` means: ``(name, None)`` for a model of the library (or any
    other string that names no file: the environment then says which names it allows), or
    ``(shape name, Shape)`` for a :class:`Shape` or for a mesh or description file (a path, or
    a string that :func:`is_object_file`), loaded with :func:`mjx_tamp.geometry.load_object`
    (docs/objects.md). A model's name wins over a file of that name."""
    if isinstance(obj, Shape):
        return obj.name, obj
    if isinstance(obj, os.PathLike) or (isinstance(obj, str) and obj not in LIBRARY
                                        and obj not in PROCEDURAL and is_object_file(obj)):
        shape = load_object(Path(obj).expanduser())
        return shape.name, shape
    if isinstance(obj, str):
        return obj, None
    raise ConfigError(f"an object is a model's name, a Shape, or a mesh or description file's "
                      f"path; got {type(obj).__name__} {obj!r}")


def body_name(name: str) -> str:
    """``name`` as a body name the scene and the atoms accept: lower case letters, digits and
    underscores, not starting with a digit (``"T-Hook v2"`` -> ``"t_hook_v2"``)."""
    text = re.sub(r"[^0-9a-z_]+", "_", name.lower()).strip("_") or "object"
    return f"obj_{text}" if text[0].isdigit() else text
