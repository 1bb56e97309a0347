"""Static scene description -> MJCF -> ``mujoco.MjModel`` / ``mjx.Model``, names resolved once.

A :class:`SceneSpec` lists a table, fixtures (static bodies: blocks, slopes, tunnels, fulcrums),
movable objects (free bodies) and the robot's base. :func:`build_scene` turns it into a
:class:`Scene` holding the MJCF text, the compiled native model, the MJX model (built on first
use) and integer ids for every name, so jitted code only ever sees arrays and ints.

Collision filtering: every geom carries contype/conaffinity bits (see ``robot.panda``): the world
(table, fixtures) collides with objects and the gripper; objects with the world, each other and the
gripper; the arm links with nothing (unless ``arm_collides``). World-world and arm-anything pairs,
which can never matter in a rollout, are thereby never tested.

MJX simulates a variant of the scene built from the same MJCF, its *collision model*
(:func:`mjx_collision`): the default collisions off, explicit contact pairs only where contact can
happen, the table top a plane for the objects, contacts capped; the native model is untouched.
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
        """The MJX model of the scene's MJX collision model (:meth:`collision_model`; built on
        first use: ``mjx.put_model`` costs a second or two)."""
        from mujoco import mjx

        try:
            return mjx.put_model(self.collision_model().model)
        except NotImplementedError as exc:
            raise ModelError(f"MJX cannot simulate this scene: {exc}") from exc

    def collision_model(self, options: MjxCollisionOptions | None = None) -> MjxCollision:
        """The scene's MJX collision model (:func:`mjx_collision`), built once per options."""
        options = options or MjxCollisionOptions()
        built = self.__dict__.setdefault("_collision_models", {})
        if options not in built:
            built[options] = mjx_collision(self, options)
        return built[options]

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


# ----------------------------------------------------------------------------------------------
# The MJX collision model


TABLE_TOP = "table_top"
"""The name of the MJX collision model's table-top plane."""


@dataclasses.dataclass(frozen=True)
class MjxCollisionOptions:
    """How :func:`mjx_collision` builds a scene's MJX collision model.

    ``table_plane``: movable objects collide with a plane at the table's top face instead of the
    table box (MJX collides a plane with a convex piece far more cheaply than two boxes); the
    gripper keeps the box, since a finger may reach below the top past the table's edge.
    ``contact_cap``: cap the contacts MJX keeps per contact-dimension group at the number that
    can be touching at once (:func:`contact_cap`); ``False`` keeps every contact.
    """

    table_plane: bool = True
    contact_cap: bool = True


@dataclasses.dataclass(frozen=True, eq=False)
class MjxCollision:
    """A scene's MJX collision model: the native model with its default contype/conaffinity
    collisions turned off and explicit ``<contact><pair>`` elements where contact can happen.

    MJX runs a collision function for every candidate geom pair of every step, touching or
    not, and solves for every contact those emit; the native scene's bit filtering leaves it
    every pair of two collidable bodies (the gripper against the table, every piece against
    every other). The pairs here are only those of the rollouts' physics and checks: the
    gripper (hand and finger pads) against every movable piece, the finger pads and the hand
    against the fixtures, the finger pads against the table (the hand cannot reach the table
    top without the pads going through it first), movable pieces against the table, the
    fixtures and each other. Each pair carries the contact parameters MuJoCo would mix for the
    two geoms (:func:`pair_params`), so a contact is the native one.

    ``geom_native`` (ngeom,) maps each geom of this model to the native scene's geom (the
    table-top plane to the table), so contacts found by MJX translate to the native ids the
    abstraction reads; ``geom_owner`` (ngeom,) is ``Scene.geom_owner`` through that map.
    ``plane_geom``: the table-top plane's geom id, or -1.
    """

    model: mujoco.MjModel
    xml: str
    pairs: tuple[tuple[str, str], ...]
    geom_native: np.ndarray
    geom_owner: np.ndarray
    plane_geom: int
    options: MjxCollisionOptions


def pair_params(m: mujoco.MjModel, g1: int, g2: int) -> dict:
    """The contact parameters MuJoCo mixes for geoms ``g1``, ``g2`` of ``m`` when they collide
    by their contype/conaffinity bits (``mj_contactParam``), as ``MjSpec.add_pair`` keywords:
    the higher priority's values, else the larger condim and friction, solref and solimp mixed
    by the geoms' solmix weights (solref's direct form: the smaller), the larger margin and
    gap."""
    eps = mujoco.mjMINVAL
    p1, p2 = int(m.geom_priority[g1]), int(m.geom_priority[g2])
    if p1 != p2:
        g = g1 if p1 > p2 else g2
        condim, fr = int(m.geom_condim[g]), m.geom_friction[g]
        solref, solimp = m.geom_solref[g], m.geom_solimp[g]
    else:
        condim = max(int(m.geom_condim[g1]), int(m.geom_condim[g2]))
        fr = np.maximum(m.geom_friction[g1], m.geom_friction[g2])
        s1, s2 = float(m.geom_solmix[g1]), float(m.geom_solmix[g2])
        if s1 < eps and s2 < eps:
            mix = 0.5
        elif s1 < eps:
            mix = 0.0
        elif s2 < eps:
            mix = 1.0
        else:
            mix = s1 / (s1 + s2)
        r1, r2 = m.geom_solref[g1], m.geom_solref[g2]
        solref = (mix * r1 + (1 - mix) * r2 if r1[0] > 0 and r2[0] > 0
                  else np.minimum(r1, r2))
        solimp = mix * m.geom_solimp[g1] + (1 - mix) * m.geom_solimp[g2]
    return {"condim": condim, "friction": [fr[0], fr[0], fr[1], fr[2], fr[2]],
            "solref": [float(x) for x in solref], "solimp": [float(x) for x in solimp],
            "margin": float(max(m.geom_margin[g1], m.geom_margin[g2])),
            "gap": float(max(m.geom_gap[g1], m.geom_gap[g2]))}


def contact_cap(n_movable: int, n_pads: int) -> int:
    """Contacts MJX keeps per contact-dimension group: four (a face) for every movable piece,
    which rests on one support, and four for every finger pad, which presses on one face.
    MJX keeps the deepest, so what a cap drops are the pairs farthest apart."""
    return 4 * (n_movable + n_pads)


def mjx_collision(scene: Scene, options: MjxCollisionOptions = MjxCollisionOptions()
                  ) -> MjxCollision:
    """Builds the MJX collision model of ``scene`` (see :class:`MjxCollision`) from its MJCF:
    the same bodies, inertias, joints, actuators and solver options; only what collides with
    what, and how many contacts MJX keeps, differ."""
    m = scene.model
    spec = mujoco.MjSpec.from_string(scene.xml)
    gid = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g): g for g in range(m.ngeom)}
    n_static = 1 + len(scene.fixture_names)
    grip = len(scene.body_names) - 1
    pads = ("left_finger_col", "right_finger_col")
    owner = scene.geom_owner
    coll = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    movable = [g for g in coll if n_static <= owner[g] < grip]
    fixture = [g for g in coll if 1 <= owner[g] < n_static]
    table = gid["table"]
    pad_ids = [gid[n] for n in pads]
    hand = [g for g in coll if owner[g] == grip and g not in pad_ids]
    links = [g for g in coll if owner[g] < 0] if scene.spec.arm_collides else []
    use_plane = options.table_plane
    pairs: list[tuple[int, int, int]] = []  # (geom1, geom2, native geom standing for geom2)
    for g in movable:
        pairs += [(p, g, g) for p in pad_ids + hand]
        pairs.append((g, -1, table) if use_plane else (g, table, table))
        pairs += [(g, f, f) for f in fixture]
        pairs += [(g, h, h) for h in movable if h > g and owner[h] != owner[g]]
    pairs += [(p, table, table) for p in pad_ids]
    pairs += [(p, f, f) for p in pad_ids + hand for f in fixture]
    pairs += [(k, w, w) for k in links for w in [table, *fixture, *movable]]
    for geom in spec.geoms:
        geom.contype = 0
        geom.conaffinity = 0
    if use_plane:
        t = scene.spec.table
        spec.worldbody.add_geom(
            name=TABLE_TOP, type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[(t.x[1] - t.x[0]) / 2, (t.y[1] - t.y[0]) / 2, 0.01],
            pos=[(t.x[1] + t.x[0]) / 2, (t.y[1] + t.y[0]) / 2, 0.0], contype=0,
            conaffinity=0, group=3, rgba=[0, 0, 0, 0],
            friction=list(m.geom_friction[table]))
    names = []
    for g1, g2, stand_in in pairs:
        n1 = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g1)
        n2 = TABLE_TOP if g2 < 0 else mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g2)
        spec.add_pair(geomname1=n1, geomname2=n2, **pair_params(m, g1, stand_in))
        names.append((n1, n2))
    if options.contact_cap:
        cap = contact_cap(len(movable), len(pad_ids))
        for n in spec.numerics:
            if n.name == "max_contact_points":
                n.data = [float(cap)]
    model = spec.compile()
    native = np.array([gid.get(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g), table)
                       for g in range(model.ngeom)], np.int32)
    plane = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, TABLE_TOP) if use_plane else -1
    return MjxCollision(model=model, xml=spec.to_xml(), pairs=tuple(names),
                        geom_native=native, geom_owner=owner[native].astype(np.int32),
                        plane_geom=int(plane), options=options)
