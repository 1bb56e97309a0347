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

from mjx_tamp.sim.replay import Trajectory, execute
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import Atom, abstract, leaning_on_hand


@dataclasses.dataclass(frozen=True, eq=False)
class Replay:
    """The replayed plan: the whole trajectory, where each step ended, and the end atoms."""

    trajectory: Trajectory
    step_ends: list[int]
    end_state: State
    atoms: frozenset[Atom]
    leaning: tuple[str, ...] = ()
    """Objects touching the empty hand at the end (:func:`~mjx_tamp.symbolic.leaning_on_hand`)."""

    def reaches(self, goal: frozenset[Atom]) -> bool:
        """The goal holds at the end, and not only because the empty hand props something up."""
        return goal <= self.atoms and not self.leaning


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
    return Replay(traj, ends, state, atoms, leaning_on_hand(atoms, scene.object_names))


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
