"""What every mechanism environment shares: object slots, randomisation, settling, the Problem.

An environment is a class with a ``default_config()`` and a ``layout()`` that places the fixtures
and the movable objects of one object variant at their canonical poses. :meth:`MechanismEnv.make`
randomises each movable object (uniform translation within ``jitter_xy`` and yaw within
``jitter_yaw``, from the seed), builds the scene, and lets it settle with the arm holding its home
pose, so the initial state is at rest. The variant may also be the user's own object (a
:class:`Shape`, a mesh or a description file; docs/objects.md), which takes the variant's slot.
"""

from __future__ import annotations

import abc
import dataclasses
import os
import re
from typing import ClassVar

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from envs.objects import LIBRARY, PROCEDURAL, body_name, make_object, resolve_object
from mjx_tamp.errors import ConfigError, check_choice
from mjx_tamp.geometry import Shape
from mjx_tamp.robot import panda
from mjx_tamp.sim import Placed, Scene, SceneSpec, SimOptions, State, Table, build_scene
from mjx_tamp.symbolic import Atom


@dataclasses.dataclass(frozen=True)
class Slot:
    """A movable object at its canonical pose.

    ``xy`` and ``yaw`` are the canonical position and heading; the object rests with its lowest
    point ``clearance`` above ``support_z`` (or at ``z`` when given); ``tilt`` (roll, pitch) is
    applied before the yaw. ``jitter_xy`` ((dx, dy) bounds, m) and ``jitter_yaw`` (rad) default to
    the config's; objects constrained by fixtures (inside a tunnel) narrow them. ``edge_inset``
    ((min, max), m) instead sets y after the yaw jitter: the centre of mass lies a uniform draw
    of that far inside the table's +y edge, so the object overhangs the edge as far as its yaw
    lets it (a flat object as a push over the edge leaves it).
    """

    name: str
    model: str
    xy: tuple[float, float]
    yaw: float = 0.0
    support_z: float = 0.0
    z: float | None = None
    tilt: tuple[float, float] = (0.0, 0.0)
    jitter_xy: tuple[float, float] | None = None
    jitter_yaw: float | None = None
    clearance: float = 0.0005
    edge_inset: tuple[float, float] | None = None
    com_at_xy: bool = False
    """The object's centre of mass, not its frame's origin, goes at ``xy`` (plus the jitter):
    for an object balanced on a small stand, whatever frame its model was written in."""


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    table: Table = Table()
    options: SimOptions = SimOptions()
    jitter_xy: float = 0.05
    jitter_yaw: float = float(np.deg2rad(15.0))
    settle_s: float = 1.5

    def __post_init__(self):
        if not 0 <= self.jitter_xy <= 0.2:
            raise ConfigError(f"jitter_xy must be in [0, 0.2] m, got {self.jitter_xy}")
        if not 0 <= self.jitter_yaw <= np.pi:
            raise ConfigError(f"jitter_yaw must be in [0, pi], got {self.jitter_yaw}")
        if not 0 <= self.settle_s <= 10:
            raise ConfigError(f"settle_s must be in [0, 10] s, got {self.settle_s}")


@dataclasses.dataclass(frozen=True)
class Layout:
    """One variant's fixtures, movable objects, goal and object roles (role -> body name)."""

    slots: tuple[Slot, ...]
    fixtures: tuple[Placed, ...]
    goal: frozenset[Atom]
    roles: dict[str, str]


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """A planning problem: a compiled scene, its settled initial state and a goal.

    ``nominal`` maps each movable object to its randomised pose before settling (pos, quat).
    """

    env: str
    variant: str
    seed: int
    scene: Scene
    state: State
    goal: frozenset[Atom]
    roles: dict[str, str]
    nominal: dict[str, tuple[np.ndarray, np.ndarray]]
    canonical: dict[str, tuple[np.ndarray, float]]
    config: EnvConfig


def _quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    x, y, z, w = Rotation.from_euler("xyz", [roll, pitch, 0.0]).as_quat()
    r = Rotation.from_euler("z", yaw) * Rotation.from_quat([x, y, z, w])
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def _rotation(quat: np.ndarray) -> Rotation:
    w, x, y, z = quat
    return Rotation.from_quat([x, y, z, w])


def _rest_z(shape: Shape, quat: np.ndarray, support_z: float, clearance: float) -> float:
    verts = _rotation(quat).apply(shape.mesh.vertices)
    return support_z - verts[:, 2].min() + clearance


def check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def settle(scene: Scene, qpos: np.ndarray, seconds: float) -> State:
    """Simulates ``seconds`` with the arm holding home and the gripper open; returns rest state."""
    data = mujoco.MjData(scene.model)
    data.qpos[:] = qpos
    data.ctrl[: panda.N_ARM] = panda.HOME
    data.ctrl[panda.N_ARM:] = panda.FINGER_TRAVEL
    for _ in range(int(round(seconds / scene.model.opt.timestep))):
        mujoco.mj_step(scene.model, data)
    return State(data.qpos.copy(), np.zeros(scene.model.nv))


def _robot_bodies() -> frozenset[str]:
    arm, _ = panda.panda_xml((0.0, 0.0, 0.0), panda.Gains(), False)
    return frozenset(re.findall(r'<body name="([^"]+)"', arm))


RESERVED_NAMES = frozenset({"table", "gripper", "world", "floor"}) | _robot_bodies()
"""Body names a user's object never takes: the scene's own and the robot's."""


class MechanismEnv(abc.ABC):
    """Base of the six mechanism environments."""

    name: ClassVar[str]
    variants: ClassVar[tuple[str, ...]]
    training_variants: ClassVar[tuple[str, ...]] = ()
    """Procedural objects for self-play only (a new shape for every seed), never evaluated on."""
    variant_role: ClassVar[str]
    description: ClassVar[str]

    @classmethod
    def default_config(cls) -> EnvConfig:
        return EnvConfig()

    @abc.abstractmethod
    def layout(self, variant: str, config: EnvConfig) -> Layout:
        """Fixtures, canonical object slots, goal and roles for one object variant."""

    def make(self, obj: str | os.PathLike | Shape | None = None, seed: int = 0,
             config: EnvConfig | None = None) -> Problem:
        """An instance with object ``obj`` in the :attr:`variant_role`: a variant's name
        (default: the first listed), or the user's object, a :class:`Shape` or a mesh or
        description file (:func:`envs.objects.resolve_object`). The user's object takes the
        variant's slot under a body name made from its name (:func:`envs.objects.body_name`,
        with a suffix ``_2``, ``_3``, ... where that is taken: by another body of the scene, by
        the robot, or by a model of the library), which is the problem's ``variant``."""
        name, custom = resolve_object(obj if obj is not None else self.variants[0])
        if custom is None:
            variant = check_choice(f"object for environment {self.name!r}", name,
                                   self.variants + self.training_variants)
        seed = check_seed(seed)
        config = config or self.default_config()
        if custom is None:
            self._instance = (None, None, seed)
            lay = self.layout(variant, config)
        else:
            variant, lay = self._custom_layout(custom, seed, config)
        rng = np.random.default_rng(seed)
        placed, nominal, canonical = [], {}, {}
        for s in lay.slots:
            shape = self.object_shape(s.model)
            jx, jy = s.jitter_xy if s.jitter_xy is not None else (config.jitter_xy,) * 2
            jyaw = s.jitter_yaw if s.jitter_yaw is not None else config.jitter_yaw
            dx, dy = rng.uniform(-jx, jx), rng.uniform(-jy, jy)
            dyaw = rng.uniform(-jyaw, jyaw)
            quat = _quat(s.tilt[0], s.tilt[1], s.yaw + dyaw)
            z = s.z if s.z is not None else _rest_z(shape, quat, s.support_z, s.clearance)
            pos = np.array([s.xy[0] + dx, s.xy[1] + dy, z])
            if s.com_at_xy:
                pos[:2] -= _rotation(quat).apply(shape.mass_properties[1])[:2]
            if s.edge_inset is not None:
                com = _rotation(quat).apply(shape.mass_properties[1])
                pos[1] = config.table.y[1] - rng.uniform(*s.edge_inset) - com[1]
            placed.append(Placed(s.name, shape, tuple(pos), tuple(quat)))
            nominal[s.name] = (pos, quat)
            canonical[s.name] = (np.array(s.xy), s.yaw)
        spec = SceneSpec(objects=tuple(placed), fixtures=lay.fixtures, table=config.table,
                         options=config.options)
        scene = build_scene(spec)
        state = settle(scene, scene.initial_qpos(), config.settle_s)
        return Problem(self.name, variant, seed, scene, state, lay.goal, lay.roles, nominal,
                       canonical, config)

    def object_shape(self, model: str) -> Shape:
        """The shape of object model ``model`` in the instance being made: the user's object
        for its body name, else the library's model (a procedural one drawn from the
        instance's seed; outside :meth:`make`, from seed 0). For a layout that decides by an
        object's geometry (the lever: where a flat weight starts)."""
        custom_name, custom, seed = getattr(self, "_instance", (None, None, 0))
        if custom is not None and model == custom_name:
            return custom
        return make_object(model, seed)

    def _custom_layout(self, shape: Shape, seed: int, config: EnvConfig) -> tuple[str, Layout]:
        """The body name of the user's object ``shape`` and the layout with it as the
        variant: :func:`body_name` of its name, suffixed until no other body of the layout,
        the robot or the library has it."""
        base = body_name(shape.name)
        taken = RESERVED_NAMES | set(LIBRARY) | set(PROCEDURAL)
        for k in range(1, 1000):
            name = base if k == 1 else f"{base}_{k}"
            if name in taken:
                continue
            self._instance = (name, shape, seed)
            lay = self.layout(name, config)
            others = ({s.name for s in lay.slots if s.model != name}
                      | {f.name for f in lay.fixtures})
            if name not in others:
                if not any(s.model == name for s in lay.slots):
                    raise ConfigError(f"environment {self.name!r} places no object of its "
                                      f"variant, so it takes no object of the user's")
                return name, lay
        raise ConfigError(f"no free body name for object {shape.name!r}")
