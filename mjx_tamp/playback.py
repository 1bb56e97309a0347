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


GIF_FPS = 10
"""Frames per second of the plan's GIF: enough to follow a push or a tip."""
GIF_SPEED = 2.0
"""The GIF plays this many times faster than real time: a plan of several steps takes tens
of simulated seconds, most of them arm motion in free space."""
GIF_SIZE = (360, 270)
"""(width, height) of the GIF's frames: the objects stay readable, at a fraction of the bytes
and software-rendering time of 640 x 480."""
KEY_SIZE = (480, 360)
"""(width, height) of each key frame of the PNG strip."""


def render_replay(scene: Scene, replay: Replay, gif: str | Path | None = None,
                  png: str | Path | None = None, fps: int = GIF_FPS,
                  speed: float = GIF_SPEED, size: tuple[int, int] = GIF_SIZE,
                  labels: Sequence[str] | None = None,
                  key_size: tuple[int, int] = KEY_SIZE) -> dict[str, str]:
    """Writes the replay as a GIF and a PNG strip of key frames.

    Args:
        scene: the scene the replay ran in.
        replay: the native replay of a plan (:func:`replay_plan`).
        gif: the GIF's path (None: no GIF).
        png: the key-frame strip's path (None: no PNG): the start and each step's end.
        fps: GIF frames per second.
        speed: how many times faster than real time the GIF plays.
        size: (width, height) of the GIF's frames.
        labels: one caption per step (the step's operator), drawn on its key frame; the
            first frame is captioned "start".
        key_size: (width, height) of each key frame.

    Returns:
        The paths written, under "gif" and "png".
    """
    from PIL import Image

    from mjx_tamp.render import Renderer, caption, save_gif, save_png

    traj = replay.trajectory
    out = {}
    if gif is not None:
        with Renderer(scene, *size, draft=True) as r:
            every = max(1, int(round(speed / (fps * traj.dt))))
            frames = [r.frame(State(q, v)) for q, v in zip(traj.qpos[::every],
                                                           traj.qvel[::every], strict=True)]
        out["gif"] = str(save_gif(frames, gif, fps))
    if png is not None:
        width, height = key_size
        keys = [0] + list(replay.step_ends)
        names = ["start"] + [f"{i}. {n}" for i, n in enumerate(labels or (), 1)]
        with Renderer(scene, width, height) as r:
            ims = [caption(r.frame(State(traj.qpos[i], traj.qvel[i])),
                           names[k] if k < len(names) else f"{k}.") for k, i in enumerate(keys)]
        cols = min(len(ims), 4)
        rows = -(-len(ims) // cols)
        sheet = Image.new("RGB", (cols * width, rows * height), "white")
        for k, im in enumerate(ims):
            sheet.paste(Image.fromarray(im), ((k % cols) * width, (k // cols) * height))
        out["png"] = str(save_png(np.asarray(sheet), png))
    return out
