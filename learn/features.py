"""Context features and parameter vectors of the learned samplers, versioned by a FeatureSpec.

Context (what a slot's model is conditioned on), for a batch of B states, one row (C,) each:
- shape features of every role object, so that they transfer across object models
  (:func:`shape_features`, :data:`SHAPE_DIM` numbers from its model, state-independent):
  axis-aligned extents and box centre in the object frame (the frame's z is up in the natural
  resting pose), the surface cloud's mean, standard deviation and skewness per axis, the mass;
- relative poses: ``xyz_yaw`` (8: x, y, z, cos yaw, sin yaw, the body's z axis) of a body in a
  reference frame, and ``rel`` (9: position, 6D rotation) of one body in another's frame.
Per slot (roles as the planner binds them):
- GRASP (object): shape(object), xyz_yaw(object in the robot base frame)            C = 24
- PLACEMENT (object, support): shape(object), shape(support), xyz_yaw(support in base),
  rel(object in support), rel(TCP in object: the current grasp)                     C = 58
  (from version 3 without rel(object in support): where the held object is now says little
  about where it should go, and a composite task brings it from elsewhere than training did,
  far outside slope_blocker's training data)                                        C = 49
  (from version 4 also what already rests on the support: rel(the other movable body nearest
  the support's centre within its footprint, in the support frame) and 1, or zeros where none
  is; slope_blocker's cube goes against the blocker, which version 3's context does not show)
                                                                                     C = 59
- CONTACT (tool, target, support): shape(tool), shape(target), shape(support),
  xyz_yaw(target in base), xyz_yaw(target in support), rel(target in tool),
  rel(TCP in tool; the identity for the gripper)                                    C = 82

Parameter vectors (P), in object-relative frames, rotations as 6D (the first two columns of the
rotation matrix, continuous; decoded by Gram-Schmidt):
- GRASP: the TCP pose in the object frame, position + 6D                            P = 9
- PLACEMENT: the held object's pose in the support frame, position + 6D             P = 9
- CONTACT: the tool (TCP for the gripper) pose in the target frame, position + 6D, the push
  direction in the target frame and the push length (m)                             P = 13
  (version 1 of the spec, still read, had no length: P = 12, the push sampler draws it)
Everything is deterministic NumPy (float32 out).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
from collections.abc import Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from mjx_tamp.errors import CheckpointError, ConfigError, ParameterError, UnknownNameError
from mjx_tamp.geometry import Shape
from mjx_tamp.samplers import bodies
from mjx_tamp.sim.scene import GRIPPER, Scene

SPEC_NAME = "shape-pose"
SPEC_VERSION = 4
READ_VERSIONS = (1, 2, 3, 4)
SHAPE_DIM = 16
POSE_DIM = 8
REL_DIM = 9
SLOTS = ("grasp", "placement", "contact")
ROLES = {"grasp": ("object",), "placement": ("object", "support"),
         "contact": ("tool", "target", "support")}
PARAM_DIM = {"grasp": REL_DIM, "placement": REL_DIM, "contact": REL_DIM + 4}
RESTING_MARGIN = 0.02
"""How far (m) beyond a support's footprint a body's origin may lie and still count as resting
on it (version 4's placement context)."""
RESTING_HEIGHT = 0.25
"""How far (m) above a support's top a body's origin may lie and still count as resting on it."""


@dataclasses.dataclass(frozen=True)
class FeatureSpec:
    """What the context and parameter vectors are; checkpoints store :meth:`to_dict` and a
    model is refused for another spec. ``cloud_points``: surface samples per shape."""

    name: str = SPEC_NAME
    version: int = SPEC_VERSION
    cloud_points: int = bodies.CLOUD_POINTS

    def __post_init__(self):
        if self.name != SPEC_NAME or self.version not in READ_VERSIONS:
            raise CheckpointError(f"feature spec {self.name!r} version {self.version} is not "
                                  f"known; this code computes {SPEC_NAME!r} versions "
                                  f"{READ_VERSIONS}")
        if self.cloud_points < 64:
            raise ConfigError(f"cloud_points must be >= 64, got {self.cloud_points}")

    def to_dict(self) -> dict:
        return {"name": self.name, "version": self.version, "cloud_points": self.cloud_points,
                "context_dim": {s: context_dim(s, self.version) for s in SLOTS},
                "param_dim": {s: param_dim(s, self.version) for s in SLOTS}}

    @staticmethod
    def from_dict(d: Mapping) -> FeatureSpec:
        """The spec a checkpoint recorded; :class:`CheckpointError` if this code computes other
        features (another name, version or dimensions)."""
        try:
            spec = FeatureSpec(d["name"], int(d["version"]), int(d["cloud_points"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"not a feature spec: {dict(d)!r} ({exc})") from exc
        if spec.to_dict() != dict(d):
            raise CheckpointError(f"feature spec {dict(d)!r} differs from this code's "
                                  f"{spec.to_dict()!r}")
        return spec


def slot_name(kind) -> str:
    """'grasp', 'placement' or 'contact' from a SamplerKind, a SlotKind or that string."""
    value = kind.value if isinstance(kind, enum.Enum) else kind
    if value not in SLOTS:
        raise UnknownNameError("learned slot kind", value, SLOTS)
    return value


def context_dim(kind, version: int = SPEC_VERSION) -> int:
    k = slot_name(kind)
    return {"grasp": SHAPE_DIM + POSE_DIM,
            "placement": (2 * SHAPE_DIM + POSE_DIM + (1 + (version < 3)) * REL_DIM
                          + (version >= 4) * (REL_DIM + 1)),
            "contact": 3 * SHAPE_DIM + 2 * POSE_DIM + 2 * REL_DIM}[k]


def param_dim(kind, version: int = SPEC_VERSION) -> int:
    k = slot_name(kind)
    return PARAM_DIM[k] - (k == "contact" and version < 2)


# ---------------------------------------------------------------------------------------------
# rotations and poses (NumPy, quaternions w x y z)

def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    q = np.asarray(quat, np.float64)
    return Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(
        q.shape[:-1] + (3, 3))


def matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    r = np.asarray(rot, np.float64)
    q = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat()[:, [3, 0, 1, 2]]
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(r.shape[:-2] + (4,))


def rot_to_6d(rot: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> (..., 6): the first two columns."""
    r = np.asarray(rot)
    return np.concatenate([r[..., :, 0], r[..., :, 1]], -1)


def rot_from_6d(v: np.ndarray) -> np.ndarray:
    """(..., 6) -> rotation matrices (..., 3, 3) by Gram-Schmidt on the two columns."""
    v = np.asarray(v, np.float64)
    a, b = v[..., :3], v[..., 3:6]
    x = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-9)
    b = b - np.sum(x * b, -1, keepdims=True) * x
    y = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-9)
    return np.stack([x, y, np.cross(x, y)], -1)


def pose_to_vector(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Poses (N,) as (N, 9): position and 6D rotation."""
    return np.concatenate([np.asarray(pos, np.float64),
                           rot_to_6d(quat_to_matrix(quat))], -1).astype(np.float32)


def vector_to_pose(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 9) -> (pos (N, 3), quat (N, 4), w >= 0)."""
    v = np.asarray(v, np.float64)
    return v[..., :3], matrix_to_quat(rot_from_6d(v[..., 3:9]))


def relative(pos_a, quat_a, pos_b, quat_b) -> tuple[np.ndarray, np.ndarray]:
    """Pose of b in a's frame (batch N): (pos (N, 3), rot (N, 3, 3))."""
    ra, rb = quat_to_matrix(quat_a), quat_to_matrix(quat_b)
    rel_pos = np.einsum("nji,nj->ni", ra, np.asarray(pos_b) - np.asarray(pos_a))
    return rel_pos, np.einsum("nji,njk->nik", ra, rb)


def xyz_yaw(pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(N, 8): position, cos and sin of the yaw of the x axis, the z axis."""
    yaw = np.arctan2(rot[:, 1, 0], rot[:, 0, 0])
    return np.concatenate([pos, np.cos(yaw)[:, None], np.sin(yaw)[:, None], rot[:, :, 2]], -1)


# ---------------------------------------------------------------------------------------------
# shape features

@functools.lru_cache(maxsize=256)
def shape_features(shape: Shape, spec: FeatureSpec = FeatureSpec()) -> np.ndarray:
    """(SHAPE_DIM,) transferable features of one object model (object frame); read-only,
    computed once per model."""
    lo, hi = np.asarray(shape.bounds, np.float64)
    pts = np.asarray(bodies.shape_cloud(shape, spec.cloud_points).points, np.float64)
    mean = pts.mean(0)
    std = pts.std(0)
    skew = np.mean((pts - mean) ** 3, 0) / np.maximum(std, 1e-4) ** 3
    out = np.concatenate([hi - lo, (hi + lo) / 2, mean, std, np.clip(skew, -10, 10),
                          [shape.mass]]).astype(np.float32)
    out.flags.writeable = False
    return out


def body_features(scene: Scene, name: str, spec: FeatureSpec = FeatureSpec()) -> np.ndarray:
    """:func:`shape_features` of any body (an object, a fixture, the table, the gripper)."""
    return shape_features(bodies.body_shape(scene, bodies.check_body(scene, name)), spec)


def _pose(scene: Scene, name: str, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = bodies.body_poses(scene, name, qpos)
    return np.asarray(p.pos, np.float64), np.asarray(p.quat, np.float64)


def _tcp_in(scene: Scene, name: str, qpos: np.ndarray) -> np.ndarray:
    """rel (B, 9) of the TCP in body ``name``'s frame (the identity for the gripper)."""
    if name == GRIPPER:
        return np.tile(pose_to_vector(np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]])),
                       (len(qpos), 1))
    pos, rot = relative(*_pose(scene, name, qpos), *_pose(scene, GRIPPER, qpos))
    return np.concatenate([pos, rot_to_6d(rot)], -1)


def resting_on(scene: Scene, support: str, held: str, qpos: np.ndarray) -> np.ndarray:
    """(B, REL_DIM + 1): rel of the movable body (not ``held``) whose origin lies within
    ``support``'s footprint (its bounds in its own frame, :data:`RESTING_MARGIN` wider, up to
    :data:`RESTING_HEIGHT` above its top) nearest its centre, and 1; zeros where none does."""
    lo, hi = np.asarray(bodies.body_shape(scene, support).bounds, np.float64)
    centre = (lo + hi) / 2
    s_pos, s_quat = _pose(scene, support, qpos)
    out = np.zeros((len(qpos), REL_DIM + 1), np.float64)
    best = np.full(len(qpos), np.inf)
    for name in scene.object_names:
        if name in (held, support):
            continue
        pos, rot = relative(s_pos, s_quat, *_pose(scene, name, qpos))
        inside = (np.all(np.abs(pos[:, :2] - centre[:2]) <= (hi - lo)[:2] / 2 + RESTING_MARGIN,
                         -1)
                  & (pos[:, 2] >= lo[2] - RESTING_MARGIN) & (pos[:, 2] <= hi[2] + RESTING_HEIGHT))
        dist = np.linalg.norm(pos[:, :2] - centre[:2], axis=-1)
        take = inside & (dist < best)
        best = np.where(take, dist, best)
        out[take] = np.concatenate([pos, rot_to_6d(rot), np.ones((len(pos), 1))], -1)[take]
    return out


def context(kind, scene: Scene, names: Mapping[str, str], qpos: np.ndarray,
            spec: FeatureSpec = FeatureSpec()) -> np.ndarray:
    """Context rows (B, C) for slot ``kind`` with role -> body ``names`` (the roles of
    :data:`ROLES`) in states ``qpos`` (B, nq)."""
    k = slot_name(kind)
    qpos = np.asarray(qpos, np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != scene.nq or len(qpos) == 0:
        raise ParameterError(f"qpos must have shape (B>=1, {scene.nq}), got {qpos.shape}")
    missing = [r for r in ROLES[k] if r not in names]
    if missing:
        raise UnknownNameError(f"role for the {k} context", missing[0], names)
    b = len(qpos)
    base = np.broadcast_to(np.asarray(scene.spec.robot_base, np.float64), (b, 3))
    tile = lambda f: np.tile(f[None], (b, 1))  # noqa: E731
    shapes = [tile(body_features(scene, names[r], spec)) for r in ROLES[k]]

    def in_base(name):
        pos, quat = _pose(scene, name, qpos)
        return xyz_yaw(pos - base, quat_to_matrix(quat))

    def rel(a, b_):
        pos, rot = relative(*_pose(scene, a, qpos), *_pose(scene, b_, qpos))
        return pos, rot

    if k == "grasp":
        parts = shapes + [in_base(names["object"])]
    elif k == "placement":
        parts = shapes + [in_base(names["support"])]
        if spec.version < 3:
            pos, rot = rel(names["support"], names["object"])
            parts.append(np.concatenate([pos, rot_to_6d(rot)], -1))
        parts.append(_tcp_in(scene, names["object"], qpos))
        if spec.version >= 4:
            parts.append(resting_on(scene, names["support"], names["object"], qpos))
    else:
        tool, target, support = names["tool"], names["target"], names["support"]
        s_pos, s_rot = rel(support, target)
        t_pos, t_rot = rel(tool, target)
        parts = shapes + [in_base(target), xyz_yaw(s_pos, s_rot),
                          np.concatenate([t_pos, rot_to_6d(t_rot)], -1), _tcp_in(scene, tool, qpos)]
    out = np.concatenate(parts, -1).astype(np.float32)
    assert out.shape == (b, context_dim(k, spec.version)), (out.shape, k, spec.version)
    return out


# ---------------------------------------------------------------------------------------------
# parameter vectors

def encode_pose_values(values: np.ndarray) -> np.ndarray:
    """Planner-recorded poses (N, >=7): [pos (3), quat wxyz (4), ...] -> (N, 9)."""
    v = np.asarray(values, np.float64)
    if v.ndim != 2 or v.shape[1] < 7:
        raise ParameterError(f"pose values must have shape (N, >=7), got {v.shape}")
    q = v[:, 3:7] / np.maximum(np.linalg.norm(v[:, 3:7], axis=-1, keepdims=True), 1e-12)
    return pose_to_vector(v[:, :3], q)


def encode_contact(pos: np.ndarray, quat: np.ndarray, push_target: np.ndarray,
                   distance: np.ndarray | None = None) -> np.ndarray:
    """Tool pose in the target frame (N,), push direction (N, 3) target frame and push length
    (N,) m -> (N, 13); without ``distance``, version 1's (N, 12)."""
    d = np.asarray(push_target, np.float64)
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    parts = [pose_to_vector(pos, quat), d]
    if distance is not None:
        parts.append(np.asarray(distance, np.float64).reshape(-1, 1))
    return np.concatenate(parts, -1).astype(np.float32)


def decode_contact(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(..., 13) (or version 1's (..., 12)) -> (pos (..., 3), quat (..., 4), unit push
    direction (..., 3), push length (...) m, NaN for version 1), target frame."""
    v = np.asarray(v, np.float64)
    if v.shape[-1] not in (12, 13):
        raise ParameterError(f"contact vectors must have 12 or 13 numbers, got {v.shape}")
    pos, quat = vector_to_pose(v[..., :9])
    d = v[..., 9:12]
    d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
    length = v[..., 12] if v.shape[-1] == 13 else np.full(v.shape[:-1], np.nan)
    return pos, quat, d, length


def encode_values(kind, values: np.ndarray, target_quat: np.ndarray | None = None,
                  version: int = SPEC_VERSION) -> np.ndarray:
    """Planner-recorded slot values (N, ...) -> parameter vectors (N, P) of spec ``version``.

    grasp / placement: [pos (3), quat (4)]; contact: [pos (3), quat (4), push direction world
    (3), distance (1)], which needs the target's world orientation ``target_quat`` (N, 4) in
    each value's state to express the push direction in the target frame.
    """
    k = slot_name(kind)
    v = np.asarray(values, np.float64)
    if k != "contact":
        return encode_pose_values(v)
    with_length = version >= 2
    need = 11 if with_length else 10
    if v.ndim != 2 or v.shape[1] < need:
        raise ParameterError(f"contact values must have shape (N, >={need}), got {v.shape}")
    if target_quat is None or np.shape(target_quat) != (len(v), 4):
        raise ParameterError("contact values need the target's orientation (N, 4) per value")
    push = np.einsum("nji,nj->ni", quat_to_matrix(target_quat), v[:, 7:10])
    q = v[:, 3:7] / np.maximum(np.linalg.norm(v[:, 3:7], axis=-1, keepdims=True), 1e-12)
    return encode_contact(v[:, :3], q, push, v[:, 10] if with_length else None)
