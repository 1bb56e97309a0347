"""The generic contact sampler C: touch the target's side with the tool (or the gripper).

Definition: (p1, n1) on the tool (the held object, or the closed gripper in the TCP frame),
(p2, n2) on the target with the world normal n2w perpendicular to the support normal n_s within
PERP_TOL (|n2w . n_s| <= sin PERP_TOL: no pushing into the support); the tool's world pose T
satisfies T p1 = T_target p2 and T n1 = -n2w, with a uniformly drawn rotation about n2w. A
candidate is kept when no surface point of the posed tool lies deeper than PENETRATION_TOL inside
another body (the target included). The push direction of move-with-contact is T n1 = -n2w.

n_s is the normal of the support's upward surface point nearest to the target's centre.
``pose`` is the tool's pose in the target's frame (for the gripper: the TCP's).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry import Pose, SurfaceCloud
from mjx_tamp.samplers import bodies
from mjx_tamp.samplers.base import SamplerKind, Samples, check_count, check_states, role_body
from mjx_tamp.samplers.placement import CHECK_POINTS, PENETRATION_TOL, align_and_check
from mjx_tamp.sim.scene import GRIPPER, Scene
from mjx_tamp.sim.state import State

Array = jax.Array

PERP_TOL = float(np.deg2rad(10.0))


@functools.partial(jax.jit, static_argnames=("n", "perp_tol", "tol"))
def sample_contacts(key: Array, tool: SurfaceCloud, tool_points: Array, target: SurfaceCloud,
                    target_pose: Pose, support_normal: Array, obstacles: bodies.Boxes, n: int,
                    perp_tol: float = PERP_TOL, tol: float = PENETRATION_TOL) -> Samples:
    """``n`` contacts per target pose (B,); ``support_normal`` (B, 3) unit, world.

    Returns Samples(SurfaceParams (B, n), valid (B, n)).
    """
    params, clear = align_and_check(key, tool, tool_points, target, target_pose, obstacles, n,
                                    tol)
    perp = jnp.abs(jnp.sum(params.n2_world * support_normal[:, None], -1)) <= np.sin(perp_tol)
    return Samples(params, clear & perp)


def _nearest_up_normal(cloud: SurfaceCloud, target_pos: np.ndarray, pose: Pose | None = None
                       ) -> np.ndarray:
    """(B, 3): the world normal of the upward (n.z > 0.5) cloud point nearest to each target
    position (B, 3), the cloud posed by ``pose`` (B,); +z where there is none."""
    pts, nrm = np.asarray(cloud.points), np.asarray(cloud.normals)
    b = target_pos.shape[0]
    if pose is None:
        wp, wn = np.broadcast_to(pts, (b,) + pts.shape), np.broadcast_to(nrm, (b,) + nrm.shape)
    else:
        pp = Pose(pose.pos[:, None], pose.quat[:, None])
        wp, wn = np.asarray(pp.apply(jnp.asarray(pts))), np.asarray(pp.rotate(jnp.asarray(nrm)))
    d = np.linalg.norm(wp - target_pos[:, None], axis=-1)
    d = np.where(wn[..., 2] > 0.5, d, np.inf)
    best = np.argmin(d, -1)
    out = wn[np.arange(b), best]
    return np.where(np.isfinite(d.min(-1))[:, None], out, np.array([0.0, 0.0, 1.0]))


@dataclasses.dataclass(frozen=True)
class ContactSampler:
    """C as a Sampler: roles ``tool`` (a movable object, or ``"gripper"``), ``target`` (a
    movable object) and ``support`` (the body the target rests on)."""

    n: int = 256
    tool_role: str = "tool"
    target_role: str = "target"
    support_role: str = "support"
    perp_tol: float = PERP_TOL
    tol: float = PENETRATION_TOL
    name: str = "C"
    kind: SamplerKind = SamplerKind.CONTACT

    def __post_init__(self):
        check_count(self.n)
        if not 0 < self.perp_tol < np.pi / 2 or self.tol < 0:
            raise ConfigError(f"perp_tol must be in (0, pi/2) rad and tol >= 0, got "
                              f"{self.perp_tol}, {self.tol}")

    @property
    def roles(self) -> tuple[str, ...]:
        return (self.tool_role, self.target_role, self.support_role)

    def __call__(self, key: Array, scene: Scene, roles: Mapping[str, str], states: State
                 ) -> Samples:
        tool = roles.get(self.tool_role, GRIPPER)  # no tool bound: the gripper pushes
        return contact_object(key, scene, tool, role_body(scene, roles, self.target_role),
                              role_body(scene, roles, self.support_role), states, self.n,
                              self.perp_tol, self.tol)


def contact_object(key: Array, scene: Scene, tool: str, target: str, support: str,
                   states: State, n: int, perp_tol: float = PERP_TOL,
                   tol: float = PENETRATION_TOL) -> Samples:
    """``n`` contacts (B, n) between ``tool`` (a movable object or ``"gripper"``) and movable
    ``target`` resting on ``support``."""
    tools = scene.object_names + (GRIPPER,)
    if tool not in tools:
        raise UnknownNameError("tool", tool, tools)
    targets = [o for o in scene.object_names if o != tool]
    if target not in targets:
        raise UnknownNameError("target object", target, targets)
    supports = [b for b in scene.body_names if b not in (tool, target, GRIPPER)]
    if support not in supports:
        raise UnknownNameError("support body", support, supports)
    check_count(n)
    qpos = check_states(scene, states)
    tool_cloud = bodies.body_cloud(scene, tool)
    target_pose = bodies.body_poses(scene, target, qpos)
    s_pose = bodies.body_poses(scene, support, qpos)
    ns = _nearest_up_normal(bodies.body_cloud(scene, support), np.asarray(target_pose.pos),
                            s_pose)
    return sample_contacts(
        key, tool_cloud, bodies.cloud_subset(tool_cloud, CHECK_POINTS),
        bodies.body_cloud(scene, target), target_pose, jnp.asarray(ns, jnp.float32),
        bodies.obstacle_boxes(scene, qpos, exclude=(tool,)), n, float(perp_tol), float(tol))
