"""Objects from mesh files: read, check, split into MJX-collidable convex pieces, stand upright.

:func:`load_mesh` turns any mesh trimesh reads (OBJ, STL, PLY, OFF, GLB/GLTF scenes, their
meshes concatenated) into a :class:`~mjx_tamp.geometry.shapes.Shape`:

1. read and scale it; merge duplicate vertices, drop degenerate faces, fix the winding and, when
   it is open, fill its holes;
2. check it is an object the robot can handle (:data:`LIMITS`);
3. split it into at most ``max_hulls`` convex pieces with CoACD (a convex input is its own
   hull), and simplify every piece to at most :data:`MAX_HULL_VERTICES` vertices (MJX's limit)
   by removing the vertices whose removal loses the least volume (:func:`simplify_hull`),
   bisecting pieces that lose too much; a ball becomes a sphere, a box hull a box;
4. turn it into its most stable resting pose (z up), the long side of its footprint along x,
   the origin at the centre of its bounding box (:func:`upright_transform`);
5. give it its mass, ``mass`` or ``density`` times the mesh's volume, and the mesh's own centre
   of mass and inertia.

Steps 3 and 4 (seconds to a minute of CoACD) are cached on disk, keyed by the file's content and
the settings (:func:`cache_dir`). Every problem is an :class:`~mjx_tamp.errors.ObjectError` of
one line that names it and what is allowed. docs/objects.md explains the choices.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import logging
import os
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from mjx_tamp.errors import ConfigError, ObjectError
from mjx_tamp.geometry.shapes import MAX_HULL_VERTICES, GeomKind, Part, Shape

_log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
"""The mesh formats :func:`load_mesh` reads (those of trimesh's that hold faces)."""

MAX_HULLS = 16
"""The most convex pieces an object may have. Each piece is one geom, and MJX tests every geom
against every geom it may touch (table, fixtures, fingers, hand, the other objects) at every
step of every rollout, convex meshes being its dearest pairs: the library's objects have 1-3
pieces, and 16 keeps a mug's wall, base and handle (CoACD merges finer splits down to this)."""

DEFAULT_DENSITY = 500.0
"""kg/m^3 for a mesh given without mass or density: a wood-like 500 (pine to oak is 400-750)."""
DEFAULT_FRICTION = 0.6
"""Sliding friction for a mesh given without one: wood or plastic on wood."""
DEFAULT_RGBA = (0.55, 0.6, 0.65, 1.0)

DEFAULT_CONCAVITY = 0.05
"""CoACD's concavity threshold (its default): a piece is split while its concavity, relative to
the object's size, exceeds this."""


OPEN_RESOLUTION = 30
"""CoACD's voxel resolution for remeshing an open mesh into a closed one (its default is 50):
the remeshing dominates its time (tens of seconds for a small open box at 50), and an open mesh
is an approximation anyway."""

LOSS_TARGET = 0.05
""":func:`convex_pieces` bisects pieces, up to ``max_hulls``, until their simplification to 32
vertices loses at most this share of the volume."""


@dataclasses.dataclass(frozen=True)
class Limits:
    """What an object must satisfy for the robot (a Franka Panda with its parallel gripper) and
    the workspace; checked by :func:`check_object`.

    - ``max_extent`` (m): the largest side of the object's tightest bounding box. The table's
      reachable area is about 0.8 m by 1 m, and a longer object sweeps through the arm and the
      fixtures when it turns.
    - ``min_extent`` (m): the largest side must reach this; a smaller object is below what the
      fingers (1.8 cm wide pads) can take in any grasp.
    - ``flat`` (m): a mesh thinner than this in every direction but two (a sheet of zero
      thickness, a plane) has no volume to simulate.
    - ``max_mass`` (kg): the Panda's rated payload, 3 kg.
    - ``density`` (kg/m^3): from foams (polystyrene, about 15) to tungsten (19 300); a mass and
      volume that imply a density outside this are a unit error (a mesh in millimetres, a mass in
      grams).
    - ``max_friction``: MuJoCo's sliding coefficient; rubber on wood is about 1, and above 2 a
      grasp or push would rely on no real material.
    - ``max_volume_loss``: the share of volume the convex pieces may lose to MJX's vertex limit.
    """

    max_extent: float = 0.6
    min_extent: float = 0.01
    flat: float = 1e-4
    max_mass: float = 3.0
    density: tuple[float, float] = (10.0, 20_000.0)
    max_friction: float = 2.0
    max_volume_loss: float = 0.15


LIMITS = Limits()


def check_physical(what: str, mass: float, friction: float, volume: float | None,
                   density: float | None = None) -> None:
    """Raises :class:`ObjectError` unless ``mass`` (kg), ``friction``, the given ``density``
    and the density implied by ``mass`` / ``volume`` (m^3) are within :data:`LIMITS`."""
    lim = LIMITS
    lo, hi = lim.density
    if density is not None and not (_is_number(density) and lo <= density <= hi):
        raise ObjectError(f"{what}: density {density!r} kg/m^3 is outside [{lo:g}, {hi:g}] "
                          f"(foam to tungsten)")
    if not (_is_number(mass) and 0 < mass <= lim.max_mass):
        raise ObjectError(f"{what}: mass {mass!r} kg is outside (0, {lim.max_mass:g}] (the "
                          f"Panda's payload)")
    if not (_is_number(friction) and 0 < friction <= lim.max_friction):
        raise ObjectError(f"{what}: friction {friction!r} is outside (0, "
                          f"{lim.max_friction:g}]")
    if volume is not None and density is None and not lo <= mass / volume <= hi:
        raise ObjectError(f"{what}: mass {mass:g} kg in {volume * 1e6:.3g} cm^3 is a density "
                          f"of {mass / volume:.3g} kg/m^3, outside [{lo:g}, {hi:g}]: is the "
                          f"mass in kg and the mesh in metres?")


def check_extents(what: str, points: np.ndarray) -> np.ndarray:
    """The sides (3,) of the tightest box around ``points`` (n, 3), largest first; raises
    :class:`ObjectError` for a flat object, or one too large or too small (:data:`LIMITS`)."""
    lim = LIMITS
    points = np.asarray(points, np.float64)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            _, ext = trimesh.bounds.oriented_bounds(points)
        if not np.isfinite(ext).all():
            raise ValueError(ext)
    except Exception:  # qhull fails on points in a plane or on a line: their principal axes
        centred = points - points.mean(0)
        _, _, axes = np.linalg.svd(centred, full_matrices=False)
        proj = centred @ axes.T
        ext = np.pad(proj.max(0) - proj.min(0), (0, 3))[:3]
    ext = np.sort(np.asarray(ext))[::-1]
    if ext[0] > lim.max_extent:
        raise ObjectError(f"{what} is {ext[0]:.3g} m long, larger than the workspace allows "
                          f"(largest extent at most {lim.max_extent} m); if the file is in "
                          f"millimetres, scale it by 0.001")
    if ext[0] < lim.min_extent:
        raise ObjectError(f"{what} is {ext[0] * 1000:.3g} mm at most, too small to grasp "
                          f"(its largest extent must be at least {lim.min_extent * 100:g} cm); "
                          f"if the file is in another unit, scale it")
    if ext[2] < lim.flat:
        raise ObjectError(f"{what} is flat ({ext[2] * 1000:.2g} mm thick, at least "
                          f"{lim.flat * 1000:g} mm needed): a solid needs a volume")
    return ext


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) \
        and bool(np.isfinite(x))


# -- reading ---------------------------------------------------------------------------------


def read_mesh(path: str | os.PathLike, scale: float | Sequence[float] = 1.0
              ) -> tuple[trimesh.Trimesh, list[str]]:
    """The mesh in ``path`` scaled by ``scale`` (a factor, or one per axis), cleaned, and what
    was repaired (empty when nothing was). A scene's meshes (a GLB's nodes, an OBJ's objects)
    are cleaned one by one and concatenated in the scene's frame."""
    path = Path(path)
    if not path.is_file():
        raise ObjectError(f"no mesh file {str(path)!r}: "
                          + ("it is a directory" if path.exists() else "it does not exist"))
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectError(f"{path.name}: not a mesh file; allowed suffixes: "
                          f"{', '.join(MESH_SUFFIXES)} (or .toml/.json descriptions)")
    factors = _scale(path.name, scale)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            bodies = trimesh.load(str(path), force="scene").dump()
    except Exception as exc:  # every reader raises its own kinds
        raise ObjectError(f"{path.name}: cannot be read as a mesh "
                          f"({type(exc).__name__}: {_one_line(exc)})") from None
    bodies = [b.copy() for b in bodies if isinstance(b, trimesh.Trimesh) and len(b.faces)]
    if not bodies:
        raise ObjectError(f"{path.name}: holds no triangles (empty, a point cloud, or not a "
                          f"mesh); a solid object needs a closed triangle mesh")
    repaired: list[str] = []
    for body in bodies:  # each on its own: bodies that touch must not share vertices
        if not np.isfinite(body.vertices).all():
            raise ObjectError(f"{path.name}: has vertices that are not finite numbers")
        if np.ndim(factors) == 0:
            body.apply_scale(factors)
        else:
            body.apply_transform(np.diag([*factors, 1.0]))
        with np.errstate(divide="ignore", invalid="ignore"):  # an open or flat body's volume
            try:
                done = _repair(body)
            except ObjectError as exc:
                raise ObjectError(f"{path.name}: {exc}") from None
        repaired += [r for r in done if r not in repaired]
    mesh = bodies[0] if len(bodies) == 1 else trimesh.util.concatenate(bodies)
    return mesh, repaired


def _repair(mesh: trimesh.Trimesh) -> list[str]:
    """Cleans ``mesh`` in place; returns what was repaired."""
    repaired = []
    before = (len(mesh.vertices), len(mesh.faces))
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if (len(mesh.vertices), len(mesh.faces)) != before:
        repaired.append("merged duplicate vertices and dropped degenerate faces")
    if len(mesh.faces) == 0:
        raise ObjectError("every triangle of the mesh is degenerate (zero area)")
    if not mesh.is_winding_consistent or mesh.volume < 0:
        trimesh.repair.fix_normals(mesh)
        repaired.append("fixed the winding")
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        repaired.append("filled holes")
    return repaired


def _scale(what: str, scale) -> float | np.ndarray:
    try:
        s = np.asarray(scale, dtype=np.float64) if not isinstance(scale, (str, bool)) \
            else np.array(np.nan)
    except (TypeError, ValueError):
        s = np.array(np.nan)
    if s.shape not in ((), (3,)) or not np.isfinite(s).all() or (s <= 0).any():
        raise ObjectError(f"{what}: scale must be a positive number or three (x, y, z), got "
                          f"{scale!r}")
    return float(s) if s.shape == () else s


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:200] + ("..." if len(text) > 200 else "")


# -- convex pieces ---------------------------------------------------------------------------


def simplify_hull(points: np.ndarray, max_vertices: int = MAX_HULL_VERTICES) -> np.ndarray:
    """The vertices (k, 3), k <= ``max_vertices``, of a convex hull inside that of ``points``
    (n, 3), a subset of them: hull vertices are removed cheapest first, the cost of one being
    the volume its removal loses, never one that holds the hull's extreme x, y or z (so the
    extents stay).

    For points in convex position, removing vertex j cuts off exactly hull(j and its
    neighbours) less hull(its neighbours), and changes only its neighbours' costs; vertices
    that are not neighbours are removed together, a third of the excess at a time, so that a
    hull of hundreds of vertices takes a few dozen hulls of all its points."""
    points = np.asarray(points, dtype=np.float64)
    pts = points[ConvexHull(points).vertices]
    if len(pts) <= max_vertices:
        return pts
    keep = np.ones(len(pts), bool)
    protected = set(np.argmin(pts, 0).tolist()) | set(np.argmax(pts, 0).tolist())

    def neighbours() -> dict[int, set[int]]:
        current = np.flatnonzero(keep)
        tri = current[ConvexHull(pts[current]).simplices]
        out: dict[int, set[int]] = {int(i): set() for i in current}
        for a, b, c in tri.tolist():
            out[a] |= {b, c}
            out[b] |= {a, c}
            out[c] |= {a, b}
        return out

    def cost(j: int, link: set[int]) -> float:
        ring = pts[sorted(link)]
        return _volume(np.vstack([ring, pts[j]])) - _volume(ring)

    adj = neighbours()
    costs = {j: cost(j, adj[j]) for j in adj if j not in protected}
    while keep.sum() > max_vertices and costs:
        # the cheapest vertices, none next to another: their cut-off regions are disjoint, so
        # removing them together is removing them one by one (a third of the excess at a time)
        batch, blocked = [], set()
        for j in sorted(costs, key=costs.get):
            if len(batch) >= max(1, (keep.sum() - max_vertices) // 3):
                break
            if j not in blocked:
                batch.append(j)
                blocked |= adj[j] | {j}
        changed = set().union(*(adj[j] for j in batch)) - set(batch)
        for j in batch:
            keep[j] = False
            del costs[j]
        adj = neighbours()
        for j in changed & costs.keys():
            costs[j] = cost(j, adj[j])
    return pts[keep]


def _volume(points: np.ndarray) -> float:
    """The volume of the convex hull of ``points``; 0 for fewer than 4 or coplanar ones."""
    if len(points) < 4:
        return 0.0
    try:
        return float(ConvexHull(points).volume)
    except Exception:  # qhull: flat or degenerate input
        return 0.0


def sphere_fit(points: np.ndarray, tol: float = 0.01) -> tuple[np.ndarray, float] | None:
    """(centre (3,), radius) when the convex hull of ``points`` (n, 3) is a sphere: more than
    :data:`MAX_HULL_VERTICES` hull vertices, all within ``tol`` (relative) of one distance from
    their mean, and a hull that fills at least 90 % of that sphere (a cylinder's vertices also
    lie on one sphere). MJX collides a sphere exactly and cheaply, where 32 vertices keep only
    about 80 % of a ball's volume."""
    hull = ConvexHull(points)
    v = points[hull.vertices]
    if len(v) <= MAX_HULL_VERTICES:
        return None
    centre = v.mean(0)
    r = np.linalg.norm(v - centre, axis=1)
    if r.max() - r.min() > tol * r.mean() or hull.volume < 0.9 * 4 / 3 * np.pi * r.mean() ** 3:
        return None
    return centre, float(r.mean())


def convex_pieces(mesh: trimesh.Trimesh, max_hulls: int = MAX_HULLS,
                  concavity: float = DEFAULT_CONCAVITY
                  ) -> tuple[list[np.ndarray], float, tuple[np.ndarray, float] | None]:
    """At most ``max_hulls`` convex pieces of ``mesh``, each as its vertices (k, 3), k <= 32;
    the share of the pieces' volume their simplification to 32 vertices lost; and, for a ball
    (:func:`sphere_fit`), its (centre, radius), to be simulated as a sphere (its one piece then
    only stands for it in frame computations).

    A mesh within 1 % of its convex hull's volume is its own hull; another is decomposed by
    CoACD (``concavity`` its threshold), with its remeshing step (which makes an open or
    self-intersecting mesh manifold) only when the mesh is not watertight. Pieces that lose
    much volume to the vertex limit are then bisected (:data:`LOSS_TARGET`)."""
    import coacd

    coacd.set_log_level("error")
    if mesh.is_watertight and mesh.volume >= 0.99 * mesh.convex_hull.volume:
        raw = [np.asarray(mesh.convex_hull.vertices)]
        ball = sphere_fit(raw[0])
        if ball is not None:
            return [simplify_hull(raw[0])], 0.0, ball
    else:
        try:
            parts = coacd.run_coacd(
                coacd.Mesh(np.asarray(mesh.vertices, np.float64),
                           np.asarray(mesh.faces, np.int32)),
                threshold=concavity, max_convex_hull=max_hulls,
                preprocess_mode="off" if mesh.is_watertight else "on",
                preprocess_resolution=OPEN_RESOLUTION, seed=0)
        except Exception as exc:
            raise ObjectError(f"CoACD could not decompose the mesh "
                              f"({type(exc).__name__}: {_one_line(exc)})") from None
        raw = [np.asarray(v, np.float64) for v, _ in parts]
    pieces = []  # (full-resolution vertices, simplified vertices, their two volumes)
    for v in raw:
        try:
            pieces.append(_piece(v))
        except Exception:  # a flat sliver: no volume, no piece
            continue
    pieces = [pc for pc in pieces if pc[2] > 0]
    if not pieces:
        raise ObjectError("the mesh has no convex piece of positive volume")
    total = sum(pc[2] for pc in pieces)
    pieces = [pc for pc in pieces if pc[2] >= 1e-4 * total]  # CoACD's crumbs
    if len(pieces) > max_hulls:
        raise ObjectError(f"the mesh split into {len(pieces)} convex pieces, more than "
                          f"max_hulls={max_hulls}")
    # Where simplifying loses too much (a ball's 32 vertices keep only 81 % of it), bisect the
    # piece that loses most: each half keeps more of itself with its own 32 vertices.
    while len(pieces) < max_hulls:
        lost = np.array([full - kept for _, _, full, kept in pieces])
        if lost.sum() <= LOSS_TARGET * total:
            break
        worst = int(np.argmax(lost))
        try:
            halves = [_piece(h) for h in bisect_convex(pieces[worst][0])]
        except Exception:
            break
        pieces[worst:worst + 1] = halves
    before = sum(pc[2] for pc in pieces)
    after = sum(pc[3] for pc in pieces)
    return [pc[1] for pc in pieces], 1.0 - after / before, None


def _piece(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    simple = simplify_hull(v)
    return v, simple, ConvexHull(v).volume, ConvexHull(simple).volume


def bisect_convex(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The convex hull of ``points`` (n, 3) cut in two by the plane through its vertices' mean
    normal to their axis of largest spread: each half's points (the hull's vertices on its side
    and where the hull's edges cross the plane)."""
    hull = ConvexHull(points)
    v = points[hull.vertices]
    centre = v.mean(0)
    _, _, axes = np.linalg.svd(v - centre, full_matrices=False)
    normal = axes[0]
    d = (points - centre) @ normal
    edges = np.concatenate([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]],
                            hull.simplices[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    da, db = d[edges[:, 0]], d[edges[:, 1]]
    cross = edges[(da < 0) != (db < 0)]
    t = d[cross[:, 0]] / (d[cross[:, 0]] - d[cross[:, 1]])
    cut = points[cross[:, 0]] + t[:, None] * (points[cross[:, 1]] - points[cross[:, 0]])
    side = d[hull.vertices]
    return (np.concatenate([v[side >= 0], cut]), np.concatenate([v[side < 0], cut]))


def _parts_of(hulls: Sequence[np.ndarray], ball: np.ndarray | None = None
              ) -> tuple[Part, ...]:
    """One part per hull: a box primitive where the hull is a box (MJX collides those
    cheaper and exactly), else a convex mesh; or a sphere, for a ``ball`` (cx, cy, cz, r)."""
    if ball is not None:
        return (Part(GeomKind.SPHERE, (float(ball[3]),), tuple(float(c) for c in ball[:3])),)
    parts = []
    for v in hulls:
        part = _as_box(v)
        parts.append(part if part is not None else Part(GeomKind.MESH, vertices=v))
    return tuple(parts)


def _as_box(v: np.ndarray) -> Part | None:
    if len(v) != 8:
        return None
    try:
        to_origin, ext = trimesh.bounds.oriented_bounds(v)
        volume = ConvexHull(v).volume
    except Exception:
        return None
    if abs(np.prod(ext) - volume) > 1e-6 * volume:
        return None
    frame = np.linalg.inv(to_origin)
    if np.linalg.det(frame[:3, :3]) < 0:
        return None
    x, y, z, w = Rotation.from_matrix(frame[:3, :3]).as_quat()
    return Part(GeomKind.BOX, tuple(float(e) / 2 for e in ext),
                tuple(float(p) for p in frame[:3, 3]), (float(w), float(x), float(y), float(z)))


# -- the object frame ------------------------------------------------------------------------


COMPACT_ASPECT = 1.5
"""A footprint whose smallest rectangle is less elongated than this (a mug, a ball) is turned
by its principal axis, not by the rectangle (see :func:`upright_transform`)."""
YAW_SNAP = float(np.deg2rad(10.0))
"""A principal axis this close to a side of the footprint's smallest rectangle is snapped to
it."""


def upright_transform(hull_points: np.ndarray, center_mass: np.ndarray,
                      inertia: np.ndarray) -> np.ndarray:
    """The rigid transform (4, 4) that re-expresses an object (its convex hull's points (n, 3),
    centre of mass (3,) and inertia (3, 3) about it, any scale) in its upright frame:

    - z up in its most stable resting pose: the most probable of trimesh's quasi-static stable
      poses (``trimesh.poses.compute_stable_poses``) of the hull with this centre of mass;
    - x along the footprint's long axis: the long side of the smallest-area rectangle around
      the footprint (a tool's handle lies along x); for a compact footprint (that rectangle's
      sides within :data:`COMPACT_ASPECT`), the horizontal principal axis of largest spread
      instead (a mug's handle lies along x), snapped to the rectangle within :data:`YAW_SNAP`;
      x points to the side of the centre of mass (a tool's head, a mug's handle at +x);
    - the origin at the centre of its bounding box (x, y and the middle of its height)."""
    hull = trimesh.Trimesh(vertices=hull_points).convex_hull
    poses, _ = trimesh.poses.compute_stable_poses(hull, center_mass=center_mass, seed=0)
    rot = np.asarray(poses[0])[:3, :3]
    pts, com, inertia = hull.vertices @ rot.T, rot @ center_mass, rot @ inertia @ rot.T
    yaw = _footprint_yaw(pts[:, :2], inertia)
    rz = Rotation.from_euler("z", -yaw).as_matrix()
    pts, com = pts @ rz.T, rz @ com
    lo, hi = pts.min(0), pts.max(0)
    if com[0] - (lo[0] + hi[0]) / 2 < -1e-6 * (hi[0] - lo[0]):
        flip = Rotation.from_euler("z", np.pi).as_matrix()
        rz, pts = flip @ rz, pts @ flip.T
        lo, hi = pts.min(0), pts.max(0)
    out = np.eye(4)
    out[:3, :3] = rz @ rot
    out[:3, 3] = -(lo + hi) / 2
    return out


def _footprint_yaw(xy: np.ndarray, inertia: np.ndarray) -> float:
    """The heading (rad) of the footprint's long axis: of ``xy`` (n, 2), the hull's points seen
    from above, and ``inertia`` (3, 3) in the same frame (see :func:`upright_transform`)."""
    # the spread in the plane, up to an isotropic term: [[Iyy, -Ixy], [-Ixy, Ixx]]
    spread = np.array([[inertia[1, 1], -inertia[0, 1]], [-inertia[0, 1], inertia[0, 0]]])
    evals, evecs = np.linalg.eigh(spread)
    major = evecs[:, -1]
    principal = float(np.arctan2(major[1], major[0]))
    ring = xy[ConvexHull(xy).vertices]
    edges = np.roll(ring, -1, axis=0) - ring
    best, best_area, best_ext = 0.0, np.inf, (1.0, 1.0)
    for a in np.unique(np.round(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2), 9)):
        c, s = np.cos(a), np.sin(a)
        r = ring @ np.array([[c, -s], [s, c]])
        ext = r.max(0) - r.min(0)
        if ext[0] * ext[1] < best_area * (1 - 1e-9):
            best, best_area, best_ext = float(a), ext[0] * ext[1], ext
    if best_ext[1] > best_ext[0]:
        best += np.pi / 2  # the long side along x
    compact = max(best_ext) < COMPACT_ASPECT * min(best_ext)
    if not compact or evals[-1] - evals[0] <= 1e-9 * max(evals[-1], 1e-30):
        return float(best)  # elongated, or no principal axis (a disc, a square)
    for side in (best, best + np.pi / 2):
        if abs(np.angle(np.exp(2j * (side - principal)))) / 2 <= YAW_SNAP:
            return float(side)
    return principal


def transform_part(part: Part, tf: np.ndarray) -> Part:
    """``part`` moved by the rigid transform ``tf`` (4, 4) of its object's frame."""
    rot = Rotation.from_matrix(tf[:3, :3])
    w, x, y, z = part.quat
    q = (rot * Rotation.from_quat([x, y, z, w])).as_quat()
    pos = rot.apply(part.pos) + tf[:3, 3]
    return dataclasses.replace(part, pos=tuple(float(p) for p in pos),
                               quat=(float(q[3]), float(q[0]), float(q[1]), float(q[2])))


def upright_parts(parts: Sequence[Part]) -> tuple[Part, ...]:
    """``parts`` (of uniform density) re-expressed in their upright frame
    (:func:`upright_transform`)."""
    probe = Shape("probe", tuple(parts), mass=1.0)
    _, com, inertia = probe.mass_properties
    tf = upright_transform(probe.mesh.vertices, com, inertia)
    return tuple(transform_part(p, tf) for p in parts)


# -- the cache -------------------------------------------------------------------------------

CACHE_ENV = "MJX_TAMP_OBJECT_CACHE"
CACHE_VERSION = 1


def cache_dir() -> Path | None:
    """Where decompositions are cached: ``$MJX_TAMP_OBJECT_CACHE`` when set (``off``: no
    cache), else ``$XDG_CACHE_HOME/mjx_tamp/objects`` (``~/.cache/mjx_tamp/objects``)."""
    v = os.environ.get(CACHE_ENV)
    if v is not None and v.strip().lower() in ("", "0", "off", "none", "false"):
        return None
    if v:
        return Path(v).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mjx_tamp" / "objects"


def _cache_key(data: bytes, settings: dict) -> str:
    from importlib.metadata import version

    h = hashlib.sha256(data)
    h.update(json.dumps({**settings, "cache": CACHE_VERSION, "coacd": version("coacd"),
                         "trimesh": trimesh.__version__}, sort_keys=True).encode())
    return h.hexdigest()[:32]


def _read_cache(path: Path) -> tuple[list[np.ndarray], dict] | None:
    """The cached hulls and facts, or None if absent or unreadable (then rebuilt)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            hulls = [np.asarray(z[f"hull_{i}"], np.float64) for i in range(meta["n"])]
        ok = all(h.ndim == 2 and h.shape[1] == 3 and 4 <= len(h) <= MAX_HULL_VERTICES
                 and np.isfinite(h).all() for h in hulls) and len(hulls) >= 1 and all(
            k in meta for k in ("volume_loss", "volume", "com", "inertia_per_kg", "ball"))
        if ok:
            return hulls, meta
    except Exception:  # a truncated or foreign file is rebuilt
        pass
    _log.warning("object cache entry %s is unreadable; rebuilding it", path)
    return None


def _write_cache(path: Path, hulls: list[np.ndarray], meta: dict) -> None:
    """Writes atomically (a temporary file in the same directory, then a rename), so a reader
    never sees half a file; a cache that cannot be written is skipped."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps({**meta, "n": len(hulls)})),
                 **{f"hull_{i}": h for i, h in enumerate(hulls)})
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(buf.getvalue())
        os.replace(tmp, path)
    except OSError as exc:
        _log.warning("cannot write the object cache %s: %s", path, exc)


# -- the loader ------------------------------------------------------------------------------


def mesh_hulls(path: str | os.PathLike, scale: float | Sequence[float] = 1.0,
               upright: bool = True, max_hulls: int = MAX_HULLS,
               concavity: float = DEFAULT_CONCAVITY, cache: bool = True,
               need_volume: bool = True) -> tuple[list[np.ndarray], dict]:
    """The convex pieces of the mesh in ``path`` (their vertices (k, 3), k <= 32, in the upright
    frame or, with ``upright=False``, in the file's scaled frame), and facts about it:

    - ``volume`` (m^3), ``com`` (3,) and ``inertia_per_kg`` (3, 3, about the centre of mass) of
      the mesh itself at uniform density, in the same frame; all None when the mesh is open;
    - ``volume_loss``: the share of the pieces' volume lost to the 32-vertex limit;
    - ``repaired``: what was repaired; ``cached``: whether the pieces came from the cache.

    ``need_volume``: the mass is to come from the volume, so an open mesh is refused."""
    path = Path(path)
    if not (isinstance(max_hulls, (int, np.integer)) and not isinstance(max_hulls, bool)
            and 1 <= max_hulls <= MAX_HULLS):
        raise ObjectError(f"{path.name}: max_hulls must be an integer in [1, {MAX_HULLS}], "
                          f"got {max_hulls!r}")
    if not (_is_number(concavity) and 0.01 <= concavity <= 1.0):
        raise ObjectError(f"{path.name}: concavity must be in [0.01, 1], got {concavity!r}")
    mesh, repaired = read_mesh(path, scale)
    check_extents(path.name, mesh.vertices)
    if not mesh.is_watertight and need_volume:
        raise ObjectError(f"{path.name}: the mesh is not closed ({_open_edges(mesh)} open "
                          f"edges after merging duplicate vertices, fixing the winding and "
                          f"filling holes), so it has no volume to give its mass; close it in "
                          f"a mesh editor, or give its mass")
    if mesh.is_watertight and abs(mesh.volume) < 1e-9:
        raise ObjectError(f"{path.name}: the mesh encloses no volume "
                          f"({abs(mesh.volume) * 1e9:.3g} mm^3; at least 1 mm^3)")
    factors = _scale(path.name, scale)
    settings = {"scale": np.atleast_1d(factors).tolist(), "upright": bool(upright),
                "max_hulls": int(max_hulls), "concavity": float(concavity)}
    where = cache_dir() if cache else None
    entry = where / f"{_cache_key(path.read_bytes(), settings)}.npz" if where else None
    hit = _read_cache(entry) if entry is not None else None
    if hit is not None:
        hulls, meta = hit
        return hulls, {**_unpack(meta), "repaired": repaired, "cached": True}
    hulls, loss, ball = convex_pieces(mesh, max_hulls, concavity)
    if loss > LIMITS.max_volume_loss:
        raise ObjectError(f"{path.name}: its convex pieces lose {loss:.0%} of their volume to "
                          f"MJX's {MAX_HULL_VERTICES} vertices per piece (at most "
                          f"{LIMITS.max_volume_loss:.0%}); raise max_hulls or lower concavity")
    closed = mesh.is_watertight
    com = np.asarray(mesh.center_mass) if closed else None
    inertia = np.asarray(mesh.moment_inertia) / mesh.volume if closed else None
    if upright:
        if com is None:
            probe = Shape("probe", tuple(Part(GeomKind.MESH, vertices=h) for h in hulls), 1.0)
            _, centre, spread = probe.mass_properties
        else:
            centre, spread = com, inertia
        tf = upright_transform(np.concatenate(hulls), centre, spread)
        rot = tf[:3, :3]
        if ball is not None:  # a ball's origin is its centre
            tf[:3, 3] = -rot @ ball[0]
        hulls = [h @ rot.T + tf[:3, 3] for h in hulls]
        if closed:
            com, inertia = rot @ com + tf[:3, 3], rot @ inertia @ rot.T
        if ball is not None:
            ball = (rot @ ball[0] + tf[:3, 3], ball[1])
    meta = {"volume_loss": float(loss), "volume": float(mesh.volume) if closed else None,
            "ball": None if ball is None else [*map(float, ball[0]), ball[1]],
            "com": None if com is None else com.tolist(),
            "inertia_per_kg": None if inertia is None else inertia.tolist()}
    if entry is not None:
        _write_cache(entry, hulls, meta)
    return hulls, {**_unpack(meta), "repaired": repaired, "cached": False}


def _unpack(meta: dict) -> dict:
    return {k: (np.asarray(v) if k in ("com", "inertia_per_kg", "ball") and v is not None
                else v)
            for k, v in meta.items() if k != "n"}


def _open_edges(mesh: trimesh.Trimesh) -> int:
    edges = np.sort(mesh.edges, axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts != 2).sum())


def load_mesh(path: str | os.PathLike, *, name: str | None = None,
              scale: float | Sequence[float] = 1.0, mass: float | None = None,
              density: float | None = None, friction: float = DEFAULT_FRICTION,
              rgba: Sequence[float] = DEFAULT_RGBA, contact_timeconst: float | None = None,
              upright: bool = True, max_hulls: int = MAX_HULLS,
              concavity: float = DEFAULT_CONCAVITY, cache: bool = True) -> Shape:
    """A :class:`Shape` from a mesh file (any of :data:`MESH_SUFFIXES`), in metres after
    ``scale``.

    ``name``: the shape's name (default: the file's stem). ``mass`` (kg) or ``density``
    (kg/m^3; default :data:`DEFAULT_DENSITY`) gives its mass, the latter times the mesh's
    volume; Shape spreads it over the pieces by volume. ``friction``, ``rgba`` and
    ``contact_timeconst`` are :class:`Shape`'s. ``upright`` (default) re-expresses it in its
    resting frame (:func:`upright_transform`); ``False`` keeps the file's frame. ``max_hulls``
    and ``concavity`` bound and steer the decomposition; ``cache=False`` ignores the cache.

    Raises :class:`ObjectError` for anything that cannot become an object (:data:`LIMITS`)."""
    path = Path(path)
    if mass is not None and density is not None:
        raise ObjectError(f"{path.name}: give mass or density, not both")
    if density is not None:
        check_physical(path.name, 1.0, friction, None, density)
    hulls, facts = mesh_hulls(path, scale, upright, max_hulls, concavity, cache,
                              need_volume=mass is None)
    volume = facts["volume"] or sum(ConvexHull(h).volume for h in hulls)
    given = density
    if mass is None:
        density = DEFAULT_DENSITY if density is None else density
        mass = density * volume
    check_physical(path.name, mass, friction, volume, given)
    inertial = None if facts["com"] is None else (facts["com"],
                                                  facts["inertia_per_kg"] * mass)
    return make_shape(name or path.stem, _parts_of(hulls, facts["ball"]), mass, friction, rgba,
                      contact_timeconst, inertial)


def make_shape(name: str, parts: tuple[Part, ...], mass: float, friction: float,
               rgba: Sequence[float], contact_timeconst: float | None,
               inertial: tuple[np.ndarray, np.ndarray] | None = None) -> Shape:
    """A :class:`Shape`, its argument errors raised as :class:`ObjectError`."""
    rgba = tuple(rgba) if isinstance(rgba, (list, tuple, np.ndarray)) else rgba
    if not (isinstance(rgba, tuple) and len(rgba) == 4 and all(_is_number(c) and 0 <= c <= 1
                                                             for c in rgba)):
        raise ObjectError(f"{name}: rgba must be four numbers in [0, 1], got {rgba!r}")
    if not isinstance(name, str) or not name.strip():
        raise ObjectError(f"an object's name must be a non-empty string, got {name!r}")
    if contact_timeconst is not None and not (_is_number(contact_timeconst)
                                              and 0 < contact_timeconst <= 1):
        raise ObjectError(f"{name}: contact_timeconst must be in (0, 1] s or unset, got "
                          f"{contact_timeconst!r}")
    try:
        return Shape(name, parts, float(mass), float(friction),
                     tuple(float(c) for c in rgba), contact_timeconst, inertial)
    except ConfigError as exc:
        raise ObjectError(str(exc)) from None
