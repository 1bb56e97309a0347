"""Foundation fact: every environment x object variant compiles for native MuJoCo and for MJX,
its initial state is at rest in both (1 s of simulation moves no object more than 2 mm), and the
two trajectories agree within 3 mm.

Both use the model the rollouts use (:func:`mjx_tamp.sim.rollout.mjx_model` with the default
:class:`~mjx_tamp.sim.rollout.SimSettings`, i.e. the scene's own solver and contact settings).
MJX runs one AOT-compiled ``lax.scan`` of
``mjx.step`` per variant with the model as a closure constant (as a jit argument a plain
unbatched step costs far more, and stepping ``jax.jit(mjx.step)(mx, d)`` from Python more
still). The first variant of each environment is compared in every run; the
others are checked natively and for MJX model conversion, and their MJX trajectories only with
``MJX_TAMP_ALL_VARIANTS=1``. Per-variant compile time and one-step costs are printed
(``pytest -s``).
"""

import time

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import envs
from mjx_tamp.robot import panda
from mjx_tamp.sim.rollout import SimSettings, _spec, mjx_model

SECONDS = 1.0
REST_MM = 2.0
AGREE_MM = 3.0


CASES = [(e, v) for e in envs.ALL for v in envs.variants(e)]
FIRST = {e: envs.variants(e)[0] for e in envs.ALL}


def _ctrl(scene) -> np.ndarray:
    return np.r_[panda.HOME, panda.FINGER_TRAVEL, panda.FINGER_TRAVEL]


def check_variant(env: str, variant: str) -> None:
    p = envs.make(env, variant, 0)
    sc = p.scene
    settings = SimSettings()
    model = _spec(sc, settings).compile()
    dt = model.opt.timestep
    n = int(round(SECONDS / dt))
    adr = sc.object_qpos_adr[:, None] + np.arange(3)

    d = mujoco.MjData(model)
    d.qpos[:] = p.state.qpos
    d.ctrl[:] = _ctrl(sc)
    t0 = time.perf_counter()
    nat = []
    for _ in range(n):
        mujoco.mj_step(model, d)
        nat.append(d.qpos[adr].copy())
    nat_step = (time.perf_counter() - t0) / n
    nat = np.array(nat)

    mx = mjx_model(sc, settings)
    dx = mjx.make_data(mx).replace(qpos=np.asarray(p.state.qpos, np.float32),
                                   ctrl=_ctrl(sc).astype(np.float32))

    def run(d):  # the model as a closure constant: as a jit argument each step costs far more
        def body(d, _):
            d = mjx.step(mx, d)
            return d, d.qpos[adr]

        return jax.lax.scan(body, d, None, length=n)[1]

    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(dx).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    traj = np.asarray(jax.block_until_ready(compiled(dx)))
    mjx_step_s = (time.perf_counter() - t0) / n
    start = p.state.qpos[adr]
    moved_nat = np.linalg.norm(nat - start, axis=-1).max() * 1e3
    moved_mjx = np.linalg.norm(traj - start, axis=-1).max() * 1e3
    agree = np.abs(traj - nat).max() * 1e3
    print(f"\n{env}/{variant}: MJX compile {compile_s:.1f} s, step MJX "
          f"{mjx_step_s * 1e3:.2f} ms vs native {nat_step * 1e3:.3f} ms; moved native "
          f"{moved_nat:.3f} mm, MJX {moved_mjx:.3f} mm; MJX - native {agree:.3f} mm")
    assert moved_nat < REST_MM, f"{env}/{variant}: native objects moved {moved_nat:.2f} mm"
    assert moved_mjx < REST_MM, f"{env}/{variant}: MJX objects moved {moved_mjx:.2f} mm"
    assert agree < AGREE_MM, f"{env}/{variant}: MJX and native differ by {agree:.2f} mm"


@pytest.mark.parametrize("env", list(FIRST))
def test_first_variant_rests_and_agrees(env):
    check_variant(env, FIRST[env])


@pytest.mark.parametrize("env,variant", [c for c in CASES if FIRST[c[0]] != c[1]])
def test_every_other_variant_compiles_for_mjx_and_rests(env, variant):
    """The other variants: MJX accepts the model and native MuJoCo keeps it at rest. Their MJX
    trajectories (a long MJX compile each) are compared by the slow test below."""
    p = envs.make(env, variant, 0)
    mx = mjx_model(p.scene, SimSettings())
    assert mx.ngeom == p.scene.collision_model().model.ngeom
    model = _spec(p.scene, SimSettings()).compile()
    d = mujoco.MjData(model)
    d.qpos[:] = p.state.qpos
    d.ctrl[:] = _ctrl(p.scene)
    adr = p.scene.object_qpos_adr[:, None] + np.arange(3)
    for _ in range(int(round(SECONDS / model.opt.timestep))):
        mujoco.mj_step(model, d)
    moved = np.linalg.norm(d.qpos[adr] - p.state.qpos[adr], axis=-1).max() * 1e3
    assert moved < REST_MM, f"{env}/{variant}: moved {moved:.2f} mm"


@pytest.mark.slow
@pytest.mark.skipif("MJX_TAMP_ALL_VARIANTS" not in __import__("os").environ,
                    reason="16 MJX compiles (~10 min): set MJX_TAMP_ALL_VARIANTS=1")
@pytest.mark.parametrize("env,variant", [c for c in CASES if FIRST[c[0]] != c[1]])
def test_every_other_variant_rests_and_agrees(env, variant):
    check_variant(env, variant)
