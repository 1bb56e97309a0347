"""From sampled slot values to executable operator batches (the "cheap checks" stage).

For one ground basis operator and a batch of particle states, :func:`propose` draws candidates
from the operator's slot samplers (generic or learned: anything satisfying the Sampler protocol),
turns them into TCP poses, solves IK for every configuration the operator needs, checks the
free-motion path to its first configuration for arm collisions, and returns the surviving
candidates as one :class:`~mjx_tamp.sim.operators.OperatorCall` ready for the rollout backend,
with the index of the particle each came from and what it cost.

Poses: ``g`` is the TCP pose in the grasped object's frame; approach is the TCP's +z axis.
- grasp(o): pre-grasp backs off ``Motion.approach`` along -z of the grasp TCP; lift raises the
  TCP by ``Motion.lift`` in the world.
- place(o, s): the object's placement pose (from P) raised by ``Motion.release_gap``; the TCP
  there is that pose composed with the current ``g``; pre-place is ``Motion.lift`` above it; the
  retreat backs off ``Motion.approach`` along -z.
- move-with-contact(t, x, s) / push(x, s): the contact pose of the tool (or TCP) from C; the
  pre-contact TCP backs off ``Motion.backoff`` against the push direction, then a straight push
  of ``backoff + d``, d ~ U[0.05, 0.25] m, through IK waypoints; the gripper then goes back
  ``Motion.push_retreat`` along the line (a held tool stays where the push left it).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping

import jax
import numpy as np
from scipy.spatial.transform import Rotation

from mjx_tamp import keys
from mjx_tamp.geometry import Pose
from mjx_tamp.robot import ik, panda
from mjx_tamp.robot.collision import CollisionChecker
from mjx_tamp.robot.control import CLOSED
from mjx_tamp.robot.ik import IKConfig
from mjx_tamp.samplers.base import SampleCounter, Sampler
from mjx_tamp.samplers.trajectory import PushConfig, sample_push
from mjx_tamp.sim import operators
from mjx_tamp.sim.collision import make_checker
from mjx_tamp.sim.scene import GRIPPER, Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic.operators import GroundOp, OpKind, SlotKind, basis_schemas, ground_op


@dataclasses.dataclass(frozen=True)
class Motion:
    """Offsets (m) of the approach, lift, release and push back-off motions, and path settings."""

    approach: float = 0.08
    lift: float = 0.10
    release_gap: float = 0.01
    backoff: float = 0.03
    # A gripper push ends by going back this far along its line: fingers left on what they
    # pushed make the empty hand seem to prop it up, and the push fails its check even with the
    # object moved as it should.
    push_retreat: float = 0.03
    # A held tool's push ends by going back along its line to where it began, at the free-motion
    # speed: otherwise a poke leaves the stick in the tunnel, from where no placement of it
    # passes the straight path check.
    tool_retreat: bool = True
    path_waypoints: int = 8
    path_resolution: float = 0.05  # rad of the largest joint change between collision checks
    push: PushConfig = PushConfig()
    # The seed first, then 8 restarts for its misses: 8 suffice for the reachable targets the
    # seed misses, and in planning most misses are unreachable anyway (every restart of theirs
    # is wasted), so more restarts cost time for nothing.
    ik: IKConfig = IKConfig(restarts=8)
    # Configurations near one already solved (pre-grasp, lift, retreat, push waypoints) start
    # from it and use the seed alone: where that seed misses, another restart practically
    # never succeeds.
    follow_ik: IKConfig = IKConfig(restarts=1, iterations=30)


@dataclasses.dataclass(frozen=True, eq=False)
class Proposal:
    """Candidates of one operator that passed the cheap checks.

    ``call`` holds M samples; ``parent`` (M,) the particle each came from; ``stats`` counts
    drawn / rejected-by-sampler / rejected-by-IK / rejected-by-path candidates; ``values`` the
    sampled slot values (M, ...) per slot kind, for learning and the plan record; ``times`` the
    seconds spent drawing (``sample_s``), in IK (``ik_s``, with the builder's pose math) and
    checking paths (``path_s``).
    """

    call: operators.OperatorCall | None
    parent: np.ndarray
    values: dict[str, np.ndarray]
    stats: dict[str, int]
    times: dict[str, float] = dataclasses.field(default_factory=dict)


def roles_of(op: GroundOp) -> dict[str, str]:
    """The sampler role names bound by a ground basis operator."""
    b = op.binding
    name = op.schema.name
    if name == "grasp":
        return {"object": b["?o"]}
    if name == "place":
        return {"object": b["?o"], "support": b["?s"]}
    if name == "move-with-contact":
        return {"tool": b["?tool"], "target": b["?target"], "support": b["?support"]}
    if name == "push":
        return {"tool": GRIPPER, "target": b["?target"], "support": b["?support"]}
    raise ValueError(f"no samplers for operator {name}")


def _flat(tree, idx):
    return jax.tree_util.tree_map(lambda x: np.asarray(x).reshape((-1,) + x.shape[2:])[idx], tree)


def _pose_np(p: Pose) -> Pose:
    """``p`` in NumPy float32: its pose math then runs on the host without compiling."""
    return Pose(np.asarray(p.pos, np.float32), np.asarray(p.quat, np.float32))


def _offset(p: Pose, local: np.ndarray | None = None, world: np.ndarray | None = None) -> Pose:
    """``p`` moved by ``local`` (in its own frame) and then ``world`` (in the world)."""
    pos = p.pos
    if local is not None:
        pos = pos + p.rotate(np.broadcast_to(np.asarray(local, np.float32), pos.shape))
    if world is not None:
        pos = pos + np.asarray(world, np.float32)
    return Pose(pos, p.quat)


_AWAY = -10.0
"""Height (m) an object put away for a check is moved to: far below the table, out of reach."""
SCORED_POOL = 32
"""Candidates solved for IK per round where a scorer ranks them (else 4 x those rolled out)."""


class Proposer:
    """Builds proposals for one scene; holds the collision checker and compiled IK shapes."""

    def __init__(self, scene: Scene, checker_scene: Scene, motion: Motion = Motion()):
        self.scene = scene
        self.motion = motion
        self._arm_scene = checker_scene
        self._checkers: dict[tuple[str, ...], CollisionChecker] = {}

    def _checker(self, allowed: tuple[str, ...]) -> CollisionChecker:
        if allowed not in self._checkers:
            self._checkers[allowed] = make_checker(self.scene, self.scene.initial_qpos(),
                                                   allowed, self._arm_scene)
        return self._checkers[allowed]

    def _ik(self, key, target: Pose, seed: np.ndarray, follow: bool = False
            ) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.motion.follow_ik if follow else self.motion.ik
        res = ik.solve_ik(key, _pose_np(target), seed, cfg, self.scene.spec.robot_base)
        q = np.clip(np.asarray(res.q, np.float64), *panda.JOINT_LIMITS.T)
        return q, np.asarray(res.ok)

    def _paths(self, qpos: np.ndarray, q0: np.ndarray, q1: np.ndarray,
               allowed: tuple[str, ...], fingers: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Straight joint paths (M, W, 7) from q0 to q1 and whether each is collision-free
        (with the fingers at ``fingers`` when the program commands them so from the start)."""
        checker = self._checker(allowed)
        if fingers is not None:
            qpos = qpos.copy()
            qpos[:, self.scene.finger_qpos_adr] = fingers
        w = self.motion.path_waypoints
        paths = np.linspace(q0, q1, w, axis=1)
        ok = np.zeros(len(q0), bool)
        for i in range(len(q0)):
            checker.qpos[:] = qpos[i]
            ok[i] = checker.path_free(paths[i], self.motion.path_resolution)
        return paths, ok

    def propose(self, key: jax.Array, op: GroundOp, states: State,
                samplers: Mapping[SlotKind, Sampler], counter: SampleCounter,
                max_out: int) -> Proposal:
        """Up to ``max_out`` candidates for ``op`` from the particles ``states`` (N,)."""
        name = op.schema.name
        roles = roles_of(op)
        sampler = samplers[slot_of(op)]
        k_s, k_ik, k_push = keys.split(key, 3)
        t0 = time.perf_counter()
        samples = counter.draw(sampler, k_s, self.scene, roles, states)
        valid = np.asarray(samples.valid)
        n_states, n_cand = valid.shape
        stats = {"drawn": int(valid.size), "sampler_rejected": int((~valid).sum()),
                 "ik_rejected": 0, "path_rejected": 0}
        times = {"sample_s": time.perf_counter() - t0, "ik_s": 0.0, "path_s": 0.0}
        flat = np.flatnonzero(valid.reshape(-1))
        if len(flat):  # beyond the arm's span no IK can succeed: not worth an IK slot
            near = self._within_span(op, roles, _flat(samples.params, flat), states,
                                     flat // n_cand)
            stats["ik_rejected"] = int((~near).sum())
            flat = flat[near]
        scored = bool(getattr(sampler, "scored", False))
        # a scored sampler's candidates are ranked after IK: give the ranking a pool to rank
        width = min(max(4 * max_out, SCORED_POOL if scored else 0), valid.size)
        if len(flat) > width:  # IK and path checks only for as many as could be used
            seed = int(jax.random.randint(k_s, (), 0, 2**30))
            flat = np.sort(np.random.default_rng(seed).choice(flat, width, replace=False))
        if len(flat) == 0:
            return Proposal(None, flat, {}, stats, times)
        # Padded to a power of two (>= 8): few shapes to compile, few duplicates to solve IK for.
        width = ik.padded_size(len(flat), width)
        real = np.arange(width) < len(flat)
        flat = np.resize(flat, width)
        parent = flat // n_cand
        qpos = np.asarray(states.qpos)[parent]
        qvel = np.asarray(states.qvel)[parent]
        q_now = self._arm_joints(qpos)
        params = _flat(samples.params, flat)
        build = {"grasp": self._grasp, "place": self._place,
                 "move-with-contact": self._contact, "push": self._contact}[name]
        t1 = time.perf_counter()
        call_args, ok, values, allowed = build(k_ik, k_push, op, roles, params, qpos,
                                                      q_now)
        times["ik_s"] = time.perf_counter() - t1
        ok = ok & real
        stats["ik_rejected"] += int((real & ~ok).sum())
        keep = np.flatnonzero(ok)
        if len(keep) == 0:
            return Proposal(None, parent[:0], {}, stats, times)
        if scored:  # the best first, and paths planned for no more than could be used
            (vals,) = values.values()
            s = np.asarray(sampler.score(self.scene, roles, qpos[keep], vals[keep]), np.float64)
            keep = keep[np.argsort(-np.nan_to_num(s, nan=-np.inf), kind="stable")[:2 * max_out]]
        t2 = time.perf_counter()
        paths, free = self._paths(qpos[keep], q_now[keep], call_args["first"][keep], allowed,
                                  call_args.get("fingers"))
        times["path_s"] = time.perf_counter() - t2
        stats["path_rejected"] = int((~free).sum())
        keep = keep[free][:max_out]
        paths = paths[free][:max_out]
        if len(keep) == 0:
            return Proposal(None, parent[:0], {}, stats, times)
        start = State(qpos[keep], qvel[keep])
        call = call_args["make"](start, paths, keep)
        return Proposal(call, parent[keep], {k: v[keep] for k, v in values.items()}, stats,
                        times)

    def graspable(self, key: jax.Array, state: State, objects, sampler: Sampler,
                  particles: int = 64) -> tuple[str, ...]:
        """The ``objects`` of which some grasp drawn by ``sampler`` in ``state`` (one state)
        passes the cheap checks (sampler validity, IK, approach path)."""
        states = State(np.repeat(np.asarray(state.qpos)[None], particles, 0),
                       np.repeat(np.asarray(state.qvel)[None], particles, 0))
        grasp = basis_schemas()["grasp"]
        out = []
        for i, obj in enumerate(objects):
            prop = self.propose(keys.fold_in(key, i), ground_op(grasp, (obj,)), states,
                                {SlotKind.GRASP: sampler}, SampleCounter(), particles)
            if prop.call is not None:
                out.append(obj)
        return tuple(out)

    def graspable_in(self, key: jax.Array, states: State, obj: str, sampler: Sampler,
                     home: np.ndarray, held: tuple[str, ...] = ()) -> np.ndarray:
        """Per state (M,), whether some grasp of ``obj`` drawn by ``sampler`` passes the cheap
        checks once the hand is free: the arm at ``home`` and the ``held`` objects (a tool,
        to be put down first) taken out of the scene."""
        qpos = np.array(states.qpos, np.float64)
        qpos[:, self.scene.arm_qpos_adr] = home
        qpos[:, self.scene.finger_qpos_adr] = panda.FINGER_TRAVEL
        for name in held:
            adr = self.scene.object_qpos_adr[self.scene.object_index(name)]
            qpos[:, adr:adr + 3] = (0.0, 0.0, _AWAY)
        free = State(qpos, np.zeros_like(np.asarray(states.qvel)))
        grasp = ground_op(basis_schemas()["grasp"], (obj,))
        prop = self.propose(key, grasp, free, {SlotKind.GRASP: sampler}, SampleCounter(),
                            len(qpos) * getattr(sampler, "n", 8))
        out = np.zeros(len(qpos), bool)
        out[np.asarray(prop.parent, int)] = True
        return out

    def _within_span(self, op: GroundOp, roles, params, states: State, parent: np.ndarray
                     ) -> np.ndarray:
        """(M,) whether each candidate's main TCP pose (at the grasp, the release, the contact)
        lies within :data:`panda.SPAN` of the shoulder; ``parent`` (M,) indexes ``states``.
        In numpy: M varies from call to call, and JAX would compile for every new M."""
        name = op.schema.name
        qpos = np.asarray(states.qpos, np.float64)

        def rot(quat):
            return Rotation.from_quat(np.asarray(quat, np.float64).reshape(-1, 4),
                                      scalar_first=True)

        if name == "grasp":
            pos, quat = self.scene.object_pose(qpos[parent], roles["object"])
            tcp = pos + rot(quat).apply(np.asarray(params.tcp.pos, np.float64))
        else:
            held = roles["object"] if name == "place" else roles.get("tool", GRIPPER)
            tcp = np.asarray(params.world.pos, np.float64)
            if name == "place":
                tcp = tcp + [0.0, 0.0, self.motion.release_gap]
            if held != GRIPPER:  # the current grasp (the TCP in the held object's frame)
                local = np.asarray(self._held_grasp(qpos, self._arm_joints(qpos), held).pos,
                                   np.float64)
                tcp = tcp + rot(params.world.quat).apply(local[parent])
        shoulder = np.asarray(self.scene.spec.robot_base, np.float64) + [0, 0, panda.SHOULDER_Z]
        return np.linalg.norm(tcp - shoulder, axis=-1) <= panda.SPAN

    # -- one builder per operator: (args for the call, ok mask, slot values, allowed bodies) --

    def _grasp(self, k_ik, _k, op, roles, params, qpos, q_now):
        obj = roles["object"]
        g = _pose_np(params.tcp)
        pos, quat = self.scene.object_pose(qpos, obj)
        tcp = Pose(np.asarray(pos, np.float32), np.asarray(quat, np.float32)) @ g
        m = self.motion
        k1, k2, k3 = keys.split(k_ik, 3)
        q_g, ok_g = self._ik(k1, tcp, q_now)
        q_pre, ok_p = self._ik(k2, _offset(tcp, local=np.array([0, 0, -m.approach])), q_g, True)
        q_lift, ok_l = self._ik(k3, _offset(tcp, world=np.array([0, 0, m.lift])), q_g, True)
        ok = ok_g & ok_p & ok_l
        values = {"grasp": np.concatenate([np.asarray(g.pos), np.asarray(g.quat)], -1)}

        def make(start, paths, keep):
            return operators.grasp(self.scene, start, obj, paths, q_g[keep], q_lift[keep])

        return ({"first": q_pre, "make": make}, ok, values, (obj,))

    def _arm_joints(self, qpos: np.ndarray) -> np.ndarray:
        """(N, 7) arm joint positions of ``qpos`` (N, nq), clipped to the joint limits:
        simulated joints can sit a hair beyond their (soft) limits."""
        return np.clip(qpos[:, self.scene.arm_qpos_adr], *panda.JOINT_LIMITS.T)

    def _held_grasp(self, qpos, q_now, obj) -> Pose:
        """The TCP pose in ``obj``'s frame for each state (the current grasp)."""
        tcp = ik.fk_pose(np.asarray(q_now, np.float32), self.scene.spec.robot_base)
        pos, quat = self.scene.object_pose(qpos, obj)
        return Pose(np.asarray(pos, np.float32), np.asarray(quat, np.float32)).inverse() @ tcp

    def _place(self, k_ik, _k, op, roles, params, qpos, q_now):
        obj = roles["object"]
        m = self.motion
        g = self._held_grasp(qpos, q_now, obj)
        world = _pose_np(params.world)
        tcp = _offset(world, world=np.array([0, 0, m.release_gap])) @ g
        k1, k2, k3 = keys.split(k_ik, 3)
        q_rel, ok_r = self._ik(k1, tcp, q_now)
        q_pre, ok_p = self._ik(k2, _offset(tcp, world=np.array([0, 0, m.lift])), q_rel, True)
        q_ret, ok_t = self._ik(k3, _offset(tcp, local=np.array([0, 0, -m.approach])), q_rel,
                               True)
        ok = ok_r & ok_p & ok_t
        rel = np.concatenate([np.asarray(params.pose.pos), np.asarray(params.pose.quat)], -1)

        def make(start, paths, keep):
            path = np.concatenate([paths, q_rel[keep][:, None]], 1)
            return operators.place(self.scene, start, obj, path, q_ret[keep])

        return ({"first": q_pre, "make": make}, ok, {"placement": rel}, (obj,))

    def _contact(self, k_ik, k_push, op, roles, params, qpos, q_now):
        tool, target = roles["tool"], roles["target"]
        m = self.motion
        world = _pose_np(params.world)
        direction = -np.asarray(params.n2_world, np.float64)
        direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
        tcp = world if tool == GRIPPER else world @ self._held_grasp(qpos, q_now, tool)
        pre = _offset(tcp, world=-m.backoff * direction)
        q_pre, ok_p = self._ik(k_ik, pre, q_now)
        lo, hi = m.push.distance
        cfg = dataclasses.replace(m.push, distance=(lo + m.backoff, hi + m.backoff))
        chosen = None if params.distance is None else np.asarray(params.distance) + m.backoff
        push, ok_push = sample_push(k_push, q_pre, _pose_np(pre), direction, cfg,
                                    self.scene.spec.robot_base, chosen)
        ok = ok_p & np.asarray(ok_push)
        q_push = np.clip(np.asarray(push.q, np.float64), *panda.JOINT_LIMITS.T)
        rel = np.concatenate([np.asarray(params.pose.pos), np.asarray(params.pose.quat),
                              direction, np.asarray(push.distance)[:, None] - m.backoff], -1)
        touch = (target,) if tool == GRIPPER else (tool, target)
        back, fast = None, False
        if tool == GRIPPER and m.push_retreat > 0:  # the waypoint push_retreat back on the line
            k = q_push.shape[1] - 1
            dist = np.maximum(np.asarray(push.distance, np.float64), 1e-6)
            idx = np.clip(k - np.ceil(m.push_retreat * k / dist).astype(int), 0, k)
            back = q_push[np.arange(len(q_push)), idx][:, None]
        elif tool != GRIPPER and m.tool_retreat:  # the push line's waypoints in reverse
            back, fast = q_push[:, -2::-1], True

        def make(start, paths, keep):
            return operators.push(self.scene, start, paths, q_push[keep], grip=CLOSED,
                                  touch=touch, retreat=None if back is None else back[keep],
                                  fast_retreat=fast)

        allowed = (target,) if tool == GRIPPER else (tool,)
        fingers = 0.0 if tool == GRIPPER else None  # the push closes the empty gripper first
        return ({"first": q_pre, "make": make, "fingers": fingers}, ok, {"contact": rel}, allowed)


def slot_of(op: GroundOp) -> SlotKind:
    return SlotKind.GRASP if op.schema.kind is OpKind.GRASP else (
        SlotKind.PLACEMENT if op.schema.kind is OpKind.PLACE else SlotKind.CONTACT)
