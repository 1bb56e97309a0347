"""Object description files: an object as data (TOML or JSON), primitives and/or a mesh.

A description names the object, its pieces and its physical properties::

    name = "hook_tool"
    density = 600.0            # kg/m^3; or mass = 0.15 (kg); neither: 500
    friction = 0.6
    rgba = [0.3, 0.5, 0.3, 1.0]

    [[parts]]
    type = "box"               # box (half), sphere (radius), capsule (radius, half_length),
    half = [0.14, 0.011, 0.011]  # convex (vertices, at most 32 on the hull)
    pos = [0.0, 0.0, 0.0]      # metres; euler (xyz, radians) turns the piece

and may add ``mesh = "part.obj"`` (relative to the description file, ``scale`` applied to it),
decomposed as :func:`~mjx_tamp.geometry.mesh_import.load_mesh` decomposes one. With a mesh, the
whole object is then stood upright (``upright``, by default true with a mesh and false without:
primitives are placed in a frame their author chose, z up as the object rests; see
:func:`~mjx_tamp.geometry.mesh_import.upright_transform`). Keys other than those listed in
:data:`TOP_KEYS` and :data:`PART_KEYS` are refused, naming the allowed ones. docs/objects.md has
the full reference.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

from mjx_tamp.errors import ConfigError, ObjectError
from mjx_tamp.geometry import mesh_import as mi
from mjx_tamp.geometry.shapes import Part, Shape, box, capsule, convex, sphere

DESCRIPTION_SUFFIXES = (".toml", ".json")

TOP_KEYS = ("name", "mesh", "scale", "upright", "max_hulls", "concavity", "mass", "density",
            "friction", "rgba", "contact_timeconst", "parts")
"""The keys a description may have (at least one of ``mesh`` and ``parts``)."""

PART_KEYS = {
    "box": ("type", "half", "pos", "euler"),
    "sphere": ("type", "radius", "pos"),
    "capsule": ("type", "radius", "half_length", "pos", "euler"),
    "convex": ("type", "vertices", "pos", "euler"),
}
"""The keys of a part, by its ``type``. ``half``: a box's half extents (m); a capsule's axis is
its z before ``euler``; ``vertices`` (k, 3) are in the part's frame (``pos``, ``euler``)."""


def _toml():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            return None
    return tomllib


def read_description(path: str | os.PathLike) -> dict:
    """The table in a ``.toml`` or ``.json`` description file."""
    path = Path(path)
    if not path.is_file():
        raise ObjectError(f"no description file {str(path)!r}")
    suffix = path.suffix.lower()
    if suffix not in DESCRIPTION_SUFFIXES:
        raise ObjectError(f"{path.name}: a description must be {' or '.join(DESCRIPTION_SUFFIXES)}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ObjectError(f"{path.name}: cannot be read as text ({exc})") from None
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ObjectError(f"{path.name}: not valid JSON ({exc})") from None
    else:
        tomllib = _toml()
        if tomllib is None:
            raise ObjectError(f"{path.name}: reading TOML needs Python 3.11 or the tomli "
                              f"package; or write the description as JSON")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ObjectError(f"{path.name}: not valid TOML ({mi._one_line(exc)})") from None
    if not isinstance(data, dict):
        raise ObjectError(f"{path.name}: a description is a table of keys, got "
                          f"{type(data).__name__}")
    return data


def _keys(what: str, table: dict, allowed) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ObjectError(f"{what}: unknown key{'s' if len(unknown) > 1 else ''} "
                          f"{', '.join(map(repr, unknown))}; allowed: {', '.join(allowed)}")


def _number(what: str, v, positive: bool = True) -> float:
    if not mi._is_number(v) or (positive and v <= 0):
        raise ObjectError(f"{what} must be a {'positive ' if positive else ''}number, got {v!r}")
    return float(v)


def _vector(what: str, v, n: int = 3) -> tuple[float, ...]:
    if not (isinstance(v, (list, tuple)) and len(v) == n and all(mi._is_number(x) for x in v)):
        raise ObjectError(f"{what} must be a list of {n} numbers, got {v!r}")
    return tuple(float(x) for x in v)


def parse_part(what: str, table) -> Part:
    """One ``[[parts]]`` table -> a :class:`Part`."""
    if not isinstance(table, dict):
        raise ObjectError(f"{what} must be a table with a type, got {table!r}")
    kind = table.get("type")
    if kind not in PART_KEYS:
        raise ObjectError(f"{what}: type must be one of {', '.join(PART_KEYS)}, got {kind!r}")
    _keys(f"{what} ({kind})", table, PART_KEYS[kind])
    needed = [k for k in PART_KEYS[kind] if k not in ("type", "pos", "euler") and k not in table]
    if needed:
        raise ObjectError(f"{what} ({kind}) needs {', '.join(needed)}")
    pos = _vector(f"{what}: pos", table.get("pos", [0.0, 0.0, 0.0]))
    euler = _vector(f"{what}: euler", table.get("euler", [0.0, 0.0, 0.0]))
    try:
        if kind == "box":
            half = _vector(f"{what}: half", table["half"])
            return box(half, pos=pos, euler=euler)
        if kind == "sphere":
            return sphere(_number(f"{what}: radius", table["radius"]), pos=pos)
        if kind == "capsule":
            return capsule(_number(f"{what}: radius", table["radius"]),
                           _number(f"{what}: half_length", table["half_length"]), pos, euler)
        v = np.asarray(table["vertices"], dtype=object)
        if v.ndim != 2 or v.shape[1] != 3 or not all(mi._is_number(x) for x in v.ravel()):
            raise ObjectError(f"{what}: vertices must be a list of [x, y, z] points")
        v = v.astype(np.float64)
        try:
            ConvexHull(v)
        except Exception:
            raise ObjectError(f"{what}: the vertices span no volume (they lie in a plane, "
                              f"or are fewer than 4)") from None
        return convex(v, pos=pos, euler=euler)
    except ConfigError as exc:
        raise ObjectError(f"{what}: {exc}") from None


def load_description(path: str | os.PathLike, cache: bool = True) -> Shape:
    """The :class:`Shape` a description file describes (see the module's docstring).

    The mass is ``mass``, or ``density`` (default :data:`~mesh_import.DEFAULT_DENSITY`) times
    the volume: the mesh's own plus each primitive's (overlapping primitives count twice, as
    :class:`Shape` counts them when it spreads the mass). A mesh's centre of mass and inertia
    are its own, combined with the primitives' by volume."""
    path = Path(path)
    data = read_description(path)
    what = path.name
    _keys(what, data, TOP_KEYS)
    if "mesh" not in data and "parts" not in data:
        raise ObjectError(f"{what}: needs parts, a mesh, or both")
    if "mass" in data and "density" in data:
        raise ObjectError(f"{what}: give mass or density, not both")
    name = data.get("name", path.stem)
    # a mesh comes in whatever frame its tool wrote; primitives in the one their author chose
    upright = data.get("upright", "mesh" in data)
    if not isinstance(upright, bool):
        raise ObjectError(f"{what}: upright must be true or false, got {upright!r}")
    raw_parts = data.get("parts", [])
    if not isinstance(raw_parts, list):
        raise ObjectError(f"{what}: parts must be a list of tables ([[parts]] in TOML)")
    parts = [parse_part(f"{what}: part {i + 1}", t) for i, t in enumerate(raw_parts)]
    # (volume, centre of mass, inertia per kg) of each solid, in the description's frame
    solids = [(m.volume, m.center_mass, m.moment_inertia / m.volume)
              for m in (p.mesh() for p in parts)]
    friction = data.get("friction", mi.DEFAULT_FRICTION)
    density = data.get("density")
    if density is not None:
        mi.check_physical(what, 1.0, friction, None, density)
    if "mesh" in data:
        if not isinstance(data["mesh"], str):
            raise ObjectError(f"{what}: mesh must be a file name, got {data['mesh']!r}")
        mesh_path = path.parent / data["mesh"]
        if not mesh_path.is_file():
            raise ObjectError(f"{what}: its mesh {data['mesh']!r} is not a file (looked for "
                              f"{mesh_path})")
        hulls, facts = mi.mesh_hulls(mesh_path, data.get("scale", 1.0), upright=False,
                                     max_hulls=data.get("max_hulls", mi.MAX_HULLS),
                                     concavity=data.get("concavity", mi.DEFAULT_CONCAVITY),
                                     cache=cache, need_volume="mass" not in data)
        mesh_parts = mi._parts_of(hulls, facts["ball"])
        if facts["volume"] is not None:
            solids.append((facts["volume"], facts["com"], facts["inertia_per_kg"]))
        else:  # an open mesh (its mass given): its pieces stand in for it
            solids += [(m.volume, m.center_mass, m.moment_inertia / m.volume)
                       for m in (p.mesh() for p in mesh_parts)]
        parts += mesh_parts
    else:
        extra = sorted({"scale", "max_hulls", "concavity"} & set(data))
        if extra:
            raise ObjectError(f"{what}: {', '.join(extra)} apply to a mesh, and there is none")
    if len(parts) > mi.MAX_HULLS:
        raise ObjectError(f"{what}: {len(parts)} pieces, more than {mi.MAX_HULLS} (each is a "
                          f"geom MJX collides at every step)")
    volume = float(sum(v for v, _, _ in solids))
    mass = data.get("mass")
    if mass is None:
        mass = (mi.DEFAULT_DENSITY if density is None else density) * volume
    mi.check_physical(what, mass, friction, volume, density)
    com, inertia = _combine(solids)
    if upright:
        tf = mi.upright_transform(np.concatenate([p.mesh().vertices for p in parts]), com,
                                  inertia)
        parts = [mi.transform_part(p, tf) for p in parts]
        com, inertia = tf[:3, :3] @ com + tf[:3, 3], tf[:3, :3] @ inertia @ tf[:3, :3].T
    shape = mi.make_shape(name, tuple(parts), mass, friction,
                          data.get("rgba", mi.DEFAULT_RGBA), data.get("contact_timeconst"),
                          (com, inertia * mass))
    mi.check_extents(what, shape.mesh.vertices)
    return shape


def _combine(solids) -> tuple[np.ndarray, np.ndarray]:
    """The centre of mass (3,) and inertia per kg (3, 3) of solids of one density, each
    (volume, centre of mass, inertia per kg about it)."""
    vols = np.array([v for v, _, _ in solids])
    w = vols / vols.sum()
    coms = np.array([c for _, c, _ in solids])
    com = (w[:, None] * coms).sum(0)
    inertia = np.zeros((3, 3))
    for wi, c, i in zip(w, coms, (i for _, _, i in solids), strict=True):
        d = c - com
        inertia += wi * (np.asarray(i) + d @ d * np.eye(3) - np.outer(d, d))
    return com, inertia


def load_object(path: str | os.PathLike, **options) -> Shape:
    """An object from a file, by its suffix: a description (``.toml``, ``.json``;
    :func:`load_description`) or a mesh (:data:`~mesh_import.MESH_SUFFIXES`;
    :func:`~mesh_import.load_mesh`, with ``options``)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in DESCRIPTION_SUFFIXES:
        if set(options) - {"cache"}:
            raise ObjectError(f"{path.name}: a description file sets its own properties; "
                              f"options {sorted(set(options) - {'cache'})} apply to meshes")
        return load_description(path, **options)
    if suffix in mi.MESH_SUFFIXES:
        return mi.load_mesh(path, **options)
    raise ObjectError(f"{path.name}: not an object file; allowed suffixes: "
                      f"{', '.join(DESCRIPTION_SUFFIXES + mi.MESH_SUFFIXES)}")
