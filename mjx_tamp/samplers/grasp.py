"""The generic grasp sampler G: antipodal point pairs -> TCP poses in the object's frame.

Definition (all in the object frame, tolerances below):
- a pair (p1, n1), (p2, n2) of surface points with n1 . n2 <= -cos(ANTIPODAL_TOL) and p2 within
  LATERAL_TOL of the line through p1 along n1, behind p1: width w = (p1 - p2) . n1 in
  [MIN_WIDTH, panda.MAX_OPENING];
- the TCP at c = p1 - (w / 2) n1 (the pair's midpoint on the closing line), the hand's y axis
  (the fingers' sliding axis) along +-n1, its z axis (approach) at a uniformly drawn angle about
  n1, x = y cross z;
- where that pose does not clear (below), a *raised* grasp: the TCP backed off along the approach
  by s, as far as still leaves MIN_GRIP_DEPTH of the object between the pads and at most
  TIP_REACH - TIP_MARGIN (the pair stays on the pads), so the tips rise clear of the table under
  a thin tool (a grasp at the midpoint holds at least TIP_REACH by construction: the pair itself
  lies TIP_REACH behind the tips);
- the hand and the fingers, swept from closed on the object (inner faces at +-w/2) to fully open,
  stay at least CLEARANCE from every other body (table, fixtures, other objects: oriented boxes,
  see :mod:`bodies`), and no surface point of the object itself lies deeper than SELF_TOL inside
  them (the fingers do not pass through another part of the object).

Antipodal pairs depend on the object's shape only, so they are enumerated once per shape (NumPy)
and padded to a power of two; a call then draws pairs, approach angles and checks in one jitted,
vectorised function over (B states, N candidates).
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from mjx_tamp.arrays import f32, i32
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry import Pose, SurfaceCloud
from mjx_tamp.persistent import persistent_jit
from mjx_tamp.robot import ik, panda
from mjx_tamp.samplers import bodies, checks
from mjx_tamp.samplers.base import SamplerKind, Samples, check_count, check_states, role_body
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State

Array = jax.Array

ANTIPODAL_TOL = float(np.deg2rad(10.0))
LATERAL_TOL = 0.004
MIN_WIDTH = 0.002
CLEARANCE = 0.002
SELF_TOL = 0.0015
SELF_POINTS = 512
TIP_REACH = panda.FINGER_BASE + 2 * panda.FINGER_HALF[2] - panda.TCP_OFFSET
"""How far the finger tips reach past the TCP along the approach (m)."""
TIP_MARGIN = 0.001
"""A raised grasp keeps its pair at least this far (m) inside the pads' tips."""
MIN_GRIP_DEPTH = TIP_REACH
"""The least length (m) of the object a raised grasp holds between its pads along the approach:
what every grasp at its pair's midpoint holds. With CLEARANCE under the tips, a flat object
needs CLEARANCE + MIN_GRIP_DEPTH (7 mm) of thickness to be grasped lying on the table."""
MIN_PAIRS = 1 << 14
"""Pair tables are padded to a power of two of at least this, so most shapes share a compile."""


@dataclasses.dataclass(frozen=True)
class GraspConfig:
    """Tolerances of the grasp definition (m, rad); see the module docstring."""

    antipodal_tol: float = ANTIPODAL_TOL
    lateral_tol: float = LATERAL_TOL
    min_width: float = MIN_WIDTH
    max_width: float = panda.MAX_OPENING
    clearance: float = CLEARANCE
    self_tol: float = SELF_TOL
    raise_max: float = TIP_REACH - TIP_MARGIN
    """The most a raised grasp backs the TCP off its pair's midpoint (m; 0: no raised grasps)."""
    min_grip_depth: float = MIN_GRIP_DEPTH

    def __post_init__(self):
        if not 0 < self.antipodal_tol < np.pi / 2:
            raise ConfigError(f"antipodal_tol must be in (0, pi/2) rad, got {self.antipodal_tol}")
        if not 0 < self.min_width < self.max_width <= panda.MAX_OPENING:
            raise ConfigError(f"need 0 < min_width < max_width <= {panda.MAX_OPENING} m, got "
                              f"{self.min_width}, {self.max_width}")
        if self.lateral_tol <= 0 or self.clearance < 0 or self.self_tol < 0:
            raise ConfigError("lateral_tol must be > 0, clearance and self_tol >= 0")
        if not 0 <= self.raise_max < TIP_REACH:
            raise ConfigError(f"raise_max must be in [0, {TIP_REACH:.4f}) m (the pads' reach "
                              f"past the TCP), got {self.raise_max}")
        if self.min_grip_depth < 0:
            raise ConfigError(f"min_grip_depth must be >= 0 m, got {self.min_grip_depth}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class AntipodalPairs:
    """Antipodal pairs of one shape, object frame: p1, n1, p2, n2 (P, 3), padded to a power of
    two by repetition; ``count`` () the number of distinct pairs (0: the shape has none)."""

    p1: Array
    n1: Array
    p2: Array
    n2: Array
    count: Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GraspParams:
    """Grasp candidates: ``tcp`` Pose (B, N) of the TCP in the object's frame; the contact pair
    ``p1``, ``n1``, ``p2``, ``n2`` (B, N, 3), object frame; ``width`` (B, N) m."""

    tcp: Pose
    p1: Array
    n1: Array
    p2: Array
    n2: Array
    width: Array


def antipodal_pairs(cloud: SurfaceCloud, config: GraspConfig = GraspConfig()) -> AntipodalPairs:
    """All antipodal pairs of ``cloud`` whose width is within the gripper's range."""
    pts = np.asarray(cloud.points, np.float64)
    nrm = np.asarray(cloud.normals, np.float64)
    i, j = np.nonzero(nrm @ nrm.T <= -np.cos(config.antipodal_tol))  # opposed normals first
    d = pts[j] - pts[i]  # p2 - p1
    width = -np.sum(d * nrm[i], -1)
    lateral = np.linalg.norm(d + width[:, None] * nrm[i], axis=-1)
    ok = ((lateral <= config.lateral_tol) & (width >= config.min_width)
          & (width <= config.max_width))
    pairs = np.stack([i[ok], j[ok]], -1)
    count = len(pairs)
    size = max(MIN_PAIRS, 1 << int(np.ceil(np.log2(max(count, 1)))))
    idx = np.resize(pairs, (size, 2)) if count else np.zeros((size, 2), int)
    return AntipodalPairs(f32(pts[idx[:, 0]]), f32(nrm[idx[:, 0]]), f32(pts[idx[:, 1]]),
                          f32(nrm[idx[:, 1]]), i32(count))


def hand_rotation(closing: Array, angle: Array, flip: Array) -> Array:
    """Hand orientations (..., 3, 3): y = +-``closing`` (unit (..., 3), sign from ``flip``
    (...) bool), z (approach) at ``angle`` (...) rad about it, x = y cross z."""
    y = jnp.where(flip[..., None], -closing, closing)
    u, v = bodies.orthonormal_basis(y)
    z = jnp.cos(angle)[..., None] * u + jnp.sin(angle)[..., None] * v
    return jnp.stack([jnp.cross(y, z), y, z], -1)


def raise_tcp(tcp: Pose, width: Array, points: Array, config: GraspConfig) -> Pose:
    """``tcp`` (Pose (N,), object frame) backed off along its approach (its z axis) as far as
    leaves ``config.min_grip_depth`` of the object (``points`` (S, 3)) between the pads closed
    on ``width`` (N,), at most ``config.raise_max``: the raised grasp of the module docstring."""
    depth = checks.grip_depth(tcp, width, points)
    s = jnp.clip(depth - config.min_grip_depth, 0.0, config.raise_max)
    return Pose(tcp.pos - s[:, None] * tcp.rotation()[..., :, 2], tcp.quat)


def choose(keep: Array, tcp: Pose, take: Array, other: Pose) -> Pose:
    """``tcp`` where ``keep`` (N,) holds, else ``other`` where ``take`` (N,) holds."""
    use = ~keep & take
    return Pose(jnp.where(use[:, None], other.pos, tcp.pos),
                jnp.where(use[:, None], other.quat, tcp.quat))


@persistent_jit(static_argnames=("n", "config"))
def sample_grasps(key: Array, pairs: AntipodalPairs, self_points: Array, obj_pose: Pose,
                  obstacles: bodies.Boxes, n: int, config: GraspConfig = GraspConfig()
                  ) -> Samples:
    """``n`` grasp candidates for each of B object poses.

    ``self_points`` (S, 3): the object's surface, object frame; ``obj_pose`` Pose (B,);
    ``obstacles`` Boxes (B, K), world frame. Returns Samples(GraspParams (B, N), valid (B, N)).
    """
    b = obj_pose.pos.shape[0]

    def one(args) -> tuple[GraspParams, Array]:
        """One state's n candidates (mapped over states sequentially to bound memory)."""
        k, pose, obs = args
        k_idx, k_ang, k_flip = jax.random.split(k, 3)
        idx = jax.random.randint(k_idx, (n,), 0, jnp.maximum(pairs.count, 1))
        p1, n1, p2, n2 = (x[idx] for x in (pairs.p1, pairs.n1, pairs.p2, pairs.n2))
        width = jnp.sum((p1 - p2) * n1, -1)
        angle = jax.random.uniform(k_ang, (n,), maxval=2 * jnp.pi)
        flip = jax.random.bernoulli(k_flip, 0.5, (n,))
        rot = hand_rotation(n1, angle, flip)
        mid = p1 - 0.5 * width[..., None] * n1
        tcp = Pose.from_rotation_translation(rot, mid)
        clear = checks.grasp_clear(tcp, width, self_points, pose, obs, config.clearance,
                                   config.self_tol)
        if config.raise_max > 0:  # where the midpoint grasp does not clear, try a raised one
            raised = raise_tcp(tcp, width, self_points, config)
            ok = (checks.grasp_clear(raised, width, self_points, pose, obs, config.clearance,
                                     config.self_tol)
                  & (checks.grip_depth(raised, width, self_points) >= config.min_grip_depth))
            tcp, clear = choose(clear, tcp, ok, raised), clear | ok
        return GraspParams(tcp, p1, n1, p2, n2, width), (pairs.count > 0) & clear

    params, valid = jax.lax.map(one, (jax.random.split(key, b), obj_pose, obstacles))
    return Samples(params, valid)


@functools.lru_cache(maxsize=64)
def shape_pairs(scene: Scene, name: str, config: GraspConfig) -> tuple[AntipodalPairs, Array]:
    """(antipodal pairs, self-check points (SELF_POINTS, 3)) of body ``name``, cached per scene."""
    cloud = bodies.body_cloud(scene, name)
    return _pairs_of(cloud, config), bodies.cloud_subset(cloud, SELF_POINTS)


_PAIRS: collections.OrderedDict = collections.OrderedDict()


def _pairs_of(cloud: SurfaceCloud, config: GraspConfig) -> AntipodalPairs:
    """:func:`antipodal_pairs`, kept per cloud content: a new scene of the same object (the
    next seed of a sweep) reuses them instead of recomputing its all-pairs normal products."""
    pts = np.ascontiguousarray(cloud.points, np.float32)
    nrm = np.ascontiguousarray(cloud.normals, np.float32)
    key = (hashlib.sha1(pts.tobytes() + nrm.tobytes()).hexdigest(), pts.shape, config)
    if key in _PAIRS:
        _PAIRS.move_to_end(key)
        return _PAIRS[key]
    pairs = _PAIRS[key] = antipodal_pairs(cloud, config)
    if len(_PAIRS) > 64:
        _PAIRS.popitem(last=False)
    return pairs


@dataclasses.dataclass(frozen=True)
class GraspSampler:
    """G as a :class:`~mjx_tamp.samplers.base.Sampler`: ``n`` candidates per state for the
    movable object bound to role ``role``; every other body is an obstacle."""

    n: int = 256
    role: str = "object"
    config: GraspConfig = GraspConfig()
    name: str = "G"
    kind: SamplerKind = SamplerKind.GRASP

    def __post_init__(self):
        check_count(self.n)

    @property
    def roles(self) -> tuple[str, ...]:
        return (self.role,)

    def __call__(self, key: Array, scene: Scene, roles: Mapping[str, str], states: State
                 ) -> Samples:
        obj = role_body(scene, roles, self.role)
        return grasp_object(key, scene, obj, states, self.n, self.config)


def grasp_object(key: Array, scene: Scene, obj: str, states: State, n: int,
                 config: GraspConfig = GraspConfig()) -> Samples:
    """``n`` grasp candidates (B, n) of movable object ``obj`` in each state of ``states``."""
    if obj not in scene.object_names:
        raise UnknownNameError("movable object to grasp", obj, scene.object_names)
    check_count(n)
    qpos = check_states(scene, states)
    pairs, pts = shape_pairs(scene, obj, config)
    pose = bodies.body_poses(scene, obj, qpos)
    obstacles = bodies.obstacle_boxes(scene, qpos, exclude=(obj,))
    return sample_grasps(key, pairs, pts, pose, obstacles, n, config)


def reachable_grasps(key: Array, samples: Samples, obj_pose: Pose, q_seed=None,
                     config: ik.IKConfig | None = None, base_pos=(0.0, 0.0, 0.0)
                     ) -> tuple[Samples, Array]:
    """G's last rejection: IK for the valid candidates only.

    ``samples``: grasp Samples (B, N); ``obj_pose``: the object's world Pose (B,). Returns the
    samples with ``valid`` narrowed to the reachable ones and joint configurations (B, N, 7)
    (:data:`panda.HOME` where invalid).
    """
    valid = np.asarray(samples.valid)
    q = np.broadcast_to(panda.HOME, valid.shape + (panda.N_ARM,)).astype(np.float32).copy()
    bi, ni = np.nonzero(valid)
    if len(bi) == 0:
        return samples, jnp.asarray(q)
    tcp = samples.params.tcp
    world = Pose(obj_pose.pos[bi], obj_pose.quat[bi]) @ Pose(tcp.pos[bi, ni], tcp.quat[bi, ni])
    res = ik.solve_ik(key, world, q_seed, config or ik.IKConfig(), base_pos)
    ok = np.zeros_like(valid)
    ok[bi, ni] = np.asarray(res.ok)
    q[bi, ni] = np.asarray(res.q)
    return Samples(samples.params, jnp.asarray(valid & ok)), jnp.asarray(q)
