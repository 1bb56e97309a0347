"""The generic placement sampler P: put a point of the held object on an upward support point.

Definition: (p1, n1) on the held object (its frame), (p2, n2) on the support (its frame) with
the world normal n2w . z > PLACE_NORMAL_Z; the held object's world pose T satisfies
T p1 = T_support p2 and T n1 = -n2w, with a uniformly drawn rotation about n2w. A candidate is
kept when, in addition, no surface point of the placed object lies deeper than PENETRATION_TOL
inside any other body (table, fixtures, other objects; oriented boxes, see :mod:`bodies`).
The result ``pose`` is the held object's pose in the support's frame (the ``place`` slot).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping

import jax
import jax.numpy as jnp

from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry import Pose, SurfaceCloud
from mjx_tamp.samplers import bodies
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
    body's frame; ``p2``, ``n2`` (B, N, 3) in the other body's frame; ``n2_world`` (B, N, 3)."""

    pose: Pose
    world: Pose
    p1: Array
    n1: Array
    p2: Array
    n2: Array
    n2_world: Array


def place_transform(p1, n1, p2, n2, angle) -> Pose:
    """The pose T (batch ...) with T p1 = p2, T n1 = -n2, turned ``angle`` (...) rad about n2.

    p1, n1, p2, n2 (..., 3); normals must be unit vectors (:class:`ParameterError` otherwise).
    """
    check_unit(n1, "n1")
    check_unit(n2, "n2")
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    rot, trans = bodies.surface_alignment(f(p1), f(n1), f(p2), f(n2), f(angle))
    return Pose.from_rotation_translation(rot, trans)


def _draw(key: Array, cloud: SurfaceCloud, shape: tuple[int, ...]) -> tuple[Array, Array]:
    idx = jax.random.randint(key, shape, 0, cloud.points.shape[0])
    return cloud.points[idx], cloud.normals[idx]


def align_and_check(key: Array, moved: SurfaceCloud, moved_points: Array, other: SurfaceCloud,
                    other_pose: Pose, obstacles: bodies.Boxes, n: int, tol: float
                    ) -> tuple[SurfaceParams, Array]:
    """Shared by P and C: draws (p1, n1) on ``moved`` and (p2, n2) on ``other`` (posed by
    ``other_pose`` (B,)), aligns them, and checks the moved body's points (S, 3) against
    ``obstacles`` (B, K). Returns (params (B, n), clear (B, n))."""
    b = other_pose.pos.shape[0]

    def one(args) -> tuple[SurfaceParams, Array]:
        """One state's n candidates (mapped over states sequentially to bound memory)."""
        k, op, obs = args
        k1, k2, k3 = jax.random.split(k, 3)
        p1, n1 = _draw(k1, moved, (n,))
        p2, n2 = _draw(k2, other, (n,))
        p2w, n2w = op.apply(p2), op.rotate(n2)
        angle = jax.random.uniform(k3, (n,), maxval=2 * jnp.pi)
        rot, trans = bodies.surface_alignment(p1, n1, p2w, n2w, angle)
        world = Pose.from_rotation_translation(rot, trans)
        pts = jnp.einsum("nij,sj->nsi", rot, moved_points) + trans[:, None]
        depth = bodies.depth_in_boxes(pts[..., None, :], obs)  # (n, S, K)
        clear = jnp.all(depth <= tol, axis=(-1, -2))
        op_n = Pose(jnp.broadcast_to(op.pos, (n, 3)), jnp.broadcast_to(op.quat, (n, 4)))
        return SurfaceParams(op_n.inverse() @ world, world, p1, n1, p2, n2, n2w), clear

    return jax.lax.map(one, (jax.random.split(key, b), other_pose, obstacles))


@functools.partial(jax.jit, static_argnames=("n", "normal_z", "tol"))
def sample_placements(key: Array, held: SurfaceCloud, held_points: Array, support: SurfaceCloud,
                      support_pose: Pose, obstacles: bodies.Boxes, n: int,
                      normal_z: float = PLACE_NORMAL_Z, tol: float = PENETRATION_TOL
                      ) -> Samples:
    """``n`` placements per support pose (B,): Samples(SurfaceParams (B, n), valid (B, n))."""
    params, clear = align_and_check(key, held, held_points, support, support_pose, obstacles,
                                    n, tol)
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


__all__ = ["PLACE_NORMAL_Z", "PENETRATION_TOL", "PlacementSampler", "SurfaceParams",
           "place_object", "place_transform", "sample_placements"]
