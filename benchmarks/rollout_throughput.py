"""Rollout throughput: per environment its most contact-heavy operator (move-with-contact: the
closed gripper sweeps the environment's main object sideways), batch sizes 1 ... 4096, native
MuJoCo and MJX backends.

Rows: env, operator, backend, batch, rollouts_per_s, steps_per_s (simulated control steps of the
real samples per second), compile_s (MJX: cold = a fresh persistent cache, warm = a recompile
with JAX's in-memory caches cleared, served by the persistent cache; native: 0), peak_rss_mb (the
process's peak so far).
Appends every row, with its settings, to benchmarks/results/rollout_throughput.jsonl as soon
as it is measured, and prints a table.

    python benchmarks/rollout_throughput.py [--quick] [--envs hook,edge] [--mjx-max-batch 256]

MJX runs chunks of ``--mjx-chunk`` samples (default 16; a smaller batch runs in one padded chunk,
so one compile per environment serves every batch size). On a CPU-only machine MJX is the slow
path: its batches are capped at ``--mjx-max-batch`` to keep the full run under 15 minutes.
"""

from __future__ import annotations

import argparse
import os
import resource
import shlex
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

import envs  # noqa: E402
from mjx_tamp.robot import HOME, JOINT_LIMITS, forward_kinematics_np  # noqa: E402
from mjx_tamp.robot.control import CLOSED  # noqa: E402
from mjx_tamp.sim import operators as ops  # noqa: E402
from mjx_tamp.sim import rollout as ro  # noqa: E402
from mjx_tamp.sim.state import State  # noqa: E402

try:
    from benchmarks import rows as log  # noqa: E402
except ModuleNotFoundError:  # run as a file: python benchmarks/rollout_throughput.py
    import rows as log  # noqa: E402

ROLE = {"edge": "target", "hook": "tool", "lever": "weight", "poke": "tool",
        "center_of_mass": "object", "slope_blocker": "blocker"}
BATCHES = (1, 16, 64, 256, 1024, 4096)
QUICK = (1, 16, 64)
OUT = log.RESULTS / "rollout_throughput.jsonl"


def _ik(pos, rot, q0=HOME):
    def res(q):
        t = forward_kinematics_np(q)
        return np.concatenate([(t[:3, 3] - pos) * 10, (t[:3, :3] - rot).ravel()])

    return least_squares(res, q0, bounds=(JOINT_LIMITS[:, 0] + 1e-3,
                                          JOINT_LIMITS[:, 1] - 1e-3)).x


def push_call(problem, batch: int) -> ops.OperatorCall:
    """The closed gripper sweeps the role object 5 cm along its +y side, from 8 cm away."""
    sc = problem.scene
    obj = problem.roles[ROLE[problem.env]]
    pos, quat = sc.object_pose(problem.state.qpos, obj)
    w, x, y, z = quat
    yaw = Rotation.from_quat([x, y, z, w]).as_euler("xyz")[2]
    ax = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    rot = np.stack([ax, np.cross([0, 0, -1.0], ax), [0, 0, -1.0]], 1)
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    p0 = pos - 0.08 * side
    p0[2] = pos[2] + 0.007
    q0 = _ik(p0 + [0, 0, 0.08], rot)
    q1 = _ik(p0, rot, q0)
    line = np.stack([_ik(p0 + s * side, rot, q1) for s in (0.07, 0.13)])
    start = State(np.repeat(problem.state.qpos[None], batch, 0),
                  np.repeat(problem.state.qvel[None], batch, 0))
    # Small per-sample offsets of the push so that the batch is not one sample repeated.
    rng = np.random.default_rng(0)
    jitter = rng.normal(0, 0.01, (batch, 1, 7))
    lo, hi = JOINT_LIMITS[:, 0] + 1e-3, JOINT_LIMITS[:, 1] - 1e-3
    line_b = np.clip(line[None] + jitter, lo, hi)
    return ops.push(sc, start, np.stack([q0, q1])[None], line_b, grip=CLOSED, touch=(obj,),
                    timing=ops.Timing(push_speed=0.2, settle_max_s=0.5))


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(env: str, batches, backends, mjx_chunk: int, mjx_max: int, rows: list,
        settings: dict, out: Path) -> None:
    problem = envs.make(env, None, 0)
    sc = problem.scene
    for backend in backends:
        compile_s = 0.0
        if backend == "mjx":
            # Cold: a fresh cache directory; warm: forget every in-memory executable and trace
            # (ours and JAX's), so the recompile is served by the persistent cache on disk.
            call = push_call(problem, mjx_chunk)
            ro._COMPILED.clear()
            r = ro.mjx_rollout(sc, call, chunk=mjx_chunk, shrink=False, progress=False)
            cold = r.compile_s
            ro._COMPILED.clear()
            jax.clear_caches()
            r = ro.mjx_rollout(sc, call, chunk=mjx_chunk, shrink=False, progress=False)
            compile_s = {"cold": round(cold, 2), "warm": round(r.compile_s, 2)}
        for b in batches:
            if backend == "mjx" and b > mjx_max:
                continue
            call = push_call(problem, b)
            t0 = time.perf_counter()
            if backend == "mjx":
                r = ro.mjx_rollout(sc, call, chunk=mjx_chunk, shrink=False, progress=False)
            else:
                r = ro.native_rollout(sc, call, progress=False)
            wall = time.perf_counter() - t0
            rows.append(log.append(out, {
                "env": env, "operator": "move-with-contact", "backend": backend, "batch": b,
                "rollouts_per_s": round(b / wall, 2),
                "steps_per_s": round(float(r.steps.sum()) / wall, 1),
                "compile_s": compile_s, "peak_rss_mb": round(peak_rss_mb(), 1),
                "wall_s": round(wall, 3), "ok_fraction": round(float(r.ok.mean()), 3),
                **settings}))
            row = rows[-1]
            print(f"{env:15s} {backend:7s} {b:5d}  {row['rollouts_per_s']:9.1f} rollouts/s "
                  f"{row['steps_per_s']:11.0f} steps/s  ok {row['ok_fraction']:.2f}  "
                  f"rss {row['peak_rss_mb']:.0f} MB", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="batches 1, 16, 64 only")
    ap.add_argument("--envs", default=",".join(envs.ALL))
    ap.add_argument("--backends", default="mujoco,mjx")
    ap.add_argument("--mjx-chunk", type=int, default=16)
    ap.add_argument("--mjx-max-batch", type=int, default=64)
    ap.add_argument("--out", type=Path, default=OUT, help="the log the rows are appended to")
    ap.add_argument("--variant", default=None, metavar="NAME",
                    help="label the rows as an experiment, kept apart from the main line in "
                         "docs/results.md")
    args = ap.parse_args(argv)
    cache = tempfile.mkdtemp(prefix="mjx_tamp_bench_cache_")
    os.environ["MJX_TAMP_JAX_CACHE"] = cache  # cold compiles: a fresh persistent cache
    batches = QUICK if args.quick else BATCHES
    argv = sys.argv[1:] if argv is None else list(argv)
    settings = {"quick": args.quick, "mjx_chunk": args.mjx_chunk,
                "mjx_max_batch": args.mjx_max_batch, "mjx_batching": ro.default_batching().value,
                "devices": [str(d) for d in jax.devices()], "variant": args.variant,
                "command": shlex.join(["python", "benchmarks/rollout_throughput.py", *argv])}
    rows: list = []
    t0 = time.perf_counter()
    for env in args.envs.split(","):
        run(env, batches, args.backends.split(","), args.mjx_chunk, args.mjx_max_batch, rows,
            settings, args.out)
    print(f"\n{'env':15s} {'backend':7s} {'batch':>5s} {'rollouts/s':>11s} {'steps/s':>10s} "
          f"{'compile cold/warm s':>20s} {'rss MB':>7s}")
    for r in rows:
        c = r["compile_s"]
        cs = f"{c['cold']}/{c['warm']}" if isinstance(c, dict) else "-"
        print(f"{r['env']:15s} {r['backend']:7s} {r['batch']:5d} {r['rollouts_per_s']:11.1f} "
              f"{r['steps_per_s']:10.0f} {cs:>20s} {r['peak_rss_mb']:7.0f}")
    print(f"appended {len(rows)} rows to {args.out} ({time.perf_counter() - t0:.1f} s); "
          "python -m benchmarks.report rebuilds docs/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
