"""Composition benchmark: tasks that need two mechanisms in one plan.

Per composite task, over seeds: (a) basis operators only, generic samplers (a longer skeleton
bound, since the composition is 4-7 basis steps); (b) the six mechanisms induced from their
demonstrations, generic samplers; (c) the six mechanisms of the shipped checkpoints, learned
samplers. Success rate, samples (rolled out) and wall time to the first solution, skeletons
tried, and which skeleton solved it. Writes ``benchmarks/results/composition.json`` (after every
row), prints a table, and renders one solved plan per task as
``benchmarks/results/composition/<task>.gif``.

    python benchmarks/composition.py --seeds 2 --budget 8000     # about an hour on 2 cores
    python benchmarks/composition.py --modes generic --first-seed 5 --seeds 5 --extend
                                                # seeds 5-9 added to the rows' earlier seeds
    python benchmarks/composition.py --recount --out F   # F's comparisons again, from its runs

A learned row is compared with the generic row of its task that was searched the same way
(particles, first batch, survivors, backtracks), on the seeds both ran, by the medians over
every seed with the unsolved ones included: an unsolved generic seed counts at the samples it
had spent, a lower bound on what it needed, and an unsolved learned seed as never finishing.
The ratio is so a lower bound on how many times fewer samples the learned samplers need. Its
90% interval comes from drawing the seeds again with replacement, each with both of its runs
(``learn.evaluate.ratio_interval``): one solve is chaotic, and the same seeds on another machine
moved single seeds 7-13x either way.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import statistics
import time
from pathlib import Path

import envs
from learn import evaluate
from learn.library import mechanism_macros
from mjx_tamp.cli import add_batch_options
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.playback import render_replay, replay_plan
from mjx_tamp.sim.cache import enable_compilation_cache

RESULTS = Path(__file__).parent / "results"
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


def settings(row: dict) -> tuple:
    """What a row's search depended on besides its budget and time limit (which only cut
    a run short: its samples stay a lower bound)."""
    run = row["run"]
    return (run.get("particles", 32), run.get("first_batch"), run.get("survivors"),
            run.get("backtracks", 0))


def add_vs_generic(rows: list[dict]) -> None:
    """Give each learned row, where a generic row of its task was searched the same way, the
    comparison over the seeds both ran: the medians over every seed, the unsolved included
    (generic's at least, learned's at most), and so how many times fewer samples learned needs
    at least."""
    generic = {(r["task"], settings(r)): r for r in rows if r["mode"] == "generic"}
    for r in rows:
        g = generic.get((r["task"], settings(r))) if r["mode"] == "learned" else None
        r.pop("vs_generic", None)
        if g is None:
            continue
        by_seed = {x["seed"]: x for x in g["runs"]}
        learned = [x for x in r["runs"] if x["seed"] in by_seed]
        if not learned:
            continue
        base = [by_seed[x["seed"]] for x in learned]
        r["vs_generic"] = {"seeds": [x["seed"] for x in learned],
                           **evaluate.against_generic(base, learned)}


def print_table(rows: list[dict]) -> None:
    print(f"\n{'task':<30}{'mode':<9}{'success':>8}{'med samples':>12}{'med wall s':>11}"
          f"{'skeletons':>10}{'fewer >=':>9}{'90% interval':>15}")
    for r in rows:
        vs = r.get("vs_generic", {})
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
    p.add_argument("--recount", action="store_true",
                   help="run nothing: compare the --out file's stored rows again (learned "
                        "against generic) and print its table")
    p.add_argument("--out", type=Path, default=RESULTS / "composition.json",
                   help="results file; its rows of tasks and modes not rerun are kept")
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
    enable_compilation_cache()
    cfg = PlannerConfig(particles=args.particles, candidates=8, rounds=6, budget=args.budget,
                        backend="mujoco", time_limit_s=args.time_limit,
                        first_batch=args.first_batch, survivors=args.survivors,
                        backtracks=args.backtracks)
    header = {"machine": platform.platform(), "date": time.strftime("%Y-%m-%d"),
              "config": {k: v for k, v in vars(cfg).items() if k != "motion"},
              "note": "the config of the last run; each row's 'run' has its own settings",
              "basis_max_skeleton_length": BASIS_LENGTH}
    out = args.out
    out.parent.mkdir(parents=True, exist_ok=True)
    # rows of (task, mode) pairs not rerun now are kept from the last run, each with the
    # settings it was measured under
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    run_info = {"date": header["date"], "budget": args.budget, "time_limit_s": args.time_limit,
                "seeds": args.seeds, "first_seed": args.first_seed,
                "particles": args.particles, "first_batch": args.first_batch,
                "survivors": args.survivors, "backtracks": args.backtracks,
                **({"checkpoints": checkpoints} if checkpoints else {}),
                **({"scorers": False} if args.no_scorers else {})}
    old = []
    if out.exists():
        data = json.loads(out.read_text())
        was = data[0]["header"]
        for r in data[1:]:
            r.setdefault("run", {"date": was.get("date"), "budget": was["config"]["budget"],
                                 "time_limit_s": was["config"]["time_limit_s"],
                                 "seeds": r.get("n_seeds")})
            old.append(r)
    if args.recount:
        if not old:
            p.error(f"--recount: {out} holds no rows")
        add_vs_generic(old)
        out.write_text(json.dumps([data[0]] + old, indent=1))
        print_table(old)
        return 0
    rerun = {(t, m) for t in args.tasks for m in args.modes}
    rows = [r for r in old if (r["task"], r["mode"]) not in rerun]
    earlier = {(r["task"], r["mode"]): r for r in old} if args.extend else {}
    for (task, mode), was in earlier.items():
        have = settings(was)
        want = settings({"run": run_info})
        if (task, mode) in rerun and have != want:
            p.error(f"--extend: the {task} {mode} row was measured with (particles, first "
                    f"batch, survivors, backtracks) {have}, not {want}")
    for task in args.tasks:
        gif_done = args.no_gif
        for mode in args.modes:
            runs = []
            for seed in seeds:
                problem = envs.make(task, None, seed)
                row, replay = run(problem, mode, dataclasses.replace(cfg, seed=seed), checkpoints,
                                  not args.no_scorers)
                runs.append(row)
                print(json.dumps({"task": task, "mode": mode, **row}), flush=True)
                if row["success"] and not gif_done:
                    d = out.parent / "composition"
                    d.mkdir(exist_ok=True)
                    render_replay(problem.scene, replay, d / f"{task}.gif", d / f"{task}.png",
                                  fps=10, width=320, height=240)
                    gif_done = True
            info = run_info
            if (task, mode) in earlier:
                was = earlier[task, mode]
                runs = sorted([r for r in was["runs"] if r["seed"] not in seeds] + runs,
                              key=lambda r: r["seed"])
                info = {**run_info, "extends": was["run"]}
            rows.append({**summarise(task, mode, runs), "run": info})
            order = {(t, m): i for i, (t, m) in enumerate(
                (t, m) for t in envs.COMPOSITES for m in MODES)}
            rows.sort(key=lambda r: order[r["task"], r["mode"]])
            add_vs_generic(rows)
            out.write_text(json.dumps([{"header": header}] + rows, indent=1))
    print_table(rows)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
