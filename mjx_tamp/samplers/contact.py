"""The generic contact sampler C: touch the target's side with the tool (or the gripper).

Definition: (p1, n1) on the tool (the held object, or the closed gripper in the TCP frame),
(p2, n2) on the target with the world normal n2w perpendicular to the support normal n_s within
PERP_TOL (|n2w . n_s| <= sin PERP_TOL: no pushing into the support); the tool's world pose T
satisfies T p1 = T_target p2 and T n1 = -n2w, turned about n2w by a drawn angle. A candidate is
kept when no check point of the posed tool lies deeper than PENETRATION_TOL inside another body
(obstacle boxes; the target by its exact convex pieces); the gripper must moreover stay
GRIPPER_CLEARANCE out of every body but the target (so that its approach passes the arm's
collision check). The push direction of
move-with-contact is T n1 = -n2w.

Sampling (it changes how often candidates are valid, not the definition): p2 is drawn only among
the target points that can pass the perpendicularity test. A held tool: p1 on its surface, half
of the draws among its tips (the points facing along its longest principal axis: a stick pokes
with its end, a hook pulls with the inside of its crook; uniform draws put few p1 there, yet
nearly every valid poke contact lies within 1 cm of the stick's end), the turn about n2w
uniform; and p2 only where the tool fits: the segment out along n2w, PROBE_FRACTION of the
tool's thinnest extent long, enters no obstacle (a side of the target facing a wall 1 cm away
cannot be touched by a 2 cm stick). The gripper: p1 on the closed fingers (mostly their last
:data:`bodies.TIP_BAND`: fingertip, outer faces, sides; the hand is too high to push anything
that lies low), the turn chosen so that the fingers point against n_s within ``GRIPPER_TILT``
(the hand stays above the fingertips, clear of the support), and the penetration check covers
the whole gripper, box corners included.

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

from mjx_tamp.arrays import f32
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.geometry import Pose, SurfaceCloud
from mjx_tamp.persistent import persistent_jit
from mjx_tamp.samplers import bodies, checks
from mjx_tamp.samplers.base import SamplerKind, Samples, check_count, check_states, role_body
from mjx_tamp.samplers.placement import (
    CHECK_POINTS,
    PENETRATION_TOL,
    Orienting,
    SurfaceParams,
    align_candidates,
)
from mjx_tamp.sim.scene import GRIPPER, Scene
from mjx_tamp.sim.state import State

Array = jax.Array

PERP_TOL = float(np.deg2rad(10.0))
GRIPPER_TILT = float(np.deg2rad(15.0))
"""The gripper's fingers point against the support normal give or take this much (rad)."""
GRIPPER_CLEARANCE = 0.0005
"""The gripper keeps this far (m) out of every body but the target."""
TIP_SHARE = 0.5
"""A held tool's p1 is drawn this often among its tip points, otherwise uniformly."""
TIP_COS = float(np.cos(np.deg2rad(30.0)))
"""Tip points: their normal is within 30 degrees of the tool's longest principal axis."""
PROBE_FRACTION = 0.9
"""The free-side test on p2 probes this fraction of the tool's thinnest extent out."""
PROBES = 4
"""at this many depths, evenly up to the probe depth."""


@persistent_jit(static_argnames=("n", "perp_tol", "tol", "obstacle_tol", "probe"))
def sample_contacts(key: Array, tool: SurfaceCloud, tool_points: Array, target: SurfaceCloud,
                    target_pose: Pose, support_normal: Array, obstacles: bodies.Boxes, n: int,
                    perp_tol: float = PERP_TOL, tol: float = PENETRATION_TOL,
                    target_planes: Array | None = None,
                    orienting: Orienting | None = None,
                    obstacle_tol: float | None = None,
                    tool_probs: Array | None = None, probe: float = 0.0) -> Samples:
    """``n`` contacts per target pose (B,); ``support_normal`` (B, 3) unit, world.

    (p2, n2) are drawn among the target points whose world normal is perpendicular to the
    support normal within ``perp_tol`` and, for ``probe`` > 0, whose point ``probe`` m out
    along that normal is not inside an obstacle (the rest cannot be valid for a tool that thick
    everywhere). ``obstacles`` (B, K) world boxes; ``target_planes`` (P, F, 4): the target's
    convex pieces (:func:`bodies.hull_planes`), checked exactly (then leave the target out of
    ``obstacles``); ``orienting``: how the turn about n2w is drawn (uniform when None);
    ``obstacle_tol``: how deep the tool may go into the obstacles (``tol`` when None; negative:
    a clearance); ``tool_probs`` (M,): how p1 is drawn from the tool's points (uniform when
    None). Returns Samples(SurfaceParams (B, n), valid (B, n)).
    """
    lim = float(np.sin(perp_tol))
    obs_tol = tol if obstacle_tol is None else obstacle_tol
    downs = -support_normal if orienting is None else orienting.down

    def one(args) -> tuple[SurfaceParams, Array]:
        """One state's n candidates (mapped over states sequentially to bound memory)."""
        k, tp, ns, obs, down = args
        usable = None
        if probe > 0:  # the segment out along the normal, at a few depths (walls are thin)
            depths = probe * jnp.linspace(0.25, 1.0, PROBES)
            out = (tp.apply(target.points)[:, None]
                   + depths[:, None] * tp.rotate(target.normals)[:, None])  # (M', PROBES, 3)
            usable = jnp.max(bodies.depth_in_boxes(out[..., None, :], obs), (-1, -2)) <= tol
        params = align_candidates(k, tool, target, tp, n, ns, -lim, lim, orienting, down,
                                  tool_probs, usable)
        clear = checks.points_clear(params.world, tool_points, obs, obs_tol)
        if target_planes is not None:
            clear &= checks.hull_depth(params.world, tool_points, tp, target_planes) <= tol
        return params, clear

    params, clear = jax.lax.map(one, (jax.random.split(key, target_pose.pos.shape[0]),
                                      target_pose, support_normal, obstacles, downs))
    perp = jnp.abs(jnp.sum(params.n2_world * support_normal[:, None], -1)) <= lim
    params = dataclasses.replace(params, distance=jnp.full(clear.shape, jnp.nan))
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
        pp = Pose(np.asarray(pose.pos)[:, None], np.asarray(pose.quat)[:, None])
        wp, wn = pp.apply(pts), pp.rotate(nrm)  # NumPy: no device program per shape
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
    gripper_tilt: float = GRIPPER_TILT
    name: str = "C"
    kind: SamplerKind = SamplerKind.CONTACT

    def __post_init__(self):
        check_count(self.n)
        if not 0 < self.perp_tol < np.pi / 2 or self.tol < 0:
            raise ConfigError(f"perp_tol must be in (0, pi/2) rad and tol >= 0, got "
                              f"{self.perp_tol}, {self.tol}")
        if not 0 <= self.gripper_tilt <= np.pi:
            raise ConfigError(f"gripper_tilt must be in [0, pi] rad, got {self.gripper_tilt}")

    @property
    def roles(self) -> tuple[str, ...]:
        return (self.tool_role, self.target_role, self.support_role)

    def __call__(self, key: Array, scene: Scene, roles: Mapping[str, str], states: State
                 ) -> Samples:
        tool = roles.get(self.tool_role, GRIPPER)  # no tool bound: the gripper pushes
        return contact_object(key, scene, tool, role_body(scene, roles, self.target_role),
                              role_body(scene, roles, self.support_role), states, self.n,
                              self.perp_tol, self.tol, self.gripper_tilt)


def contact_object(key: Array, scene: Scene, tool: str, target: str, support: str,
                   states: State, n: int, perp_tol: float = PERP_TOL,
                   tol: float = PENETRATION_TOL, gripper_tilt: float = GRIPPER_TILT) -> Samples:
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
    target_pose = bodies.body_poses(scene, target, qpos)
    ns = f32(support_normals(scene, target, support, qpos))
    cloud, points, orienting = tool_geometry(scene, tool, ns, gripper_tilt)
    probs, probe = (None, 0.0) if tool == GRIPPER else tool_proposal(scene, tool)
    return sample_contacts(
        key, cloud, points, bodies.body_cloud(scene, target), target_pose, ns,
        bodies.obstacle_boxes(scene, qpos, exclude=(tool, target)), n, float(perp_tol),
        float(tol), bodies.hull_planes(scene.shape(target)), orienting,
        obstacle_tolerance(tool, tol), probs, probe)


def tip_proposal(cloud: SurfaceCloud) -> tuple[np.ndarray, float]:
    """For a tool's ``cloud``: p1's probabilities over its points (:data:`TIP_SHARE` of the
    mass on the points facing along its longest principal axis) and the probe depth (m) of the
    free-side test on p2 (:data:`PROBE_FRACTION` of its thinnest extent in its own frame)."""
    pts = np.asarray(cloud.points, np.float64)
    nrm = np.asarray(cloud.normals, np.float64)
    n = len(pts)
    centred = pts - pts.mean(0)
    long_axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    tip = np.abs(nrm @ long_axis) >= TIP_COS
    probs = np.full(n, (1.0 - TIP_SHARE) / n)
    if tip.any():
        probs[tip] += TIP_SHARE / tip.sum()
    # the box-frame extents: principal axes of a square section are arbitrary (its diagonal)
    thinnest = float(np.min(pts.max(0) - pts.min(0)))
    return probs / probs.sum(), PROBE_FRACTION * thinnest


@functools.lru_cache(maxsize=64)
def tool_proposal(scene: Scene, tool: str) -> tuple[Array, float]:
    """:func:`tip_proposal` of the held ``tool``'s cloud (computed once per scene)."""
    probs, probe = tip_proposal(bodies.body_cloud(scene, tool))
    return f32(probs), probe


def obstacle_tolerance(tool: str, tol: float = PENETRATION_TOL) -> float:
    """How deep ``tool`` may go into bodies other than the target: ``tol`` for a held object;
    for the gripper none, with GRIPPER_CLEARANCE to spare (the arm's collision checker, which
    vets the approach, tolerates only :data:`collision.PENETRATION_TOL`)."""
    return -GRIPPER_CLEARANCE if tool == GRIPPER else float(tol)


def support_normals(scene: Scene, target: str, support: str, qpos: np.ndarray) -> np.ndarray:
    """n_s (B, 3): the world normal of ``support``'s upward surface point nearest the target's
    centre in each state ``qpos`` (B, nq)."""
    target_pose = bodies.body_poses(scene, target, qpos)
    return _nearest_up_normal(bodies.body_cloud(scene, support), np.asarray(target_pose.pos),
                              bodies.body_poses(scene, support, qpos))


def tool_geometry(scene: Scene, tool: str, support_normal: Array,
                  gripper_tilt: float = GRIPPER_TILT
                  ) -> tuple[SurfaceCloud, Array, Orienting | None]:
    """What C draws p1 from, what it checks for penetration and how it orients ``tool``: for a
    held object its cloud, a subset of it and a uniform turn; for the gripper its closed
    fingers' surface (mostly the fingertips), points of the whole gripper (corners included)
    and the fingers pointed against the support normal (B, 3) within ``gripper_tilt``."""
    if tool == GRIPPER:
        return (bodies.gripper_contact_cloud(), bodies.gripper_check_points(CHECK_POINTS),
                Orienting(jnp.array([0.0, 0.0, 1.0]), -support_normal, float(gripper_tilt)))
    cloud = bodies.body_cloud(scene, tool)
    return cloud, bodies.cloud_subset(cloud, CHECK_POINTS), None
