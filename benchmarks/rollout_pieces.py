"""Native rollouts in pieces against one piece, on the operator calls of real solves.

Solves each task and seed once with the planner, keeping every native rollout call it made, then
reruns every call with one piece over the whole horizon (``piece_s=None``: each sample simulated
to its chunk's longest horizon) and in pieces of ``rollout.PIECE_S`` (finished samples leave),
alternating the two ``--repeats`` times. One row per task, sampler and seed:

- ``one_piece_s`` / ``pieces_s``: median wall seconds over the repeats of all its calls;
- ``one_piece_steps`` / ``pieces_steps``: control steps simulated (summed over samples);
- ``reasons_agree``: share of samples with the same failure reason;
- ``end_diff_over_1e6``: share of samples whose end ``qpos`` differ by more than 1e-6 (the
  warm start a piece starts from is the solver's solution at its start state, so end states
  agree to the solver's tolerance, not bit for bit), and ``end_diff_max``.

Rows go to ``benchmarks/results/rollout_pieces.jsonl``::

    python benchmarks/rollout_pieces.py --tasks hook,lever,edge,center_of_mass --seeds 2
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import envs
from learn.library import mechanism_macros
from mjx_tamp import PlannerConfig, solve
from mjx_tamp.cli import SAMPLER_DEFAULTS
from mjx_tamp.sim import rollout as ro

try:
    from benchmarks import rows as log
except ModuleNotFoundError:  # run as a file: python benchmarks/rollout_pieces.py
    import rows as log

OUT = log.RESULTS / "rollout_pieces.jsonl"


def captured_calls(task: str, sampler: str, seed: int, time_limit: float):
    """The native rollout calls (scene, call) of one solve, and whether it solved."""
    calls = []
    orig = ro.native_rollout

    def keep(scene, call, *a, **k):
        calls.append((scene, call))
        return orig(scene, call, *a, **k)

    learned = sampler == "learned"
    macros, samplers = mechanism_macros(task, learned)
    cfg = PlannerConfig(seed=seed, backend="mujoco", time_limit_s=time_limit,
                        **SAMPLER_DEFAULTS[sampler])
    ro.native_rollout = keep
    try:
        sol = solve(envs.make(task, None, seed), macros, samplers, cfg)
    finally:
        ro.native_rollout = orig
    return calls, sol.solved


def compare(calls, repeats: int) -> dict:
    """Both ways of rolling out ``calls``, alternating, ``repeats`` times."""
    walls = {"one": [], "pieces": []}
    results = {}
    for _ in range(repeats):
        for name, piece in (("one", None), ("pieces", ro.PIECE_S)):
            t = time.perf_counter()
            results[name] = [ro.native_rollout(sc, c, piece_s=piece, progress=False)
                             for sc, c in calls]
            walls[name].append(time.perf_counter() - t)
    one, pieces = results["one"], results["pieces"]
    diff = np.concatenate([np.abs(a.state.qpos - b.state.qpos).max(1)
                           for a, b in zip(one, pieces, strict=True)])
    agree = np.concatenate([a.reason == b.reason for a, b in zip(one, pieces, strict=True)])
    return {"one_piece_s": round(statistics.median(walls["one"]), 4),
            "pieces_s": round(statistics.median(walls["pieces"]), 4),
            "one_piece_steps": int(sum(r.sim_steps for r in one)),
            "pieces_steps": int(sum(r.sim_steps for r in pieces)),
            "reasons_agree": round(float(agree.mean()), 4),
            "end_diff_over_1e6": round(float(np.mean(diff > 1e-6)), 4),
            "end_diff_max": float(diff.max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="hook,lever,edge,center_of_mass")
    ap.add_argument("--samplers", default="learned,generic")
    ap.add_argument("--seeds", type=int, default=2, help="seeds 0 .. N-1")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=300.0)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    command = shlex.join(["python", "benchmarks/rollout_pieces.py", *argv])
    print(f"{'task':16s} {'sampler':8s} {'seed':>4s} {'calls':>5s} {'samples':>7s} "
          f"{'one piece s':>11s} {'pieces s':>8s} {'steps ratio':>11s} {'agree':>6s}")
    for task in args.tasks.split(","):
        for sampler in args.samplers.split(","):
            for seed in range(args.seeds):
                calls, solved = captured_calls(task, sampler, seed, args.time_limit)
                if not calls:
                    continue
                row = log.append(args.out, {
                    "task": task, "sampler": sampler, "seed": seed, "solved": solved,
                    "calls": len(calls), "samples": int(sum(c.batch for _, c in calls)),
                    **compare(calls, args.repeats), "piece_s": ro.PIECE_S,
                    "repeats": args.repeats, "threads": ro.native_threads(),
                    "command": command})
                print(f"{task:16s} {sampler:8s} {seed:4d} {row['calls']:5d} "
                      f"{row['samples']:7d} {row['one_piece_s']:11.2f} {row['pieces_s']:8.2f} "
                      f"{row['one_piece_steps'] / max(row['pieces_steps'], 1):11.2f} "
                      f"{row['reasons_agree']:6.3f}", flush=True)
    print(f"rows appended to {args.out}; python -m benchmarks.report rebuilds docs/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
