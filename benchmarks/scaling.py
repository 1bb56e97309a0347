"""Scaling benchmark: one learned sweep on 1 and on 2 Ray workers, side by side.

A sweep of 20 independent solves (center_of_mass with the shipped learned samplers, seeds 0-19,
the learned-vs-generic benchmark's search with a first batch of 2, 2 survivors and 3
backtracks: a few seconds each) runs on a local Ray of each worker count in turn (each worker
one CPU, one thread per library: ``learn.sweep``). Before the timed sweep every worker solves
one instance of another seed, so that the sweep measures warm workers; Ray's start-up, that
warm-up and the round trip of a trivial task are measured apart. Appends one row per worker
count to ``benchmarks/results/scaling.jsonl``, with the speedup over the first count's wall
time and whether its rows equal the first count's (they must: results do not depend on where
they ran), and prints them.

    python benchmarks/scaling.py                       # 1 and 2 workers, 20 solves
    python benchmarks/scaling.py --workers 1 2 4 --tasks 40
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import sys
import time
from pathlib import Path

from learn import evaluate, sweep
from learn.induction import macro_to_json
from learn.train import default_checkpoint, load_mechanism, sampler_source

try:
    from benchmarks import rows
except ModuleNotFoundError:  # run as a file: python benchmarks/scaling.py
    import rows

LOG = rows.RESULTS / "scaling.jsonl"
MECHANISM = "center_of_mass"
SEARCH = {"first_batch": 2, "survivors": 2, "backtracks": 3}
TRIVIAL = 40  # trivial tasks whose round trips give Ray's overhead per task


def timed_solve(settings: dict) -> dict:
    """A sweep task: one solve (:func:`learn.evaluate.instance_task`) and its seconds in the
    worker, setting up the instance included."""
    t0 = time.perf_counter()
    row = evaluate.instance_task(settings)
    return {**row, "task_s": time.perf_counter() - t0}


def noop(settings: dict) -> dict:
    """A sweep task that does nothing: its round trip is Ray's overhead."""
    return {}


def tasks(seeds, shared: dict) -> list[sweep.Task]:
    return [sweep.Task(f"{shared['mechanism']}_s{seed}", {**shared, "obj": None, "seed": seed})
            for seed in seeds]


def measure(workers: int, shared: dict, seeds: list[int]) -> tuple[dict, list[dict]]:
    """(timings, the sweep's rows) of the sweep on ``workers`` local workers."""
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    with sweep.Runner(workers=workers) as runner:
        runner.start()
        startup = time.perf_counter() - t0
        t1 = time.perf_counter()  # one solve per worker (the pool gives each one of them)
        list(runner.run(timed_solve, tasks(range(900, 900 + workers), shared)))
        warmup = time.perf_counter() - t1
        t2 = time.perf_counter()
        list(runner.run(noop, [sweep.Task(str(i), {}) for i in range(TRIVIAL)],
                        progress=False))
        overhead = (time.perf_counter() - t2) * workers / TRIVIAL
        t3 = time.perf_counter()
        found = list(runner.run(timed_solve, tasks(seeds, shared), desc=f"{workers} workers"))
        wall = time.perf_counter() - t3
    failed = [r for r in found if r.get("failed")]
    if failed:
        raise SystemExit(f"scaling: {len(failed)} solves failed, e.g. {failed[0]['error']}")
    return {"workers": workers, "tasks": len(seeds), "wall_s": round(wall, 2),
            "per_task_s": round(statistics.median(r["task_s"] for r in found), 3),
            "ray_startup_s": round(startup, 2), "warmup_s": round(warmup, 2),
            "ray_overhead_per_task_s": round(overhead, 4),
            "load_avg_1min_before": round(load, 2),
            "load_avg_1min_after": round(os.getloadavg()[0], 2)}, found


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                   help="worker counts, in turn (the speedup is over the first)")
    p.add_argument("--tasks", type=int, default=20, help="solves in the timed sweep")
    p.add_argument("--out", type=Path, default=LOG, help="the log the rows are appended to")
    args = p.parse_args(argv)
    if args.tasks < 1 or any(w < 1 for w in args.workers):
        p.error("--tasks and every --workers count must be positive")
    cfg = evaluate.planner_config(**SEARCH)
    macro, _ = load_mechanism(default_checkpoint(MECHANISM), MECHANISM, cfg.candidates)
    shared = {"mechanism": MECHANISM, "config": sweep.to_json(cfg),
              "macro": macro_to_json(macro),
              "samplers": sampler_source(default_checkpoint(MECHANISM), MECHANISM,
                                         cfg.candidates)}
    seeds = list(range(args.tasks))
    argv = sys.argv[1:] if argv is None else list(argv)
    first, first_runs = None, None
    for w in args.workers:
        timing, found = measure(w, shared, seeds)
        runs = {r["key"]: {k: v for k, v in sweep.payload(r).items()
                           if k not in ("wall_s", "task_s")} for r in found}
        first = first or timing
        first_runs = first_runs or runs
        row = {**timing, "speedup": round(first["wall_s"] / timing["wall_s"], 2),
               "same_rows_as_first": runs == first_runs, "mechanism": MECHANISM,
               "seeds": seeds, "search": SEARCH, "particles": cfg.particles,
               "budget": cfg.budget, "solved": sum(r["success"] for r in runs.values()),
               "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else os.cpu_count(),
               "command": shlex.join(["python", "benchmarks/scaling.py", *argv])}
        rows.append(args.out, row)
        print(json.dumps({k: v for k, v in row.items() if k != "seeds"}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
