"""The generic placement sampler P: put a point of the held object on an upward support point.

Definition: (p1, n1) on the held object (its frame), (p2, n2) on the support (its frame) with
the world normal n2w . z > PLACE_NORMAL_Z; the held object's world pose T satisfies
T p1 = T_support p2 and T n1 = -n2w, with a uniformly drawn rotation about n2w. A candidate is
kept when, in addition, no surface point of the placed object lies deeper than PENETRATION_TOL
inside any other body (table, fixtures, other objects; oriented boxes, see :mod:`bodies`).
The result ``pose`` is the held object's pose in the support's frame (the ``place`` slot).
p2 is drawn only among the support points whose world normal passes the n2w . z test (so more
candidates are valid; the valid ones are distributed as by rejection).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import jax
import jax.numpy as jnp

from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry import Pose, SurfaceCloud
from mjx_tamp.persistent import persistent_jit
from mjx_tamp.samplers import bodies, checks
from mjx_tamp.samplers.base import (
    SamplerKind,
    Samples,
    check_count,
    check_states,
    check_unit,
    role_body,
)
from mjx_tamp.sim.scene import GRIPPER, Scene
from mjx_tamp.sim.state import State

Array = jax.Array

PLACE_NORMAL_Z = 0.9
PENETRATION_TOL = 0.002
CHECK_POINTS = 256


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SurfaceParams:
    """Candidates of P and C: ``pose`` Pose (B, N) of the moved body in the other body's frame;
    ``world`` Pose (B, N) of the moved body in the world; ``p1``, ``n1`` (B, N, 3) in the moved
    body's frame; ``p2``, ``n2`` (B, N, 3) in the other body's frame; ``n2_world`` (B, N, 3).
    ``distance`` (B, N): for C, the push length (m) chosen with the contact, NaN where the push
    sampler draws it; None for P."""

    pose: Pose
    world: Pose
    p1: Array
    n1: Array
    p2: Array
    n2: Array
    n2_world: Array
    distance: Array | None = None


def place_transform(p1, n1, p2, n2, angle) -> Pose:
    """The pose T (batch ...) with T p1 = p2, T n1 = -n2, turned ``angle`` (...) rad about n2.

    p1, n1, p2, n2 (..., 3); normals must be unit vectors (:class:`ParameterError` otherwise).
    """
    check_unit(n1, "n1")
    check_unit(n2, "n2")
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    rot, trans = bodies.surface_alignment(f(p1), f(n1), f(p2), f(n2), f(angle))
    return Pose.from_rotation_translation(rot, trans)


def draw_filtered(key: Array, cloud: SurfaceCloud, world_normals: Array, axis: Array,
                  lo: float, hi: float, n: int, usable: Array | None = None
                  ) -> tuple[Array, Array, Array]:
    """``n`` draws (p, normal, world normal; each (n, 3)) from ``cloud``, uniform among the
    points whose world normal (``world_normals`` (M, 3)) has ``lo <= n . axis <= hi`` (``axis``
    (3,)) and, if given, ``usable`` (M,) bool; uniform over the whole cloud when no point
    qualifies (then all fail the caller's test). Drawing only from the points that can pass
    changes how many candidates are valid, not which ones: the valid candidates have the same
    distribution as by rejection."""
    dots = world_normals @ axis
    ok = (dots >= lo) & (dots <= hi)
    if usable is not None:
        ok &= usable
    count = jnp.sum(ok)
    cum = jnp.cumsum(ok)
    u = jax.random.randint(key, (n,), 0, jnp.maximum(count, 1))
    picked = jnp.searchsorted(cum, u, side="right")
    uniform = jax.random.randint(jax.random.fold_in(key, 1), (n,), 0, cloud.points.shape[0])
    idx = jnp.where(count > 0, jnp.minimum(picked, cloud.points.shape[0] - 1), uniform)
    return cloud.points[idx], cloud.normals[idx], world_normals[idx]


def pointing_angle(rot0: Array, axis_local: Array, k: Array, down: Array) -> tuple[Array, Array]:
    """The turn (n,) about unit ``k`` (n, 3) that brings ``rot0 @ axis_local`` (rot0 (n, 3, 3),
    axis_local (3,)) closest to ``down`` (3,), and whether it is defined (n,) (False when the
    axis lies along k, so that no turn moves it)."""
    a = jnp.einsum("nij,j->ni", rot0, axis_local)
    a_perp = a - jnp.sum(a * k, -1, keepdims=True) * k
    d_perp = down - jnp.sum(down * k, -1, keepdims=True) * k
    ang = jnp.arctan2(jnp.sum(k * jnp.cross(a_perp, d_perp), -1), jnp.sum(a_perp * d_perp, -1))
    defined = (jnp.linalg.norm(a_perp, axis=-1) > 0.2) & (jnp.linalg.norm(d_perp, axis=-1) > 0.2)
    return ang, defined


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Orienting:
    """How the free turn about n2w is drawn: uniformly, or (for a tool with an approach axis,
    the gripper) so that ``axis`` (3,) of the moved body points along ``down`` (B, 3) world,
    give or take a uniform ``tilt`` (rad); uniformly where the axis lies along n2w."""

    axis: Array
    down: Array
    tilt: float = dataclasses.field(metadata={"static": True}, default=0.0)


def align_candidates(key: Array, moved: SurfaceCloud, other: SurfaceCloud, other_pose: Pose,
                     n: int, normal_axis: Array, lo: float, hi: float,
                     orienting: Orienting | None = None, down: Array | None = None,
                     moved_probs: Array | None = None, other_usable: Array | None = None
                     ) -> SurfaceParams:
    """One state's ``n`` candidates (shared by P and C): (p1, n1) on ``moved`` (uniform, or
    by ``moved_probs`` (M,)), (p2, n2) on ``other`` (posed by ``other_pose`` (), drawn among
    the points with ``lo <= n2w . normal_axis <= hi`` and ``other_usable`` (M',) if given),
    aligned so that T p1 = T_o p2 and T n1 = -n2w, turned about n2w as ``orienting`` says
    (``down`` (3,): this state's row of ``orienting.down``)."""
    k1, k2, k3 = jax.random.split(key, 3)
    m = moved.points.shape[0]
    idx = (jax.random.randint(k1, (n,), 0, m) if moved_probs is None
           else jax.random.choice(k1, m, (n,), p=moved_probs))
    p1, n1 = moved.points[idx], moved.normals[idx]
    p2, n2, n2w = draw_filtered(k2, other, other_pose.rotate(other.normals), normal_axis, lo,
                                hi, n, other_usable)
    p2w = other_pose.apply(p2)
    angle = jax.random.uniform(k3, (n,), maxval=2 * jnp.pi)
    if orienting is not None:
        rot0 = bodies.align_rotation(n1, -n2w)
        aim, defined = pointing_angle(rot0, orienting.axis, n2w, down)
        jitter = jax.random.uniform(jax.random.fold_in(k3, 1), (n,), minval=-orienting.tilt,
                                    maxval=orienting.tilt)
        angle = jnp.where(defined, aim + jitter, angle)
    rot, trans = bodies.surface_alignment(p1, n1, p2w, n2w, angle)
    world = Pose.from_rotation_translation(rot, trans)
    op_n = Pose(jnp.broadcast_to(other_pose.pos, (n, 3)), jnp.broadcast_to(other_pose.quat, (n, 4)))
    return SurfaceParams(op_n.inverse() @ world, world, p1, n1, p2, n2, n2w)


@persistent_jit(static_argnames=("n", "normal_z", "tol"))
def sample_placements(key: Array, held: SurfaceCloud, held_points: Array, support: SurfaceCloud,
                      support_pose: Pose, obstacles: bodies.Boxes, n: int,
                      normal_z: float = PLACE_NORMAL_Z, tol: float = PENETRATION_TOL
                      ) -> Samples:
    """``n`` placements per support pose (B,): Samples(SurfaceParams (B, n), valid (B, n))."""
    up = jnp.array([0.0, 0.0, 1.0])

    def one(args) -> tuple[SurfaceParams, Array]:
        k, sp, obs = args
        params = align_candidates(k, held, support, sp, n, up, normal_z + 1e-6, 2.0)
        return params, checks.points_clear(params.world, held_points, obs, tol)

    params, clear = jax.lax.map(one, (jax.random.split(key, support_pose.pos.shape[0]),
                                      support_pose, obstacles))
    return Samples(params, clear & (params.n2_world[..., 2] > normal_z))


@dataclasses.dataclass(frozen=True)
class PlacementSampler:
    """P as a Sampler: roles ``held`` (a movable object) and ``support`` (any body but the
    gripper)."""

    n: int = 256
    held_role: str = "object"
    support_role: str = "support"
    normal_z: float = PLACE_NORMAL_Z
    tol: float = PENETRATION_TOL
    name: str = "P"
    kind: SamplerKind = SamplerKind.PLACEMENT

    def __post_init__(self):
        check_count(self.n)
        if not 0 < self.normal_z < 1 or self.tol < 0:
            raise ConfigError(f"normal_z must be in (0, 1) and tol >= 0, got {self.normal_z}, "
                              f"{self.tol}")

    @property
    def roles(self) -> tuple[str, ...]:
        return (self.held_role, self.support_role)

    def __call__(self, key: Array, scene: Scene, roles: Mapping[str, str], states: State
                 ) -> Samples:
        return place_object(key, scene, role_body(scene, roles, self.held_role),
                            role_body(scene, roles, self.support_role), states, self.n,
                            self.normal_z, self.tol)


def place_object(key: Array, scene: Scene, held: str, support: str, states: State, n: int,
                 normal_z: float = PLACE_NORMAL_Z, tol: float = PENETRATION_TOL) -> Samples:
    """``n`` placements (B, n) of movable object ``held`` on body ``support``."""
    if held not in scene.object_names:
        raise UnknownNameError("movable object to place", held, scene.object_names)
    allowed = [b for b in scene.body_names if b not in (held, GRIPPER)]
    if support not in allowed:
        raise UnknownNameError("support body", support, allowed)
    check_count(n)
    qpos = check_states(scene, states)
    held_cloud = bodies.body_cloud(scene, held)
    return sample_placements(
        key, held_cloud, bodies.cloud_subset(held_cloud, CHECK_POINTS),
        bodies.body_cloud(scene, support), bodies.body_poses(scene, support, qpos),
        bodies.obstacle_boxes(scene, qpos, exclude=(held,)), n, float(normal_z), float(tol))


__all__ = ["CHECK_POINTS", "PLACE_NORMAL_Z", "PENETRATION_TOL", "Orienting", "PlacementSampler",
           "SurfaceParams", "align_candidates", "draw_filtered", "place_object",
           "place_transform", "pointing_angle", "sample_placements"]
