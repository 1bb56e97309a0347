"""The batched rollout evaluator: operator programs, both backends, failure reasons, atoms.

All operator kinds of one environment share one MJX compile (chunk 4, programs padded to 8
waypoints), held by the module-scoped ``runs`` fixture; the hand-written parameters come from a
small least-squares IK on ``forward_kinematics_np``.
"""

import logging

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

import envs
from mjx_tamp.errors import ParameterError, UnknownNameError
from mjx_tamp.robot import HOME, JOINT_LIMITS, forward_kinematics_np
from mjx_tamp.robot.control import CLOSED, OPEN, Program, reference, reference_ctrl
from mjx_tamp.sim import operators as ops
from mjx_tamp.sim.replay import execute
from mjx_tamp.sim.rollout import Backend, Reason, choose_backend, native_rollout, rollout
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import hand_empty, holding, on

CHUNK = 4
POS_TOL = 0.02  # m: MJX (float32) vs native end positions of objects, grasped ones included


def down(yaw: float) -> np.ndarray:
    """A TCP orientation pointing down whose closing (y) axis is the object's y at ``yaw``."""
    x = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([x, np.cross(z, x), z], 1)


def ik(pos, rot, q0=HOME) -> np.ndarray:
    def res(q):
        t = forward_kinematics_np(q)
        return np.concatenate([(t[:3, 3] - pos) * 10, (t[:3, :3] - rot).ravel()])

    r = least_squares(res, q0, bounds=(JOINT_LIMITS[:, 0] + 1e-3, JOINT_LIMITS[:, 1] - 1e-3))
    assert np.linalg.norm(forward_kinematics_np(r.x)[:3, 3] - pos) < 1e-3
    return r.x


def tool_frame(problem, name):
    pos, quat = problem.scene.object_pose(problem.state.qpos, name)
    w, x, y, z = quat
    return pos, Rotation.from_quat([x, y, z, w]).as_euler("xyz")[2]


def batch(state: State, b: int) -> State:
    return State(np.repeat(np.asarray(state.qpos)[None], b, 0),
                 np.repeat(np.asarray(state.qvel)[None], b, 0))


@pytest.fixture(scope="module")
def hook():
    return envs.make("hook", "l_stick", 0)


@pytest.fixture(scope="module")
def calls(hook):
    """Hand-written calls of every operator kind on the hook env's L-stick (batch 2 each)."""
    sc, tool = hook.scene, "l_stick"
    pos, yaw = tool_frame(hook, tool)
    rot = down(yaw)
    qg = ik(pos, rot)
    qpre = ik(pos + [0, 0, 0.10], rot, qg)
    qlift = ik(pos + [0, 0, 0.15], rot, qg)
    air = pos + [0.0, -0.12, 0.0]  # 12 cm beside the handle: closes on air
    qair = ik(air, rot, qg)
    qair_pre = ik(air + [0, 0, 0.10], rot, qair)
    start = batch(hook.state, 2)
    out = {
        "grasp": ops.grasp(sc, start, tool, qpre[None, None], qg[None], qlift[None]),
        "grasp_air": ops.grasp(sc, start, tool, qair_pre[None, None], qair[None],
                               ik(air + [0, 0, 0.15], rot, qair)[None]),
        "move": ops.move(sc, start, np.stack([qpre, qlift])[None]),
    }
    # Push: the closed fingers sweep the handle 6 cm along the world's +y (its side facing -y).
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    z = pos[2] + 0.007
    p0 = pos - 0.09 * side
    p0[2] = z
    q0 = ik(p0 + [0, 0, 0.08], rot, qg)
    q1 = ik(p0, rot, q0)
    line = [ik(p0 + s * side, rot, q1) for s in (0.05, 0.09, 0.13)]
    out["push"] = ops.push(sc, start, np.stack([q0, q1])[None], np.stack(line)[None],
                           grip=CLOSED, touch=(tool,), timing=ops.Timing(push_speed=0.1))
    out["side"] = side
    return out


@pytest.fixture(scope="module")
def runs(hook, calls):
    """Every call on both backends (one MJX compile for all)."""
    res = {}
    for name in ("grasp", "grasp_air", "move", "push"):
        for be in ("mujoco", "mjx"):
            res[name, be] = rollout(hook.scene, calls[name], backend=be, chunk=CHUNK)
    # Place: from the end of the good grasp, lower the stick to 3 cm above the table, release.
    grasped = res["grasp", "mujoco"].state
    pos, yaw = tool_frame(hook, "l_stick")
    rot = down(yaw)
    qrel = ik(pos + [0.0, 0.06, 0.03], rot)
    qret = ik(pos + [0.0, 0.06, 0.15], rot, qrel)
    place = ops.place(hook.scene, grasped, "l_stick", qrel[None, None], qret[None])
    for be in ("mujoco", "mjx"):
        res["place", be] = rollout(hook.scene, place, backend=be, chunk=CHUNK)
    return res


def test_reference_interpolates_and_holds():
    q = np.stack([np.zeros(7), np.ones(7), np.ones(7)])
    prog = Program(q, np.array([0.0, 1.0, 1.0]), np.array([OPEN, CLOSED, CLOSED]), np.array(1.0))
    arm, fingers = reference(prog, np.array([-0.5, 0.25, 1.0, 3.0]))
    np.testing.assert_allclose(arm[:, 0], [0.0, 0.25, 1.0, 1.0])
    np.testing.assert_allclose(fingers[:, 0], [OPEN, OPEN, CLOSED, CLOSED])
    import jax.numpy as jnp

    jprog = Program(*(jnp.asarray(a) for a in (q, prog.t, prog.grip, prog.end)))
    np.testing.assert_allclose(np.asarray(reference_ctrl(jprog, 0.25, jnp)),
                               reference_ctrl(prog, 0.25), atol=1e-6)


def test_programs_are_padded_to_a_bucket(calls):
    for name in ("grasp", "move", "push"):
        prog = calls[name].program
        assert prog.q.shape[1] % ops.WAYPOINT_BUCKET == 0
        assert np.all(np.diff(prog.t, axis=1) >= 0)


def test_invalid_parameters_raise_before_compiling(hook):
    sc, start = hook.scene, batch(hook.state, 2)
    with pytest.raises(ParameterError, match="shape"):
        ops.move(sc, start, np.zeros((2, 3, 6)))
    bad = np.tile(HOME, (2, 1, 1))
    bad[1, 0, 3] = 0.5  # joint4 must stay below -0.0698
    with pytest.raises(ParameterError, match="joint4 .* outside its limits"):
        ops.move(sc, start, bad)
    with pytest.raises(ParameterError, match="batch size 3"):
        ops.grasp(sc, start, "l_stick", np.tile(HOME, (3, 1, 1)), np.tile(HOME, (3, 1)),
                  np.tile(HOME, (3, 1)))
    with pytest.raises(ParameterError, match="finger positions"):
        ops.move(sc, start, HOME[None, None], grip=0.2)
    with pytest.raises(UnknownNameError):
        ops.grasp(sc, start, "teapot", HOME[None, None], HOME[None], HOME[None])
    with pytest.raises(UnknownNameError):
        rollout(sc, ops.move(sc, start, HOME[None, None]), backend="cuda")


def test_auto_picks_native_on_cpu_and_says_why(caplog):
    b, why = choose_backend("auto")
    assert b is Backend.MUJOCO and "CPU" in why
    assert choose_backend("mjx")[0] is Backend.MJX


@pytest.mark.parametrize("backend", ["mujoco", "mjx"])
def test_good_grasp_holds_and_air_grasp_does_not(runs, backend):
    good, air = runs["grasp", backend], runs["grasp_air", backend]
    assert good.ok.all(), good.reasons()
    assert all(holding("l_stick") in a for a in good.atoms)
    assert all(holding("l_stick") not in a and hand_empty() in a for a in air.atoms)
    z = good.state.qpos[:, good_adr(runs) + 2]
    assert np.all(z > 0.1)  # lifted


def good_adr(runs):
    return 0  # l_stick is the first object: qpos 0..6


@pytest.mark.parametrize("backend", ["mujoco", "mjx"])
def test_push_moves_the_object_in_the_push_direction(hook, calls, runs, backend):
    r = runs["push", backend]
    assert r.ok.all(), r.reasons()
    before, _ = hook.scene.object_pose(hook.state.qpos, "l_stick")
    after, _ = hook.scene.object_pose(r.state.qpos, "l_stick")
    shift = after - before
    along = shift @ calls["side"]
    assert np.all(along > 0.015), along
    assert np.all(np.abs(shift[:, 2]) < 0.01)


@pytest.mark.parametrize("backend", ["mujoco", "mjx"])
def test_release_above_the_table_ends_on_it(runs, backend):
    r = runs["place", backend]
    assert r.ok.all() and r.settled.all(), r.reasons()
    for a in r.atoms:
        assert on("l_stick", "table") in a and hand_empty() in a, sorted(map(str, a))


@pytest.mark.parametrize("name", ["grasp", "grasp_air", "move", "push", "place"])
def test_backends_agree_on_end_states_and_atoms(hook, runs, name):
    nat, mjx_ = runs[name, "mujoco"], runs[name, "mjx"]
    np.testing.assert_array_equal(nat.reason, mjx_.reason)
    for obj in hook.scene.object_names:
        a, _ = hook.scene.object_pose(nat.state.qpos, obj)
        b, _ = hook.scene.object_pose(mjx_.state.qpos, obj)
        assert np.abs(a - b).max() < POS_TOL, (obj, a, b)
    key = ("holding", "hand-empty", "on")
    for x, y in zip(nat.atoms, mjx_.atoms, strict=True):
        fx = {a for a in x if a.pred.value in key}
        fy = {a for a in y if a.pred.value in key}
        assert fx == fy


@pytest.mark.parametrize("backend", ["mujoco", "mjx"])
def test_nan_sample_fails_alone(hook, calls, runs, backend):
    call = calls["move"]
    qvel = call.start.qvel.copy()
    qvel[1, 0] = np.nan  # sample 1 of the chunk
    nan_call = ops.OperatorCall(call.kind, State(call.start.qpos, qvel), call.program,
                                call.touch, call.obj, call.timing)
    r = rollout(hook.scene, nan_call, backend=backend, chunk=CHUNK)
    clean = runs["move", backend]
    assert r.reasons()[1] is Reason.NONFINITE and not r.ok[1]
    assert r.ok[0] and np.all(np.isfinite(r.state.qpos[0]))
    np.testing.assert_allclose(r.state.qpos[0], clean.state.qpos[0], atol=1e-6)


def test_finished_samples_leave_the_rollout_and_the_rest_end_as_before(hook, calls):
    """Rolled out in pieces, a sample that failed early leaves the batch, and every sample ends
    bit for bit as in one piece over the whole horizon (each piece starts from the warm start
    its sample's last step left) and as a sequential replay of it."""
    sc = hook.scene
    pos, yaw = tool_frame(hook, "l_stick")
    q_low = ik(pos + [0.0, -0.15, -0.02], down(yaw))  # into the table: collides early
    q_air = ik(pos + [0.0, -0.15, 0.20], down(yaw))
    mixed = ops.move(sc, batch(hook.state, 3), np.stack([q_air, q_low, q_air])[:, None])
    for call in (calls["push"], calls["grasp"], mixed):
        one = native_rollout(sc, call, piece_s=None, progress=False)
        pieced = native_rollout(sc, call, progress=False)
        for field in ("reason", "settled", "steps"):
            np.testing.assert_array_equal(getattr(pieced, field), getattr(one, field))
        np.testing.assert_array_equal(pieced.state.qpos, one.state.qpos)
        np.testing.assert_array_equal(pieced.state.qvel, one.state.qvel)
        for j in np.flatnonzero(pieced.ok):
            end, _ = execute(sc, State(call.start.qpos[j], call.start.qvel[j]),
                             call.program[j], call.timing.settle_max_s,
                             n_steps=int(pieced.steps[j]))
            np.testing.assert_array_equal(end.qpos, pieced.state.qpos[j])
            np.testing.assert_array_equal(end.qvel, pieced.state.qvel[j])
    assert pieced.reasons()[1] is Reason.ARM_COLLISION and pieced.ok[[0, 2]].all()
    assert pieced.sim_steps < one.sim_steps


def test_leaving_the_workspace_is_a_failure_reason(hook):
    qpos = batch(hook.state, 2).qpos.copy()
    adr = hook.scene.object_qpos_adr[1]
    qpos[1, adr + 2] = -0.5  # the target below the table's edge: fell off
    call = ops.move(hook.scene, State(qpos, np.zeros((2, hook.scene.nv))), HOME[None, None])
    r = rollout(hook.scene, call, backend="mujoco")
    assert r.reasons()[1] is Reason.LEFT_WORKSPACE and r.ok[0]


def test_gripper_driven_into_the_table_is_a_collision(hook, calls):
    pos, yaw = tool_frame(hook, "l_stick")
    q_low = ik(pos + [0.0, -0.15, -0.02], down(yaw))  # 2 cm below the table top
    call = ops.move(hook.scene, batch(hook.state, 1), q_low[None, None])
    r = rollout(hook.scene, call, backend="mujoco")
    assert r.reasons() == [Reason.ARM_COLLISION]


def test_rollout_logs_the_auto_choice(hook, calls, caplog):
    with caplog.at_level(logging.INFO, logger="mjx_tamp.sim.rollout"):
        r = rollout(hook.scene, calls["move"], backend="auto")
    assert r.backend is Backend.MUJOCO
    assert any("rollout backend: mujoco" in m for m in caplog.messages)


@pytest.mark.slow
def test_4096_samples_in_one_mjx_call(hook):
    timing = ops.Timing(hold_s=0.0, settle_max_s=0.1)  # two rest tests: the shortest settle
    start = batch(hook.state, 4096)
    q = np.asarray(hook.state.qpos)[hook.scene.arm_qpos_adr]
    call = ops.move(hook.scene, start, q[None, None], timing=timing)
    r = rollout(hook.scene, call, backend="mjx", chunk=1024, progress=False)
    assert r.state.qpos.shape == (4096, hook.scene.nq)
    assert r.ok.all(), np.unique(r.reason, return_counts=True)
