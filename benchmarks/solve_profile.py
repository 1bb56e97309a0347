"""Where a solve's time goes: a cold CLI process against a solve in a warm process.

For each task (mechanism or composite), sampler and seed, two runs of the same solve:
- ``cold``: ``mjx-tamp solve TASK --seed S --sampler X`` in a fresh process (the persistent
  compilation cache as the machine has it), timed from launch to exit, with its GIF;
- ``warm``: the same solve inside this process, after one solve of the task at another seed
  (the compiled functions and loaded checkpoints already there), with its GIF.

Each appends a row to ``benchmarks/results/solve_profile.jsonl``: ``task``, ``sampler``,
``seed``, ``process``, ``solved``, ``samples``, ``wall_s`` (cold: the whole process; warm: the
solve, replay and rendering), ``planner_s``, ``physics_s`` (inside the rollout engine),
``sample_s``, ``ik_s``, ``path_s``, ``effects_s``, ``compile_s`` (JAX's tracing, lowering and
compiling, which overlaps the phases above), ``replay_s``, ``render_s`` and
``pipeline_efficiency`` (``physics_s`` over ``planner_s``), with the settings, commit and
machine. A table is printed at the end.

    python benchmarks/solve_profile.py --tasks center_of_mass,hook_center_of_mass --seeds 3
    python benchmarks/solve_profile.py --samplers learned --processes warm

``--prime`` first solves each task's seeds once in an unmeasured process, so that the cold
processes find every program and executable they need in the persistent caches: a user's second
run of a command (the first run after installing or editing the code traces and compiles).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import envs
from learn.library import mechanism_macros
from mjx_tamp import PlannerConfig, solve
from mjx_tamp.cli import SAMPLER_DEFAULTS

try:
    from benchmarks import rows as log
except ModuleNotFoundError:  # run as a file: python benchmarks/solve_profile.py
    import rows as log

OUT = log.RESULTS / "solve_profile.jsonl"
WARMUP_SEED = 1000
PHASES = ("physics_s", "sample_s", "ik_s", "path_s", "effects_s")


def row_of(record: dict, task: str, sampler: str, seed: int, process: str, wall_s: float,
           settings: dict) -> dict:
    """A result row from a solve's ``plan.json`` record."""
    t = record.get("timings", {})
    planner = t.get("planner_s", record.get("wall_s", 0.0))
    jax_t = t.get("jax", {})
    return {"task": task, "sampler": sampler, "seed": seed, "process": process,
            "solved": bool(record.get("success")
                           and record.get("validation", {}).get("goal_reached")),
            "samples": record.get("rolled_out"), "wall_s": round(wall_s, 3),
            "planner_s": planner, **{k: t.get(k) for k in PHASES},
            "compile_s": jax_t.get("seconds"),
            "executables": jax_t.get("executables"),
            "fresh_compiles": jax_t.get("fresh_compiles"),
            "replay_s": record.get("validation", {}).get("seconds"),
            "render_s": record.get("render_s"),
            "pipeline_efficiency": (round(t["physics_s"] / planner, 4)
                                    if planner and t.get("physics_s") is not None else None),
            **settings}


def cold(task: str, sampler: str, seed: int, settings: dict, out: Path) -> dict:
    """The solve as a user runs it: a fresh ``mjx-tamp solve`` process."""
    t0 = time.perf_counter()
    _cli_solve(task, sampler, settings, out, "--seed", str(seed))
    wall = time.perf_counter() - t0
    record = json.loads((out / "plan.json").read_text())
    return row_of(record, task, sampler, seed, "cold", wall, settings)


def prime(task: str, sampler: str, seeds: list[int], settings: dict, out: Path) -> None:
    """Solves the seeds once in a fresh process (one ``mjx-tamp solve --seeds``), unmeasured."""
    _cli_solve(task, sampler, settings, out, "--seeds", f"{seeds[0]}-{seeds[-1]}", "--no-gif")


def _cli_solve(task: str, sampler: str, settings: dict, out: Path, *args: str) -> None:
    """``mjx-tamp solve TASK --sampler X --time-limit S --out OUT ARGS`` in a fresh process."""
    cmd = [sys.executable, "-m", "mjx_tamp.cli", "solve", task, "--sampler", sampler,
           "--time-limit", str(settings["time_limit_s"]), "--out", str(out), *args]
    subprocess.run(cmd, capture_output=True, text=True, check=False)


def warm(task: str, sampler: str, seeds: list[int], settings: dict, tmp: Path) -> list[dict]:
    """The same solves one after another in this process, after a warm-up solve."""
    macros, samplers = mechanism_macros(task, sampler == "learned")
    rows = []
    for seed in [WARMUP_SEED, *seeds]:
        config = PlannerConfig(seed=seed, time_limit_s=settings["time_limit_s"],
                               **SAMPLER_DEFAULTS[sampler])
        t0 = time.perf_counter()
        sol = solve(envs.make(task, None, seed), macros, samplers, config,
                    out=tmp / f"{task}_{sampler}_{seed}")
        wall = time.perf_counter() - t0
        if seed != WARMUP_SEED:
            rows.append(row_of(sol.record, task, sampler, seed, "warm", wall, settings))
    return rows


def table(rows: list[dict]) -> str:
    """Medians per (task, sampler, process)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["sampler"], r["process"]), []).append(r)
    cols = ("wall_s", "planner_s", "physics_s", "ik_s", "compile_s", "render_s",
            "pipeline_efficiency")
    lines = [f"{'task':<22} {'sampler':<8} {'process':<7} {'solved':>6} "
             + " ".join(f"{c[:-2] if c.endswith('_s') else 'efficiency':>10}" for c in cols)]
    for (task, sampler, process), rs in groups.items():
        med = [statistics.median([r[c] for r in rs if r.get(c) is not None] or [float("nan")])
               for c in cols]
        lines.append(f"{task:<22} {sampler:<8} {process:<7} "
                     f"{sum(r['solved'] for r in rs):>3}/{len(rs):<2} "
                     + " ".join(f"{m:>10.3f}" for m in med))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default=",".join(envs.TASKS),
                   help="comma-separated mechanisms and composite tasks (default: all)")
    p.add_argument("--samplers", default="learned,generic")
    p.add_argument("--processes", default="cold,warm")
    p.add_argument("--seeds", type=int, default=5, help="seeds 0 .. N-1")
    p.add_argument("--time-limit", type=float, default=300.0)
    p.add_argument("--prime", action="store_true",
                   help="fill the persistent caches with each task's seeds first, unmeasured")
    p.add_argument("--variant", default=None, help="names an experiment's rows")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    tasks = [t for t in args.tasks.split(",") if t]
    for t in tasks:
        envs.get(t)
    settings = {"time_limit_s": args.time_limit, "variant": args.variant, "primed": args.prime,
                "command": " ".join(["python benchmarks/solve_profile.py", *(argv or
                                                                             sys.argv[1:])])}
    seeds = list(range(args.seeds))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in tasks:
            for sampler in args.samplers.split(","):
                if args.prime:
                    prime(task, sampler, seeds, settings, Path(tmp) / "prime")
                if "cold" in args.processes:
                    for seed in seeds:
                        rows.append(log.append(args.out, cold(task, sampler, seed, settings,
                                                              Path(tmp) / f"cold_{seed}")))
                        print(f"{task} {sampler} seed {seed} cold: {rows[-1]['wall_s']:.1f} s",
                              flush=True)
                if "warm" in args.processes:
                    for r in warm(task, sampler, seeds, settings, Path(tmp)):
                        rows.append(log.append(args.out, r))
                        print(f"{task} {sampler} seed {r['seed']} warm: {r['wall_s']:.1f} s",
                              flush=True)
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
