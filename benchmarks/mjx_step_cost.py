"""One MJX step per collision model: the collision functions MJX runs (geom pairs per function
group), the contacts it solves for, and the seconds of one unbatched step, for the native scene's
collisions and each MJX collision model (``rollout.MJX_COLLISION``), and with contacts disabled.

The step is a ``lax.scan`` of ``mjx.step`` from the environment's initial state, the arm holding
home, with the model a closure constant (as ``tests/test_sim_agreement.py``), best of five timed
runs. Rows (env, collision_model, groups, pairs, ncon, step_ms, compile_s) are appended to
benchmarks/results/mjx_step_cost.jsonl.

    python benchmarks/mjx_step_cost.py [--envs hook,center_of_mass] [--models native,pairs]
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import mjx  # noqa: E402
from mujoco.mjx._src import collision_driver  # noqa: E402

import envs  # noqa: E402
from mjx_tamp.robot import panda  # noqa: E402
from mjx_tamp.sim import rollout as ro  # noqa: E402

try:
    from benchmarks import rows as log  # noqa: E402
except ModuleNotFoundError:  # run as a file
    import rows as log  # noqa: E402

OUT = log.RESULTS / "mjx_step_cost.jsonl"
STEPS = 200


def step_cost(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[float, float]:
    """(seconds per step, compile seconds) of an unbatched MJX step of ``model``."""
    mx = mjx.put_model(model)
    ctrl = np.r_[panda.HOME, panda.FINGER_TRAVEL, panda.FINGER_TRAVEL].astype(np.float32)
    dx = mjx.make_data(mx).replace(qpos=np.asarray(qpos, np.float32), ctrl=ctrl)

    def run(d):
        return jax.lax.scan(lambda d, _: (mjx.step(mx, d), None), d, None, length=STEPS)[0]

    t0 = time.perf_counter()
    f = jax.jit(run).lower(dx).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(f(dx))
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        jax.block_until_ready(f(dx))
        best = min(best, (time.perf_counter() - t0) / STEPS)
    return best, compile_s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", default="hook,center_of_mass")
    ap.add_argument("--models", default="native,pairs_box,pairs_uncapped,pairs,no_contacts")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args(argv)
    command = shlex.join(["python", "benchmarks/mjx_step_cost.py",
                          *(sys.argv[1:] if argv is None else argv)])
    for env in args.envs.split(","):
        p = envs.make(env, None, 0)
        for name in args.models.split(","):
            if name == "no_contacts":
                model = mujoco.MjModel.from_xml_string(p.scene.xml)
                model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
            else:
                mc = ro.collision_of(p.scene, ro.SimSettings(mjx_collision=name))
                model = p.scene.model if mc is None else mc.model
            groups = {} if name == "no_contacts" else collision_driver._geom_groups(model)
            ncon = 0 if name == "no_contacts" else len(collision_driver.make_condim(model))
            per_step, compile_s = step_cost(model, p.state.qpos)
            row = log.append(args.out, {
                "env": env, "collision_model": name, "groups": len(groups),
                "pairs": sum(len(v) for v in groups.values()), "ncon": ncon,
                "functions": sorted({"-".join(mujoco.mjtGeom(t).name[7:].lower()
                                              for t in k.types) for k in groups}),
                "step_ms": round(per_step * 1e3, 4), "compile_s": round(compile_s, 1),
                "steps": STEPS, "command": command})
            print(f"{env:15s} {name:15s} groups {row['groups']:2d} pairs {row['pairs']:3d} "
                  f"contacts {ncon:4d}  step {row['step_ms']:.3f} ms", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
