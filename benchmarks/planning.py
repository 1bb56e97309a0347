"""Planning benchmark: success rate, samples and wall time to the first solution.

Per environment and object, over seeds: (a) basis operators only and (b) with the environment's
reference macro, both with generic samplers and the batched planner; beside them the sequential
baseline (Algorithm 2 as the seed writes it: one sample per operator at a time, native MuJoCo,
same samplers and budget, skeletons retried in turn until the budget is spent) on the same
instances. Appends one row per environment, object and mode (its runs, their summary, the
samples each sampler drew, and the settings) to ``benchmarks/results/planning.jsonl`` as soon
as it is measured, and prints a table; ``python -m benchmarks.report`` draws the stacked bars of
the samples each sampler drew (like the seed's Fig. 9).

    python benchmarks/planning.py --quick      # a few minutes: 1 object per env, 2 seeds
    python benchmarks/planning.py              # every object, 20 seeds (hours on 2 cores)
    python benchmarks/planning.py --envs hook --first-object --modes macro --seeds 5 \
        --seed-start 20 --append               # seeds 20-24 join the latest row's seeds

Every seed is an independent solve (:func:`solve_seed`), run by a :class:`learn.sweep.Runner`
(docs/sweeps.md): here, one after another, by default; with ``--workers N`` (local) or
``--ray ADDRESS`` (a cluster) on Ray workers, a row appended once its seeds are all in and the
rows before it are written (the serial run's order), the solves kept meanwhile in a result file
under the log's ``.sweeps/`` folder, so that the same command run again after an interruption
resumes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import envs
from envs.macros import reference_macro
from learn import sweep
from mjx_tamp.errors import SweepError
from mjx_tamp.planner import Planner, PlannerConfig, ground_operators
from mjx_tamp.sim.cache import enable_compilation_cache
from mjx_tamp.symbolic import basis_schemas, skeletons, symbolic_state

try:
    from benchmarks import rows
except ModuleNotFoundError:  # run as a file: python benchmarks/planning.py
    import rows

LOG = rows.RESULTS / "planning.jsonl"


def batched(problem, mode: str, cfg: PlannerConfig) -> dict:
    macros = [reference_macro(problem.env)] if mode == "macro" else []
    t0 = time.perf_counter()
    r = Planner(problem.scene, cfg).solve(problem.state, problem.goal, macros)
    return {"success": r.success, "samples": r.rolled_out, "wall_s": time.perf_counter() - t0,
            "drawn": {k: v["candidates"] for k, v in r.sampler_counts.items()},
            "skeletons": len(r.skeletons_tried)}


def sequential(problem, mode: str, cfg: PlannerConfig, max_skeletons: int = 8) -> dict:
    """Algorithm 2: one sample per operator; a failed operator restarts the next skeleton."""
    macros = [reference_macro(problem.env)] if mode == "macro" else []
    one = dataclasses.replace(cfg, particles=1, candidates=1, rounds=1)
    planner = Planner(problem.scene, one)
    ops, _ = ground_operators(problem.scene, macros, basis_schemas(), parts=False)
    init = symbolic_state(planner.initial_atoms(problem.state))
    skels = []
    for s in skeletons(init, problem.goal, ops, cfg.max_skeleton_length):
        skels.append(s)
        if len(skels) >= max_skeletons:
            break
    t0 = time.perf_counter()
    used, attempt = 0, 0
    while skels and used < cfg.budget and time.perf_counter() - t0 < cfg.time_limit_s:
        planner.config = dataclasses.replace(one, seed=cfg.seed + attempt)
        r = planner.solve_skeleton(problem.state, problem.goal, skels[attempt % len(skels)],
                                   macros)
        used += r.rolled_out
        attempt += 1
        if r.success:
            return {"success": True, "samples": used, "wall_s": time.perf_counter() - t0}
    return {"success": False, "samples": used, "wall_s": time.perf_counter() - t0}


def planner_config(budget: int, time_limit_s: float) -> PlannerConfig:
    """The planner settings of the benchmark (generic samplers, native rollouts)."""
    return PlannerConfig(particles=32, candidates=8, rounds=6, budget=budget, backend="mujoco",
                         max_skeletons=8, time_limit_s=time_limit_s)


def solve_seed(settings: dict) -> dict:
    """A sweep task: one seed of an environment, object and mode, batched (``run``) and, with
    ``sequential``, by the sequential baseline on the same instance (``seq``)."""
    seed = settings["seed"]
    cfg = dataclasses.replace(planner_config(settings["budget"], settings["time_limit_s"]),
                              seed=seed)
    problem = envs.make(settings["env"], settings["obj"], seed)
    out = {"run": {"seed": seed, **batched(problem, settings["mode"], cfg)}}
    if settings["sequential"]:
        out["seq"] = {"seed": seed, **sequential(problem, settings["mode"], cfg)}
    return out


def summarise(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["success"]]
    samples = [r["samples"] for r in ok]
    walls = [r["wall_s"] for r in ok]
    return {"success_rate": len(ok) / len(rows), "n_seeds": len(rows),
            "median_samples": statistics.median(samples) if ok else None,
            "p90_samples": float(np.percentile(samples, 90)) if ok else None,
            "median_wall_s": statistics.median(walls) if ok else None}


def _num(x) -> str:
    return "-" if x is None else f"{x:.0f}"


def make_row(env: str, obj: str, mode: str, runs: list[dict], seq: list[dict]) -> dict:
    ok = [r for r in runs if r["success"]]
    row = {"env": env, "obj": obj, "mode": mode, **summarise(runs),
           "drawn_median": {k: statistics.median([r["drawn"].get(k, 0) for r in ok])
                            for k in {k for r in runs for k in r["drawn"]}} if ok else {},
           "runs": runs}
    if seq:
        row["sequential"] = summarise(seq)
        row["sequential_runs"] = seq
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--envs", nargs="*", default=list(envs.ALL))
    p.add_argument("--seeds", type=int, default=None)
    p.add_argument("--seed-start", type=int, default=0, help="first seed (to extend a run)")
    p.add_argument("--modes", nargs="*", default=["basis", "macro"])
    p.add_argument("--sequential", action="store_true", help="also run the sequential baseline")
    p.add_argument("--budget", type=int, default=20_000)
    p.add_argument("--time-limit", type=float, default=None,
                   help="seconds per solve (default 300 with --quick, else 1200)")
    p.add_argument("--first-object", action="store_true",
                   help="only each environment's default object (as --quick does)")
    p.add_argument("--other-objects", action="store_true",
                   help="only the objects other than each environment's default")
    p.add_argument("--out", type=Path, default=LOG, help="the log the rows are appended to")
    p.add_argument("--append", action="store_true",
                   help="the new seeds join the runs of the latest row of the same environment, "
                        "object, mode, budget and time limit (its new row holds both)")
    p.add_argument("--variant", default=None, metavar="NAME",
                   help="label the rows as an experiment, kept apart from the main line in "
                        "docs/results.md")
    p.add_argument("--combine", type=Path, nargs="+", default=None, metavar="LOG",
                   help="run nothing: append the rows of these logs to --out")
    sweep.add_sweep_arguments(p)
    args = p.parse_args(argv)
    if args.combine:
        return rows.merge(args.combine, args.out)
    try:
        runner = sweep.runner_from_args(args)
    except SweepError as exc:
        p.error(str(exc))
    enable_compilation_cache()
    n_seeds = args.seeds or (2 if args.quick else 20)
    cfg = planner_config(args.budget, args.time_limit or (300.0 if args.quick else 1200.0))
    argv = sys.argv[1:] if argv is None else list(argv)
    log = rows.read(args.out) if args.append else []
    config = {k: v for k, v in vars(cfg).items() if k != "motion"}
    seeds = list(range(args.seed_start, args.seed_start + n_seeds))
    groups = []  # (env, obj, mode) in the order measured
    for env in args.envs:
        objs = envs.variants(env)
        if args.quick or args.first_object:
            objs = objs[:1]
        elif args.other_objects:
            objs = objs[1:]
        groups += [(env, obj, mode) for obj in objs for mode in args.modes]
    shared = {"budget": cfg.budget, "time_limit_s": cfg.time_limit_s,
              "sequential": args.sequential}
    tasks = [sweep.Task(f"{env}/{obj}/{mode}/{seed}",
                        {**shared, "env": env, "obj": obj, "mode": mode, "seed": seed})
             for env, obj, mode in groups for seed in seeds]
    job = None if runner.embedded else rows.sweep_file(args.out, "planning", solve_seed,
                                                       shared)
    measured, done, lost = [], {}, []

    def write(env, obj, mode):
        got = [done[f"{env}/{obj}/{mode}/{seed}"] for seed in seeds]
        if any(r.get("failed") for r in got):
            lost.extend(f"{r['key']}: {r['error']}" for r in got if r.get("failed"))
            print(f"{env} {obj} {mode}: no row, a solve failed", file=sys.stderr)
            return
        runs = [r["run"] for r in got]
        seq = [r["seq"] for r in got] if args.sequential else []
        row_seeds = list(seeds)
        settings = {"env": env, "obj": obj, "mode": mode, "budget": cfg.budget,
                    "time_limit_s": cfg.time_limit_s}
        extends = None
        was = rows.latest(log, "planning", args.variant, **settings) if log else None
        if was is not None:  # --append: this row's earlier seeds come first
            runs = was.get("runs", []) + runs
            seq = was.get("sequential_runs", []) + seq
            row_seeds = was["seeds"] + row_seeds if was.get("seeds") is not None else None
            extends = {k: was.get(k) for k in ("commit", "date", "seeds")}
        row = {**settings, "variant": args.variant,
               **make_row(env, obj, mode, runs, seq), "seeds": row_seeds,
               "particles": cfg.particles, "sequential_baseline": args.sequential,
               "quick": args.quick, "config": config,
               "command": shlex.join(["python", "benchmarks/planning.py", *argv])}
        if extends:
            row["extends"] = extends
        # appended after every row, so an interrupted run keeps what it measured
        measured.append(rows.append(args.out, row))
        print(json.dumps({k: v for k, v in row.items() if "runs" not in k}), flush=True)

    with runner:
        pending = list(groups)
        for result in runner.run(solve_seed, tasks, out=job, settings=shared,
                                 desc="planning", unit="solve"):
            done[result["key"]] = result
            while pending and all(f"{'/'.join(pending[0])}/{s}" in done for s in seeds):
                write(*pending.pop(0))
    if job is not None and not lost:
        rows.sweep_done(job)
    print(f"\n{'env':<15}{'obj':<13}{'mode':<7}{'success':>8}{'med samples':>12}"
          f"{'p90':>8}{'med wall s':>11}{'seq wall s':>11}")
    for r in measured:
        seq = r.get("sequential", {})
        print(f"{r['env']:<15}{r['obj']:<13}{r['mode']:<7}{r['success_rate']:>8.2f}"
              f"{_num(r['median_samples']):>12}{_num(r['p90_samples']):>8}"
              f"{(round(r['median_wall_s'], 1) if r['median_wall_s'] else '-'):>11}"
              f"{(round(seq['median_wall_s'], 1) if seq.get('median_wall_s') else '-'):>11}")
    print(f"appended {len(measured)} rows to {args.out}; python -m benchmarks.report rebuilds "
          "docs/results.md")
    if lost:
        print(f"{len(lost)} solves failed ({lost[0]}); run the same command again to retry "
              "them", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
