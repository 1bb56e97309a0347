"""The batched rollout evaluator: operator calls -> settled end states, failure reasons and atoms.

One interface, :func:`rollout`, three backend choices (a parameter, never a global):

- ``mjx``: ``jax.jit`` over a fixed-size chunk of samples, sharded over the local devices with
  ``jax.shard_map``; each device batches its share with ``jax.vmap`` (accelerators) or runs it
  sample by sample with ``lax.map`` (the CPU default: on a CPU a vmapped MJX step costs far
  more per sample than an unbatched one), see :class:`Batching`. Inside, a
  ``lax.while_loop`` over blocks of ``BLOCK_STEPS``
  control steps (each block a ``lax.scan`` of ``mjx.step``) runs until every sample of the chunk
  has failed, come to rest or timed out. The MJX model is an *argument* of the compiled function,
  so one compile serves every scene of the same structure (every seed of an environment variant),
  every operator kind (all are :class:`~mjx_tamp.robot.control.Program` s) and every chunk of the
  same size; JAX's persistent compilation cache (:mod:`mjx_tamp.sim.cache`) keeps it across runs.
- ``mujoco``: native ``mujoco.rollout`` with one thread per core, in pieces of steps; the samples
  still moving after a piece go on in the next one. A copy of the scene's model with one contact
  sensor per body (the gripper's subtree against it, minimum distance) reports gripper collisions
  per step; the physics is the scene's.
- ``auto``: the faster of the two at the call's batch size on this machine, by a cached
  measurement (:mod:`mjx_tamp.sim.calibrate`); native on a CPU-only machine that has no MJX
  measurement (one log line says which and why).

Both backends apply the same checks at every step (non-finite state, an object outside the
workspace, an object faster than physical speeds, the gripper penetrating a body it may not
touch) and the same rest test at the end of every block once the motion is over, so they agree on
which samples fail and why (:class:`Reason`), and on the end states within float32 tolerance.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import enum
import functools
import logging
import math
import os
import time

import jax
import mujoco
import numpy as np

from mjx_tamp.errors import ConfigError, ParameterError, check_choice
from mjx_tamp.robot.control import Program, reference_ctrl
from mjx_tamp.sim.cache import enable_compilation_cache, not_written
from mjx_tamp.sim.operators import OperatorCall
from mjx_tamp.sim.scene import MjxCollision, MjxCollisionOptions, Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic.abstraction import abstract, atoms_from_contacts
from mjx_tamp.symbolic.atoms import Atom

_log = logging.getLogger(__name__)

BLOCK_STEPS = 10
"""Rest and timeout are tested at the end of every block of this many control steps. The
scene is settled when the rest test holds at two consecutive block ends: a single test passed
for a cube released at zero speed on a slope, which then slid off (it was still at 1.3 cm/s)."""


class Backend(enum.Enum):
    MJX = "mjx"
    MUJOCO = "mujoco"
    AUTO = "auto"


class Reason(enum.IntEnum):
    """Why a sample failed (OK when it did not). The first failure of a sample is kept."""

    OK = 0
    NONFINITE = 1  # NaN or inf in the state (or a native solver reset)
    LEFT_WORKSPACE = 2  # an object outside the table's extent plus a margin, or fell off
    OVERSPEED = 3  # an object faster than Limits.max_lin_speed / max_ang_speed
    ARM_COLLISION = 4  # the gripper penetrated the static world or a body it may not touch
    UNSETTLED = 5  # objects still moving settle_max_s after the motion ended


@dataclasses.dataclass(frozen=True)
class Limits:
    """Thresholds of the per-step checks and of the rest test (m, m/s, rad/s)."""

    workspace_margin: float = 0.3
    z_min: float = -0.3
    z_max: float = 1.5
    max_lin_speed: float = 5.0
    max_ang_speed: float = 60.0
    rest_lin_speed: float = 0.02
    rest_ang_speed: float = 0.5
    collision_depth: float = 0.002


@dataclasses.dataclass(frozen=True, eq=False)
class RolloutResult:
    """Per-sample outcome of a batch of B rollouts.

    ``state``: settled end states (B, nq)/(B, nv) (for a failed sample, the last state before its
    failing block); ``reason`` (B,) int8 :class:`Reason` codes; ``settled`` (B,) objects at rest;
    ``steps`` (B,) control steps simulated; ``atoms``: the contact-mode atoms of each end state;
    ``sim_steps``: total steps the backend simulated (including padding); ``wall_s``: wall time.
    """

    state: State
    reason: np.ndarray
    settled: np.ndarray
    steps: np.ndarray
    atoms: list[frozenset[Atom]]
    backend: Backend
    sim_steps: int
    wall_s: float
    compile_s: float = 0.0

    @property
    def ok(self) -> np.ndarray:
        return self.reason == Reason.OK

    @property
    def finite(self) -> np.ndarray:
        return self.reason != Reason.NONFINITE

    @property
    def collided(self) -> np.ndarray:
        return self.reason == Reason.ARM_COLLISION

    def reasons(self) -> list[Reason]:
        return [Reason(int(r)) for r in self.reason]


# ----------------------------------------------------------------------------------------------
# Shared per-scene constants and checks (numpy or jax.numpy through ``xp``)


@functools.partial(jax.tree_util.register_dataclass,
                   data_fields=["obj_qpos", "obj_qvel", "lo", "hi", "geom_owner", "obj_body",
                                "table_lo", "table_hi"],
                   meta_fields=["n_static", "grip", "plane"])
@dataclasses.dataclass(frozen=True)
class _Consts:
    """Per-scene arrays the checks need: object qpos/qvel addresses, workspace box, geom owners
    (of the simulated model's geoms), object body ids, the table's footprint (x, y) and the
    MJX collision model's table-top plane geom (-1: none)."""

    obj_qpos: np.ndarray  # (n_obj, 3) position addresses
    obj_qvel: np.ndarray  # (n_obj, 6) velocity addresses
    lo: np.ndarray  # (3,)
    hi: np.ndarray  # (3,)
    geom_owner: np.ndarray  # (ngeom,)
    obj_body: np.ndarray  # (n_obj,)
    table_lo: np.ndarray  # (2,)
    table_hi: np.ndarray  # (2,)
    n_static: int
    grip: int
    plane: int = -1


def _consts(scene: Scene, limits: Limits) -> _Consts:
    t = scene.spec.table
    m = limits.workspace_margin
    return _Consts(
        obj_qpos=scene.object_qpos_adr[:, None] + np.arange(3),
        obj_qvel=scene.object_qvel_adr[:, None] + np.arange(6),
        lo=np.array([t.x[0] - m, t.y[0] - m, limits.z_min]),
        hi=np.array([t.x[1] + m, t.y[1] + m, limits.z_max]),
        geom_owner=scene.geom_owner.astype(np.int32),
        obj_body=scene.object_body_id.astype(np.int32),
        table_lo=np.array([t.x[0], t.y[0]]),
        table_hi=np.array([t.x[1], t.y[1]]),
        n_static=1 + len(scene.fixture_names),
        grip=len(scene.body_names) - 1,
    )


def _state_code(c: _Consts, limits: Limits, qpos, qvel, xp):
    """Failure code (...,) from qpos (..., nq), qvel (..., nv): 0 when fine."""
    finite = xp.all(xp.isfinite(qpos), -1) & xp.all(xp.isfinite(qvel), -1)
    pos = qpos[..., c.obj_qpos]  # (..., n_obj, 3)
    vel = qvel[..., c.obj_qvel]  # (..., n_obj, 6)
    out = xp.any((pos < c.lo) | (pos > c.hi), axis=(-1, -2))
    lin = xp.sqrt(xp.sum(vel[..., :3] ** 2, -1))
    ang = xp.sqrt(xp.sum(vel[..., 3:] ** 2, -1))
    fast = xp.any((lin > limits.max_lin_speed) | (ang > limits.max_ang_speed), -1)
    code = xp.where(fast, int(Reason.OVERSPEED), 0)
    code = xp.where(out, int(Reason.LEFT_WORKSPACE), code)
    return xp.where(finite, code, int(Reason.NONFINITE))


def _at_rest(c: _Consts, limits: Limits, qvel, xp):
    vel = qvel[..., c.obj_qvel]
    lin = xp.sqrt(xp.sum(vel[..., :3] ** 2, -1))
    ang = xp.sqrt(xp.sum(vel[..., 3:] ** 2, -1))
    return xp.all((lin < limits.rest_lin_speed) & (ang < limits.rest_ang_speed), -1)


def _allowed(scene: Scene, call: OperatorCall) -> np.ndarray:
    """(n_body,) bool: bodies the gripper may touch (never the static world or itself)."""
    allowed = np.zeros(len(scene.body_names), bool)
    for n in call.touch:
        allowed[scene.body_index(n)] = True
    allowed[: 1 + len(scene.fixture_names)] = False
    return allowed


def _horizon(program: Program, dt: float, settle_max_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(end step (B,), last allowed step (B,)), the latter a multiple of BLOCK_STEPS."""
    end = np.ceil(np.asarray(program.end) / dt - 1e-6).astype(np.int64)
    last = end + int(round(settle_max_s / dt))
    last = -(-last // BLOCK_STEPS) * BLOCK_STEPS
    return end, np.maximum(last, BLOCK_STEPS)


def _validate(scene: Scene, call: OperatorCall) -> None:
    q, v = np.shape(call.start.qpos), np.shape(call.start.qvel)
    if len(q) != 2 or q[1] != scene.nq or v != (q[0], scene.nv):
        raise ParameterError(f"the call's start states are qpos {q} / qvel {v}; this scene needs "
                             f"(B, {scene.nq}) / (B, {scene.nv})")
    if np.shape(call.program.q)[:1] != (q[0],):
        raise ParameterError(f"the call has {np.shape(call.program.q)[0]} programs for {q[0]} "
                             "start states")


# ----------------------------------------------------------------------------------------------
# Backend choice


def choose_backend(backend: str | Backend = "auto", scene: Scene | None = None,
                   batch: int | None = None) -> tuple[Backend, str]:
    """The backend to use and why.

    ``auto`` with a ``scene`` and ``batch``: by measurement (:mod:`mjx_tamp.sim.calibrate`: the
    faster backend at this batch size on this machine for this scene's structure; a CPU-only
    machine without a cached MJX measurement uses native and compiles nothing). Without them:
    MJX when an accelerator is present, else native."""
    b = Backend(check_choice("rollout backend", getattr(backend, "value", backend),
                             [x.value for x in Backend]))
    if b is not Backend.AUTO:
        return b, "requested"
    if scene is not None and batch is not None:
        from mjx_tamp.sim import calibrate

        name, why = calibrate.choose(scene, batch)
        return Backend(name), why

    accel = [d for d in jax.devices() if d.platform not in ("cpu",)]
    if accel:
        return Backend.MJX, f"accelerator present ({accel[0].platform}: {accel[0].device_kind})"
    return Backend.MUJOCO, (f"CPU only ({os.cpu_count()} cores): native MuJoCo is faster than MJX "
                            "on CPUs (see benchmarks/rollout_throughput.py)")


def rollout(scene: Scene, call: OperatorCall, backend: str | Backend = "auto",
            limits: Limits = Limits(), chunk: int | None = None, progress: bool | None = None,
            batching: str | None = None, settings: SimSettings | None = None
            ) -> RolloutResult:
    """Executes every sample of ``call`` on ``backend`` ('mjx', 'mujoco' or 'auto').

    ``chunk``: samples per compiled MJX call (default 256, rounded up to a multiple of the device
    count) or per native ``mujoco.rollout`` call (default 64); ``progress``: a tqdm bar over chunks
    (None: when there are more than 4 chunks); ``batching``: MJX only, see :class:`Batching`.
    """
    _validate(scene, call)
    b, why = choose_backend(backend, scene, call.batch)
    if getattr(backend, "value", backend) == "auto":
        _log.info("rollout backend: %s (%s)", b.value, why)
    if b is Backend.MJX:
        return mjx_rollout(scene, call, limits, chunk or 256, progress, batching,
                           settings or SimSettings())
    return native_rollout(scene, call, limits, chunk or 64, progress,
                          settings=settings or SimSettings())


def _bar(n: int, progress: bool | None, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=n, desc=desc, unit="chunk", disable=not (progress or
                                                                (progress is None and n > 4)))


# ----------------------------------------------------------------------------------------------
# MJX backend


def _mjx_sample(mx, d0, c: _Consts, limits: Limits, dt: float, qpos, qvel, prog: Program,
                allowed, bounds):
    """One sample: (qpos (nq,), qvel (nv,), reason, settled, steps, contact geom (k, 2), normal
    (k, 3), dist (k,)). ``prog`` unbatched (W, ...); ``bounds`` (2,) int: the step the motion
    ends and the timeout step; ``allowed`` (n_body,) bodies the gripper may touch."""
    import jax.numpy as jnp
    from jax import lax
    from mujoco import mjx

    # ``d0`` is made outside the compiled function: mjx.make_data inside it is many times slower.
    d = d0.replace(qpos=qpos.astype(d0.qpos.dtype), qvel=qvel.astype(d0.qvel.dtype))
    end_step, last_step = bounds[0], bounds[1]

    def collided(d):
        owner = c.geom_owner[d._impl.contact.geom]  # (k, 2)
        g0, g1 = owner[:, 0] == c.grip, owner[:, 1] == c.grip
        other = jnp.where(g0, owner[:, 1], owner[:, 0])
        bad = (g0 ^ g1) & (other >= 0) & ~allowed[jnp.maximum(other, 0)]
        return jnp.any(bad & (d._impl.contact.dist < -limits.collision_depth))

    def off_table(d):
        """An object resting on the table-top plane with its centre of mass past the table's
        edge: natively it tips off the box and falls (LEFT_WORKSPACE); the plane, unbounded,
        would hold it up."""
        if c.plane < 0:
            return jnp.bool_(False)
        g = d._impl.contact.geom
        first = g[:, 0] == c.plane
        other = jnp.where(first, g[:, 1], g[:, 0])
        obj = jnp.clip(c.geom_owner[other] - c.n_static, 0, c.obj_body.shape[0] - 1)
        com = d.xipos[c.obj_body[obj], :2]
        past = jnp.any((com < c.table_lo) | (com > c.table_hi), -1)
        touching = (first | (g[:, 1] == c.plane)) & (d._impl.contact.dist < 0)
        return jnp.any(touching & past)

    def step(carry, _):
        d, i, reason = carry
        ctrl = reference_ctrl(prog, i.astype(jnp.float32) * dt, jnp)
        d = mjx.step(mx, d.replace(ctrl=ctrl.astype(d.ctrl.dtype)))
        code = _state_code(c, limits, d.qpos, d.qvel, jnp)
        code = jnp.where((code == 0) & off_table(d), int(Reason.LEFT_WORKSPACE), code)
        code = jnp.where((code == 0) & collided(d), int(Reason.ARM_COLLISION), code)
        return (d, i + 1, jnp.where(reason == 0, code, reason)), None

    def block(carry):
        d, i, reason, _, _, was_rest = carry
        (d2, i2, r2), _ = lax.scan(step, (d, i, reason), None, length=BLOCK_STEPS)
        failed = r2 != 0
        rest_now = _at_rest(c, limits, d2.qvel, jnp) & (i2 >= end_step) & ~failed
        rest = rest_now & was_rest
        d_new = jax.tree_util.tree_map(lambda a, b: jnp.where(failed, a, b), d, d2)
        i_new = jnp.where(failed, i, i2)
        done = failed | rest | (i2 >= last_step)
        return d_new, i_new, r2, done, rest, rest_now

    code0 = _state_code(c, limits, qpos, qvel, jnp)
    init = (d, jnp.int32(0), code0.astype(jnp.int32), code0 != 0, jnp.bool_(False),
            jnp.bool_(False))
    d, i, reason, _, settled, _ = lax.while_loop(lambda s: ~s[3], block, init)
    reason = jnp.where((reason == 0) & ~settled, int(Reason.UNSETTLED), reason)
    con = d._impl.contact
    return d.qpos, d.qvel, reason, settled, i, con.geom, con.frame[:, 0, :], con.dist


@functools.cache
def _mesh(ndev: int):

    return jax.sharding.Mesh(np.array(jax.local_devices()[:ndev]), ("b",))


class Batching(enum.Enum):
    """How a device runs its share of a chunk: ``vmap`` (one batched program, the accelerator
    path) or ``map`` (``lax.map``: the samples one after another, much faster on a CPU, where
    vmapped MJX steps cost many times more per sample than unbatched ones; docs/results.md)."""

    VMAP = "vmap"
    MAP = "map"


def default_batching() -> Batching:
    return Batching.VMAP if any(d.platform != "cpu" for d in jax.devices()) else Batching.MAP


@functools.cache
def _mjx_fn(ndev: int, limits: Limits, dt: float, batching: Batching):
    """The jitted, batched, sharded chunk function for ``ndev`` devices."""
    from jax.sharding import PartitionSpec as P

    def chunk_fn(mx, d0, c, qpos, qvel, prog, allowed, bounds):
        f = functools.partial(_mjx_sample, mx, d0, c, limits, dt)
        if batching is Batching.VMAP:
            return jax.vmap(f, in_axes=(0, 0, 0, None, 0))(qpos, qvel, prog, allowed, bounds)
        return jax.lax.map(lambda a: f(a[0], a[1], a[2], allowed, a[3]),
                           (qpos, qvel, prog, bounds))

    sharded = jax.shard_map(chunk_fn, mesh=_mesh(ndev),
                            in_specs=(P(), P(), P(), P("b"), P("b"), P("b"), P(), P("b")),
                            out_specs=P("b"), check_vma=False)
    return jax.jit(sharded)


def _consts_jax(c: _Consts) -> _Consts:
    import jax.numpy as jnp

    f32 = jnp.float32
    return _Consts(jnp.asarray(c.obj_qpos), jnp.asarray(c.obj_qvel), jnp.asarray(c.lo, f32),
                   jnp.asarray(c.hi, f32), jnp.asarray(c.geom_owner), jnp.asarray(c.obj_body),
                   jnp.asarray(c.table_lo, f32), jnp.asarray(c.table_hi, f32), c.n_static,
                   c.grip, c.plane)


@dataclasses.dataclass(frozen=True)
class SimSettings:
    """Settings applied to a copy of the scene's model by both backends (the collision numerics
    matter to MJX only; the solver iterations to both).

    ``iterations`` / ``ls_iterations``: override the scene's (10 / 10; at 4 / 8 a pushed 12 cm
    stick spun up to 70 rad/s on contact onset even natively). None: the scene's values.

    ``max_contact_points``: MJX keeps at most this many contacts *per condim group of the whole
    scene* (not per geom pair: ``mujoco/mjx/_src/collision_driver.py``); -1 keeps every contact.
    A cap of 4 dropped resting contacts (objects sank 6 mm and jittered), so the scene sets -1.
    ``max_geom_pairs``: per geom-type group, only this many nearest pairs are
    collided (-1: all). ``None`` leaves the scene's value.

    ``mjx_collision``: the collision model MJX simulates, one of :data:`MJX_COLLISION`:
    ``pairs`` (None, the default: the scene's MJX collision model, explicit contact pairs,
    the table top a plane, capped contacts; :func:`mjx_tamp.sim.scene.mjx_collision`),
    ``pairs_box`` (the same pairs with the table box), ``pairs_uncapped`` (no contact cap) or
    ``native`` (the native scene's contype/conaffinity collisions). The native backend
    always simulates the native scene.
    """

    max_contact_points: int | None = None
    max_geom_pairs: int | None = None
    iterations: int | None = None
    ls_iterations: int | None = None
    mjx_collision: str | None = None

    def __post_init__(self):
        if self.mjx_collision is not None:
            check_choice("MJX collision model", self.mjx_collision, list(MJX_COLLISION))

    @property
    def collision_model(self) -> str:
        """The MJX collision model's name (``pairs`` when unset)."""
        return self.mjx_collision or "pairs"


MJX_COLLISION: dict[str, MjxCollisionOptions | None] = {
    "pairs": MjxCollisionOptions(),
    "pairs_box": MjxCollisionOptions(table_plane=False),
    "pairs_uncapped": MjxCollisionOptions(contact_cap=False),
    "native": None,
}
"""The MJX collision models :class:`SimSettings` can name: options of
:func:`~mjx_tamp.sim.scene.mjx_collision`, or None for the native scene's own collisions."""


def _spec(scene: Scene, settings: SimSettings, collision: MjxCollision | None = None
          ) -> mujoco.MjSpec:
    """A spec of the scene's native model (or of its MJX ``collision`` model) with the solver
    iterations of ``settings``."""
    spec = mujoco.MjSpec.from_string(scene.xml if collision is None else collision.xml)
    if settings.iterations is not None:
        spec.option.iterations = settings.iterations
    if settings.ls_iterations is not None:
        spec.option.ls_iterations = settings.ls_iterations
    return spec


_COMPILED: dict = {}
_REPLICATED: dict = {}
_MJX_MODELS: dict = {}


def collision_of(scene: Scene, settings: SimSettings = SimSettings()) -> MjxCollision | None:
    """The MJX collision model ``settings`` names for ``scene`` (None: the native scene's)."""
    options = MJX_COLLISION[settings.collision_model]
    return None if options is None else scene.collision_model(options)


def mjx_model(scene: Scene, settings: SimSettings = SimSettings()):
    """The scene's MJX model (its MJX collision model, :func:`collision_of`) with ``settings``
    applied (cached per scene and settings)."""
    from mujoco import mjx

    key = (id(scene), settings)
    if key in _MJX_MODELS:
        return _MJX_MODELS[key][1]
    mc = collision_of(scene, settings)
    if dataclasses.replace(settings, mjx_collision=None) == SimSettings():
        mx = scene.mjx_model if settings.collision_model == "pairs" else mjx.put_model(
            scene.model if mc is None else mc.model)
    else:
        spec = _spec(scene, settings, mc)
        for name, value in (("max_contact_points", settings.max_contact_points),
                            ("max_geom_pairs", settings.max_geom_pairs)):
            if value is None:
                continue
            found = [n for n in spec.numerics if n.name == name]
            if found:
                found[0].data = [float(value)]
            else:
                spec.add_numeric(name=name, data=[float(value)])
        mx = mjx.put_model(spec.compile())
    _MJX_MODELS[key] = (scene, mx)
    return mx


def _replicated(scene: Scene, limits: Limits, ndev: int, settings: SimSettings):
    """(mjx model, template data, consts) placed on every device of the mesh, cached."""
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P
    from mujoco import mjx

    key = (id(scene), limits, ndev, settings)
    if key not in _REPLICATED:
        rep = NamedSharding(_mesh(ndev), P())
        mx = mjx_model(scene, settings)
        c = _consts(scene, limits)
        mc = collision_of(scene, settings)
        if mc is not None:  # the checks read the MJX collision model's geoms
            c = dataclasses.replace(c, geom_owner=mc.geom_owner, plane=mc.plane_geom)
        _REPLICATED[key] = (scene, jax.device_put(mx, rep), jax.device_put(mjx.make_data(mx), rep),
                            jax.device_put(_consts_jax(c), rep))
    return _REPLICATED[key][1:]


def _compiled(scene: Scene, limits: Limits, chunk: int, n_wp: int, batching: Batching,
              settings: SimSettings):
    """(compiled function, compile seconds: 0 when reused) for this scene structure and sizes."""
    enable_compilation_cache()
    mx = mjx_model(scene, settings)
    ndev = _ndev(chunk)
    dt = float(scene.model.opt.timestep)
    key = (jax.tree_util.tree_structure(mx), limits, chunk, n_wp, ndev, dt, batching, scene.nq,
           scene.nv,
           len(scene.object_names), len(scene.body_names), scene.fixture_names.__len__(),
           settings.collision_model, int(mx.ngeom), int(mx.npair))
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    mx, d0, c = _replicated(scene, limits, ndev, settings)
    f32 = np.float32
    args = (mx, d0, c, np.zeros((chunk, scene.nq), f32), np.zeros((chunk, scene.nv), f32),
            Program(np.zeros((chunk, n_wp, 7), f32), np.zeros((chunk, n_wp), f32),
                    np.zeros((chunk, n_wp), f32), np.zeros(chunk, f32)),
            np.zeros(len(scene.body_names), bool), np.zeros((chunk, 2), np.int32))
    t0 = time.perf_counter()
    with not_written():
        fn = _mjx_fn(ndev, limits, dt, batching).lower(*args).compile()
    dt_c = time.perf_counter() - t0
    _log.info("compiled the MJX rollout (chunk %d, %d waypoints, %d devices) in %.1f s",
              chunk, n_wp, ndev, dt_c)
    _COMPILED[key] = fn
    return fn, dt_c


def _ndev(chunk: int) -> int:

    n = len(jax.local_devices())
    while n > 1 and chunk % n:
        n -= 1
    return n


def mjx_rollout(scene: Scene, call: OperatorCall, limits: Limits = Limits(), chunk: int = 256,
                progress: bool | None = None, batching: Batching | str | None = None,
                settings: SimSettings = SimSettings(), shrink: bool = True) -> RolloutResult:
    """The MJX backend: chunks of ``chunk`` samples (the last padded), one compile reused;
    ``batching`` None picks :func:`default_batching`; ``shrink``: a batch smaller than ``chunk``
    runs in a chunk of the next power of two (another compile) instead of a padded full one."""
    batching = default_batching() if batching is None else Batching(getattr(batching, "value",
                                                                            batching))

    if chunk < 1:
        raise ConfigError(f"chunk must be >= 1, got {chunk}")
    ndev = len(jax.local_devices())
    chunk = -(-chunk // ndev) * ndev if chunk >= ndev else chunk
    t_start = time.perf_counter()
    n = call.batch
    if shrink and n < chunk:  # a small batch: the next power of two, so small sizes share compiles
        chunk = max(ndev, 1 << max(0, int(math.ceil(math.log2(n)))))
    prog = call.program
    n_wp = prog.n_waypoints
    fn, compile_s = _compiled(scene, limits, chunk, n_wp, batching, settings)
    dt = float(scene.model.opt.timestep)
    end, last = _horizon(prog, dt, call.timing.settle_max_s)
    bounds = np.stack([end, last], -1).astype(np.int32)
    allowed = _allowed(scene, call)
    mx, d0, c = _replicated(scene, limits, _ndev(chunk), settings)
    outs = []
    n_chunks = -(-n // chunk)
    sim_steps = 0
    with _bar(n_chunks, progress, "mjx rollout") as bar:
        for k in range(n_chunks):
            idx = np.arange(k * chunk, (k + 1) * chunk)
            idx = np.minimum(idx, n - 1)  # pad the last chunk with copies of the last sample
            f32 = np.float32
            sub = Program(prog.q[idx].astype(f32), prog.t[idx].astype(f32),
                          prog.grip[idx].astype(f32), np.asarray(prog.end)[idx].astype(f32))
            out = fn(mx, d0, c, call.start.qpos[idx].astype(f32), call.start.qvel[idx].astype(f32),
                     sub, allowed, bounds[idx])
            out = jax.device_get(out)
            real = (k + 1) * chunk - n if k == n_chunks - 1 else 0
            keep = chunk - real
            outs.append([np.asarray(o)[:keep] for o in out])
            sim_steps += int(np.max(out[4])) * chunk
            bar.update(1)
    qpos, qvel, reason, settled, steps, geom, normal, dist = (np.concatenate(x) for x in
                                                              zip(*outs, strict=True))
    mc = collision_of(scene, settings)
    if mc is not None:  # the MJX collision model's geom ids -> the native scene's
        geom = mc.geom_native[geom]
    atoms = [atoms_from_contacts(scene, geom[i], normal[i], dist[i], qpos[i]) for i in range(n)]
    return RolloutResult(State(qpos.astype(np.float64), qvel.astype(np.float64)),
                         reason.astype(np.int8), settled.astype(bool), steps.astype(np.int64),
                         atoms, Backend.MJX, sim_steps, time.perf_counter() - t_start, compile_s)


# ----------------------------------------------------------------------------------------------
# Native backend


@dataclasses.dataclass(frozen=True, eq=False)
class _NativeModel:
    model: mujoco.MjModel  # the scene's model plus contact sensors (gripper vs each body)
    datas: tuple[mujoco.MjData, ...]  # one per thread
    runners: tuple[object, ...]  # one mujoco.rollout.Rollout(nthread=0) per thread
    threads: object  # a ThreadPoolExecutor of as many threads, or None for one


_NATIVE: dict = {}

THREADS_ENV = "MJX_TAMP_THREADS"


def native_threads() -> int:
    """Threads of a native rollout: ``$MJX_TAMP_THREADS`` when set (a sweep's worker sets 1,
    so that N workers on N cores do not each start one thread per core), else one per core."""
    v = os.environ.get(THREADS_ENV)
    if v is None or not v.strip():
        return os.cpu_count() or 1
    try:
        n = int(v)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"{THREADS_ENV} must be a positive integer, got {v!r}")
    return n


def _native_model(scene: Scene, nthread: int, settings: SimSettings) -> _NativeModel:
    key = (id(scene), nthread, settings)
    if key in _NATIVE:
        return _NATIVE[key][1]
    from mujoco import rollout as mj_rollout

    spec = _spec(scene, settings)
    for name in scene.body_names[:-1]:
        ref = "world" if name == "table" else name
        spec.add_sensor(name=f"_grip_contact_{name}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_XBODY, objname="hand",
                        reftype=mujoco.mjtObj.mjOBJ_BODY, refname=ref,
                        intprm=[1 | (1 << 3), 1, 1])  # found + dist, min distance, 1 contact
    model = spec.compile()
    datas = tuple(mujoco.MjData(model) for _ in range(nthread))
    runners = tuple(mj_rollout.Rollout(nthread=0) for _ in range(nthread))
    threads = (concurrent.futures.ThreadPoolExecutor(nthread, "native-rollout")
               if nthread > 1 else None)
    nm = _NativeModel(model, datas, runners, threads)
    _NATIVE[key] = (scene, nm)
    return nm


def physics_model(scene: Scene, settings: SimSettings = SimSettings()) -> mujoco.MjModel:
    """The native model the rollouts simulate (the scene's with ``settings`` applied): what a
    sequential replay must step to reproduce them."""
    return _native_model(scene, native_threads(), settings).model


PIECE_S = 0.5
"""A native rollout runs in pieces of this many simulated seconds (rounded to whole blocks),
counted from the start of its program; a sample that has failed or settled leaves the batch at
the end of the piece it finished in, instead of being simulated to the longest horizon of its
chunk."""


def piece_steps(dt: float, piece_s: float | None = PIECE_S) -> int | None:
    """Control steps of a rollout piece (a multiple of :data:`BLOCK_STEPS`), or None for one
    piece over the whole horizon."""
    if piece_s is None:
        return None
    return max(BLOCK_STEPS, int(round(piece_s / dt / BLOCK_STEPS)) * BLOCK_STEPS)


def native_rollout(scene: Scene, call: OperatorCall, limits: Limits = Limits(), chunk: int = 64,
                   progress: bool | None = None, nthread: int | None = None,
                   piece_s: float | None = PIECE_S, settings: SimSettings = SimSettings()
                   ) -> RolloutResult:
    """The native backend: ``mujoco.rollout`` on ``nthread`` threads (:func:`native_threads`).

    Samples run together in pieces of ``piece_s`` (:data:`PIECE_S`) until they rest, fail or
    time out; those that finished leave the batch between pieces, until no more samples than
    threads are left, which then finish in one piece. ``piece_s=None``: one piece
    over the whole horizon (motion plus the longest settle), every sample simulated to the
    chunk's longest. Each sample is rolled out on its own (``nthread`` at a time), and a piece
    starts from the solver warm start the sample's last step left, so pieces change nothing:
    a sample's steps are those of one uninterrupted simulation, independent of its chunk
    neighbours and reproduced bit for bit by a sequential replay
    (:func:`mjx_tamp.sim.replay.execute`).
    """
    t_start = time.perf_counter()
    nthread = nthread or native_threads()
    nm = _native_model(scene, nthread, settings)
    m = nm.model
    dt = float(m.opt.timestep)
    c = _consts(scene, limits)
    allowed = _allowed(scene, call)
    n = call.batch
    prog = call.program
    end, last = _horizon(prog, dt, call.timing.settle_max_s)
    qpos = np.array(call.start.qpos, dtype=np.float64)
    qvel = np.array(call.start.qvel, dtype=np.float64)
    reason = _state_code(c, limits, qpos, qvel, np).astype(np.int8)
    settled = np.zeros(n, bool)
    was_rest = np.zeros(n, bool)  # the rest test held at the previous block end
    steps = np.zeros(n, np.int64)
    done = reason != 0
    warm = np.zeros((n, scene.nv))  # each sample's solver warm start for its next step
    nstate = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    piece = piece_steps(dt, piece_s)
    sim_steps = 0
    n_chunks = -(-n // chunk)
    with _bar(n_chunks, progress, "native rollout") as bar:
        for k in range(n_chunks):
            ids = np.arange(k * chunk, min(n, (k + 1) * chunk))
            while True:
                act = ids[~done[ids]]
                if act.size == 0:
                    break
                i0 = steps[act]  # all equal within a piece: samples start together
                length = int(last[act].max() - i0.min())
                if piece is not None and act.size > nthread:
                    # with no more samples than threads, the longest sets the wall time
                    # whoever leaves: the rest in one piece saves the pieces' overhead
                    length = min(length, piece)
                sim_steps += length * act.size
                _native_piece(scene, nm, c, limits, prog, act, i0, length, qpos, qvel, reason,
                              settled, was_rest, steps, done, end, last, allowed, nstate, warm)
            bar.update(1)
    reason = np.where((reason == 0) & ~settled, int(Reason.UNSETTLED), reason).astype(np.int8)
    atoms = abstract(scene, State(qpos, qvel))
    return RolloutResult(State(qpos, qvel), reason, settled, steps, atoms, Backend.MUJOCO,
                         sim_steps, time.perf_counter() - t_start)


def _simulate(nm: _NativeModel, init: np.ndarray, ctrl: np.ndarray, warm: np.ndarray,
              nstate: int) -> tuple[np.ndarray, np.ndarray]:
    """(states (b, length, nstate), sensor data (b, length, n)) of ``b`` samples from ``init``
    (b, nstate) under ``ctrl`` (b, length, nu), each from its warm start ``warm`` (b, nv),
    which it replaces with the one its last step left.

    One ``mujoco.rollout`` call per sample, on the calling thread of each of the model's
    threads, which take the samples in turn as they come free: ``mujoco.rollout`` returns no
    warm start, but the data it steps keeps the last one, which a batched call would lose
    between its samples. A sample's result does not depend on which thread ran it."""
    m = nm.model
    b, length = ctrl.shape[:2]
    state = np.empty((b, length, nstate))
    sens = np.empty((b, length, m.nsensordata))

    init, ctrl = np.ascontiguousarray(init), np.ascontiguousarray(ctrl)
    spec = mujoco.mjtState.mjSTATE_CTRL.value
    todo = iter(range(b))  # shared: each thread takes the next sample (next() holds the GIL)

    def run(k: int) -> None:
        d, runner = nm.datas[k], nm.runners[k]
        w = np.zeros((1, m.nv))
        for r in todo:
            w[0] = warm[r]
            # shapes and types are right by construction: skip the wrapper's per-call
            # checks, a measurable share of a short per-sample call
            runner.rollout([m], [d], init[r:r + 1], ctrl[r:r + 1], control_spec=spec,
                           skip_checks=True, nstep=length, initial_warmstart=w,
                           state=state[r:r + 1], sensordata=sens[r:r + 1])
            warm[r] = d.qacc_warmstart

    if nm.threads is None or b == 1:
        run(0)
    else:
        for f in [nm.threads.submit(run, k) for k in range(min(b, len(nm.datas)))]:
            f.result()
    return state, sens


def _native_piece(scene, nm, c, limits, prog, act, i0, length, qpos, qvel, reason, settled,
                  was_rest, steps, done, end, last, allowed, nstate, warm):
    """Simulates samples ``act`` for ``length`` steps from step ``i0`` (from, and updating,
    their solver warm starts ``warm`` (n, nv)) and updates the arrays."""
    m = nm.model
    nq, nv = scene.nq, scene.nv
    dt = float(m.opt.timestep)
    b = act.size
    init = np.zeros((b, nstate))
    init[:, 0] = i0 * dt
    init[:, 1:1 + nq] = qpos[act]
    init[:, 1 + nq:1 + nq + nv] = qvel[act]
    times = i0[:, None] + np.arange(length)[None]  # (b, length) the step index of each control
    ctrl = np.stack([reference_ctrl(prog[int(j)], times[r] * dt) for r, j in enumerate(act)])
    w = warm[act]
    state, sens = _simulate(nm, init, ctrl, w, nstate)
    warm[act] = w
    tq = state[:, :, 1:1 + nq]
    tv = state[:, :, 1 + nq:1 + nq + nv]
    code = _state_code(c, limits, tq, tv, np)  # (b, length)
    # MuJoCo resets diverging data (time jumps back): count it as non-finite.
    expect = (times + 1) * dt
    code = np.where(np.abs(state[:, :, 0] - expect) > 0.5 * dt, int(Reason.NONFINITE), code)
    s = sens.reshape(b, length, -1, 2)  # (b, length, n_body - 1, [found, dist])
    hit = (s[..., 0] > 0) & (s[..., 1] < -limits.collision_depth) & ~allowed[None, None, :-1]
    code = np.where((code == 0) & hit.any(-1), int(Reason.ARM_COLLISION), code)
    at_rest = _at_rest(c, limits, tv, np)  # (b, length)
    for r, j in enumerate(act):
        for blk in range(BLOCK_STEPS - 1, length, BLOCK_STEPS):
            lo = blk - BLOCK_STEPS + 1
            bad = code[r, lo:blk + 1]
            nz = np.flatnonzero(bad)
            i_end = int(times[r, blk]) + 1
            if nz.size:
                reason[j] = bad[nz[0]]
                done[j] = True  # state stays at the start of this block
                break
            qpos[j], qvel[j] = tq[r, blk], tv[r, blk]
            steps[j] = i_end
            rest_now = bool(at_rest[r, blk]) and i_end >= end[j]
            if rest_now and was_rest[j]:
                settled[j] = done[j] = True
                break
            was_rest[j] = rest_now
            if i_end >= last[j]:
                done[j] = True
                break


__all__ = ["BLOCK_STEPS", "PIECE_S", "Backend", "Batching", "Limits", "SimSettings",
           "default_batching", "piece_steps",
           "mjx_model", "Reason", "RolloutResult", "choose_backend",
           "mjx_rollout", "native_rollout", "rollout"]
