"""Composition benchmark: tasks that need two mechanisms in one plan.

Per composite task, over seeds: (a) basis operators only, generic samplers (a longer skeleton
bound, since the composition is 4-7 basis steps); (b) the six mechanisms induced from their
demonstrations, generic samplers; (c) the six mechanisms of the shipped checkpoints, learned
samplers. Success rate, samples (rolled out) and wall time to the first solution, skeletons
tried, and which skeleton solved it. Appends one row per task and mode (its runs and every
setting) to ``benchmarks/results/composition.jsonl`` as soon as it is measured, prints a table,
and renders one solved plan per task as ``benchmarks/results/composition/<task>.gif``.

    python benchmarks/composition.py --seeds 2 --budget 8000     # about an hour on 2 cores
    python benchmarks/composition.py --modes generic --first-seed 5 --seeds 5 --extend
                                                # seeds 5-9 added to the latest row's seeds
    python benchmarks/composition.py --recount  # the log's latest rows compared again

A learned row is compared with the latest generic row of its task that was searched the same
way (particles, first batch, survivors, backtracks; of its own ``--variant`` if that has one,
else of the main line), on the seeds both ran, by the medians over every seed with the unsolved
ones included: an unsolved generic seed counts at the samples it had spent, a lower bound on
what it needed, and an unsolved learned seed as never finishing. The ratio is so a lower bound
on how many times fewer samples the learned samplers need. Its 90% interval comes from drawing
the seeds again with replacement, each with both of its runs (``learn.evaluate.ratio_interval``):
one solve is chaotic, and the same seeds on another machine moved single seeds 7-13x either way.

Every seed is an independent solve (:func:`solve_seed`) run by a :class:`learn.sweep.Runner`
(docs/sweeps.md): here, one after another, by default; with ``--workers N`` or ``--ray ADDRESS``
on Ray workers, each row appended once its seeds are in and the rows before it are written (the
serial run's order), the solves kept meanwhile under the log's ``.sweeps/`` folder so that the
same command resumes after an interruption. A worker sends back the replay of a solved plan
for the GIF; a resumed solve has none, so the GIF is then the next solved seed's.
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

import envs
from learn import evaluate, sweep
from learn.library import mechanism_macros
from mjx_tamp.cli import add_batch_options
from mjx_tamp.errors import SweepError
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.playback import render_replay, replay_plan
from mjx_tamp.sim.cache import enable_compilation_cache

try:
    from benchmarks import rows
except ModuleNotFoundError:  # run as a file: python benchmarks/composition.py
    import rows

LOG = rows.RESULTS / "composition.jsonl"
MODES = ("basis", "generic", "learned")
BASIS_LENGTH = 7  # the longest composition, in basis steps (poke_slope_blocker)


def run(problem, mode: str, cfg: PlannerConfig, checkpoints: dict[str, str] | None = None,
        use_scorers: bool = True) -> tuple[dict, object]:
    macros, samplers = ([], {}) if mode == "basis" else mechanism_macros(
        problem.env, learned=mode == "learned", candidates=cfg.candidates,
        checkpoints=checkpoints, use_scorers=use_scorers)
    if mode == "basis":
        cfg = dataclasses.replace(cfg, max_skeleton_length=BASIS_LENGTH)
    t0 = time.perf_counter()
    r = Planner(problem.scene, cfg, samplers).solve(problem.state, problem.goal, macros)
    row = {"seed": problem.seed, "success": r.success, "samples": r.rolled_out,
           "wall_s": round(time.perf_counter() - t0, 2), "skeletons_tried": len(r.skeletons_tried),
           "skeleton": r.skeleton, "steps": [s.op for s in r.steps],
           "failure": None if r.failure is None else r.failure.name}
    replay = None
    if r.success:
        replay = replay_plan(problem.scene, problem.state, r.steps)
        row["replay_reaches_goal"] = replay.reaches(problem.goal)
        row["success"] = row["replay_reaches_goal"]
    return row, replay


def planner_config(s: dict) -> PlannerConfig:
    """The planner settings of a run from its ``search`` settings (particles, budget, time
    limit, first batch, survivors, backtracks)."""
    return PlannerConfig(particles=s["particles"], candidates=8, rounds=6, budget=s["budget"],
                         backend="mujoco", time_limit_s=s["time_limit_s"],
                         first_batch=s["first_batch"], survivors=s["survivors"],
                         backtracks=s["backtracks"])


def solve_seed(settings: dict) -> dict:
    """A sweep task: one seed of a task in a mode (``run``: its row), with the replay of its
    plan (``_replay``, for the GIF; never written to a result file) where it was solved and
    ``gif`` asks for it."""
    cfg = dataclasses.replace(planner_config(settings["search"]), seed=settings["seed"])
    problem = envs.make(settings["task"], None, settings["seed"])
    row, replay = run(problem, settings["mode"], cfg, settings["checkpoints"],
                      settings["scorers"])
    out = {"run": row}
    if settings["gif"] and replay is not None:
        out["_replay"] = replay
    return out


def fmt(v) -> str:
    return "-" if v is None else f"{v:g}"


def summarise(task: str, mode: str, runs: list[dict]) -> dict:
    ok = [r for r in runs if r["success"]]

    def med(k):
        return statistics.median(r[k] for r in ok) if ok else None

    return {"task": task, "mode": mode, "mechanisms": list(envs.mechanisms_of(task)),
            "success_rate": len(ok) / len(runs), "n_seeds": len(runs),
            "median_samples": med("samples"), "median_wall_s": med("wall_s"),
            "median_skeletons_tried": med("skeletons_tried"), "runs": runs}


def search(row: dict) -> dict:
    """What a row's search depended on besides its budget and time limit (which only cut
    a run short: its samples stay a lower bound)."""
    return {"particles": row.get("particles", 32), "first_batch": row.get("first_batch"),
            "survivors": row.get("survivors"), "backtracks": row.get("backtracks", 0)}


def vs_generic(row: dict, log: list[dict]) -> dict | None:
    """For a learned row, the comparison with the latest generic row of its task searched the
    same way (of its own variant, else of the main line) over the seeds both ran: the medians
    over every seed, the unsolved included (generic's at least, learned's at most), and so how
    many times fewer samples learned needs at least, with its interval."""
    if row["mode"] != "learned":
        return None
    for variant in dict.fromkeys((rows.line(row, "composition"), None)):
        g = rows.latest(log, "composition", variant, task=row["task"], mode="generic",
                        **search(row))
        if g is None:
            continue
        by_seed = {x["seed"]: x for x in g["runs"]}
        learned = [x for x in row["runs"] if x["seed"] in by_seed]
        if not learned:
            return None
        base = [by_seed[x["seed"]] for x in learned]
        return {"seeds": [x["seed"] for x in learned], "generic_date": g.get("date"),
                "generic_commit": g.get("commit"), **evaluate.against_generic(base, learned)}
    return None


def print_table(found: list[dict]) -> None:
    print(f"\n{'task':<30}{'mode':<9}{'success':>8}{'med samples':>12}{'med wall s':>11}"
          f"{'skeletons':>10}{'fewer >=':>9}{'90% interval':>15}")
    for r in found:
        vs = r.get("vs_generic") or {}
        ci = vs.get("fewer_interval_90")
        print(f"{r['task']:<30}{r['mode']:<9}{r['success_rate']:>8.2f}"
              f"{fmt(r['median_samples']):>12}{fmt(r['median_wall_s']):>11}"
              f"{fmt(r['median_skeletons_tried']):>10}{fmt(vs.get('fewer_at_least')):>9}"
              f"{'-' if ci is None else f'{ci[0]:g}-{ci[1]:g}':>15}")
    print("fewer >=: on the seeds both ran, generic's median samples over every seed (an "
          "unsolved one counted at what it spent) over learned's (an unsolved one never "
          "finishing); 90% interval: of that ratio, the seeds drawn again with both runs")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", nargs="*", default=list(envs.COMPOSITES))
    p.add_argument("--modes", nargs="*", default=list(MODES), choices=MODES)
    p.add_argument("--seeds", type=int, default=20, help="how many seeds")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--extend", action="store_true",
                   help="add the runs to the file's rows of the same task and mode (a seed run "
                        "again replaces its old run) instead of replacing the rows")
    p.add_argument("--budget", type=int, default=20_000)
    p.add_argument("--time-limit", type=float, default=1200.0, help="seconds per solve")
    p.add_argument("--particles", type=int, default=32)
    add_batch_options(p)
    p.add_argument("--checkpoint", action="append", default=[], metavar="MECHANISM=DIR",
                   help="learned mode: this checkpoint for a mechanism instead of the shipped "
                        "one (repeatable)")
    p.add_argument("--no-scorers", action="store_true",
                   help="learned mode: the samplers do not rank their candidates with the "
                        "checkpoints' success scorers")
    p.add_argument("--no-gif", action="store_true")
    p.add_argument("--variant", default=None, metavar="NAME",
                   help="label the rows as an experiment, kept apart from the main line in "
                        "docs/results.md")
    p.add_argument("--recount", action="store_true",
                   help="run nothing: compare the log's latest rows again (learned against "
                        "generic) and print their table")
    p.add_argument("--out", type=Path, default=LOG,
                   help="the log the rows are appended to (plans render beside it)")
    sweep.add_sweep_arguments(p)
    args = p.parse_args(argv)
    if args.seeds < 1 or args.first_seed < 0:
        p.error(f"--seeds must be positive and --first-seed not negative, got {args.seeds} "
                f"and {args.first_seed}")
    checkpoints = {}
    for item in args.checkpoint:
        mech, sep, path = item.partition("=")
        if not sep or mech not in envs.ALL or not Path(path).is_dir():
            p.error(f"--checkpoint wants MECHANISM=DIR with a mechanism of {envs.ALL} and a "
                    f"checkpoint directory, got {item!r}")
        checkpoints[mech] = path
    out = args.out
    log = rows.read(out)
    if args.recount:
        latest = {}
        for r in log:  # the last row of each task, mode and setting
            latest[json.dumps([r["task"], r["mode"], search(r), r.get("scorers", True),
                               r.get("checkpoints") or {}, rows.line(r, "composition")])] = r
        if not latest:
            p.error(f"--recount: {out} holds no rows")
        found = [{**r, "vs_generic": vs_generic(r, log)} for r in latest.values()]
        print_table(found)
        return 0
    try:
        runner = sweep.runner_from_args(args)
    except SweepError as exc:
        p.error(str(exc))
    enable_compilation_cache()
    search_args = {"particles": args.particles, "budget": args.budget,
                   "time_limit_s": args.time_limit, "first_batch": args.first_batch,
                   "survivors": args.survivors, "backtracks": args.backtracks}
    cfg = planner_config(search_args)
    argv = sys.argv[1:] if argv is None else list(argv)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    settings = {"budget": args.budget, "time_limit_s": args.time_limit,
                "particles": args.particles, "first_batch": args.first_batch,
                "survivors": args.survivors, "backtracks": args.backtracks,
                "scorers": not args.no_scorers, "checkpoints": checkpoints,
                "first_seed": args.first_seed, "variant": args.variant,
                "config": {k: v for k, v in vars(cfg).items() if k != "motion"},
                "command": shlex.join(["python", "benchmarks/composition.py", *argv])}
    shared = {"search": search_args, "scorers": not args.no_scorers, "gif": not args.no_gif,
              "checkpoints": {m: str(Path(d).resolve()) for m, d in checkpoints.items()}}
    groups = [(task, mode) for task in args.tasks for mode in args.modes]
    tasks = [sweep.Task(f"{task}/{mode}/{seed}",
                        {**shared, "task": task, "mode": mode, "seed": seed})
             for task, mode in groups for seed in seeds]
    job = None if runner.embedded else rows.sweep_file(out, "composition", solve_seed, shared)
    measured, done, lost, gif_done = [], {}, [], set()

    def render(task: str, mode: str, got: list[dict]) -> None:
        """The task's first solved plan (modes and seeds in order) as a GIF and key frames."""
        for r in got:
            if args.no_gif or task in gif_done:
                return
            if r["run"]["success"] and r.get("_replay") is not None:
                d = out.parent / "composition"
                d.mkdir(parents=True, exist_ok=True)
                problem = envs.make(task, None, r["run"]["seed"])
                render_replay(problem.scene, r["_replay"], d / f"{task}.gif", d / f"{task}.png",
                              fps=10, size=(320, 240))
                gif_done.add(task)

    def write(task: str, mode: str) -> None:
        got = [done[f"{task}/{mode}/{seed}"] for seed in seeds]
        if any(r.get("failed") for r in got):
            lost.extend(f"{r['key']}: {r['error']}" for r in got if r.get("failed"))
            print(f"{task} {mode}: no row, a solve failed", file=sys.stderr)
            return
        render(task, mode, got)
        runs = [r["run"] for r in got]
        row = {"task": task, "mode": mode, **settings}
        if mode == "basis":
            row["basis_max_skeleton_length"] = BASIS_LENGTH
        was = (rows.latest(log, "composition", args.variant, task=task, mode=mode,
                           **search(row)) if args.extend else None)
        if args.extend and was is None:
            print(f"--extend: no earlier {task} {mode} row searched so: a new row")
        if was is not None:  # --extend: a seed run again replaces its old run
            runs = sorted([r for r in was["runs"] if r["seed"] not in seeds] + runs,
                          key=lambda r: r["seed"])
            row["extends"] = {k: was.get(k) for k in ("commit", "date", "seeds")}
        row.update(summarise(task, mode, runs), seeds=[r["seed"] for r in runs])
        if (vs := vs_generic(row, log + [row])) is not None:
            row["vs_generic"] = vs
        measured.append(rows.append(out, row))  # after every row: nothing lost
        log.append(measured[-1])

    with runner:
        pending = list(groups)
        for result in runner.run(solve_seed, tasks, out=job, settings=shared,
                                 desc="composition", unit="solve"):
            done[result["key"]] = result
            if not result.get("failed"):
                task, mode, _ = result["key"].split("/")
                print(json.dumps({"task": task, "mode": mode, **result["run"]}), flush=True)
            while pending and all(f"{'/'.join(pending[0])}/{s}" in done for s in seeds):
                write(*pending.pop(0))
    if job is not None and not lost:
        rows.sweep_done(job)
    print_table(measured)
    print(f"appended {len(measured)} rows to {out}; python -m benchmarks.report rebuilds "
          "docs/results.md")
    if lost:
        print(f"{len(lost)} solves failed ({lost[0]}); run the same command again to retry "
              "them", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
