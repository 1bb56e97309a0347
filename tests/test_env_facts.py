"""Each environment's defining physical fact holds in native MuJoCo, for every object variant.

No planner is involved: objects are teleported (their free joints' qpos set) to hand-written
poses, the arm is posed by a small least-squares IK, pushes are kinematic, and the outcome is read
with the contact abstraction after the scene settles. Everything is native MuJoCo (no JAX
compiles), with the environments' own solver settings, except the lever's "ungraspable at rest,
graspable tipped", which asks the generic grasp sampler G and the IK. The "edge ungraspable" and
"hook unreachable" facts belong to the sampler/IK tests.
"""

from __future__ import annotations

import mjx_tamp  # noqa: F401  (first: it chooses MuJoCo's GL backend)

# isort: split

import dataclasses

import jax
import mujoco
import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

import envs
from envs import center_of_mass as com_env
from envs import lever as lever_env
from envs import poke as poke_env
from envs import slope_blocker as slope_env
from envs.base import Problem
from envs.edge import EDGE_Y
from envs.objects import LIBRARY, document
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.robot import panda
from mjx_tamp.samplers.grasp import grasp_object
from mjx_tamp.sim import State
from mjx_tamp.symbolic import abstract, hand_empty, holding, on
from mjx_tamp.symbolic.atoms import Pred

MUJOCO_SOLIMP = (0.9, 0.95, 0.001)
"""MuJoCo's default contact impedance (dmin, dmax, width)."""

SEEDS = range(5)


# --------------------------------------------------------------------------- helpers


def rot(quat_wxyz) -> Rotation:
    w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64)
    return Rotation.from_quat([x, y, z, w])


def wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def pose_of(problem: Problem, qpos: np.ndarray, name: str) -> tuple[np.ndarray, Rotation]:
    pos, quat = problem.scene.object_pose(qpos, name)
    return np.array(pos, dtype=np.float64), rot(quat)


def set_pose(problem: Problem, qpos: np.ndarray, name: str, pos, r: Rotation) -> None:
    adr = problem.scene.object_qpos_adr[problem.scene.object_index(name)]
    qpos[adr:adr + 3] = pos
    qpos[adr + 3:adr + 7] = wxyz(r)


def place_on_surface(problem: Problem, qpos: np.ndarray, name: str, origin, frame: Rotation,
                     at, yaw: float, gap: float):
    """Teleports object ``name`` onto a surface: ``origin``/``frame`` is a point on the surface
    and its orientation (z = the surface normal). The object, turned by ``yaw`` about the
    normal, has its centre of mass over the surface point ``at`` (x, y in the frame) and its
    lowest point ``gap`` above the surface. Returns the map from object to surface frame."""
    shape = problem.scene.shape(name)
    rz = Rotation.from_euler("z", yaw)
    verts = rz.apply(shape.mesh.vertices)
    com = rz.apply(shape.mass_properties[1])
    local = np.array([at[0] - com[0], at[1] - com[1], gap - verts[:, 2].min()])
    set_pose(problem, qpos, name, np.asarray(origin) + frame.apply(local), frame * rz)
    return lambda points: rz.apply(points) + local


def simulate(problem: Problem, qpos: np.ndarray, seconds: float, arm=None, fingers=None,
             each_step=None) -> mujoco.MjData:
    """Steps native MuJoCo from ``qpos`` at rest, the arm servoing to ``arm`` (default home) and
    the fingers to ``fingers`` (default open); ``each_step(data)`` runs before every step."""
    model = problem.scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    data.ctrl[:panda.N_ARM] = panda.HOME if arm is None else arm
    data.ctrl[panda.N_ARM:] = panda.FINGER_TRAVEL if fingers is None else fingers
    for _ in range(int(round(seconds / model.opt.timestep))):
        if each_step is not None:
            each_step(data)
        mujoco.mj_step(model, data)
    return data


def atoms_of(problem: Problem, data: mujoco.MjData):
    return abstract(problem.scene, State(data.qpos.copy(), data.qvel.copy()))[0]


def object_speed(problem: Problem, data: mujoco.MjData, name: str) -> float:
    adr = problem.scene.object_qvel_adr[problem.scene.object_index(name)]
    return float(np.linalg.norm(data.qvel[adr:adr + 3]))


def solve_ik(target: np.ndarray, q0=panda.HOME) -> np.ndarray:
    """Joint angles whose TCP pose (forward_kinematics_np) matches ``target`` (4, 4)."""

    def residual(q):
        fk = panda.forward_kinematics_np(q)
        rot_err = Rotation.from_matrix(target[:3, :3].T @ fk[:3, :3]).as_rotvec()
        return np.concatenate([fk[:3, 3] - target[:3, 3], 0.1 * rot_err])

    lo, hi = panda.JOINT_LIMITS.T
    sol = least_squares(residual, np.clip(q0, lo + 1e-3, hi - 1e-3), bounds=(lo, hi),
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    fk = panda.forward_kinematics_np(sol.x)
    assert np.linalg.norm(fk[:3, 3] - target[:3, 3]) < 1e-4, "IK did not converge"
    return sol.x


# --------------------------------------------------------------------------- lever


def _lever_place(problem: Problem, far_side: bool, margin: float = 0.015, side: float = 0.0,
                 turn: float = 0.0):
    """Places the weight (long axis along the board, turned by ``turn``, ``side`` off the
    board's axis) on the board's top face, dropped from 1 cm: on the far arm its footprint
    ``margin`` inside the far end; on the near arm its centre of mass ``margin`` inboard of the
    rest (the near end overhangs the rest: a weight out there tips the board over it)."""
    weight = problem.roles["weight"]
    qpos = problem.state.qpos.copy()
    bpos, brot = pose_of(problem, qpos, "board")
    hx, _, hz = problem.scene.shape("board").bounds[1]
    shape = problem.scene.shape(weight)
    verts = shape.mesh.vertices - shape.mass_properties[1]
    # heavy end (the cup, the bowl) toward the board's end it is placed on
    yaw = (0.0 if far_side else np.pi) + turn
    v = Rotation.from_euler("z", yaw).apply(verts)
    x = (hx - v[:, 0].max() - margin) if far_side else (-hx + lever_env.REST_INSET + margin)
    place_on_surface(problem, qpos, weight, bpos + brot.apply([0, 0, hz]), brot, (x, side),
                     yaw, 0.01)
    return qpos, x


def _near_end_height(problem: Problem, qpos: np.ndarray) -> float:
    bpos, brot = pose_of(problem, qpos, "board")
    hx = problem.scene.shape("board").bounds[1][0]
    return float((bpos + brot.apply([-hx, 0.0, 0.0]))[2])


FINGER_THICKNESS = 2 * panda.FINGER_HALF[1]
"""A finger's thickness along the closing axis: the least lift that lets one under the end."""
HAND_REACH = panda.HAND_HALF[1]
"""The hand's half length along the closing axis: a grasp across the board's thickness needs its
end about this high (the hand then clears the table below it)."""


def _tipped(problem: Problem, side: float = 0.0, turn: float = 0.0):
    """The weight dropped on the far end, settled for 2 s; returns (data, the weight's x)."""
    qpos, x = _lever_place(problem, far_side=True, side=side, turn=turn)
    return simulate(problem, qpos, 2.0), x


@pytest.mark.parametrize(("side", "turn"), ((0.0, 0.0), (0.02, 0.25)))
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("weight", envs.variants("lever"))
def test_lever_weight_on_far_end_lifts_near_end(weight, seed, side, turn):
    problem = envs.make("lever", weight, seed)
    before = _near_end_height(problem, problem.state.qpos)
    data, x = _tipped(problem, side, turn)
    pivot_x = lever_env.BOARD_OFFSET  # in the board frame, nominally
    assert x > pivot_x + 0.02, "the weight's centre of mass must lie beyond the fulcrum"
    near = _near_end_height(problem, data.qpos)
    assert near - before > FINGER_THICKNESS, f"near end lifted only {(near - before) * 100:.1f} cm"
    assert near > HAND_REACH, f"near end only {near * 100:.1f} cm up"
    atoms = atoms_of(problem, data)
    assert on(weight, "board") in atoms
    assert on("board", "fulcrum") in atoms
    assert on("board", "stop") in atoms
    # ... and it stays there, at rest
    data2 = simulate(problem, data.qpos.copy(), 1.0)
    assert _near_end_height(problem, data2.qpos) > HAND_REACH
    assert on(weight, "board") in atoms_of(problem, data2)
    assert object_speed(problem, data2, "board") < 0.02


@pytest.mark.parametrize("weight", envs.variants("lever"))
def test_lever_weight_on_near_end_does_not_lift(weight):
    problem = envs.make("lever", weight, 0)
    qpos, _ = _lever_place(problem, far_side=False)
    before = _near_end_height(problem, qpos)
    data = simulate(problem, qpos, 2.0)
    assert abs(_near_end_height(problem, data.qpos) - before) < 0.005
    assert on("board", "rest") in atoms_of(problem, data)


def test_lever_board_rests_low_and_level():
    for seed in SEEDS:
        problem = envs.make("lever", "box", seed)
        near = _near_end_height(problem, problem.state.qpos)
        assert abs(near - lever_env.REST_HEIGHT - lever_env.BOARD_HALF[2]) < 0.003
        data = simulate(problem, problem.state.qpos.copy(), 2.0)
        assert abs(_near_end_height(problem, data.qpos) - near) < 0.002
        hx = problem.scene.shape("board").bounds[1][0]
        _, brot = pose_of(problem, data.qpos, "board")
        far = brot.apply([hx, 0.0, 0.0])[2] - brot.apply([-hx, 0.0, 0.0])[2]
        assert abs(far) < 0.005  # level: nothing of it stands higher than the near end
    assert lever_env.rest_height_of_far_end() < HAND_REACH - 0.02
    assert lever_env.lift_height() > HAND_REACH + 0.01


def _board_grasps(problem: Problem, qpos: np.ndarray, n: int = 1024):
    """G's candidates for the board in states ``qpos`` (B, nq) of ``problem``'s scene, and
    which of them IK reaches."""
    import jax

    from mjx_tamp.samplers import bodies
    from mjx_tamp.samplers.grasp import grasp_object, reachable_grasps

    states = State(qpos, np.zeros((len(qpos), problem.scene.nv)))
    samples = grasp_object(jax.random.PRNGKey(0), problem.scene, "board", states, n)
    reached, _ = reachable_grasps(jax.random.PRNGKey(1), samples,
                                  bodies.body_poses(problem.scene, "board", qpos))
    return np.asarray(samples.valid), np.asarray(reached.valid)


def test_lever_resting_board_is_ungraspable():
    """G finds no grasp of the resting board: across its thickness the hand would enter the
    table, and it is too wide (12 cm) and too long to grasp across otherwise."""
    problems = [envs.make("lever", "box", seed) for seed in SEEDS]
    valid, _ = _board_grasps(problems[0], np.stack([p.state.qpos for p in problems]))
    assert valid.sum(-1).tolist() == [0] * len(problems)


@pytest.mark.parametrize("weight", envs.variants("lever"))
def test_lever_tipped_board_is_graspable(weight):
    """Tipped by any weight, the board's lifted near end has valid grasps, and IK reaches them."""
    problems = [envs.make("lever", weight, seed) for seed in SEEDS]
    qpos = np.stack([_tipped(p)[0].qpos for p in problems])
    valid, reached = _board_grasps(problems[0], qpos)  # one scene: same bodies, other states
    assert (valid.sum(-1) >= 5).all(), valid.sum(-1)
    assert (reached.sum(-1) >= 5).all(), reached.sum(-1)


@pytest.mark.parametrize("weight", lever_env.FLAT_WEIGHTS)
def test_lever_flat_weights_start_over_the_edge_at_rest_and_graspable_only_there(weight):
    """The lever's flat weights start at any yaw, their centre of mass 1-2 cm inside the table's
    edge: they stay put for 2 s, and G finds grasps of them there but none with them moved
    10 cm in."""
    import jax

    from mjx_tamp.samplers.grasp import grasp_object

    problems = [envs.make("lever", weight, seed) for seed in SEEDS]
    over, inward = [], []
    for problem in problems:
        qpos = problem.state.qpos.copy()
        pos, r = pose_of(problem, qpos, weight)
        shape = problem.scene.shape(weight)
        assert 0.009 < EDGE_Y - (pos + r.apply(shape.mass_properties[1]))[1] < 0.021
        assert (r.apply(shape.mesh.vertices) + pos)[:, 1].max() - EDGE_Y > 0.02
        # (the edge contact chatters: the weight never quite stops but barely moves, so the
        # check is on its displacement, not its speed)
        end, r_end = pose_of(problem, simulate(problem, qpos.copy(), 2.0).qpos, weight)
        assert np.abs(end - pos).max() < 0.002
        assert (r_end * r.inv()).magnitude() < np.deg2rad(2.0)
        over.append(qpos)
        moved = qpos.copy()
        set_pose(problem, moved, weight, pos - [0.0, 0.1, 0.0], r)
        inward.append(moved)
    qpos = np.stack(over + inward)
    states = State(qpos, np.zeros((len(qpos), problems[0].scene.nv)))
    valid = np.asarray(grasp_object(jax.random.PRNGKey(0), problems[0].scene, weight, states,
                                    1024).valid).sum(-1)
    assert (valid[:len(over)] > 0).all() and (valid[len(over):] == 0).all(), valid


@pytest.mark.parametrize("weight", envs.variants("edge_lever"))
def test_edge_lever_flat_weight_on_far_end_tips_the_guided_board(weight):
    """edge_lever's flat weights lie on the board between its guides (not on them), and tip it
    onto the stop far enough for the hand, also turned by 0.3 rad; the guides leave the lifted
    near end graspable (fewer of its generic grasps are valid than for the unguided board, but
    IK reaches enough of them)."""
    states = []
    for seed, turn in ((0, 0.0), (1, 0.3)):
        problem = envs.make("edge_lever", weight, seed)
        data, _ = _tipped(problem, turn=turn)
        atoms = atoms_of(problem, data)
        assert on(weight, "board") in atoms and on("board", "stop") in atoms, sorted(atoms)
        assert _near_end_height(problem, data.qpos) > HAND_REACH
        states.append(data.qpos.copy())
    _, reached = _board_grasps(problem, np.stack(states))
    assert (reached.sum(-1) >= 10).all(), reached.sum(-1)


@pytest.mark.parametrize("pitch_deg", [10.0, 13.0, 16.0])
def test_edge_lever_bare_board_lifted_against_the_fence_falls_back(pitch_deg):
    """edge_lever's bare board tipped (near end up) and slid on until its far bottom edge meets
    the fence, as a push can leave it, falls back onto the rest: the leaning fence cannot lock
    it. (Not so in the lever environment: its fence stands 2.2 cm off, more than the board's
    2 cm offset, and slid that far the bare board tips by itself.)"""
    for seed in (0, 1):
        problem = envs.make("edge_lever", None, seed)
        qpos = problem.state.qpos.copy()
        a = np.deg2rad(pitch_deg)
        hx, _, hz = lever_env.BOARD_HALF
        u, n = np.array([np.cos(a), 0.0, -np.sin(a)]), np.array([np.sin(a), 0.0, np.cos(a)])
        fence_x = next(f for f in problem.scene.spec.fixtures if f.name == "stop").pos[0]
        cx, cz = lever_env._contact(-a)  # where the bottom face touches the pivot ridge
        touch = np.array([cx, 0.0, cz])
        along = (fence_x - 0.001 - touch[0]) / np.cos(a) - hx
        adr = problem.scene.object_qpos_adr[problem.scene.object_index("board")]
        centre = touch + along * u + hz * n
        centre[1] = qpos[adr + 1]
        qpos[adr:adr + 7] = [*centre, np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]
        data = simulate(problem, qpos, 2.0)
        assert _near_end_height(problem, data.qpos) < HAND_REACH - 0.02, seed
        assert on("board", "rest") in atoms_of(problem, data)


# --------------------------------------------------------------------------- poke


def _gripper_frames(problem: Problem, opening: float):
    """Poses of the hand and finger geoms relative to the TCP, with each finger ``opening`` open.
    """
    scene, model = problem.scene, problem.scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = problem.state.qpos
    data.qpos[scene.finger_qpos_adr] = opening
    mujoco.mj_kinematics(model, data)
    t_tcp = np.eye(4)
    t_tcp[:3, :3] = data.site_xmat[scene.tcp_site].reshape(3, 3)
    t_tcp[:3, 3] = data.site_xpos[scene.tcp_site]
    hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "hand_col")
    rel = {}
    for g in (hand, scene.left_finger_geom, scene.right_finger_geom):
        t = np.eye(4)
        t[:3, :3] = data.geom_xmat[g].reshape(3, 3)
        t[:3, 3] = data.geom_xpos[g]
        rel[g] = np.linalg.inv(t_tcp) @ t
    return rel


def _body_geoms(problem: Problem, name: str) -> list[int]:
    model = problem.scene.model
    if name == "table":
        return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")]
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]


def _enclosing_poses(centre: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Random TCP poses (4, 4) near the target's centre: any orientation, within 2 cm."""
    rng = np.random.default_rng(seed)
    rots = Rotation.random(n, random_state=seed).as_matrix()
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = rots
    out[:, :3, 3] = centre + rng.uniform(-0.02, 0.02, (n, 3))
    return out


def _min_distance(model, data, g1: int, others: list[int]) -> float:
    fromto = np.zeros(6)
    return min(mujoco.mj_geomDistance(model, data, g1, g2, 0.05, fromto) for g2 in others)


@pytest.mark.parametrize("tool", envs.variants("poke"))
def test_poke_gripper_cannot_enclose_target_in_tunnel(tool):
    """Every gripper pose whose fingers would surround the target without touching it or the
    table collides with the tunnel; the same poses around a target in the open do not."""
    problem = envs.make("poke", tool, 0)
    model = problem.scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = problem.state.qpos
    mujoco.mj_kinematics(model, data)
    cpos, _ = pose_of(problem, problem.state.qpos, "target")
    target, table = _body_geoms(problem, "target"), _body_geoms(problem, "table")
    tunnel = _body_geoms(problem, "tunnel")
    # the same target moved out into the open (for the control): geoms shifted by ``shift``
    shift = np.array([0.0, -0.4, 0.0])
    n_free, n_enclosing = 0, 0
    for opening in (panda.FINGER_TRAVEL, 0.0275):
        rel = _gripper_frames(problem, opening)
        for k, t in enumerate(_enclosing_poses(cpos, 2000, seed=int(opening * 1e4))):
            for where in ("tunnel", "open"):
                off = np.zeros(3) if where == "tunnel" else shift
                t_here = t.copy()
                t_here[:3, 3] += off
                for g, r in rel.items():
                    tg = t_here @ r
                    data.geom_xpos[g] = tg[:3, 3]
                    data.geom_xmat[g] = tg[:3, :3].ravel()
                if where == "open":
                    for g in target:
                        data.geom_xpos[g] += off
                free_of_target = all(_min_distance(model, data, g, target) > 0 for g in rel)
                free_of_table = all(_min_distance(model, data, g, table) > 0 for g in rel)
                if where == "open":
                    for g in target:
                        data.geom_xpos[g] -= off
                if not (free_of_target and free_of_table):
                    continue
                if where == "open":
                    n_free += 1
                else:
                    n_enclosing += 1
                    hits = min(_min_distance(model, data, g, tunnel) for g in rel)
                    assert hits < 0, f"pose {k} (opening {opening}) fits into the tunnel"
    # the samples are not vacuous: in the open, many of them enclose the target
    assert n_free >= 20, n_free
    assert n_enclosing >= 1, n_enclosing  # some enclose it, and all of those hit the tunnel


def _push_through_tunnel(problem: Problem, direction: int, speed: float = 0.1):
    """Teleports the tool into the tunnel mouth (on the table, along the tunnel's axis, its
    +x end leading) and drives it kinematically along the axis; returns the final data."""
    tool = problem.roles["tool"]
    x0, y0 = poke_env.TUNNEL_XY
    length = poke_env.INNER[1]
    qpos = problem.state.qpos.copy()
    shape = problem.scene.shape(tool)
    yaw = np.pi / 2 if direction > 0 else -np.pi / 2
    r = Rotation.from_euler("z", yaw)
    verts = r.apply(shape.mesh.vertices)
    lead = verts[:, 1].max() if direction > 0 else -verts[:, 1].min()
    y_start = y0 - direction * (length + 0.005) - direction * lead  # tip just outside the mouth
    z = -verts[:, 2].min() + 0.001
    centre_x = x0 - 0.5 * (verts[:, 0].max() + verts[:, 0].min())
    set_pose(problem, qpos, tool, [centre_x, y_start, z], r)
    # pushed until its tip is 2 cm past the far mouth
    travel = 2 * length + 0.025
    steps = int(round(travel / speed / problem.scene.model.opt.timestep))
    adr = problem.scene.object_qpos_adr[problem.scene.object_index(tool)]
    vadr = problem.scene.object_qvel_adr[problem.scene.object_index(tool)]
    dt = problem.scene.model.opt.timestep
    counter = {"k": 0}

    def drive(data):
        k = min(counter["k"], steps)
        data.qpos[adr:adr + 3] = [centre_x, y_start + direction * speed * dt * k, z]
        data.qpos[adr + 3:adr + 7] = wxyz(r)
        data.qvel[vadr:vadr + 6] = 0.0
        if counter["k"] < steps:
            data.qvel[vadr + 1] = direction * speed
        counter["k"] += 1

    data = simulate(problem, qpos, steps * dt + 0.5, each_step=drive)
    return data


@pytest.mark.parametrize("direction", (1, -1))
@pytest.mark.parametrize("tool", envs.variants("poke"))
def test_poke_tool_pushes_target_out_of_tunnel(tool, direction):
    problem = envs.make("poke", tool, 1)
    assert on("target", "table") in abstract(problem.scene, problem.state)[0]
    data = _push_through_tunnel(problem, direction)
    cpos, _ = pose_of(problem, data.qpos, "target")
    half = problem.scene.shape("target").bounds[1][1]
    mouth = poke_env.TUNNEL_XY[1] + direction * poke_env.INNER[1]
    out_by = direction * (cpos[1] - mouth) - half * np.sqrt(2)
    assert out_by > 0, f"the target is still {-out_by * 100:.1f} cm inside the tunnel"
    assert abs(cpos[0] - poke_env.TUNNEL_XY[0]) < 0.03
    atoms = atoms_of(problem, data)
    assert on("target", "table") in atoms
    assert not any(a.pred is Pred.IN_CONTACT and set(a.args) == {"target", "tunnel"}
                   for a in atoms)


def test_poke_target_fits_in_tunnel_for_every_seed():
    for seed in range(10):
        problem = envs.make("poke", "wooden_stick", seed)
        atoms = abstract(problem.scene, problem.state)[0]
        assert on("target", "table") in atoms
        assert not any(a.pred is Pred.IN_CONTACT and set(a.args) == {"target", "tunnel"}
                       for a in atoms), seed
        pos, _ = pose_of(problem, problem.state.qpos, "target")
        assert abs(pos[1] - poke_env.TUNNEL_XY[1]) < poke_env.INNER[1] - 0.04


# --------------------------------------------------------------------------- center of mass


def _release_over_block(problem: Problem, offset_xy, yaw: float = 0.3):
    obj = problem.roles["object"]
    qpos = problem.state.qpos.copy()
    top = np.array([*com_env.BLOCK_XY, 2 * com_env.BLOCK_HALF[2]])
    place_on_surface(problem, qpos, obj, top, Rotation.identity(), offset_xy, yaw, 0.005)
    return simulate(problem, qpos, 1.5)


@pytest.mark.parametrize("obj", envs.variants("center_of_mass"))
def test_center_of_mass_over_block_stays(obj):
    problem = envs.make("center_of_mass", obj, 0)
    inner = com_env.BLOCK_HALF[0] * 0.5
    for offset in ((0.0, 0.0), (inner, -inner), (-inner, 0.0)):
        data = _release_over_block(problem, offset)
        atoms = atoms_of(problem, data)
        assert on(obj, "block") in atoms, offset
        assert object_speed(problem, data, obj) < 0.01


BEYOND = com_env.BLOCK_HALF[0] + 0.015
@pytest.mark.parametrize("offset", ((BEYOND, 0.0), (0.0, -BEYOND), (-BEYOND, BEYOND)))
@pytest.mark.parametrize("obj", envs.variants("center_of_mass"))
def test_center_of_mass_beyond_block_edge_falls(obj, offset):
    problem = envs.make("center_of_mass", obj, 0)
    data = _release_over_block(problem, offset)
    pos, _ = pose_of(problem, data.qpos, obj)
    top = 2 * com_env.BLOCK_HALF[2]
    assert pos[2] < top - 0.02  # physically it has fallen off the top
    assert on(obj, "block") not in atoms_of(problem, data)


def _close_on_document_edge(problem: Problem) -> tuple[mujoco.MjData, mujoco.MjData]:
    """The open fingers straddle the document's overhang on its stand (closing vertically, the
    TCP 2.5 cm inside an edge), close, then lift 5 cm: (data when closed, data when lifted)."""
    pos, r = pose_of(problem, problem.state.qpos, "document")
    edge = np.array([0.0, 0.025 - document().parts[0].size[1], 0.0])
    inward = -r.apply(edge)
    inward[2] = 0.0
    inward /= np.linalg.norm(inward)
    up = np.array([0.0, 0.0, 1.0])
    target = np.eye(4)
    target[:3, :3] = np.stack([np.cross(up, inward), up, inward], axis=1)
    target[:3, 3] = pos + r.apply(edge)
    q = solve_ik(target)
    qpos = problem.state.qpos.copy()
    qpos[problem.scene.arm_qpos_adr] = q
    qpos[problem.scene.finger_qpos_adr] = panda.FINGER_TRAVEL
    closed = simulate(problem, qpos, 0.6, arm=q, fingers=0.0)
    target[2, 3] += 0.05
    return closed, simulate(problem, closed.qpos, 1.0, arm=solve_ik(target, q), fingers=0.0)


def test_center_of_mass_document_is_held_by_its_edge_and_lifted():
    problem = envs.make("center_of_mass", "document", 0)
    closed, lifted = _close_on_document_edge(problem)
    assert closed.qpos[problem.scene.finger_qpos_adr].sum() > 1e-3  # closed on it
    assert holding("document") in atoms_of(problem, closed)
    z0 = pose_of(problem, problem.state.qpos, "document")[0][2]
    assert pose_of(problem, lifted.qpos, "document")[0][2] > z0 + 0.04
    assert holding("document") in atoms_of(problem, lifted)


def test_center_of_mass_stand_is_tall_enough_for_a_vertical_grasp_of_the_document():
    """The hand spans 10 cm below a vertical grasp: on a 10 cm stand no grasp of the document
    clears the table, on the 12 cm one the sampler finds some."""
    problem = envs.make("center_of_mass", "document", 0)
    states = State(problem.state.qpos[None], problem.state.qvel[None])
    valid = np.asarray(grasp_object(jax.random.PRNGKey(0), problem.scene, "document", states,
                                    256).valid)
    assert valid.sum() >= 10


def test_document_without_its_stiff_contacts_lets_the_fingers_through(monkeypatch):
    """Why the document has its own contact time constant: under MuJoCo's default contact
    parameters (on the pads as well) the squeeze presses the pads through the 3 mm sheet until
    they meet. The pads' own stiffer impedance (``panda.PAD_SOLIMP``) holds even such a sheet."""
    soft = dataclasses.replace(document(), contact_timeconst=None)
    monkeypatch.setitem(LIBRARY, "document", lambda: soft)
    problem = envs.make("center_of_mass", "document", 0)
    closed, _ = _close_on_document_edge(problem)
    assert closed.qpos[problem.scene.finger_qpos_adr].sum() > 1e-3
    assert holding("document") in atoms_of(problem, closed)
    monkeypatch.setattr(panda, "PAD_SOLIMP", MUJOCO_SOLIMP)
    monkeypatch.setattr(panda, "PAD_SOLMIX", 1.0)
    problem = envs.make("center_of_mass", "document", 0)
    closed, _ = _close_on_document_edge(problem)
    assert closed.qpos[problem.scene.finger_qpos_adr].sum() < 1e-3
    assert holding("document") not in atoms_of(problem, closed)


# --------------------------------------------------------------------------- slope + blocker


def _slope_frame() -> tuple[np.ndarray, Rotation]:
    a = np.deg2rad(slope_env.SLOPE_DEG)
    r = Rotation.from_euler("y", -a)
    centre = np.array([*slope_env.SLOPE_XY, slope_env.slope_centre_z()])
    return centre + r.apply([0.0, 0.0, slope_env.SLOPE_HALF[2]]), r


@pytest.mark.parametrize("blocker", envs.variants("slope_blocker"))
def test_slope_object_slides_off(blocker):
    problem = envs.make("slope_blocker", blocker, 0)
    origin, frame = _slope_frame()
    for u, v in ((0.06, 0.0), (0.0, 0.08), (-0.05, -0.08)):
        qpos = problem.state.qpos.copy()
        place_on_surface(problem, qpos, "cube", origin, frame, (u, v), 0.0, 0.001)
        data = simulate(problem, qpos, 2.0)
        assert on("cube", "slope") not in atoms_of(problem, data), (u, v)


@pytest.mark.parametrize("blocker", envs.variants("slope_blocker"))
def test_slope_blocker_holds_object(blocker):
    problem = envs.make("slope_blocker", blocker, 0)
    origin, frame = _slope_frame()
    cases = ((-0.06, 0.0, 0.0, 0.001), (-0.02, 0.03, 0.15, 0.001), (-0.08, -0.03, -0.15, 0.001),
             (-0.06, 0.0, 0.3, 0.02))  # the last: the cube slides 2 cm into the blocker
    for u, v, turn, gap in cases:
        qpos = problem.state.qpos.copy()
        # the blocker lies across the slope (its long axis horizontal), low on it
        to_slope = place_on_surface(problem, qpos, blocker, origin, frame, (u, v),
                                    np.pi / 2 + turn, 0.002)
        # the cube (turned alike) just uphill of the blocker's uphill side
        surface = to_slope(np.asarray(problem.scene.shape(blocker).surface_cloud(4096).points))
        band = np.abs(surface[:, 1]) < 0.01
        uphill = surface[band, 0].max()
        half = problem.scene.shape("cube").bounds[1][0]
        place_on_surface(problem, qpos, "cube", origin, frame,
                         (uphill + half / np.cos(turn) + gap, 0.0), turn, 0.001)
        b0, _ = pose_of(problem, qpos, blocker)
        data = simulate(problem, qpos, 2.0)
        atoms = atoms_of(problem, data)
        assert on("cube", "slope") in atoms, (u, v, turn)
        assert on(blocker, "slope") in atoms, (u, v, turn)
        b1, _ = pose_of(problem, data.qpos, blocker)
        assert np.linalg.norm(b1 - b0) < 0.025, (u, v, turn)  # it creeps a little


# --------------------------------------------------------------------------- randomisation


def _slots(problem: Problem):
    return envs.get(problem.env).layout(problem.variant, problem.config).slots


def _yaw(quat_wxyz) -> float:
    return float(rot(quat_wxyz).as_euler("ZYX")[0])


ALL_VARIANTS = [(name, v) for name in envs.ALL
                for v in envs.variants(name) + envs.training_variants(name)]


def test_a_procedural_training_object_is_new_every_seed_and_never_evaluated_on():
    """The edge's random_flat is for self-play only: not among the variants the benchmarks
    evaluate on, a new outline for every seed, and still refused when misspelt."""
    assert envs.training_variants("edge") == ("random_flat",)
    assert "random_flat" not in envs.variants("edge")
    a, b = (envs.make("edge", "random_flat", s).scene.shape("random_flat") for s in (1, 2))
    assert not np.allclose(a.mesh.extents, b.mesh.extents)
    with pytest.raises(UnknownNameError, match="random_flat"):
        envs.make("edge", "random_flats", 0)


@pytest.mark.parametrize(("name", "variant"), ALL_VARIANTS)
def test_randomisation_within_bounds(name, variant):
    for seed in range(3):
        problem = envs.make(name, variant, seed)
        for slot in _slots(problem):
            jx, jy = slot.jitter_xy or (problem.config.jitter_xy,) * 2
            jyaw = problem.config.jitter_yaw if slot.jitter_yaw is None else slot.jitter_yaw
            pos, quat = problem.nominal[slot.name]
            xy, yaw = problem.canonical[slot.name]
            assert abs(pos[0] - xy[0]) <= jx + 1e-12
            if slot.edge_inset is None:
                assert abs(pos[1] - xy[1]) <= jy + 1e-12
            else:  # y from the centre of mass's distance inside the table's edge
                com = rot(quat).apply(problem.scene.shape(slot.name).mass_properties[1])
                inset = problem.config.table.y[1] - pos[1] - com[1]
                assert slot.edge_inset[0] - 1e-9 <= inset <= slot.edge_inset[1] + 1e-9
            dyaw = (_yaw(quat) - yaw + np.pi) % (2 * np.pi) - np.pi
            assert abs(dyaw) <= jyaw + 1e-9, (slot.name, dyaw)
            # settling moved nothing far: the initial state is the nominal one, at rest
            settled, _ = pose_of(problem, problem.state.qpos, slot.name)
            assert np.linalg.norm(settled[:2] - pos[:2]) < 0.02, (slot.name, settled, pos)


@pytest.mark.parametrize("name", envs.ALL)
def test_randomisation_reproducible_from_seed(name):
    a, b, c = envs.make(name, seed=3), envs.make(name, seed=3), envs.make(name, seed=4)
    np.testing.assert_array_equal(a.state.qpos, b.state.qpos)
    for k in a.nominal:
        np.testing.assert_array_equal(a.nominal[k][0], b.nominal[k][0])
    assert not np.allclose(a.state.qpos, c.state.qpos)
    assert any(not np.allclose(a.nominal[k][0], c.nominal[k][0]) for k in a.nominal)


# --------------------------------------------------------------------------- abstraction


EXPECTED = {
    "edge": lambda p: {on(p.roles["target"], "table")},
    "hook": lambda p: {on(p.roles["tool"], "table"), on("target", "table")},
    "lever": lambda p: {on("board", "fulcrum"), on("board", "rest"),
                        on(p.roles["weight"], "table")},
    "poke": lambda p: {on(p.roles["tool"], "table"), on("target", "table")},
    "center_of_mass": lambda p: {on(p.roles["object"], "stand")},
    "slope_blocker": lambda p: {on(p.roles["blocker"], "table"), on("cube", "table")},
}


@pytest.mark.parametrize(("name", "variant"), ALL_VARIANTS)
def test_abstraction_of_initial_states(name, variant):
    problem = envs.make(name, variant, 0)
    atoms = abstract(problem.scene, problem.state)[0]
    on_atoms = {a for a in atoms if a.pred is Pred.ON}
    assert on_atoms == EXPECTED[name](problem)
    assert hand_empty() in atoms
    assert not any(a.pred is Pred.HOLDING for a in atoms)


def test_fk_matches_the_simulated_tcp():
    problem = envs.make("hook", "l_stick", 0)
    data = mujoco.MjData(problem.scene.model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(*panda.JOINT_LIMITS.T)
        data.qpos[problem.scene.arm_qpos_adr] = q
        mujoco.mj_kinematics(problem.scene.model, data)
        fk = panda.forward_kinematics_np(q)
        np.testing.assert_allclose(data.site_xpos[problem.scene.tcp_site], fk[:3, 3], atol=1e-6)
        np.testing.assert_allclose(data.site_xmat[problem.scene.tcp_site].reshape(3, 3),
                                   fk[:3, :3], atol=1e-6)


@pytest.mark.parametrize("tool", ("l_stick", "hammer"))
def test_abstraction_holding_after_closing_on_handle(tool):
    """The arm is teleported (IK) so that the open fingers surround the tool's handle; closing
    them gives holding(tool) and no hand-empty."""
    problem = envs.make("hook", tool, 0)
    tpos, trot = pose_of(problem, problem.state.qpos, tool)
    handle = problem.scene.shape(tool).parts[0]
    centre = tpos + trot.apply([-0.06, 0.0, 0.0])  # on the handle, away from the head
    centre[2] = tpos[2] + handle.size[2] * 0.25  # tips 5 mm above the table or more
    across = trot.apply([0.0, 1.0, 0.0])
    across[2] = 0.0
    across /= np.linalg.norm(across)
    down = np.array([0.0, 0.0, -1.0])
    target = np.eye(4)
    target[:3, :3] = np.stack([np.cross(across, down), across, down], axis=1)
    target[:3, 3] = centre
    q = solve_ik(target)
    qpos = problem.state.qpos.copy()
    qpos[problem.scene.arm_qpos_adr] = q
    qpos[problem.scene.finger_qpos_adr] = panda.FINGER_TRAVEL
    assert hand_empty() in abstract(problem.scene, State(qpos, np.zeros(problem.scene.nv)))[0]
    data = simulate(problem, qpos, 0.6, arm=q, fingers=0.0)
    atoms = atoms_of(problem, data)
    assert holding(tool) in atoms
    assert hand_empty() not in atoms
    assert data.qpos[problem.scene.finger_qpos_adr].sum() > 0.015  # closed on the handle


# --------------------------------------------------------------------------- bad input


def test_unknown_environment_names_the_allowed_ones():
    with pytest.raises(UnknownNameError) as exc:
        envs.make("nope")
    assert "nope" in str(exc.value)
    for name in envs.ALL:
        assert name in str(exc.value)


def test_unknown_object_names_the_variants():
    with pytest.raises(UnknownNameError) as exc:
        envs.make("hook", obj="teapot")
    assert "teapot" in str(exc.value)
    for v in envs.variants("hook"):
        assert v in str(exc.value)


@pytest.mark.parametrize("seed", (-1, 1.5, "3", True))
def test_bad_seed_is_a_config_error(seed):
    with pytest.raises(ConfigError, match="non-negative integer"):
        envs.make("hook", seed=seed)
