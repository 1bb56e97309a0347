"""Sequential native execution of one controller program, recording every control step.

The batched backends return end states only; replaying a chosen plan (validation, GIFs,
demonstrations) needs the whole trajectory. :func:`execute` steps native MuJoCo through one
:class:`~mjx_tamp.robot.control.Program` and then lets the scene settle ("briefly dynamic"), with
the same rest test as the rollout backends.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from mjx_tamp.robot.control import Program, reference_ctrl
from mjx_tamp.sim.rollout import BLOCK_STEPS, Limits, _at_rest, _consts, physics_model
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """States at each control step: ``qpos`` (T, nq), ``qvel`` (T, nv), finger command (T,)."""

    qpos: np.ndarray
    qvel: np.ndarray
    grip: np.ndarray
    dt: float

    def __len__(self) -> int:
        return len(self.qpos)

    @staticmethod
    def concatenate(parts: list[Trajectory]) -> Trajectory:
        return Trajectory(np.concatenate([p.qpos for p in parts]),
                          np.concatenate([p.qvel for p in parts]),
                          np.concatenate([p.grip for p in parts]), parts[0].dt)


def execute(scene: Scene, state: State, program: Program, settle_max_s: float = 1.0,
            limits: Limits = Limits(), data: mujoco.MjData | None = None,
            n_steps: int | None = None) -> tuple[State, Trajectory]:
    """Runs ``program`` (unbatched: q (W, 7), t (W,), grip (W,)) from ``state`` in native MuJoCo,
    then holds the last command until the objects rest or ``settle_max_s`` passes; with
    ``n_steps``, exactly that many control steps (to reproduce a rollout step for step)."""
    m = physics_model(scene)
    d = data or mujoco.MjData(m)
    d.qpos[:] = np.asarray(state.qpos, np.float64)
    d.qvel[:] = np.asarray(state.qvel, np.float64)
    mujoco.mj_forward(m, d)
    dt = float(m.opt.timestep)
    end = float(np.asarray(program.end))
    n_motion = int(np.ceil(end / dt))
    n_max = n_motion + int(np.ceil(settle_max_s / dt)) if n_steps is None else int(n_steps)
    consts = _consts(scene, limits)  # the rollout backends' rest test, not a copy of it
    qs, vs, gs = [], [], []
    was_rest = False
    for i in range(n_max):
        ctrl = reference_ctrl(program, i * dt)
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d)
        qs.append(d.qpos.copy())
        vs.append(d.qvel.copy())
        gs.append(float(ctrl[-1]))
        if n_steps is None and i % BLOCK_STEPS == BLOCK_STEPS - 1:
            # the backends' rule: at rest at two consecutive block ends after the motion
            rest_now = i + 1 >= n_motion and bool(_at_rest(consts, limits, d.qvel, np))
            if rest_now and was_rest:
                break
            was_rest = rest_now
        if not np.all(np.isfinite(d.qpos)):
            break
    traj = Trajectory(np.array(qs), np.array(vs), np.array(gs), dt)
    return State(traj.qpos[-1].copy(), traj.qvel[-1].copy()), traj
