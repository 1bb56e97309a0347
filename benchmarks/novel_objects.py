"""Objects no training saw: learned against generic samplers on a held-out suite of objects.

The suite is files under ``benchmarks/objects/<mechanism>/`` (mesh files and object
descriptions, loaded as a user's own objects are, see docs/objects.md), of shapes outside the
parameters of the mechanism's training family (:mod:`envs.families`). Each is put in the
mechanism environment's varying role (the hook's tool, the edge's target, ...) and solved on
held-out seeds with the learned samplers of a checkpoint and with the generic samplers, at the
same settings, side by side. A composite task takes the suite of the mechanism whose role its
object plays (``hook_center_of_mass``: the hook's tools), or its own folder where those objects
do not fit the task (``edge_lever``: flat weights narrow enough for the lever's guides).

One row per solve is appended to ``benchmarks/results/novel_objects.jsonl`` as it finishes
(an interrupted run resumes: solves already in the log with the same settings and commit are
skipped),
and a table is printed: solved counts, median samples, median wall seconds to a validated plan,
and generic over learned for both with a paired bootstrap interval.

    python benchmarks/novel_objects.py --tasks center_of_mass --seeds 10
    python benchmarks/novel_objects.py --tasks hook hook_center_of_mass --seeds 3 --workers 2

The solves run through :class:`learn.sweep.Runner` (docs/sweeps.md): here, one after another,
by default, or on Ray workers with ``--workers N`` / ``--ray ADDRESS``; rows are appended as
each solve finishes, in whatever order the workers finish them. A fresh worker's first solves
pay its JAX compiles inside their time limit, so on workers give a time limit that allows it.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import shlex
import sys
from pathlib import Path

import numpy as np

import envs
from envs.objects import OBJECT_FILE_SUFFIXES
from learn import sweep
from learn.evaluate import planner_config, ratio_interval
from learn.library import mechanism_macros
from mjx_tamp.cli import add_batch_options
from mjx_tamp.errors import ConfigError, SweepError
from mjx_tamp.geometry.description import DESCRIPTION_SUFFIXES, read_description
from mjx_tamp.solver import solve

try:
    from benchmarks import rows
except ModuleNotFoundError:  # run as a file: python benchmarks/novel_objects.py
    import rows

LOG = rows.RESULTS / "novel_objects.jsonl"
SUITE = Path(__file__).parent / "objects"
HELD_OUT_SEEDS = 2000  # self-play uses 100 and up, learned_vs_generic 1000 and up
COMPOSITE_SUITE = {"hook_center_of_mass": "hook", "poke_slope_blocker": "poke",
                   "edge_lever": "edge_lever"}
"""The suite folder of a composite task's varying role: the suite of the mechanism that acts on
it, or one of its own where that mechanism's objects do not fit the task (edge_lever's weight
must lie between the lever board's guides, 13.6 cm apart, and the edge's suite is 19-31 cm
across)."""
SAMPLERS = ("learned", "generic")


def suite(task: str, root: Path = SUITE) -> list[Path]:
    """The held-out object files of ``task`` (sorted; a mesh a description names is not an
    object of its own unless it sits in the suite's folder)."""
    folder = root / COMPOSITE_SUITE.get(task, task)
    files = sorted(f for f in folder.glob("*") if f.suffix.lower() in OBJECT_FILE_SUFFIXES)
    described = {(folder / m).resolve() for f in files
                 if f.suffix.lower() in DESCRIPTION_SUFFIXES for m in _meshes_named(f)}
    return [f for f in files if f.resolve() not in described]


def _meshes_named(description: Path) -> list[str]:
    """The mesh file a description builds on, if any."""
    mesh = read_description(description).get("mesh")
    return [str(mesh)] if isinstance(mesh, str) else []


@functools.cache
def _planning_tools(task: str, sampler: str, checkpoint: str | None, candidates: int):
    ck = {task: checkpoint} if checkpoint and task in envs.ALL else None
    return mechanism_macros(task, learned=sampler == "learned", candidates=candidates,
                            checkpoints=ck)


def solve_one(task: str, obj: str, seed: int, sampler: str, settings: dict) -> dict:
    """One solve of ``task`` with the object file ``obj`` in its varying role: the row the log
    keeps (solved means a plan whose native replay reaches the goal)."""
    cfg = planner_config(settings["budget"], settings["particles"], settings["time_limit"],
                         settings["first_batch"], settings["survivors"], settings["backtracks"])
    cfg = dataclasses.replace(cfg, seed=seed)
    if task in envs.COMPOSITES:  # the composition is searched for, as a user's solve does
        cfg = dataclasses.replace(cfg, max_skeletons=8, grow_skeletons=True)
    macros, samplers = _planning_tools(task, sampler, settings.get("checkpoint"),
                                       cfg.candidates)
    problem = envs.make(task, obj, seed)
    sol = solve(problem, macros, samplers, cfg)
    r = sol.result
    return {"task": task, "mechanism": task if task in envs.ALL else None,
            "object": Path(obj).stem, "object_file": obj, "seed": seed, "sampler": sampler,
            "solved": sol.solved, "samples": r.rolled_out, "wall_s": round(r.wall_s, 2),
            "skeleton": r.skeleton if r.success else None,
            "blocking_step": None if r.success else r.blocking_step(),
            **settings}


def solve_task(settings: dict) -> dict:
    """A sweep task (:class:`learn.sweep.Task`): :func:`solve_one` of the task's settings."""
    s = dict(settings)
    return solve_one(s.pop("task"), s.pop("obj"), s.pop("seed"), s.pop("sampler"), s)


def checkpoint_provenance(path: str | None) -> dict:
    """For a run's checkpoint (None: the shipped ones, nothing to add): its weights' hash, as
    in its ``meta.json``, and the shipped checkpoint directory holding the same weights, if
    any (a checkpoint shipped after its run is named so in its rows by hand)."""
    if path is None:
        return {}
    from learn import checkpoint
    from learn.train import CHECKPOINTS

    sha = checkpoint.read_meta(path)["weights_sha256"]
    shipped = [d for d in sorted(CHECKPOINTS.iterdir()) if (d / "meta.json").is_file()
               and checkpoint.read_meta(d)["weights_sha256"] == sha]
    return {"checkpoint_weights_sha256": sha,
            "checkpoint_shipped_as": f"learn/checkpoints/{shipped[0].name}" if shipped else None}


def key(row: dict) -> tuple:
    return (row["task"], row["object_file"], row["seed"], row["sampler"])


def logged(log: list[dict], settings: dict, commit: str | None
           ) -> tuple[dict[tuple, dict], set[tuple]]:
    """The latest row of each solve in ``log`` at ``settings`` (what the table shows), and the
    solves among them run at ``commit`` (what a run skips: an interrupted run resumes, a run at
    a later commit, whose physics or samplers may differ, solves them again). ``+dirty`` is
    ignored: the rows a run appends make its own checkout dirty."""
    def base(c: str | None) -> str | None:
        return None if c is None else c.removesuffix("+dirty")

    latest = {key(r): r for r in log if all(r.get(k) == v for k, v in settings.items())}
    return latest, {k for k, r in latest.items() if base(r.get("commit")) == base(commit)}


def _ratio(generic: list[dict], learned: list[dict], field: str) -> dict:
    """Generic's median over learned's (unsolved: the run's value, a lower bound for generic
    and an upper bound for learned as far as the time limit allows) and a paired interval."""
    g = [{"samples": r[field], "success": True} for r in generic]
    lr = [{"samples": r[field], "success": r["solved"]} for r in learned]
    med_g = float(np.median([r[field] for r in generic]))
    med_l = float(np.median([r[field] if r["solved"] else np.inf for r in learned]))
    return {"generic_median": med_g, "learned_median": med_l if np.isfinite(med_l) else None,
            "ratio": None if not np.isfinite(med_l) or med_l == 0 else round(med_g / med_l, 2),
            "interval_90": ratio_interval(g, lr)}


def table(found: list[dict]) -> list[dict]:
    """Per task, both samplers side by side over the instances both ran."""
    out = []
    for task in dict.fromkeys(r["task"] for r in found):
        by = {s: {(r["object_file"], r["seed"]): r for r in found
                  if r["task"] == task and r["sampler"] == s} for s in SAMPLERS}
        both = sorted(set(by["learned"]) & set(by["generic"]))
        if not both:
            continue
        lrn, gen = [by["learned"][k] for k in both], [by["generic"][k] for k in both]
        out.append({"task": task, "instances": len(both),
                    "objects": len({k[0] for k in both}),
                    "learned_solved": sum(r["solved"] for r in lrn),
                    "generic_solved": sum(r["solved"] for r in gen),
                    "samples": _ratio(gen, lrn, "samples"),
                    "wall_s": _ratio(gen, lrn, "wall_s")})
    return out


def print_table(summary: list[dict]) -> None:
    head = (f"{'task':22s} {'inst':>4s} {'solved L/G':>10s} {'samples L/G':>13s} "
            f"{'x fewer [90%]':>18s} {'wall s L/G':>13s} {'x faster [90%]':>18s}")
    print(head)

    def fmt(r: dict) -> tuple[str, str]:
        lm = "-" if r["learned_median"] is None else f"{r['learned_median']:.0f}"
        iv = r["interval_90"]
        ratio = "-" if r["ratio"] is None else f"{r['ratio']:.1f}"
        return (f"{lm}/{r['generic_median']:.0f}",
                ratio + ("" if iv is None else f" [{iv[0]:.1f}, {iv[1]:.1f}]"))

    for s in summary:
        (ns, rs), (nw, rw) = fmt(s["samples"]), fmt(s["wall_s"])
        print(f"{s['task']:22s} {s['instances']:4d} "
              f"{s['learned_solved']:>4d}/{s['generic_solved']:<5d} {ns:>13s} {rs:>18s} "
              f"{nw:>13s} {rw:>18s}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tasks", nargs="*", default=[*envs.ALL, *COMPOSITE_SUITE])
    p.add_argument("--seeds", type=int, default=10, help="held-out seeds per object")
    p.add_argument("--objects", nargs="*", default=None,
                   help="only these object files (stems), default: the task's whole suite")
    p.add_argument("--budget", type=int, default=2000)
    p.add_argument("--particles", type=int, default=8)
    add_batch_options(p)
    p.add_argument("--time-limit", type=float, default=120.0, help="seconds per solve")
    p.add_argument("--checkpoint", default=None,
                   help="the learned samplers of this checkpoint (one mechanism task)")
    p.add_argument("--samplers", nargs="*", default=list(SAMPLERS), choices=SAMPLERS)
    p.add_argument("--variant", default=None, metavar="NAME",
                   help="label the rows as an experiment (another checkpoint, other settings)")
    p.add_argument("--out", type=Path, default=LOG)
    p.add_argument("--report", action="store_true", help="run nothing: print the table")
    sweep.add_sweep_arguments(p)
    args = p.parse_args(argv)
    try:
        runner = sweep.runner_from_args(args)
    except SweepError as exc:
        p.error(str(exc))
    for t in args.tasks:
        if t not in envs.ALL and t not in COMPOSITE_SUITE:
            p.error(f"unknown task {t!r}; allowed: {', '.join([*envs.ALL, *COMPOSITE_SUITE])}")
    if args.checkpoint and len(args.tasks) != 1:
        p.error("--checkpoint is one mechanism's: name that mechanism alone in --tasks")
    settings = {"budget": args.budget, "particles": args.particles,
                "first_batch": args.first_batch, "survivors": args.survivors,
                "backtracks": args.backtracks, "time_limit": args.time_limit,
                "checkpoint": args.checkpoint, "variant": args.variant}
    provenance = checkpoint_provenance(args.checkpoint)
    here = rows.commit()
    done, ran = logged(rows.read(args.out), settings, here)
    if not args.report:
        seeds = range(HELD_OUT_SEEDS, HELD_OUT_SEEDS + args.seeds)
        todo = []
        for task in args.tasks:
            files = [f for f in suite(task) if args.objects is None or f.stem in args.objects]
            if not files:
                raise ConfigError(f"no held-out objects for {task!r} under "
                                  f"{SUITE / COMPOSITE_SUITE.get(task, task)}")
            rel = [str(f.relative_to(Path.cwd())) if f.is_relative_to(Path.cwd()) else str(f)
                   for f in files]
            todo += [(task, f, s, smp) for f in rel for s in seeds for smp in args.samplers]
        command = shlex.join(["python", "benchmarks/novel_objects.py",
                              *(sys.argv[1:] if argv is None else argv)])
        todo = [t for t in todo if t not in ran]
        print(f"{len(todo)} solves to run ({len(ran)} already in {args.out} at commit {here})",
              flush=True)
        tasks = [sweep.Task("/".join(map(str, t)), {**settings, "task": t[0], "obj": t[1],
                                                    "seed": t[2], "sampler": t[3]})
                 for t in todo]
        job = None if runner.embedded else rows.sweep_file(args.out, "novel_objects",
                                                           solve_task, settings)
        lost = []
        with runner:
            for result in runner.run(solve_task, tasks, out=job, settings=settings,
                                     desc="novel objects", unit="solve"):
                if result.get("failed"):
                    lost.append(f"{result['key']}: {result['error']}")
                    print(f"  {result['key']}: failed ({result['error']})", file=sys.stderr)
                    continue
                result.pop("key")
                row = rows.append(args.out, {**result, **provenance, "command": command})
                done[key(row)] = row
                print(f"  {row['task']} {row['object']} seed {row['seed']} {row['sampler']}: "
                      f"solved={row['solved']}, {row['samples']} samples, "
                      f"{row['wall_s']:.0f} s", flush=True)
        if job is not None and not lost:
            rows.sweep_done(job)
    print_table(table([r for r in done.values() if r["task"] in args.tasks]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
