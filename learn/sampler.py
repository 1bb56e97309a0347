"""Learned samplers: a fitted p(params | context) behind the planner's Sampler protocol.

:class:`LearnedSampler` computes each state's context (:mod:`learn.features`), draws ``n``
parameter vectors per state from the mixture density network, decodes them into the parameter
structures the generic samplers return, and marks them valid with the generic samplers' own
cheap checks (:mod:`mjx_tamp.samplers.checks`):
- GRASP -> :class:`GraspParams`: the TCP pose as drawn; the fingers' closing width where they
  stop on the object (:func:`checks.closing_width`), p1/p2 the finger contacts on the closing
  line (n1 = the TCP's y axis, n2 = -n1). Valid: the object lies between the fingers, the width
  is within the gripper's range, and :func:`checks.grasp_clear` (G's clearance and self tests);
  where the drawn pose fails those, G's raised grasp of it (:func:`grasp.raise_tcp`).
- PLACEMENT -> :class:`SurfaceParams`: the drawn pose in the support frame, turned about the
  held object's centre of mass onto its nearest resting face (:func:`_onto_rest`), then
  lowered (or raised) along the world z until it rests on the support: p1 (n1) is the held object's
  surface point with the least height above the top of the support's convex pieces beneath
  it, p2 (n2) that top point and its face normal. Valid: some surface point lies over the
  support, that face looks up (n2w . z > PLACE_NORMAL_Z), and :func:`checks.points_clear`
  (P's penetration test).
- CONTACT -> :class:`SurfaceParams`: the drawn tool pose in the target frame, moved along the
  drawn push direction to where it first touches the target (:func:`checks.touch_point`).
  The push then follows C's definition: (p2, n2) is the target's surface point there and its
  face's normal, or, where that normal is more than ALIGN_TOL from the drawn direction, the
  point nearest across the push among those whose normal is nearest that direction (the tool
  moved across to it); the push runs along -n2 (n2_world = -push, world), the tool moved along
  it to where it touches again (:data:`checks.TOUCH_BAND`: the middle of a flat contact); p1
  the same point in the tool frame and n1 = -n2w in the tool frame, so T p1 = T_target p2 and
  T n1 = -n2w hold. Valid: both lines meet the target, some surface normal is within ALIGN_TOL,
  C's tests (push perpendicular to the support normal, no penetration, the target by its exact
  pieces) and some tool point within CONTACT_GAP of the target.
:func:`training_pairs` turns the planner's recorded slot values into (context, params) rows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from learn import features, training
from learn import scorer as scorer_lib
from learn.features import FeatureSpec
from learn.novelty import FAMILIAR, novelty
from mjx_tamp.arrays import f32
from mjx_tamp.errors import ConfigError, ParameterError
from mjx_tamp.geometry import Pose, SurfaceCloud
from mjx_tamp.persistent import persistent_jit
from mjx_tamp.samplers import bodies, checks, contact, grasp, placement
from mjx_tamp.samplers.base import SamplerKind, Samples, check_count, check_states, role_body
from mjx_tamp.sim.scene import GRIPPER, Scene
from mjx_tamp.sim.state import State

Array = jax.Array

CONTACT_GAP = 0.01
"""A learned contact needs a tool point within this (m) of the target."""
ALIGN_TOL = float(np.deg2rad(15.0))
"""A learned push runs along the target's inward normal at a surface point whose normal is
within this (rad) of the drawn direction: the plate's 16 sides are 22.5 degrees apart."""
DEFAULT_SPEC = FeatureSpec()
DEFAULT_GRASP = grasp.GraspConfig()


# ---------------------------------------------------------------------------------------------
# decoding + checks, jitted per slot (one state at a time, mapped over the batch)

@persistent_jit(static_argnames=("config",))
def _grasp_checks(tcp: Pose, surface: Array, self_points: Array, obj_pose: Pose,
                  obstacles: bodies.Boxes, config: grasp.GraspConfig) -> Samples:
    def holds(tcp, obj_pose, obs):
        width, between = checks.closing_width(tcp, surface)
        ok = between & (width >= config.min_width) & (width <= config.max_width)
        ok &= checks.grasp_clear(tcp, width, self_points, obj_pose, obs, config.clearance,
                                 config.self_tol)
        return width, ok

    def one(tcp, obj_pose, obs):
        width, ok = holds(tcp, obj_pose, obs)
        if config.raise_max > 0:  # G's raised grasp where the drawn one does not clear
            raised = grasp.raise_tcp(tcp, width, self_points, config)
            w_up, ok_up = holds(raised, obj_pose, obs)
            ok_up &= checks.grip_depth(raised, w_up, self_points) >= config.min_grip_depth
            tcp, width = grasp.choose(ok, tcp, ok_up, raised), jnp.where(ok, width, w_up)
            ok = ok | ok_up
        y = tcp.rotation()[..., 1]
        half = 0.5 * width[:, None]
        return grasp.GraspParams(tcp, tcp.pos + half * y, y, tcp.pos - half * y, -y, width), ok

    params, ok = checks.per_state(one, tcp, obj_pose, obstacles)
    return Samples(params, ok)


def _onto_rest(world: Pose, rests: Array, com: Array, up: Array) -> Pose:
    """``world`` (n,) turned by the least rotation about the held object's centre of mass
    ``com`` (object frame) that puts the nearest of its resting faces (``rests`` (R, 3), the
    down direction of each in the object frame) flat on a support facing ``up`` (n, 3)."""
    rot = world.rotation()
    downs = jnp.einsum("nij,rj->nri", rot, rests)  # (n, R, 3)
    best = jnp.argmax(jnp.einsum("nri,ni->nr", downs, -up), -1)
    turn = bodies.align_rotation(downs[jnp.arange(downs.shape[0]), best], -up)
    turned = Pose.from_rotation_translation(turn @ rot, world.pos)
    return Pose(world.pos + world.apply(com) - turned.apply(com), turned.quat)


@persistent_jit(static_argnames=("normal_z", "tol", "snap"))
def _placement_checks(pose: Pose, held: SurfaceCloud, held_points: Array, support_planes: Array,
                      support_pose: Pose, obstacles: bodies.Boxes, rests: Array, com: Array,
                      normal_z: float, tol: float, snap: bool) -> Samples:
    def one(pose, sp, obs):
        n = pose.pos.shape[0]
        sp_n = Pose(jnp.broadcast_to(sp.pos, (n, 3)), jnp.broadcast_to(sp.quat, (n, 4)))
        world = sp_n @ pose
        planes = checks.world_planes(support_planes, sp)
        if snap:
            # A drawn rotation between two of an object's resting faces (a plate's MDN mixes
            # its two flat faces and every yaw) lands on an edge and falls off a small block.
            centre = world.apply(com)[:, :2]
            _, below, over = checks.support_top(planes, centre)
            up = jnp.where(over[:, None], below, jnp.array([0.0, 0.0, 1.0]))
            world = _onto_rest(world, rests, com, up)
        # Lowered straight down, the held object first touches the support at the point with
        # the least height above the support's top beneath it; its lowest point overall may
        # hang beside the support (the corner of a sheet centred on a small block does).
        pts = checks.posed_points(world, held.points)  # (n, S, 3)
        s = pts.shape[1]
        top, normals, over = checks.support_top(planes, pts[..., :2].reshape(-1, 2))
        top, over = top.reshape(n, s), over.reshape(n, s)
        low = jnp.argmin(jnp.where(over, pts[..., 2] - top, jnp.inf), -1)  # (n,)
        row = jnp.arange(n)
        crossed = over[row, low]
        p1, n1, p1w = held.points[low], held.normals[low], pts[row, low]
        n2w = normals.reshape(n, s, 3)[row, low]
        z = jnp.where(crossed, top[row, low], p1w[:, 2])
        world = Pose(world.pos.at[:, 2].add(z - p1w[:, 2]), world.quat)
        p2w = p1w.at[:, 2].set(z)
        ok = crossed & (n2w[:, 2] > normal_z)
        ok &= checks.points_clear(world, held_points, obs, tol)
        params = placement.SurfaceParams(sp_n.inverse() @ world, world, p1, n1,
                                         sp_n.inverse().apply(p2w), sp_n.inverse().rotate(n2w),
                                         n2w)
        return params, ok

    params, ok = checks.per_state(one, pose, support_pose, obstacles)
    return Samples(params, ok)


@persistent_jit(static_argnames=("perp_tol", "tol", "obstacle_tol"))
def _contact_checks(pose: Pose, push: Array, tool_points: Array, target: SurfaceCloud,
                    target_pose: Pose, planes: Array, support_normal: Array,
                    obstacles: bodies.Boxes, perp_tol: float, tol: float, obstacle_tol: float
                    ) -> Samples:
    lim = float(np.sin(perp_tol))
    facing_min = float(np.cos(ALIGN_TOL))

    def one(pose, push, tp, ns, obs):
        n = pose.pos.shape[0]
        # Along its push line, where a drawn tool first touches is geometry, not learning: the
        # checks want it within millimetres (2 mm deep, 1 cm off), while learned contacts land
        # centimetres off and would fail on that alone.
        t, hit, touched, normal = checks.touch_point(pose, tool_points, push, planes)
        pose = Pose(pose.pos + t[:, None] * push, pose.quat)
        # So is pushing along the inward normal where it touches (C's definition): a push
        # drawn tens of degrees off it slides along the rim and moves the target only part of
        # its length.
        on_face = jnp.sum(normal * -push, -1) >= facing_min
        along = (-push) @ target.normals.T  # (n, M)
        facing = along >= facing_min
        best = along >= jnp.max(along, -1, keepdims=True) - 1e-3  # the side nearest the push
        gap = target.points[None] - touched[:, None]  # (n, M, 3)
        lateral = gap - jnp.sum(gap * push[:, None], -1, keepdims=True) * push[:, None]
        j = jnp.argmin(jnp.where(best, jnp.sum(lateral * lateral, -1), jnp.inf), -1)
        p2 = jnp.where(on_face[:, None], touched, target.points[j])  # target frame
        n2 = jnp.where(on_face[:, None], normal, target.normals[j])
        t2, hit2, at, _ = checks.touch_point(pose, tool_points, -n2, planes)
        pose = Pose(pose.pos - t2[:, None] * n2, pose.quat)
        for _ in range(2):  # the tool's leading point can change with the push's direction
            across = p2 - at + jnp.sum((at - p2) * n2, -1, keepdims=True) * n2
            moved = Pose(pose.pos + across, pose.quat)
            t3, h3, at, _ = checks.touch_point(moved, tool_points, -n2, planes)
            pose = Pose(moved.pos - t3[:, None] * n2, pose.quat)
            hit2 &= h3
        tp_n = Pose(jnp.broadcast_to(tp.pos, (n, 3)), jnp.broadcast_to(tp.quat, (n, 4)))
        world = tp_n @ pose
        n2w = tp.rotate(n2)
        p1 = world.inverse().apply(tp.apply(p2))
        n1 = world.inverse().rotate(-n2w)
        depth = checks.hull_depth(world, tool_points, tp, planes)
        ok = hit & hit2 & (on_face | jnp.any(facing, -1))
        ok &= (jnp.abs(n2w @ ns) <= lim) & (depth <= tol) & (-depth <= CONTACT_GAP)
        ok &= checks.points_clear(world, tool_points, obs, obstacle_tol)
        return placement.SurfaceParams(pose, world, p1, n1, p2, n2, n2w), ok

    params, ok = checks.per_state(one, pose, push, target_pose, support_normal, obstacles)
    return Samples(params, ok)


# ---------------------------------------------------------------------------------------------

def _sampler_kind(kind) -> SamplerKind:
    return SamplerKind(features.slot_name(kind))


@dataclasses.dataclass(frozen=True, eq=False)
class LearnedSampler:
    """A learned sampler for one slot: ``kind`` (GRASP, PLACEMENT or CONTACT; a SamplerKind, a
    SlotKind or its name), ``fitted`` p(params | context) trained on this ``spec``'s vectors,
    ``n`` candidates per state at ``temperature``; ``roles`` default to the planner's names
    (:data:`features.ROLES`). A CONTACT sampler with no tool bound pushes with the gripper."""

    kind: SamplerKind
    fitted: training.Fitted
    spec: FeatureSpec = FeatureSpec()
    name: str = "learned"
    n: int = 64
    roles: tuple[str, ...] = ()
    temperature: float = 1.0
    scorer: scorer_lib.FittedScorer | None = None
    grasp_config: grasp.GraspConfig = grasp.GraspConfig()
    normal_z: float = placement.PLACE_NORMAL_Z
    perp_tol: float = contact.PERP_TOL
    tol: float = placement.PENETRATION_TOL
    snap_to_rest: bool = True
    trained_on: tuple[frozenset[str] | None, ...] = ()
    """Per argument of the step it samples for, the objects its training instances bound there
    (None: one object, not varied in training); see :func:`mjx_tamp.planner.untrained_steps`."""
    trained_shapes: tuple[np.ndarray | None, ...] = ()
    """Per argument, the :func:`~learn.features.shape_features` (k, SHAPE_DIM) of the objects
    training bound there (None: not known); where given, :meth:`unfamiliar` judges an object
    by its geometry instead of its name."""

    def __post_init__(self):
        kind = _sampler_kind(self.kind)
        object.__setattr__(self, "kind", kind)
        check_count(self.n)
        slot = kind.value
        roles = tuple(self.roles) or features.ROLES[slot]
        if len(roles) != len(features.ROLES[slot]):
            raise ConfigError(f"a {slot} sampler needs {len(features.ROLES[slot])} role names "
                              f"{features.ROLES[slot]}, got {roles}")
        object.__setattr__(self, "roles", roles)
        cfg = self.fitted.config
        c, p = (features.context_dim(slot, self.spec.version),
                features.param_dim(slot, self.spec.version))
        if (cfg.context_dim, cfg.param_dim) != (c, p):
            raise ConfigError(f"the model maps context {cfg.context_dim} -> params "
                              f"{cfg.param_dim}; the {slot} slot of feature spec "
                              f"{self.spec.name!r} v{self.spec.version} needs {c} -> {p}")
        if not self.temperature > 0:
            raise ConfigError(f"temperature must be positive, got {self.temperature}")

    def bodies_of(self, scene: Scene, roles: Mapping[str, str]) -> dict[str, str]:
        """Canonical role -> body name, from the caller's role mapping."""
        canon = features.ROLES[self.kind.value]
        out = {}
        for c, r in zip(canon, self.roles, strict=True):
            if c == "tool" and r not in roles:
                out[c] = GRIPPER
            else:
                out[c] = role_body(scene, roles, r)
        return out

    def unfamiliar(self, scene: Scene | None, args: Sequence[str]) -> bool:
        """Whether a step with ``args`` binds an object unlike those training bound there: a
        movable whose geometry lies beyond :data:`~learn.novelty.FAMILIAR` of the training
        objects' (:func:`~learn.novelty.novelty`), or, where the shapes are not known (a
        support, or no scene), a name training never bound."""
        for i, arg in enumerate(args):
            shapes = self.trained_shapes[i] if i < len(self.trained_shapes) else None
            names = self.trained_on[i] if i < len(self.trained_on) else None
            if shapes is not None and scene is not None and arg in scene.object_names:
                if novelty(features.body_features(scene, arg, self.spec), shapes) > FAMILIAR:
                    return True
            elif names is not None and arg not in names:
                return True
        return False

    @property
    def scored(self) -> bool:
        return self.scorer is not None

    def score(self, scene: Scene, roles: Mapping[str, str], qpos: np.ndarray,
              values: np.ndarray) -> np.ndarray | None:
        """Success logits (M,) of candidates as the planner records them (``values`` (M, ...)
        in states ``qpos`` (M, nq)), from this slot's scorer; None without one."""
        if self.scorer is None:
            return None
        ctx, par = training_pairs(self.kind, scene, self.bodies_of(scene, roles), qpos, values,
                                  self.spec)
        return scorer_lib.score(self.scorer, ctx, par)

    def draw(self, key: Array, context: np.ndarray) -> np.ndarray:
        """Parameter vectors (B, n, P) for context rows (B, C)."""
        b = context.shape[0]
        flat = training.sample(self.fitted, key, np.repeat(context, self.n, 0),
                               self.temperature)
        return np.asarray(flat, np.float64).reshape(b, self.n, -1)

    def __call__(self, key: Array, scene: Scene, roles: Mapping[str, str], states: State
                 ) -> Samples:
        names = self.bodies_of(scene, roles)
        qpos = check_states(scene, states)
        ctx = features.context(self.kind, scene, names, qpos, self.spec)
        vec = self.draw(key, ctx)
        slot = self.kind.value
        if slot == "grasp":
            return decode_grasps(scene, names["object"], qpos, vec, self.grasp_config)
        if slot == "placement":
            return decode_placements(scene, names["object"], names["support"], qpos, vec,
                                     self.normal_z, self.tol, snap=self.snap_to_rest)
        return decode_contacts(scene, names["tool"], names["target"], names["support"], qpos,
                               vec, self.perp_tol, self.tol)


def decode_grasps(scene: Scene, obj: str, qpos: np.ndarray, vec: np.ndarray,
                  config: grasp.GraspConfig = DEFAULT_GRASP) -> Samples:
    """Grasp vectors (B, n, 9) -> Samples(GraspParams (B, n), valid (B, n))."""
    pos, quat = features.vector_to_pose(vec)
    cloud = bodies.body_cloud(scene, obj)
    _, self_points = grasp.shape_pairs(scene, obj, config)
    return _grasp_checks(Pose(f32(pos), f32(quat)), cloud.points, self_points,
                         bodies.body_poses(scene, obj, qpos),
                         bodies.obstacle_boxes(scene, qpos, exclude=(obj,)), config)


def decode_placements(scene: Scene, held: str, support: str, qpos: np.ndarray, vec: np.ndarray,
                      normal_z: float = placement.PLACE_NORMAL_Z,
                      tol: float = placement.PENETRATION_TOL, trim_faces: bool = True,
                      snap: bool = True) -> Samples:
    """Placement vectors (B, n, 9) -> Samples(SurfaceParams (B, n), valid (B, n)); ``snap``
    turns each onto the held object's nearest resting face first (:func:`_onto_rest`).
    ``trim_faces=False`` keeps the planes' padding (:func:`bodies.distinct_faces`), to
    measure it."""
    pos, quat = features.vector_to_pose(vec)
    held_cloud = bodies.body_cloud(scene, held)
    held_shape = bodies.body_shape(scene, held)
    planes = bodies.hull_planes(bodies.body_shape(scene, support))
    return _placement_checks(Pose(f32(pos), f32(quat)), held_cloud,
                             bodies.cloud_subset(held_cloud, placement.CHECK_POINTS),
                             bodies.distinct_faces(planes) if trim_faces else planes,
                             bodies.body_poses(scene, support, qpos),
                             bodies.obstacle_boxes(scene, qpos, exclude=(held,)),
                             f32(bodies.rest_downs(held_shape)),
                             f32(held_shape.mass_properties[1]), float(normal_z), float(tol),
                             bool(snap))


def decode_contacts(scene: Scene, tool: str, target: str, support: str, qpos: np.ndarray,
                    vec: np.ndarray, perp_tol: float = contact.PERP_TOL,
                    tol: float = placement.PENETRATION_TOL) -> Samples:
    """Contact vectors (B, n, 13) (or version 1's 12) -> Samples(SurfaceParams (B, n), valid
    (B, n)); the push length (NaN for version 1: the push sampler draws it) rides along."""
    pos, quat, push, length = features.decode_contact(vec)
    ns = f32(contact.support_normals(scene, target, support, qpos))
    _, points, _ = contact.tool_geometry(scene, tool, ns)
    out = _contact_checks(Pose(f32(pos), f32(quat)), f32(push), points,
                          bodies.body_cloud(scene, target), bodies.body_poses(scene, target, qpos),
                          bodies.hull_planes(scene.shape(target)), ns,
                          bodies.obstacle_boxes(scene, qpos, exclude=(tool, target)),
                          float(perp_tol), float(tol), contact.obstacle_tolerance(tool, tol))
    return Samples(dataclasses.replace(out.params, distance=f32(length)), out.valid)


def training_pairs(kind, scene: Scene, roles: Mapping[str, str], states: State | np.ndarray,
                   values: np.ndarray, spec: FeatureSpec = DEFAULT_SPEC
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(context (N, C), params (N, P)) from planner-recorded slot ``values`` (N, ...) (a
    Proposal's ``values[slot]``) and the N states they were sampled in (``qpos`` (N, nq)).
    ``roles``: the planner's role -> body mapping (:func:`mjx_tamp.actions.roles_of`)."""
    slot = features.slot_name(kind)
    qpos = np.asarray(states.qpos if isinstance(states, State) else states, np.float64)
    values = np.asarray(values, np.float64)
    if qpos.ndim != 2 or len(qpos) != len(values):
        raise ParameterError(f"need one state per value: qpos {qpos.shape}, values "
                             f"{values.shape}")
    names = {r: roles.get(r, GRIPPER) if r == "tool" else roles[r]
             for r in features.ROLES[slot] if r in roles or r == "tool"}
    ctx = features.context(slot, scene, names, qpos, spec)
    target_quat = None
    if slot == "contact":
        target_quat = np.asarray(bodies.body_poses(scene, names["target"], qpos).quat)
    return ctx, features.encode_values(slot, values, target_quat, spec.version)
