"""Object shapes as unions of convex pieces, with mass properties and surface samples.

Every piece is one MuJoCo geom that MJX can collide: a box, sphere, capsule or convex mesh of at
most :data:`MAX_HULL_VERTICES` vertices. trimesh supplies each piece's surface, volume and inertia.
"""

from __future__ import annotations

import dataclasses
import enum
from functools import cached_property

import jax
import numpy as np
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from mjx_tamp.arrays import f32
from mjx_tamp.errors import ConfigError

MAX_HULL_VERTICES = 32
"""MJX's convex collision slows sharply with larger hulls; pieces are kept under this."""


class GeomKind(enum.Enum):
    BOX = "box"
    SPHERE = "sphere"
    CAPSULE = "capsule"
    MESH = "mesh"


@dataclasses.dataclass(frozen=True, eq=False)
class Part:
    """One convex piece in its object's frame.

    ``size``: box half extents (3,), sphere (radius,), capsule (radius, half length along z); for a
    mesh, ``vertices`` (k, 3) in the piece frame with k <= 32. ``pos`` (3,), ``quat`` (4,) wxyz.
    """

    kind: GeomKind
    size: tuple[float, ...] = ()
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    vertices: np.ndarray | None = None

    def __post_init__(self):
        want = {GeomKind.BOX: 3, GeomKind.SPHERE: 1, GeomKind.CAPSULE: 2, GeomKind.MESH: 0}
        if len(self.size) != want[self.kind]:
            raise ConfigError(f"a {self.kind.value} part needs {want[self.kind]} size values, "
                              f"got {self.size}")
        if any(s <= 0 for s in self.size):
            raise ConfigError(f"part sizes must be positive, got {self.size}")
        if self.kind is GeomKind.MESH:
            v = np.asarray(self.vertices, dtype=np.float64)
            if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
                raise ConfigError(f"a mesh part needs vertices (k>=4, 3), got {v.shape}")
            hull = ConvexHull(v)
            v = v[hull.vertices]
            if len(v) > MAX_HULL_VERTICES:
                raise ConfigError(f"a mesh part may have at most {MAX_HULL_VERTICES} hull "
                                  f"vertices for MJX, got {len(v)}")
            object.__setattr__(self, "vertices", v)

    def local_mesh(self) -> trimesh.Trimesh:
        """The piece's surface in the piece frame."""
        if self.kind is GeomKind.BOX:
            return trimesh.creation.box(extents=2 * np.asarray(self.size))
        if self.kind is GeomKind.SPHERE:
            return trimesh.creation.icosphere(subdivisions=2, radius=self.size[0])
        if self.kind is GeomKind.CAPSULE:
            r, h = self.size
            # 32 around: a capsule lying on the table then has faces within 6 degrees of
            # vertical at its sides, and a grasp's closing line across them clears the table
            return trimesh.creation.capsule(height=2 * h, radius=r, count=[16, 32])
        return trimesh.Trimesh(vertices=self.vertices).convex_hull

    def transform(self) -> np.ndarray:
        mat = np.eye(4)
        w, x, y, z = self.quat
        mat[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
        mat[:3, 3] = self.pos
        return mat

    def mesh(self) -> trimesh.Trimesh:
        """The piece's surface in the object frame."""
        return self.local_mesh().apply_transform(self.transform())


def box(half: tuple[float, float, float], pos=(0.0, 0.0, 0.0), yaw: float = 0.0,
        euler: tuple[float, float, float] | None = None) -> Part:
    """A box piece; ``euler`` (xyz, radians) overrides ``yaw``."""
    return Part(GeomKind.BOX, tuple(float(s) for s in half), tuple(float(p) for p in pos),
                _quat(euler if euler is not None else (0.0, 0.0, yaw)))


def capsule(radius: float, half_length: float, pos=(0.0, 0.0, 0.0),
            euler=(0.0, 0.0, 0.0)) -> Part:
    return Part(GeomKind.CAPSULE, (float(radius), float(half_length)),
                tuple(float(p) for p in pos), _quat(euler))


def sphere(radius: float, pos=(0.0, 0.0, 0.0)) -> Part:
    return Part(GeomKind.SPHERE, (float(radius),), tuple(float(p) for p in pos))


def convex(vertices: np.ndarray, pos=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0)) -> Part:
    return Part(GeomKind.MESH, (), tuple(float(p) for p in pos), _quat(euler),
                np.asarray(vertices, dtype=np.float64))


def prism_vertices(radius: float, half_height: float, sides: int = 16,
                   scale_xy: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """A regular ``sides``-gon prism (2*sides vertices): round thin objects such as plates."""
    ang = np.arange(sides) * 2 * np.pi / sides
    ring = np.stack([radius * scale_xy[0] * np.cos(ang), radius * scale_xy[1] * np.sin(ang)], -1)
    top = np.concatenate([ring, np.full((sides, 1), half_height)], -1)
    return np.concatenate([top, top * np.array([1.0, 1.0, -1.0])], 0)


def frustum_vertices(r_top: float, r_bottom: float, height: float, sides: int = 12,
                     scale_xy: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """A truncated cone, bottom ring at z=0 and top ring at z=height: bowls, dipper heads."""
    ang = np.arange(sides) * 2 * np.pi / sides
    c, s = np.cos(ang) * scale_xy[0], np.sin(ang) * scale_xy[1]
    top = np.stack([r_top * c, r_top * s, np.full(sides, height)], -1)
    bot = np.stack([r_bottom * c, r_bottom * s, np.zeros(sides)], -1)
    return np.concatenate([top, bot], 0)


def _quat(euler) -> tuple[float, float, float, float]:
    x, y, z, w = Rotation.from_euler("xyz", euler).as_quat()
    return (float(w), float(x), float(y), float(z))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SurfaceCloud:
    """Points on an object's outer surface with outward unit normals, object frame.

    ``points`` (n, 3), ``normals`` (n, 3). Points of one piece that lie inside another piece are
    excluded, so every point is on the surface of the union.
    """

    points: jax.Array
    normals: jax.Array

    @property
    def size(self) -> int:
        return int(self.points.shape[0])


def sample_surface(key: jax.Array, cloud: SurfaceCloud, n: int) -> tuple[jax.Array, jax.Array]:
    """Draws ``n`` surface points (n, 3) and normals (n, 3) uniformly by area from ``cloud``.

    Vectorised and jittable; ``n`` may be thousands.
    """
    idx = jax.random.randint(key, (n,), 0, cloud.points.shape[0])
    return cloud.points[idx], cloud.normals[idx]


@dataclasses.dataclass(frozen=True, eq=False)
class Shape:
    """A rigid object: a union of convex :class:`Part` pieces, a total mass (kg) and friction.

    Mass is spread over the pieces by volume. ``friction`` is MuJoCo's sliding coefficient.
    ``contact_timeconst`` (s), when set, is the time constant of every contact this object makes
    (MuJoCo's solref, over the other geom's): a thin object needs contacts stiffer than MuJoCo's
    default 0.02 s, under which the gripper's squeeze pushes each finger pad about a millimetre
    into what it holds, and the pads pass through a 3 mm sheet.

    ``inertial``, when set, is the (centre of mass (3,), inertia about it (3, 3), kg m^2) to use
    instead of spreading ``mass`` over the pieces: a mesh's own, exact where its convex pieces
    are not (they overlap, fill some of a hollow, and lose some volume to the vertex limit).
    """

    name: str
    parts: tuple[Part, ...]
    mass: float
    friction: float = 0.6
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    contact_timeconst: float | None = None
    inertial: tuple[np.ndarray, np.ndarray] | None = None

    def __post_init__(self):
        if not self.parts:
            raise ConfigError(f"shape {self.name!r} needs at least one part")
        if not self.mass > 0:
            raise ConfigError(f"shape {self.name!r} needs a positive mass, got {self.mass}")
        if not 0 < self.friction < 5:
            raise ConfigError(f"shape {self.name!r}: friction must be in (0, 5), "
                              f"got {self.friction}")
        if self.contact_timeconst is not None and not self.contact_timeconst > 0:
            raise ConfigError(f"shape {self.name!r}: contact_timeconst must be positive "
                              f"(seconds) or None, got {self.contact_timeconst}")
        if self.inertial is not None:
            com, inertia = (np.asarray(a, dtype=np.float64) for a in self.inertial)
            if com.shape != (3,) or inertia.shape != (3, 3) or not (
                    np.isfinite(com).all() and np.allclose(inertia, inertia.T)
                    and np.linalg.eigvalsh(inertia).min() > 0):
                raise ConfigError(f"shape {self.name!r}: inertial must be a centre of mass (3,) "
                                  f"and a symmetric positive-definite inertia (3, 3)")
            object.__setattr__(self, "inertial", (com, (inertia + inertia.T) / 2))

    @cached_property
    def meshes(self) -> tuple[trimesh.Trimesh, ...]:
        return tuple(p.mesh() for p in self.parts)

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """All pieces in one mesh (object frame); for rendering and bounds."""
        return trimesh.util.concatenate(list(self.meshes))

    @cached_property
    def mass_properties(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass, centre of mass (3,), inertia about the centre of mass (3, 3))."""
        if self.inertial is not None:
            return float(self.mass), self.inertial[0].copy(), self.inertial[1].copy()
        vols = np.array([m.volume for m in self.meshes])
        masses = self.mass * vols / vols.sum()
        coms = np.array([m.center_mass for m in self.meshes])
        com = (masses[:, None] * coms).sum(0) / self.mass
        inertia = np.zeros((3, 3))
        for m, mass, c in zip(self.meshes, masses, coms, strict=True):
            local = m.moment_inertia * (mass / m.mass)  # trimesh's mass assumes unit density
            d = c - com
            inertia += local + mass * (d @ d * np.eye(3) - np.outer(d, d))
        return float(self.mass), com, inertia

    @cached_property
    def bounds(self) -> np.ndarray:
        """Axis-aligned bounds (2, 3) in the object frame."""
        return self.mesh.bounds

    def surface_cloud(self, n: int = 2048, seed: int = 0) -> SurfaceCloud:
        """About ``n`` area-uniform samples of the union's outer surface (fixed by ``seed``)."""
        areas = np.array([m.area for m in self.meshes])
        counts = np.maximum(8, np.round(n * areas / areas.sum()).astype(int))
        rng = np.random.default_rng(seed)
        halfspaces = [ConvexHull(m.vertices).equations for m in self.meshes]
        pts, nrm = [], []
        for i, (m, k) in enumerate(zip(self.meshes, counts, strict=True)):
            p, face = trimesh.sample.sample_surface(m, int(k), seed=int(rng.integers(1 << 31)))
            normal = m.face_normals[face]
            keep = np.ones(len(p), bool)
            for j, eq in enumerate(halfspaces):
                if j != i:
                    inside = (p @ eq[:, :3].T + eq[:, 3]).max(axis=1) < -1e-4
                    keep &= ~inside
            pts.append(p[keep])
            nrm.append(normal[keep])
        return SurfaceCloud(f32(np.concatenate(pts)), f32(np.concatenate(nrm)))
