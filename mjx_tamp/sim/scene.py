"""Static scene description -> MJCF -> ``mujoco.MjModel`` / ``mjx.Model``, names resolved once.

A :class:`SceneSpec` lists a table, fixtures (static bodies: blocks, slopes, tunnels, fulcrums),
movable objects (free bodies) and the robot's base. :func:`build_scene` turns it into a
:class:`Scene` holding the MJCF text, the compiled native model, the MJX model (built on first
use) and integer ids for every name, so jitted code only ever sees arrays and ints.

Collision filtering: every geom carries contype/conaffinity bits (see ``robot.panda``): the world
(table, fixtures) collides with objects and the gripper; objects with the world, each other and the
gripper; the arm links with nothing (unless ``arm_collides``). World-world and arm-anything pairs,
which can never matter in a rollout, are thereby never tested, which is what MJX pays most for.
"""

from __future__ import annotations

import dataclasses
from functools import cached_property

import mujoco
import numpy as np

from mjx_tamp.errors import ConfigError, ModelError, UnknownNameError
from mjx_tamp.geometry.shapes import GeomKind, Shape
from mjx_tamp.robot import panda

GRIPPER = "gripper"
"""The name the hand and fingers go by in atoms (the gripper is a tool of its own)."""
FLOOR_Z = -0.75
"""Height (m) of the floor under the table: drawn only, nothing collides with it, so an object
knocked off the table falls on below it."""


@dataclasses.dataclass(frozen=True)
class SimOptions:
    """Solver settings, chosen for MJX's cost (see docs/simulation.md).

    MJX always runs the full iteration count, so a few Newton iterations with a short line
    search are far cheaper than the defaults (100, 50); 10 / 10 keep contact onsets clean,
    where fewer do not (a pushed stick spins up on first contact, and a cube stacked against the
    slope's blocker is launched).
    """

    timestep: float = 0.005
    iterations: int = 10
    ls_iterations: int = 10
    integrator: str = "implicitfast"
    cone: str = "pyramidal"
    # MJX keeps at most this many contacts per contact-dimension group of the whole scene (not
    # per geom pair); any cap drops resting contacts in these scenes (objects sink into their
    # supports), so none (-1).
    max_contact_points: int = -1
    impratio: float = 1.0

    def __post_init__(self):
        if not 0 < self.timestep <= 0.01:
            raise ConfigError(f"timestep must be in (0, 0.01] s, got {self.timestep}")
        if self.iterations < 1 or self.ls_iterations < 1:
            raise ConfigError("iterations and ls_iterations must be >= 1")
        if self.integrator not in ("euler", "implicitfast"):
            raise ConfigError(f"integrator must be 'euler' or 'implicitfast' (MJX supports "
                              f"these), got {self.integrator!r}")


@dataclasses.dataclass(frozen=True)
class Placed:
    """A shape at a pose in the world: ``pos`` (3,), ``quat`` (4,) wxyz."""

    name: str
    shape: Shape
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class Table:
    """A box table whose top face is at z = 0, spanning ``x`` and ``y`` (min, max) in metres."""

    x: tuple[float, float] = (-0.25, 1.15)
    y: tuple[float, float] = (-0.5, 0.5)
    thickness: float = 0.05
    friction: float = 0.6


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    objects: tuple[Placed, ...]
    fixtures: tuple[Placed, ...] = ()
    table: Table = Table()
    robot_base: tuple[float, float, float] = (0.0, 0.0, 0.0)
    options: SimOptions = SimOptions()
    arm_collides: bool = False
    gains: panda.Gains = panda.Gains()

    def __post_init__(self):
        names = [p.name for p in self.objects + self.fixtures]
        reserved = {"table", GRIPPER, "world"}
        bad = [n for n in names if n in reserved or not n.isidentifier()]
        if bad:
            raise ConfigError(f"invalid body names {bad}: names must be identifiers other "
                              f"than {sorted(reserved)}")
        if len(set(names)) != len(names):
            raise ConfigError(f"body names must be unique, got {names}")
        least = 2 * self.options.timestep  # MuJoCo silently raises a smaller one to this
        for p in self.objects + self.fixtures:
            tc = p.shape.contact_timeconst
            if tc is not None and tc < least:
                raise ConfigError(f"{p.name}: contact_timeconst {tc} s is below twice the "
                                  f"timestep ({least} s), the stiffest MuJoCo simulates")


def _fmt(v) -> str:
    return " ".join(f"{x:.12g}" for x in np.asarray(v, dtype=float).ravel())


SOLMIX_OWN = 1e3
"""The solmix of a geom with its own contact time constant: its solref outweighs the other
geom's (MuJoCo's default solmix of 1) in every contact it makes."""


def _geoms_xml(p: Placed, contype: int, conaffinity: int, mesh_prefix: str) -> tuple[str, str]:
    """Geom elements for one body and the mesh assets they need."""
    assets, geoms = [], []
    rgba = _fmt(p.shape.rgba)
    tc = p.shape.contact_timeconst
    stiff = "" if tc is None else f' solref="{tc:.12g} 1" solmix="{SOLMIX_OWN:g}"'
    for k, part in enumerate(p.shape.parts):
        common = (f'name="{p.name}_g{k}" pos="{_fmt(part.pos)}" quat="{_fmt(part.quat)}" '
                  f'contype="{contype}" conaffinity="{conaffinity}" rgba="{rgba}" '
                  f'friction="{p.shape.friction} 0.01 0.0001" mass="0"{stiff}')
        if part.kind is GeomKind.MESH:
            mesh = f"{mesh_prefix}{p.name}_m{k}"
            assets.append(f'<mesh name="{mesh}" vertex="{_fmt(part.vertices)}"/>')
            geoms.append(f'<geom type="mesh" mesh="{mesh}" {common}/>')
        else:
            geoms.append(f'<geom type="{part.kind.value}" size="{_fmt(part.size)}" {common}/>')
    return "\n".join(geoms), "\n".join(assets)


def scene_xml(spec: SceneSpec) -> str:
    """The MJCF text of a scene."""
    o = spec.options
    world_aff = panda.OBJECT_BIT | panda.GRIPPER_BIT
    obj_aff = panda.WORLD_BIT | panda.OBJECT_BIT | panda.GRIPPER_BIT
    t = spec.table
    half = [(t.x[1] - t.x[0]) / 2, (t.y[1] - t.y[0]) / 2, t.thickness / 2]
    centre = [(t.x[1] + t.x[0]) / 2, (t.y[1] + t.y[0]) / 2, -t.thickness / 2]
    assets: list[str] = []
    bodies: list[str] = [
        f'<geom name="table" type="box" size="{_fmt(half)}" pos="{_fmt(centre)}" '
        f'contype="{panda.WORLD_BIT}" conaffinity="{world_aff}" '
        f'friction="{t.friction} 0.01 0.0001" rgba="0.55 0.42 0.3 1"/>',
    ]
    for f in spec.fixtures:
        geoms, a = _geoms_xml(f, panda.WORLD_BIT, world_aff, "fix_")
        assets.append(a)
        bodies.append(f'<body name="{f.name}" pos="{_fmt(f.pos)}" quat="{_fmt(f.quat)}">'
                      f"{geoms}</body>")
    for obj in spec.objects:
        geoms, a = _geoms_xml(obj, panda.OBJECT_BIT, obj_aff, "obj_")
        assets.append(a)
        mass, com, inertia = obj.shape.mass_properties
        evals = np.linalg.eigvalsh(inertia)
        if evals.min() <= 0:
            raise ModelError(f"object {obj.name!r} has a degenerate inertia {evals}")
        full = [inertia[0, 0], inertia[1, 1], inertia[2, 2],
                inertia[0, 1], inertia[0, 2], inertia[1, 2]]
        bodies.append(
            f'<body name="{obj.name}" pos="{_fmt(obj.pos)}" quat="{_fmt(obj.quat)}">'
            f'<freejoint name="{obj.name}_joint"/>'
            f'<inertial pos="{_fmt(com)}" mass="{mass:.6g}" fullinertia="{_fmt(full)}"/>'
            f"{geoms}</body>"
        )
    arm, actuators = panda.panda_xml(spec.robot_base, spec.gains, spec.arm_collides)
    return f"""<mujoco model="mjx_tamp_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{o.timestep}" iterations="{o.iterations}" ls_iterations="{o.ls_iterations}"
          integrator="{o.integrator}" cone="{o.cone}" impratio="{o.impratio}"/>
  <custom><numeric name="max_contact_points" data="{o.max_contact_points}"/></custom>
  <visual><global offwidth="960" offheight="720"/><quality shadowsize="2048"/></visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.85 0.88 0.92" rgb2="0.45 0.5 0.6"
             width="256" height="256"/>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.3 0.32 0.35" rgb2="0.25 0.27 0.3"
             width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="8 8"/>
    {"".join(assets)}
  </asset>
  <worldbody>
    <light pos="0.4 -0.6 2.0" dir="0 0.3 -1" directional="true" castshadow="true"/>
    <light pos="1.5 1.0 1.5" dir="-0.6 -0.4 -0.8" directional="true" castshadow="false"
           diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 {FLOOR_Z}" material="floor"
          contype="0" conaffinity="0"/>
    {"".join(bodies)}
    {arm}
  </worldbody>
  <actuator>
    {actuators}
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """A compiled scene with every name resolved to ids.

    ``object_names``: movable bodies in order; ``body_names``: every body the abstraction can
    mention (``table``, fixtures, objects, ``gripper``), indexed by ``body_index``.
    ``geom_owner`` (ngeom,) maps each geom to its index in ``body_names`` or -1 (arm links, floor).
    """

    spec: SceneSpec
    xml: str
    model: mujoco.MjModel
    object_names: tuple[str, ...]
    fixture_names: tuple[str, ...]
    body_names: tuple[str, ...]
    geom_owner: np.ndarray
    object_qpos_adr: np.ndarray  # (n_objects,) start of each free joint's 7 qpos
    object_qvel_adr: np.ndarray  # (n_objects,) start of each free joint's 6 qvel
    object_body_id: np.ndarray  # (n_objects,)
    arm_qpos_adr: np.ndarray  # (7,)
    finger_qpos_adr: np.ndarray  # (2,)
    left_finger_geom: int
    right_finger_geom: int
    tcp_site: int

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    def body_index(self, name: str) -> int:
        if name not in self.body_names:
            raise UnknownNameError("body", name, self.body_names)
        return self.body_names.index(name)

    def object_index(self, name: str) -> int:
        if name not in self.object_names:
            raise UnknownNameError("object", name, self.object_names)
        return self.object_names.index(name)

    def shape(self, name: str) -> Shape:
        for p in self.spec.objects + self.spec.fixtures:
            if p.name == name:
                return p.shape
        raise UnknownNameError("shape", name, [p.name for p in self.spec.objects +
                                               self.spec.fixtures])

    @cached_property
    def hull_points(self) -> dict[str, np.ndarray]:
        """Each movable object's convex-hull vertices (k, 3) in its body frame."""
        return {p.name: np.asarray(p.shape.mesh.convex_hull.vertices) for p in self.spec.objects}

    @cached_property
    def mjx_model(self):
        """The MJX model (built on first use: ``mjx.put_model`` costs a second or two)."""
        from mujoco import mjx

        try:
            return mjx.put_model(self.model)
        except NotImplementedError as exc:
            raise ModelError(f"MJX cannot simulate this scene: {exc}") from exc

    def initial_qpos(self) -> np.ndarray:
        """(nq,): objects at their spec poses, arm at home, gripper open."""
        qpos = self.model.qpos0.copy()
        qpos[self.arm_qpos_adr] = panda.HOME
        qpos[self.finger_qpos_adr] = panda.FINGER_TRAVEL
        return qpos

    def object_pose(self, qpos: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(pos (..., 3), quat (..., 4)) of object ``name`` from qpos (..., nq)."""
        adr = self.object_qpos_adr[self.object_index(name)]
        return qpos[..., adr:adr + 3], qpos[..., adr + 3:adr + 7]


def build_scene(spec: SceneSpec) -> Scene:
    """Compiles ``spec``; raises :class:`ModelError` with MuJoCo's message if it cannot."""
    xml = scene_xml(spec)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ModelError(f"MuJoCo rejected the scene's MJCF: {exc}") from exc
    obj_names = tuple(p.name for p in spec.objects)
    fix_names = tuple(p.name for p in spec.fixtures)
    body_names = ("table",) + fix_names + obj_names + (GRIPPER,)

    def body_id(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

    gripper_bodies = {body_id(n) for n in ("hand", "left_finger", "right_finger")}
    owner_of_body = {body_id(n): i for i, n in enumerate(body_names) if n not in ("table",
                                                                                 GRIPPER)}
    table_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    geom_owner = np.full(model.ngeom, -1, dtype=np.int32)
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if g == table_geom:
            geom_owner[g] = 0
        elif b in gripper_bodies:
            geom_owner[g] = len(body_names) - 1
        elif b in owner_of_body:
            geom_owner[g] = owner_of_body[b]

    def joint_adr(name: str, kind: str = "qpos") -> int:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        return int(model.jnt_qposadr[j] if kind == "qpos" else model.jnt_dofadr[j])

    return Scene(
        spec=spec,
        xml=xml,
        model=model,
        object_names=obj_names,
        fixture_names=fix_names,
        body_names=body_names,
        geom_owner=geom_owner,
        object_qpos_adr=np.array([joint_adr(f"{n}_joint") for n in obj_names], np.int32),
        object_qvel_adr=np.array([joint_adr(f"{n}_joint", "qvel") for n in obj_names], np.int32),
        object_body_id=np.array([body_id(n) for n in obj_names], np.int32),
        arm_qpos_adr=np.array([joint_adr(f"joint{i + 1}") for i in range(panda.N_ARM)], np.int32),
        finger_qpos_adr=np.array([joint_adr("finger_left"), joint_adr("finger_right")], np.int32),
        left_finger_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "left_finger_col"),
        right_finger_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "right_finger_col"),
        tcp_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp"),
    )
