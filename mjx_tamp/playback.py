"""Replaying a plan in native MuJoCo: validation, and its GIF and key-frame PNG.

:func:`replay_plan` executes the plan's controller programs one after another from the initial
state (:func:`mjx_tamp.sim.replay.execute`, which settles after each), so the goal check is made on
an independent simulation of the whole plan, not on the rollouts the search kept.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mjx_tamp.robot import panda
from mjx_tamp.sim import operators as ops
from mjx_tamp.sim.replay import Trajectory, execute
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import Atom, Pred, abstract, hand_empty, leaning_on_hand

ARM_AWAY_SETTLE_S = 2.0
"""How long (s, at most) the scene may settle once the arm is gone (:func:`without_the_arm`)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Replay:
    """The replayed plan: the whole trajectory, where each step ended, and the end atoms."""

    trajectory: Trajectory
    step_ends: list[int]
    end_state: State
    atoms: frozenset[Atom]
    leaning: tuple[str, ...] = ()
    """Objects touching the empty hand at the end (:func:`~mjx_tamp.symbolic.leaning_on_hand`)."""
    stands: bool = True
    """With the hand empty at the end: the scene keeps its ``on`` atoms once the arm is gone
    (:func:`stands_without_the_arm`)."""

    def reaches(self, goal: frozenset[Atom]) -> bool:
        """The goal holds at the end, and not only because the robot props something up."""
        return goal <= self.atoms and not self.leaning and self.stands


def without_the_arm(scene: Scene, state: State, settle_max_s: float = ARM_AWAY_SETTLE_S
                    ) -> State:
    """The state after the arm is moved home at once (whatever it propped up is let go; the
    objects keep their velocities) and the scene has settled again (up to ``settle_max_s``)."""
    qpos = np.array(state.qpos, np.float64)
    qpos[scene.arm_qpos_adr] = panda.HOME
    qvel = np.zeros(scene.nv)
    for adr in scene.object_qvel_adr:
        qvel[adr:adr + 6] = np.asarray(state.qvel)[adr:adr + 6]
    call = ops.move(scene, State(qpos[None], qvel[None]), panda.HOME[None, None])
    end, _ = execute(scene, State(qpos, qvel), call.program[0], settle_max_s=settle_max_s)
    return end


def stands_without_the_arm(scene: Scene, state: State, atoms: frozenset[Atom]) -> bool:
    """Whether a hand-empty state (its ``atoms``) keeps every ``on`` atom once the arm is gone:
    an object the arm holds up (a cube that crept against the wrist on a slope after release,
    with no contact at the moment of the check) does not rest by itself. True when the hand is
    not empty (the arm is meant to hold something then)."""
    if hand_empty() not in atoms:
        return True
    resting = {a for a in atoms if a.pred is Pred.ON}
    return resting <= abstract(scene, without_the_arm(scene, state))[0]


def replay_plan(scene: Scene, init: State, steps: Sequence, settle_max_s: float = 1.0,
                exact: bool = True) -> Replay:
    """Runs every step's ``program`` in order from ``init`` (native MuJoCo). With ``exact``,
    each step runs for the control steps its rollout took, so a plan found with the native
    backend replays identically; otherwise each step settles by the rest test."""
    state = State(np.asarray(init.qpos, np.float64), np.asarray(init.qvel, np.float64))
    parts, ends, total = [], [], 0
    for step in steps:
        state, traj = execute(scene, state, step.program, settle_max_s,
                              n_steps=step.steps if exact else None)
        parts.append(traj)
        total += len(traj)
        ends.append(total - 1)
    traj = Trajectory.concatenate(parts) if parts else Trajectory(
        state.qpos[None], state.qvel[None], np.zeros(1), float(scene.model.opt.timestep))
    atoms = abstract(scene, state)[0]
    return Replay(traj, ends, state, atoms, leaning_on_hand(atoms, scene.object_names),
                  stands_without_the_arm(scene, state, atoms))


def render_replay(scene: Scene, replay: Replay, gif: str | Path | None = None,
                  png: str | Path | None = None, fps: int = 20, width: int = 480,
                  height: int = 360) -> dict[str, str]:
    """Writes a GIF at ``fps`` (real time) and a PNG strip of the start and each step's end."""
    from PIL import Image

    from mjx_tamp.render import Renderer, save_gif, save_png

    traj = replay.trajectory
    out = {}
    with Renderer(scene, width, height) as r:
        if gif is not None:
            every = max(1, int(round(1.0 / (fps * traj.dt))))
            frames = [r.frame(State(q, v)) for q, v in zip(traj.qpos[::every],
                                                           traj.qvel[::every], strict=True)]
            out["gif"] = str(save_gif(frames, gif, fps))
        if png is not None:
            keys = [0] + list(replay.step_ends)
            ims = [Image.fromarray(r.frame(State(traj.qpos[i], traj.qvel[i]))) for i in keys]
            cols = min(len(ims), 4)
            rows = -(-len(ims) // cols)
            sheet = Image.new("RGB", (cols * width, rows * height), "white")
            for k, im in enumerate(ims):
                sheet.paste(im, ((k % cols) * width, (k // cols) * height))
            out["png"] = str(save_png(np.asarray(sheet), png))
    return out
