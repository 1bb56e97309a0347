"""Body geometry for the samplers: shapes, surface clouds, poses per state, oriented boxes.

Every body the samplers reason about (``table``, fixtures, movable objects, ``gripper``) is
resolved here to a :class:`~mjx_tamp.geometry.Shape` in its own frame and a batch of world
poses. Collision-style checks use oriented boxes (:class:`Boxes`): box pieces exactly, other
pieces by the box bounding them in their own frame (conservative). The gripper is three boxes
in the TCP frame: the hand and the two fingers.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from mjx_tamp.arrays import f32
from mjx_tamp.errors import UnknownNameError
from mjx_tamp.geometry import GeomKind, Pose, Shape, SurfaceCloud, box, quat_to_matrix
from mjx_tamp.geometry.pose import array_namespace
from mjx_tamp.robot import panda
from mjx_tamp.sim.scene import GRIPPER, Scene

Array = jax.Array

HAND_HALF, HAND_Z = panda.HAND_HALF, panda.HAND_Z
CLOUD_POINTS = 2048
"""Surface samples per body used by the samplers."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Boxes:
    """Oriented boxes: ``center`` (..., 3), ``rot`` (..., 3, 3) (columns: box axes), ``half``
    (..., 3) half extents."""

    center: Array
    rot: Array
    half: Array

    def transform(self, pose: Pose) -> Boxes:
        """The boxes moved by ``pose`` (broadcast against the boxes' leading axes)."""
        xp = array_namespace(pose.pos, pose.quat, self.center)
        r = quat_to_matrix(pose.quat)
        center, rot = pose.apply(self.center), r @ self.rot
        return Boxes(center, rot, xp.broadcast_to(self.half, center.shape))


def part_boxes(shape: Shape) -> Boxes:
    """One box per piece of ``shape`` (P,), object frame."""
    centers, rots, halves = [], [], []
    for part in shape.parts:
        mat = part.transform()
        if part.kind is GeomKind.BOX:
            lo, hi = -np.asarray(part.size), np.asarray(part.size)
        elif part.kind is GeomKind.SPHERE:
            lo, hi = -np.full(3, part.size[0]), np.full(3, part.size[0])
        elif part.kind is GeomKind.CAPSULE:
            r, h = part.size
            hi = np.array([r, r, h + r])
            lo = -hi
        else:
            lo, hi = part.vertices.min(0), part.vertices.max(0)
        centers.append(mat[:3, :3] @ ((lo + hi) / 2) + mat[:3, 3])
        rots.append(mat[:3, :3])
        halves.append((hi - lo) / 2)
    return Boxes(np.array(centers, np.float32), np.array(rots, np.float32),
                 np.array(halves, np.float32))


def gripper_boxes(width: Array | float = 0.0, open_to: float = panda.FINGER_TRAVEL) -> Boxes:
    """The hand and the two fingers (..., 3) in the TCP frame.

    Each finger box spans the volume the finger sweeps from closed on an object of ``width``
    (...,) (inner faces at +-width/2 along y) out to ``open_to`` per finger.
    """
    w = jnp.asarray(width, jnp.float32)
    fx, fy, fz = panda.FINGER_HALF
    inner = w / 2
    outer = open_to + 2 * fy
    mid, half_y = (inner + outer) / 2, (outer - inner) / 2
    zc = panda.FINGER_BASE + fz - panda.TCP_OFFSET
    hz = HAND_Z - panda.TCP_OFFSET
    shape = w.shape
    full = lambda v: jnp.broadcast_to(jnp.asarray(v, jnp.float32), shape + (3,))  # noqa: E731
    center = jnp.stack([full([0.0, 0.0, hz]),
                        jnp.stack([0 * w, mid, 0 * w + zc], -1),
                        jnp.stack([0 * w, -mid, 0 * w + zc], -1)], -2)
    half = jnp.stack([full(HAND_HALF), jnp.stack([0 * w + fx, half_y, 0 * w + fz], -1),
                      jnp.stack([0 * w + fx, half_y, 0 * w + fz], -1)], -2)
    rot = jnp.broadcast_to(jnp.eye(3, dtype=jnp.float32), shape + (3, 3, 3))
    return Boxes(center, rot, half)


@functools.lru_cache(maxsize=8)
def gripper_shape() -> Shape:
    """The hand with its fingers closed, TCP frame: what pushes when the gripper is the tool."""
    fx, fy, fz = panda.FINGER_HALF
    zc = panda.FINGER_BASE + fz - panda.TCP_OFFSET
    return Shape(GRIPPER, (
        box(HAND_HALF, pos=(0.0, 0.0, HAND_Z - panda.TCP_OFFSET)),
        box((fx, fy, fz), pos=(0.0, fy, zc)),
        box((fx, fy, fz), pos=(0.0, -fy, zc)),
    ), mass=1.0)


@functools.lru_cache(maxsize=8)
def fingers_shape() -> Shape:
    """The two closed fingers as the one box they form (TCP frame): inner faces touching, so
    only the outer faces, the fingertips and the finger sides are surface."""
    fx, fy, fz = panda.FINGER_HALF
    zc = panda.FINGER_BASE + fz - panda.TCP_OFFSET
    return Shape("fingers", (box((fx, 2 * fy, fz), pos=(0.0, 0.0, zc)),), mass=1.0)


TIP_BAND = 0.004
"""The fingertip region: the last TIP_BAND m of the closed fingers' sides."""
SIDE_FRACTION = 0.5
"""Share of the gripper's contact points on the fingers' sides within TIP_BAND of the tips (what
pushes a thin object that lies low) ..."""
TIP_FRACTION = 0.15
"""... on the fingertip face (pushes with the fingers pointing at the target); the rest
area-uniform over the closed fingers."""


@functools.lru_cache(maxsize=8)
def gripper_contact_cloud(n: int = CLOUD_POINTS, band: float = TIP_BAND,
                          side_fraction: float = SIDE_FRACTION,
                          tip_fraction: float = TIP_FRACTION, seed: int = 0) -> SurfaceCloud:
    """Where the closed gripper touches what it pushes: ``n`` points (n, 3) with outward
    normals on the closed fingers, TCP frame: a ``side_fraction`` on the finger sides (outer
    faces and edges) within ``band`` of the tips, a ``tip_fraction`` on the fingertip face, the
    rest area-uniform over the fingers. The hand is left out: it is too high to push anything
    that lies low, and it is still checked for penetration."""
    dense = fingers_shape().surface_cloud(16 * n, seed=seed)
    pts, nrm = np.asarray(dense.points), np.asarray(dense.normals)
    tip_z = panda.FINGER_BASE + 2 * panda.FINGER_HALF[2] - panda.TCP_OFFSET
    face = nrm[:, 2] > 0.5
    side = np.flatnonzero(~face & (nrm[:, 2] > -0.5) & (pts[:, 2] >= tip_z - band))
    tip = np.flatnonzero(face)
    rng = np.random.default_rng(seed)
    k_side, k_tip = int(round(side_fraction * n)), int(round(tip_fraction * n))
    sel = np.concatenate([rng.choice(side, k_side, replace=len(side) < k_side),
                          rng.choice(tip, k_tip, replace=len(tip) < k_tip),
                          rng.choice(len(pts), n - k_side - k_tip, replace=False)])
    return SurfaceCloud(jnp.asarray(pts[sel], jnp.float32), jnp.asarray(nrm[sel], jnp.float32))


def box_corners(boxes: Boxes) -> Array:
    """The 8 corners (..., 8, 3) of each box (...)."""
    signs = jnp.asarray(np.array(np.meshgrid(*[[-1.0, 1.0]] * 3, indexing="ij")).reshape(3, -1).T,
                        jnp.float32)
    local = signs * boxes.half[..., None, :]
    return jnp.einsum("...ij,...kj->...ki", boxes.rot, local) + boxes.center[..., None, :]


@functools.lru_cache(maxsize=8)
def gripper_check_points(n: int = 256, seed: int = 0) -> Array:
    """``n`` points (n, 3) of the closed gripper (hand and fingers, TCP frame) for penetration
    checks: every box corner (the deepest point of a box in a flat face is a corner), then
    surface samples, a third of them on the fingers."""
    corners = np.asarray(box_corners(part_boxes(gripper_shape()))).reshape(-1, 3)
    rest = n - len(corners)
    fingers = np.asarray(cloud_subset(shape_cloud(fingers_shape()), rest // 3, seed))
    whole = np.asarray(cloud_subset(shape_cloud(gripper_shape()), rest - rest // 3, seed))
    return jnp.asarray(np.concatenate([corners, fingers, whole]), jnp.float32)


HULL_FACES = 32
"""Face planes per convex piece in :func:`hull_planes` (pieces with more use their bounding
box instead)."""


def _piece_planes(part) -> np.ndarray:
    """Unique outward face planes (F, 4) of one convex piece in the object frame."""
    from scipy.spatial import ConvexHull

    mat = part.transform()
    verts = np.asarray(part.local_mesh().vertices) @ mat[:3, :3].T + mat[:3, 3]
    eq = ConvexHull(verts).equations
    _, idx = np.unique(np.round(eq, 6), axis=0, return_index=True)
    return eq[np.sort(idx)]


def _box_planes(boxes: Boxes, i: int) -> np.ndarray:
    rot, c, h = (np.asarray(x[i], np.float64) for x in (boxes.rot, boxes.center, boxes.half))
    out = []
    for a in range(3):
        for s in (1.0, -1.0):
            nrm = s * rot[:, a]
            out.append([*nrm, -(nrm @ c) - h[a]])
    return np.asarray(out)


@functools.lru_cache(maxsize=64)
def hull_planes(shape: Shape, faces: int = HULL_FACES) -> Array:
    """Face planes (P, faces, 4) of every convex piece of ``shape`` (object frame): outward unit
    normal n and offset d with n . x + d <= 0 inside, padded by repeating a plane. Exact for
    boxes and convex pieces with at most ``faces`` faces; others use their bounding box."""
    boxes = part_boxes(shape)
    out = []
    for i, part in enumerate(shape.parts):
        eq = _box_planes(boxes, i) if part.kind is GeomKind.BOX else _piece_planes(part)
        if len(eq) > faces:
            eq = _box_planes(boxes, i)
        out.append(np.resize(eq, (faces, 4)))
    return f32(np.asarray(out))


def distinct_faces(planes: Array) -> Array:
    """:func:`hull_planes`' ``planes`` (P, F, 4) cut to the most faces any piece has: each
    piece's own planes come first and the padding repeats them, so the cut changes no top or
    bottom. Fewer planes make the learned placement decoder's first-touch search over a whole
    cloud cheaper (``benchmarks/placement_decode.py`` times it)."""
    eq = np.asarray(planes)
    return f32(eq[:, :max(len(np.unique(piece, axis=0)) for piece in eq)])


@functools.lru_cache(maxsize=16)
def _table_shape(table) -> Shape:
    half = ((table.x[1] - table.x[0]) / 2, (table.y[1] - table.y[0]) / 2, table.thickness / 2)
    centre = ((table.x[1] + table.x[0]) / 2, (table.y[1] + table.y[0]) / 2,
              -table.thickness / 2)
    return Shape("table", (box(half, pos=centre),), mass=1.0, friction=table.friction)


def body_shape(scene: Scene, name: str) -> Shape:
    """The shape of any body the abstraction names (table, fixture, object or gripper)."""
    if name == "table":
        return _table_shape(scene.spec.table)
    if name == GRIPPER:
        return gripper_shape()
    return scene.shape(name)


def check_body(scene: Scene, name: str) -> str:
    if name not in scene.body_names:
        raise UnknownNameError("body", name, scene.body_names)
    return name


def shape_cloud(shape: Shape, n: int = CLOUD_POINTS, seed: int = 0) -> SurfaceCloud:
    """Exactly ``n`` surface samples of ``shape`` (object frame), so that clouds of different
    shapes share compiled code."""
    cloud = shape.surface_cloud(n, seed=seed)
    m = cloud.size
    sel = np.random.default_rng(seed).choice(m, n, replace=m < n) if m != n else np.arange(n)
    return SurfaceCloud(f32(np.asarray(cloud.points)[sel]), f32(np.asarray(cloud.normals)[sel]))


REST_MIN_PROBABILITY = 0.01
"""A resting face counts when at least this share of random drops ends on it (trimesh's
quasi-static estimate): a plate's two flat faces get nearly all drops, each of its rim facets
far less than this share."""
REST_FACES = 8
"""Resting faces kept per shape (the likeliest), padded by repeating, so that shapes share
compiled code."""


@functools.lru_cache(maxsize=64)
def rest_downs(shape: Shape) -> np.ndarray:
    """(REST_FACES, 3): in ``shape``'s frame, the direction that points down when it rests on
    a flat support on each face it can rest on (its convex hull's statically stable faces,
    ``trimesh.poses.compute_stable_poses`` about its centre of mass)."""
    hull = shape.mesh.convex_hull
    transforms, prob = trimesh.poses.compute_stable_poses(hull,
                                                          center_mass=shape.mass_properties[1])
    order = np.argsort(-prob)
    keep = [i for i in order if prob[i] >= REST_MIN_PROBABILITY][:REST_FACES] or list(order[:1])
    downs = np.array([transforms[i][:3, :3].T @ np.array([0.0, 0.0, -1.0]) for i in keep])
    return np.resize(downs, (REST_FACES, 3)).astype(np.float32)


@functools.lru_cache(maxsize=64)
def body_cloud(scene: Scene, name: str, n: int = CLOUD_POINTS) -> SurfaceCloud:
    """A fixed surface cloud (n, 3) of body ``name`` in its own frame (computed once per scene)."""
    return shape_cloud(body_shape(scene, check_body(scene, name)), n)


def body_poses(scene: Scene, name: str, qpos: np.ndarray) -> Pose:
    """World poses (B,) of body ``name`` for states ``qpos`` (B, nq), in NumPy float32; the
    gripper's is the TCP's."""
    check_body(scene, name)
    qpos = np.asarray(qpos, np.float32)
    b = qpos.shape[0]
    if name in scene.object_names:
        pos, quat = scene.object_pose(qpos, name)
        return Pose(np.asarray(pos, np.float32), np.asarray(quat, np.float32))
    if name == GRIPPER:
        from mjx_tamp.robot.ik import fk_pose

        return fk_pose(qpos[:, scene.arm_qpos_adr], scene.spec.robot_base)
    if name == "table":
        return Pose(np.zeros((b, 3), np.float32),
                    np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (b, 1)))
    fix = next(p for p in scene.spec.fixtures if p.name == name)
    return Pose(np.tile(np.asarray(fix.pos, np.float32), (b, 1)),
                np.tile(np.asarray(fix.quat, np.float32), (b, 1)))


def obstacle_boxes(scene: Scene, qpos: np.ndarray, exclude: tuple[str, ...] = ()) -> Boxes:
    """World boxes (B, K) of the table, the fixtures and the movable objects not in
    ``exclude`` (the arm and gripper are never included)."""
    names = [n for n in scene.body_names if n != GRIPPER and n not in exclude]
    parts = []
    for name in names:
        local = part_boxes(body_shape(scene, name))
        pose = body_poses(scene, name, qpos)
        parts.append(local.transform(Pose(pose.pos[:, None], pose.quat[:, None])))
    return Boxes(*(np.concatenate(x, axis=1) for x in zip(
        *((p.center, p.rot, p.half) for p in parts), strict=True)))


def box_separation(a: Boxes, b: Boxes) -> Array:
    """Separating-axis lower bound (...) on the distance between boxes ``a`` and ``b``
    (broadcast); negative when they overlap (then minus the smallest overlap depth)."""
    ra, rb = a.rot, b.rot
    ea, eb = jnp.swapaxes(ra, -1, -2), jnp.swapaxes(rb, -1, -2)  # (..., 3 axes, 3)
    ea, eb = jnp.broadcast_arrays(ea, eb)
    cross = jnp.cross(ea[..., :, None, :], eb[..., None, :, :]).reshape(ea.shape[:-2] + (9, 3))
    norm = jnp.linalg.norm(cross, axis=-1, keepdims=True)
    cross_ok = norm[..., 0] > 1e-6
    axes = jnp.concatenate([ea, eb, cross / jnp.maximum(norm, 1e-6)], -2)  # (..., 15, 3)
    t = b.center - a.center
    proj = jnp.abs(jnp.einsum("...kj,...j->...k", axes, t))
    rad_a = jnp.einsum("...ki,...i->...k", jnp.abs(jnp.einsum("...kj,...ij->...ki", axes, ea)),
                       a.half)
    rad_b = jnp.einsum("...ki,...i->...k", jnp.abs(jnp.einsum("...kj,...ij->...ki", axes, eb)),
                       b.half)
    sep = proj - rad_a - rad_b
    valid = jnp.concatenate([jnp.ones(cross_ok.shape[:-1] + (6,), bool), cross_ok], -1)
    return jnp.max(jnp.where(valid, sep, -jnp.inf), -1)


def depth_in_boxes(points: Array, boxes: Boxes) -> Array:
    """How deep (...) each point lies inside each box (points (..., 3) broadcast against the
    boxes): positive inside (distance to the nearest face), negative outside."""
    local = jnp.einsum("...ji,...j->...i", boxes.rot, points - boxes.center)
    return jnp.min(boxes.half - jnp.abs(local), -1)


def orthonormal_basis(n: Array) -> tuple[Array, Array]:
    """Two unit vectors (..., 3) completing unit ``n`` (..., 3) to a right-handed frame."""
    helper = jnp.where(jnp.abs(n[..., :1]) < 0.9, jnp.array([1.0, 0.0, 0.0]),
                       jnp.array([0.0, 1.0, 0.0]))
    u = jnp.cross(n, helper)
    u = u / jnp.linalg.norm(u, axis=-1, keepdims=True)
    return u, jnp.cross(n, u)


def rotation_about(axis: Array, angle: Array) -> Array:
    """Rotation matrices (..., 3, 3) by ``angle`` (...) about unit ``axis`` (..., 3)."""
    k = axis
    kx = jnp.stack([
        jnp.stack([0 * k[..., 0], -k[..., 2], k[..., 1]], -1),
        jnp.stack([k[..., 2], 0 * k[..., 0], -k[..., 0]], -1),
        jnp.stack([-k[..., 1], k[..., 0], 0 * k[..., 0]], -1),
    ], -2)
    s, c = jnp.sin(angle)[..., None, None], jnp.cos(angle)[..., None, None]
    return jnp.eye(3) + s * kx + (1 - c) * (kx @ kx)


def align_rotation(a: Array, b: Array) -> Array:
    """The smallest rotations (..., 3, 3) taking unit ``a`` onto unit ``b`` (both (..., 3));
    for opposite vectors, a half turn about an axis perpendicular to ``a``."""
    axis = jnp.cross(a, b)
    s = jnp.linalg.norm(axis, axis=-1)
    c = jnp.sum(a * b, -1)
    fallback, _ = orthonormal_basis(a)
    unit = jnp.where(s[..., None] > 1e-6, axis / jnp.maximum(s, 1e-12)[..., None], fallback)
    return rotation_about(unit, jnp.arctan2(s, c))


def surface_alignment(p1: Array, n1: Array, p2: Array, n2: Array, angle: Array
                      ) -> tuple[Array, Array]:
    """The rigid transforms (rot (..., 3, 3), trans (..., 3)) with T p1 = p2 and T n1 = -n2,
    turned by ``angle`` (...) rad about n2: the solve shared by P and C (unit normals)."""
    rot = rotation_about(n2, angle) @ align_rotation(n1, -n2)
    return rot, p2 - jnp.einsum("...ij,...j->...i", rot, p1)


def cloud_subset(cloud: SurfaceCloud, n: int, seed: int = 0) -> Array:
    """``n`` fixed points (n, 3) of ``cloud`` for penetration checks."""
    pts = np.asarray(cloud.points)
    sel = np.random.default_rng(seed).choice(len(pts), n, replace=len(pts) < n)
    return f32(pts[sel])
