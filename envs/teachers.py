"""Scripted teachers: each performs its environment's mechanism once on the canonical instance.

A teacher knows the scene it was written for (the canonical poses, the object models) and picks
its parameters by hand: TCP poses for grasps and releases, push lines. It turns them into arm
configurations with the project's batched IK (:func:`mjx_tamp.robot.ik.solve_ik`), builds the basis
operations' controller programs with :mod:`mjx_tamp.sim.operators`, and runs them one after the
other with :func:`mjx_tamp.sim.replay.execute`, which records every control step. The result is a
:class:`~mjx_tamp.sim.recording.Recording`: what a learner sees of the demonstration.

TCP frames follow :mod:`mjx_tamp.robot.panda`: the approach is the TCP frame's +z, the fingers
close along its y axis. Poses are built by :func:`tcp_frame` from an approach and a closing
direction in the world.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import numpy as np
from scipy.spatial.transform import Rotation

import envs
from envs.base import Problem
from mjx_tamp.errors import MjxTampError
from mjx_tamp.geometry import Pose
from mjx_tamp.robot import ik, panda
from mjx_tamp.robot.control import CLOSED
from mjx_tamp.sim import operators as ops
from mjx_tamp.sim.recording import Recording
from mjx_tamp.sim.replay import Trajectory, execute
from mjx_tamp.sim.scene import build_scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import Pred, abstract

IK_CONFIG = ik.IKConfig(restarts=16, iterations=100, chunk=1, seed_first=False)
"""One target per call (teachers chain their solutions), many restarts for hard poses, the
closest of all to the seed (the recorded demonstrations were made so)."""
MAX_JOINT_JUMP = 0.6
"""Largest joint change (rad) between consecutive waypoints of a Cartesian line."""
LINE_STEP = 0.02
"""Spacing (m) of the IK waypoints along a Cartesian line ..."""
LINE_TURN = np.deg2rad(4.0)
"""... and their largest turn (rad)."""
CLEAR_Z = 0.22
"""Height (m) of the TCP for transfers between operations."""
CARRY_TIMING = ops.Timing(speed=0.4)
"""Carrying a held object: slow enough that it does not swing in the pinch."""
TIMING = ops.Timing(approach_speed=0.12)
"""Slow approaches: the position servo lags its reference by about 0.1 s of motion, and the
fingers close the moment the reference arrives; a slow approach keeps them from closing on the
top edge of a low object (which squeezes it away)."""


class TeacherError(MjxTampError):
    """A scripted teacher could not perform its mechanism (unreachable pose, goal not reached)."""


# --------------------------------------------------------------------------- poses and IK


def tcp_frame(approach, close) -> np.ndarray:
    """The TCP rotation (3, 3) with +z along ``approach`` and y along ``close`` (made orthogonal
    to the approach); columns x, y, z."""
    z = np.asarray(approach, np.float64)
    z = z / np.linalg.norm(z)
    y = np.asarray(close, np.float64)
    y = y - (y @ z) * z
    y = y / np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], 1)


def down(yaw: float) -> np.ndarray:
    """A top-down TCP rotation whose x axis points along heading ``yaw`` (as at home, yaw 0);
    the fingers close across the heading."""
    return tcp_frame((0.0, 0.0, -1.0), (np.sin(yaw), -np.cos(yaw), 0.0))


def _wxyz(rot: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(rot).as_quat()
    return np.array([w, x, y, z])


def _solve(pos, rot: np.ndarray, seed: np.ndarray) -> tuple[bool, np.ndarray, float]:
    target = Pose(np.asarray(pos, np.float32)[None], _wxyz(rot).astype(np.float32)[None])
    res = ik.solve_ik(jax.random.PRNGKey(0), target, np.asarray(seed, np.float32), IK_CONFIG)
    return bool(res.ok[0]), np.asarray(res.q[0], np.float64), float(res.pos_err[0])


def flip(rot: np.ndarray) -> np.ndarray:
    """The same grasp with the fingers swapped: rotated by pi about the approach axis."""
    return rot @ np.diag([-1.0, -1.0, 1.0])


def posture(pos) -> np.ndarray:
    """A natural seed (7,) for a TCP at ``pos``: home, with the base turned toward it."""
    q = panda.HOME.copy()
    q[0] = np.arctan2(pos[1], pos[0])
    return q


def ik_pose(pos, rot: np.ndarray, seed: np.ndarray | None = None, symmetric: bool = True
            ) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (7,) placing the TCP at ``pos`` (3,) with rotation ``rot`` (3, 3), nearest
    ``seed`` (7,); with ``symmetric`` the finger-swapped rotation is tried too and the one that
    leaves the wrist (joint 7) the most room to turn either way is kept. Returns (q, the
    rotation used); raises :class:`TeacherError` if unreachable."""
    seed = posture(pos) if seed is None else np.asarray(seed, np.float64)
    best = None
    for r in ((rot, flip(rot)) if symmetric else (rot,)):
        ok, q, err = _solve(pos, r, seed)
        if ok and (best is None or abs(q[6]) < abs(best[0][6])):
            best = (q, r)
    if best is None:
        raise TeacherError(f"no IK solution for the TCP at {np.round(pos, 3).tolist()} "
                           f"(approach {np.round(rot[:, 2], 2).tolist()})")
    return best


def tcp_of(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), rotation (3, 3)) of the TCP for joint angles q (7,)."""
    m = panda.forward_kinematics_np(q)
    return m[:3, 3].copy(), m[:3, :3].copy()


def line(q0: np.ndarray, p1, rot: np.ndarray | None = None, step: float = LINE_STEP
         ) -> np.ndarray:
    """IK waypoints (n, 7) of a straight Cartesian TCP line from the pose of ``q0`` to ``p1``,
    the orientation interpolated to ``rot`` (default: kept); each solution seeds the next."""
    p0, r0 = tcp_of(q0)
    r1 = r0 if rot is None else rot
    n = max(1, int(np.ceil(np.linalg.norm(np.asarray(p1) - p0) / step)),
            int(np.ceil(_angle(r0, r1) / LINE_TURN)))
    rots = Rotation.from_matrix(np.stack([r0, r1]))
    slerp = _slerp(rots, np.linspace(0, 1, n + 1)[1:])
    out, q = [], q0
    for k, s in enumerate(np.linspace(0, 1, n + 1)[1:]):
        p = p0 + s * (np.asarray(p1) - p0)
        # A natural posture keeps the chain from drifting along the arm's redundancy into a
        # joint limit; the previous waypoint's solution is the fallback.
        ok, qn, _ = _solve(p, slerp[k], posture(p))
        if not ok or np.abs(qn - q).max() > MAX_JOINT_JUMP / 2:
            qn, _ = ik_pose(p, slerp[k], q, symmetric=False)
        if np.abs(qn - q).max() > MAX_JOINT_JUMP:
            raise TeacherError(f"the Cartesian line to {np.round(p1, 3).tolist()} jumps "
                               f"{np.abs(qn - q).max():.2f} rad between waypoints")
        out.append(qn)
        q = qn
    return np.stack(out)


def _slerp(rots: Rotation, s: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Slerp

    return Slerp([0.0, 1.0], rots)(s).as_matrix()


# --------------------------------------------------------------------------- running operations


@dataclasses.dataclass(frozen=True, eq=False)
class Run:
    """A demonstration in progress: the problem, the current state and the recorded parts."""

    problem: Problem
    state: State
    parts: tuple[Trajectory, ...] = ()
    calls: tuple[ops.OperatorCall, ...] = ()
    """The operator calls executed, in order (each holds its start state)."""

    @property
    def q(self) -> np.ndarray:
        """The current arm configuration (7,)."""
        q = np.asarray(self.state.qpos)[self.problem.scene.arm_qpos_adr]
        return np.clip(q, panda.JOINT_LIMITS[:, 0], panda.JOINT_LIMITS[:, 1])

    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of object ``name`` now."""
        pos, quat = self.problem.scene.object_pose(np.asarray(self.state.qpos), name)
        w, x, y, z = quat
        return np.array(pos), Rotation.from_quat([x, y, z, w]).as_matrix()

    def atoms(self):
        return abstract(self.problem.scene, self.state)[0]

    def held(self) -> tuple[str, ...]:
        """The objects in the hand now: a move may touch them (the rollouts check this)."""
        return tuple(a.args[0] for a in self.atoms() if a.pred is Pred.HOLDING)


def run_call(run: Run, call: ops.OperatorCall) -> Run:
    """Executes one operator call (batch 1) and appends its trajectory."""
    end, traj = execute(run.problem.scene, run.state, call.program[0],
                        settle_max_s=call.timing.settle_max_s)
    return Run(run.problem, end, run.parts + (traj,), run.calls + (call,))


def transfer(q_from: np.ndarray, p_to, rot: np.ndarray, clear_z: float = CLEAR_Z,
             symmetric: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints (k, 7) from ``q_from`` up to ``clear_z``, across above ``p_to`` (turning to
    ``rot``) and down to ``p_to``. Up and down are straight Cartesian lines. With
    ``symmetric`` (empty hand) the move across is one joint-space step to a natural posture and
    the finger-swapped ``rot`` may be used instead; otherwise (holding something) it is a
    Cartesian line too, so the hand's orientation is controlled all the way and the held object
    does not swing. Returns the waypoints and the rotation used."""
    p0, r0 = tcp_of(q_from)
    up = line(q_from, (p0[0], p0[1], max(p0[2], clear_z)))
    above = np.array([p_to[0], p_to[1], max(p_to[2], clear_z)])
    if symmetric:  # the hand is empty: a joint-space move to a natural posture above
        q_above, r = ik_pose(above, rot, None, True)
        across = q_above[None]
    else:
        r = rot
        across = line(up[-1], above, r)
    down_ = line(across[-1], p_to, r)
    return np.concatenate([up, across, down_]), r


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(a.T @ b).as_rotvec()))


def carry(run: Run, obj: str, pos, rot: np.ndarray, above: float = 0.06,
          clear_z: float = CLEAR_Z, retreat: float = 0.08, retreat_dir=None) -> Run:
    """Carries the held ``obj`` to ``above`` m over its release pose (``pos``, ``rot``) slowly
    (a move), measures how it sits in the hand now, then descends and releases it there (a
    place) and retreats."""
    g = held_pose(run, obj)
    p, r = tcp_for(np.asarray(pos) + np.array([0.0, 0.0, above]), rot, g)
    path, _ = transfer(run.q, p, r, clear_z=clear_z, symmetric=False)
    run = run_call(run, ops.move(run.problem.scene, run.state, path[None], CLOSED, run.held(),
                                 timing=CARRY_TIMING))
    g = held_pose(run, obj)
    p, r = tcp_for(pos, rot, g)
    return place(run, obj, line(run.q, p, r), retreat, retreat_dir)


def grasp(run: Run, obj: str, pos, rot: np.ndarray, pre: float = 0.08, lift: float = 0.08,
          lift_dir=(0.0, 0.0, 1.0), clear_z: float = CLEAR_Z, pre_dir=None) -> Run:
    """Grasps ``obj`` with the TCP at ``pos`` (3,) and rotation ``rot``: transfer to ``pre`` m
    back along the approach (or ``pre`` m along ``pre_dir``, the world direction from the grasp
    to the pre-grasp), approach, close, lift ``lift`` m along ``lift_dir``."""
    pos = np.asarray(pos, np.float64)
    away = -rot[:, 2] if pre_dir is None else np.asarray(pre_dir, np.float64)
    pre_pos = pos + pre * away / np.linalg.norm(away)
    path, r = transfer(run.q, pre_pos, rot, clear_z)
    q_grasp = line(path[-1], pos, r)[-1]
    q_lift = line(q_grasp, pos + lift * np.asarray(lift_dir))[-1]
    call = ops.grasp(run.problem.scene, run.state, obj, path[None], q_grasp[None], q_lift[None],
                     timing=TIMING)
    return run_call(run, call)


def place(run: Run, obj: str, path: np.ndarray, retreat: float = 0.08,
          retreat_dir=None) -> Run:
    """Carries the held ``obj`` along ``path`` (k, 7) (its last waypoint releases), opens and
    retreats ``retreat`` m along ``retreat_dir`` (default: back along the approach)."""
    p, r = tcp_of(path[-1])
    d = -r[:, 2] if retreat_dir is None else np.asarray(retreat_dir, np.float64)
    q_back = line(path[-1], p + retreat * d)[-1]
    call = ops.place(run.problem.scene, run.state, obj, path[None], q_back[None], timing=TIMING)
    return run_call(run, call)


def push(run: Run, path: np.ndarray, push_path: np.ndarray, grip: float, touch) -> Run:
    call = ops.push(run.problem.scene, run.state, path[None], push_path[None], grip, touch)
    return run_call(run, call)


def move(run: Run, path: np.ndarray, grip: float) -> Run:
    return run_call(run, ops.move(run.problem.scene, run.state, path[None], grip, run.held()))


def held_pose(run: Run, obj: str) -> np.ndarray:
    """The held object's pose in the TCP frame (4, 4), read from the current state."""
    p, r = run.pose(obj)
    t, rt = tcp_of(run.q)
    m = np.eye(4)
    m[:3, :3] = rt.T @ r
    m[:3, 3] = rt.T @ (p - t)
    return m


def tcp_for(obj_pos, obj_rot: np.ndarray, grip_in_tcp: np.ndarray) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """The TCP pose that puts the held object at (``obj_pos``, ``obj_rot``) given its pose in
    the TCP frame (4, 4)."""
    rt = obj_rot @ grip_in_tcp[:3, :3].T
    return np.asarray(obj_pos) - rt @ grip_in_tcp[:3, 3], rt


# --------------------------------------------------------------------------- the teachers


def canonical_problem(name: str, gains: panda.Gains | None = None) -> Problem:
    """Environment ``name``'s canonical instance: default object variant, seed 0, no jitter;
    with ``gains`` its scene is rebuilt with those servo gains (same bodies, same state)."""
    env = envs.get(name)
    config = dataclasses.replace(env.default_config(), jitter_xy=0.0, jitter_yaw=0.0)
    problem = env.make(None, 0, config)
    if gains is None or gains == problem.scene.spec.gains:
        return problem
    scene = build_scene(dataclasses.replace(problem.scene.spec, gains=gains))
    return dataclasses.replace(problem, scene=scene)


SIDE_INSET = 0.035
"""How far (m) a side grasp of a thin object reaches in past its rim."""


def teach_edge(run: Run) -> Run:
    """Push the plate toward +y with the closed gripper until its centre is 2.5 cm from the
    table edge (overhang 7.5 cm), then grasp the overhang from the side: approach along +x, the
    fingers closing across the plate's thickness."""
    from envs.edge import EDGE_Y

    obj = run.problem.variant
    radius = float(run.problem.scene.shape(obj).bounds[1][0])
    (cx, cy, cz), _ = run.pose(obj)
    rot = tcp_frame((0.0, 0.0, -1.0), (1.0, 0.0, 0.0))  # fingers side by side along x
    face = panda.FINGER_HALF[0]  # the fingers' half thickness along the push
    z = 0.009  # fingertips 4 mm above the table, on the plate's rim
    start = np.array([cx, cy - radius - face - 0.02, z])
    goal_cy = EDGE_Y - 0.025
    end = np.array([cx, goal_cy - radius - face, z])
    path, r = transfer(run.q, start, rot)
    run = push(run, path, line(path[-1], end, r), CLOSED, (obj,))
    (cx, cy, cz), _ = run.pose(obj)
    y = EDGE_Y + 0.035  # the fingers and the hand clear the table edge beside the overhang
    half = np.sqrt(max(radius ** 2 - (y - cy) ** 2, 0.0))
    if half < 0.03:
        raise TeacherError(f"the {obj} overhangs the edge by only {cy + radius - EDGE_Y:.3f} m")
    pos = np.array([cx - half + SIDE_INSET, y, cz])
    return grasp(run, obj, pos, tcp_frame((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), lift=0.06)


def teach_center_of_mass(run: Run) -> Run:
    """Grasp the plate's near rim from the side (approach +x, fingers across its thickness),
    carry it over the block and release it centred, 4 mm above the block's top."""
    from envs.center_of_mass import BLOCK_HALF, BLOCK_XY

    obj = run.problem.variant
    radius = float(run.problem.scene.shape(obj).bounds[1][0])
    thick = float(run.problem.scene.shape(obj).bounds[1][2])
    (cx, cy, cz), _ = run.pose(obj)
    side = tcp_frame((1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    run = grasp(run, obj, (cx - radius + SIDE_INSET, cy, cz), side, lift=0.06)
    _, r_obj = run.pose(obj)
    target = np.array([BLOCK_XY[0], BLOCK_XY[1], 2 * BLOCK_HALF[2] + thick + 0.004])
    return carry(run, obj, target, Rotation.from_euler("z", _yaw(r_obj)).as_matrix(),
                 above=0.04, clear_z=target[2] + 0.04)

def _yaw(rot: np.ndarray) -> float:
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def carry_to(run: Run, obj: str, pos, yaw: float, via_z: float = CLEAR_Z) -> np.ndarray:
    """Waypoints (k, 7) carrying the held ``obj`` (as it sits in the hand now) over and down to
    its pose (``pos``, level at heading ``yaw``)."""
    g = held_pose(run, obj)
    p, r = tcp_for(pos, Rotation.from_euler("z", yaw).as_matrix(), g)
    return transfer(run.q, p, r, clear_z=via_z, symmetric=False)[0]


HOOK_GRASP_X = -0.12
"""Where the teacher holds the L-stick's handle (m along it from the tool's origin, 4 cm from
its end): far enough back to reach behind the target, but 16 cm from the tool's centre of mass,
where the pinch does not hold the tool level in the air (lifted, it tilts in the fingers). The
tool is therefore slid on the table, its handle's end lifted ``HOOK_LIFT``."""
HOOK_PITCH = np.deg2rad(10.0)
"""The approach leans this far forward (about the closing axis): it extends the arm's reach."""
HOOK_PULL = 0.25
HOOK_LIFT = 0.008
"""The tool slides with its handle's end this high (m): pressed onto the table, it drags hard
enough to slip in the hand."""


def pitched(yaw: float, pitch: float) -> np.ndarray:
    """A TCP rotation pointing down, leaning ``pitch`` forward toward heading ``yaw``, the
    fingers closing across that heading (:func:`down` for ``pitch`` 0)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return tcp_frame((np.sin(pitch) * c, np.sin(pitch) * s, -np.cos(pitch)), (s, -c, 0.0))


def slide(q0: np.ndarray, run: Run, obj: str, waypoints) -> np.ndarray:
    """IK waypoints (k, 7) sliding the held ``obj`` (as it sits in the hand now) through object
    poses ``waypoints`` [(pos (3,), yaw), ...] in straight Cartesian lines."""
    g = held_pose(run, obj)
    out, q = [], q0
    for pos, yaw in waypoints:
        p, r = tcp_for(pos, Rotation.from_euler("z", yaw).as_matrix(), g)
        seg = line(q, p, r)
        out.append(seg)
        q = seg[-1]
    return np.concatenate(out)


def teach_hook(run: Run) -> Run:
    """Grasp the L-stick's handle near its end (from above, leaning 10 degrees forward) and slide
    the tool on the table: along its axis until the hook is beside the target, 1 cm past its far
    face, then sideways until the hook's middle is level with the target, then 25 cm back toward
    the robot, dragging the target along. Slide the tool 5 cm back out along its axis (off the
    target) and let go of it on the table, then grasp the target from above, the fingers closing
    along x. The pinch lets the tool slip a little as it drags, so every slide is computed from
    the tool's pose in the hand measured just before it."""
    tool = run.problem.variant
    (tx, ty, tz), _ = run.pose("target")
    (sx, sy, sz), r_tool = run.pose(tool)
    yaw0 = _yaw(r_tool)
    grip_at = np.array([sx, sy, sz]) + r_tool @ np.array([HOOK_GRASP_X, 0.0, 0.0])
    run = grasp(run, tool, grip_at, pitched(yaw0, HOOK_PITCH), lift=0.004)
    # The hook piece's inner face (local x 0.136) 1 cm behind the target's far face; the
    # middle of the hook (local y 0.069) level with the target.
    half = float(run.problem.scene.shape("target").bounds[1][0])
    z = sz + HOOK_LIFT
    behind = np.array([tx + half + 0.01 - 0.136, ty - 0.069, z])
    beside = np.array([behind[0], min(sy, ty - half - 0.14), z])
    run = move(run, slide(run.q, run, tool, [(beside, yaw0)]), CLOSED)
    path = slide(run.q, run, tool, [(behind, 0.0)])
    pull = slide(path[-1], run, tool, [(behind - np.array([HOOK_PULL, 0.0, 0.0]), 0.0)])
    run = push(run, path, pull, CLOSED, (tool,))
    (ox, oy, oz), r_now = run.pose(tool)
    yaw = _yaw(r_now)
    out = np.array([ox, oy, z]) + r_now @ np.array([0.05, 0.0, 0.0])
    run = place(run, tool, slide(run.q, run, tool, [(out, yaw)]), retreat=0.08,
                retreat_dir=(0.0, 0.0, 1.0))
    (tx, ty, tz), r_t = run.pose("target")
    return grasp(run, "target", (tx, ty, tz + 0.005), down(_yaw(r_t) + np.pi / 2), lift=0.08)

def teach_poke(run: Run) -> Run:
    """Grasp the stick from above 3 cm from its end and slide it on the table, turning it a
    quarter turn, until it lies along the tunnel's axis with its tip 2 cm short of the near
    mouth; push it in along the axis until the target's centre is 5 cm past the far mouth; slide
    the stick back out of the tunnel and let go of it on the table; grasp the target from above
    beyond the far mouth, the fingers closing across the tunnel's axis."""
    from envs.poke import INNER, TUNNEL_XY

    tool = run.problem.variant
    lo, hi = run.problem.scene.shape(tool).bounds
    (sx, sy, sz), r_tool = run.pose(tool)
    (tx, ty, tz), _ = run.pose("target")
    half = float(run.problem.scene.shape("target").bounds[1][0])
    back = float(lo[0]) + 0.03  # the grasp, in the tool's frame
    reach = float(hi[0]) - back  # grasp to tip
    grip_at = np.array([sx, sy, sz]) + r_tool @ np.array([back, 0.0, 0.0])
    run = grasp(run, tool, grip_at, down(_yaw(r_tool)), lift=0.004)
    z = sz + 0.004
    mouth = TUNNEL_XY[1] - INNER[1]
    far = TUNNEL_XY[1] + INNER[1]
    # The tool's origin sits -back from the grasp along the tool's axis (+y once turned).
    start = np.array([tx, mouth - 0.02 - reach - back, z])
    run = move(run, slide(run.q, run, tool, [(start, np.pi / 2)]), CLOSED)
    tip_end = far + 0.05 - half  # the target's centre 5 cm past the far mouth
    path = slide(run.q, run, tool, [(start, np.pi / 2)])
    (ox, oy, oz), _ = run.pose(tool)
    pushed = slide(path[-1], run, tool, [(np.array([tx, oy + tip_end - (oy + float(hi[0])),
                                                    z]), np.pi / 2)])
    run = push(run, path, pushed, CLOSED, (tool,))
    (ox, oy, oz), r_now = run.pose(tool)
    out = np.array([ox, mouth - 0.03 - float(hi[0]), z])
    run = place(run, tool, slide(run.q, run, tool, [(out, _yaw(r_now))]), retreat=0.08,
                retreat_dir=(0.0, 0.0, 1.0))
    (tx, ty, tz), r_t = run.pose("target")
    return grasp(run, "target", (tx, ty, tz + 0.005), down(_yaw(r_t) + np.pi / 2), lift=0.08)


def teach_slope_blocker(run: Run) -> Run:
    """Grasp the stick at its middle from above, turn it across the slope and release it on the
    slope's lower part (4 cm up from the low edge), tilted with the plank; grasp the cube from
    above and release it on the slope 4 mm uphill of the stick, tilted with the plank."""
    from envs.slope_blocker import SLOPE_DEG, SLOPE_HALF, SLOPE_XY, slope_centre_z

    blocker = run.problem.variant
    a = np.deg2rad(SLOPE_DEG)
    tilt = Rotation.from_euler("y", -a).as_matrix()  # the plank's frame: rises toward +x
    top = np.array([SLOPE_XY[0], SLOPE_XY[1], slope_centre_z()]) + tilt @ np.array(
        [0.0, 0.0, SLOPE_HALF[2]])

    def on_slope(u: float, height: float) -> np.ndarray:
        """The point ``u`` m uphill of the plank's centre and ``height`` above its surface."""
        return top + tilt @ np.array([u, 0.0, height])

    (bx, by, bz), r_b = run.pose(blocker)
    run = grasp(run, blocker, (bx, by, bz), down(_yaw(r_b)), lift=0.08)
    b_half = run.problem.scene.shape(blocker).bounds[1]
    u_b = -SLOPE_HALF[0] + 0.04 + b_half[1]
    pose_b = on_slope(u_b, b_half[2] + 0.003)
    run = carry(run, blocker, pose_b, tilt @ Rotation.from_euler("z", np.pi / 2).as_matrix(),
                above=0.05)
    (cx, cy, cz), r_c = run.pose("cube")
    c_half = float(run.problem.scene.shape("cube").bounds[1][0])
    run = grasp(run, "cube", (cx, cy, cz + 0.005), down(_yaw(r_c)), lift=0.08)
    (bx, by, bz), _ = run.pose(blocker)
    u_now = float((tilt.T @ (np.array([bx, by, bz]) - top))[0])
    pose_c = on_slope(u_now + b_half[1] + 0.004 + c_half, c_half + 0.003)
    pose_c[1] = by
    return carry(run, "cube", pose_c, tilt, above=0.05)


LEVER_WEIGHT_INSET = 0.03
"""The teacher releases the weight with its footprint this far (m) inside the board's far end."""
LEVER_INSET = 0.02
"""The TCP this far (m) inside the lifted near end, on the board's mid-plane: the fingers (5 cm
long) pinch the end across the board's thickness, the hand clear of it."""


def teach_lever(run: Run) -> Run:
    """Grasp the weight from above and release it, level with the board, 5 mm above its far
    part (its footprint 3 cm inside the far end); the board tips onto the stop and its near end
    rises 11 cm. Grasp the near end across the board's thickness: the fingers close along the
    board's normal, approaching along the board from its near side (tilted down with it, which
    keeps the hand, 20 cm long along the closing axis, above the table), and lift it 3 cm."""
    weight = run.problem.variant
    (wx, wy, wz), r_w = run.pose(weight)
    run = grasp(run, weight, (wx, wy, wz), down(_yaw(r_w)), lift=0.1)
    (bx, by, bz), r_b = run.pose("board")
    hx, _, hz = run.problem.scene.shape("board").bounds[1]
    w_lo, w_hi = run.problem.scene.shape(weight).bounds
    centre = np.array([bx, by, bz]) + r_b @ np.array(
        [hx - LEVER_WEIGHT_INSET - w_hi[0], 0.0, hz])
    centre = centre + r_b[:, 2] * (0.005 - w_lo[2])
    run = carry(run, weight, centre, r_b, above=0.05, retreat=0.1, retreat_dir=(0.0, 0.0, 1.0))
    (bx, by, bz), r_b = run.pose("board")
    near = np.array([bx, by, bz]) + r_b @ np.array([-hx + LEVER_INSET, 0.0, 0.0])
    # The tilted approach is out of reach high above the pre-grasp: go there directly.
    return grasp(run, "board", near, tcp_frame(r_b[:, 0], r_b[:, 2]), pre=0.08, lift=0.03,
                 clear_z=0.0)


TEACHERS: dict[str, Callable[[Run], Run]] = {
    "edge": teach_edge,
    "center_of_mass": teach_center_of_mass,
    "hook": teach_hook,
    "lever": teach_lever,
    "poke": teach_poke,
    "slope_blocker": teach_slope_blocker,
}


def to_recording(run: Run) -> Recording:
    """The whole run as a float32 recording with header {env, variant, seed, jitter: 0}."""
    traj = Trajectory.concatenate(list(run.parts))
    p = run.problem
    head = {"env": p.env, "variant": p.variant, "seed": p.seed, "jitter": 0}
    if p.scene.spec.gains != panda.Gains():
        head["gains"] = dataclasses.asdict(p.scene.spec.gains)
    return Recording(traj.qpos.astype(np.float32), traj.qvel.astype(np.float32),
                     traj.grip.astype(np.float32), traj.dt, head)


def demonstrate(name: str, gains: panda.Gains | None = None) -> tuple[Recording, Run]:
    """Runs environment ``name``'s teacher on its canonical instance (with the project's servo
    gains, or ``gains``: a recording names non-default gains in its header); raises
    :class:`TeacherError` unless the final state satisfies the goal."""
    problem = canonical_problem(name, gains)
    run = TEACHERS[name](Run(problem, problem.state))
    atoms = run.atoms()
    if not problem.goal <= atoms:
        missing = sorted(str(a) for a in problem.goal - atoms)
        raise TeacherError(f"{name}: the teacher's run ends without {', '.join(missing)}; "
                           f"final atoms: {sorted(str(a) for a in atoms)}")
    return to_recording(run), run
