"""Rollout throughput: per environment its most contact-heavy operator (move-with-contact: the
closed gripper sweeps the environment's main object sideways), batch sizes 1 ... 4096, native
MuJoCo and MJX backends.

Rows: env, operator, backend, batch, rollouts_per_s, steps_per_s (simulated control steps of the
real samples per second), compile_s (MJX: cold = a fresh persistent cache, warm = a recompile
with JAX's in-memory caches cleared, served by the persistent cache; native: 0), peak_rss_mb (the
process's peak so far), collision_model (MJX: the collision model simulated,
``rollout.MJX_COLLISION``; native: ``native``), mjx_batching (``map`` or ``vmap``), nthread
(native threads).
Appends every row, with its settings, to benchmarks/results/rollout_throughput.jsonl as soon
as it is measured, and prints a table.

    python benchmarks/rollout_throughput.py [--quick] [--envs hook,edge] [--mjx-max-batch 256]
        [--batches 16,64,256] [--collision pairs,native] [--batching map,vmap]

MJX runs chunks of ``--mjx-chunk`` samples (default 16; a smaller batch runs in one padded chunk,
so one compile per environment serves every batch size); ``--mjx-chunk 0`` runs each batch in
one chunk of its size (a compile per batch size: what vmapped batching needs to batch at all).
On a CPU-only machine MJX is the slow path: its batches are capped at ``--mjx-max-batch`` to
keep the full run under 15 minutes.

``--cache-test`` instead measures the MJX compile of a fresh process twice, with MJX
executables written to the persistent cache (``$MJX_TAMP_CACHE_MJX=1``): cold (an empty cache)
and warm (the cache the first wrote), and whether either process crashed; rows with
``measure: cache``.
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


def _mjx(sc, call, chunk: int, batching: str, collision: str):
    settings = ro.SimSettings(mjx_collision=collision)
    return ro.mjx_rollout(sc, call, chunk=chunk or call.batch, shrink=False, progress=False,
                          batching=batching, settings=settings)


def run(env: str, batches, backends, mjx_chunk: int, mjx_max: int, rows: list,
        settings: dict, out: Path, collisions=("pairs",), batchings=(None,),
        nthread: int | None = None) -> None:
    problem = envs.make(env, None, 0)
    sc = problem.scene
    configs = [("mujoco", "native", None)] if "mujoco" in backends else []
    if "mjx" in backends:
        configs += [("mjx", c, b or ro.default_batching().value) for c in collisions
                    for b in batchings]
    for backend, collision, batching in configs:
        compile_s: float | dict = 0.0
        if backend == "mjx" and mjx_chunk:
            # Cold: a fresh cache directory; warm: forget every in-memory executable and trace
            # (ours and JAX's), so the recompile is served by the persistent cache on disk.
            call = push_call(problem, mjx_chunk)
            ro._COMPILED.clear()
            cold = _mjx(sc, call, mjx_chunk, batching, collision).compile_s
            compile_s = {"cold": round(cold, 2)}
            if not settings.get("no_warm"):
                ro._COMPILED.clear()
                jax.clear_caches()
                warm = _mjx(sc, call, mjx_chunk, batching, collision).compile_s
                compile_s["warm"] = round(warm, 2)
        for b in batches:
            if backend == "mjx" and b > mjx_max:
                continue
            call = push_call(problem, b)
            if backend == "mjx" and not mjx_chunk:  # a chunk of this batch: its own compile
                compile_s = {"cold": round(_mjx(sc, call, 0, batching, collision).compile_s, 2)}
            t0 = time.perf_counter()
            if backend == "mjx":
                r = _mjx(sc, call, mjx_chunk, batching, collision)
            else:
                r = ro.native_rollout(sc, call, progress=False, nthread=nthread)
            wall = time.perf_counter() - t0
            variant = settings["variant"]
            if backend == "mjx" and (collision, batching) != ("pairs",
                                                              ro.default_batching().value):
                variant = f"{variant or 'mjx'}:{collision}:{batching}"
            rows.append(log.append(out, {
                "env": env, "operator": "move-with-contact", "backend": backend, "batch": b,
                "rollouts_per_s": round(b / wall, 2),
                "steps_per_s": round(float(r.steps.sum()) / wall, 1),
                "compile_s": compile_s, "peak_rss_mb": round(peak_rss_mb(), 1),
                "wall_s": round(wall, 3), "ok_fraction": round(float(r.ok.mean()), 3),
                **settings, "variant": variant, "collision_model": collision,
                "mjx_batching": batching, "mjx_chunk": (mjx_chunk or b) if batching else None,
                "nthread": None if batching else (nthread or ro.native_threads())}))
            row = rows[-1]
            label = f"{backend} {collision} {batching or ''}".strip()
            print(f"{env:15s} {label:22s} {b:5d}  {row['rollouts_per_s']:9.2f} rollouts/s "
                  f"{row['steps_per_s']:11.0f} steps/s  ok {row['ok_fraction']:.2f}  "
                  f"rss {row['peak_rss_mb']:.0f} MB", flush=True)


def cache_test(env: str, collision: str, settings: dict, out: Path, rows: list) -> None:
    """Two fresh processes compile the MJX rollout (chunk 16) with MJX executables written to a
    new persistent cache: the first cold, the second served by what the first wrote."""
    import json
    import subprocess

    cache = tempfile.mkdtemp(prefix="mjx_tamp_cache_test_")
    code = (f"import json, sys; sys.path.insert(0, {str(log.REPO)!r}); import envs; "
            "from benchmarks.rollout_throughput import push_call, _mjx; "
            f"p = envs.make({env!r}, None, 0); "
            f"r = _mjx(p.scene, push_call(p, 16), 16, None, {collision!r}); "
            "print('RESULT', json.dumps({'compile_s': r.compile_s}))")
    environ = dict(os.environ, MJX_TAMP_JAX_CACHE=cache, MJX_TAMP_CACHE_MJX="1")
    for which in ("cold", "warm"):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True,
                              text=True)
        wall = time.perf_counter() - t0
        found = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")]
        compile_s = json.loads(found[-1][7:])["compile_s"] if found else None
        rows.append(log.append(out, {
            "measure": "cache", "env": env, "backend": "mjx", "cache": which,
            "collision_model": collision, "returncode": done.returncode,
            "compile_s": None if compile_s is None else round(compile_s, 2),
            "process_s": round(wall, 1), "stderr_tail": done.stderr[-400:] if done.returncode
            else None, **settings}))
        print(f"{env} cache {which}: rc {done.returncode} compile {compile_s} s, process "
              f"{wall:.1f} s", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="batches 1, 16, 64 only")
    ap.add_argument("--envs", default=",".join(envs.ALL))
    ap.add_argument("--backends", default="mujoco,mjx")
    ap.add_argument("--mjx-chunk", type=int, default=16,
                    help="samples per compiled MJX chunk (0: each batch in one chunk)")
    ap.add_argument("--mjx-max-batch", type=int, default=64)
    ap.add_argument("--batches", default=None, help="comma-separated batch sizes")
    ap.add_argument("--collision", default="pairs",
                    help="MJX collision models, comma-separated (rollout.MJX_COLLISION)")
    ap.add_argument("--batching", default=None,
                    help="MJX batching, comma-separated map/vmap (default: the machine's)")
    ap.add_argument("--nthread", type=int, default=None, help="native threads (default: all)")
    ap.add_argument("--no-warm", action="store_true",
                    help="skip the warm recompile (one MJX compile per configuration)")
    ap.add_argument("--cache-test", action="store_true",
                    help="measure cold and warm MJX compiles in fresh processes instead")
    ap.add_argument("--out", type=Path, default=OUT, help="the log the rows are appended to")
    ap.add_argument("--variant", default=None, metavar="NAME",
                    help="label the rows as an experiment, kept apart from the main line in "
                         "docs/results.md")
    args = ap.parse_args(argv)
    cache = tempfile.mkdtemp(prefix="mjx_tamp_bench_cache_")
    os.environ["MJX_TAMP_JAX_CACHE"] = cache  # cold compiles: a fresh persistent cache
    batches = QUICK if args.quick else BATCHES
    if args.batches:
        batches = tuple(int(b) for b in args.batches.split(","))
    argv = sys.argv[1:] if argv is None else list(argv)
    settings = {"quick": args.quick, "mjx_chunk": args.mjx_chunk,
                "mjx_max_batch": args.mjx_max_batch, "mjx_batching": ro.default_batching().value,
                "devices": [str(d) for d in jax.devices()], "variant": args.variant,
                "no_warm": args.no_warm,
                "command": shlex.join(["python", "benchmarks/rollout_throughput.py", *argv])}
    rows: list = []
    t0 = time.perf_counter()
    if args.cache_test:
        for env in args.envs.split(","):
            for collision in args.collision.split(","):
                cache_test(env, collision, settings, args.out, rows)
        return 0
    batchings = tuple(args.batching.split(",")) if args.batching else (None,)
    for env in args.envs.split(","):
        run(env, batches, args.backends.split(","), args.mjx_chunk, args.mjx_max_batch, rows,
            settings, args.out, tuple(args.collision.split(",")), batchings, args.nthread)
    print(f"\n{'env':15s} {'backend':22s} {'batch':>5s} {'rollouts/s':>11s} {'steps/s':>10s} "
          f"{'compile cold/warm s':>20s} {'rss MB':>7s}")
    for r in rows:
        c = r["compile_s"]
        cs = f"{c['cold']}/{c.get('warm', '-')}" if isinstance(c, dict) else "-"
        label = f"{r['backend']} {r['collision_model']} {r['mjx_batching'] or ''}".strip()
        print(f"{r['env']:15s} {label:22s} {r['batch']:5d} {r['rollouts_per_s']:11.2f} "
              f"{r['steps_per_s']:10.0f} {cs:>20s} {r['peak_rss_mb']:7.0f}")
    print(f"appended {len(rows)} rows to {args.out} ({time.perf_counter() - t0:.1f} s); "
          "python -m benchmarks.report rebuilds docs/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
