"""Learned vs generic samplers: success within a sample budget and samples to first success.

Per mechanism, on held-out seeds (never used in self-play), the planner runs the mechanism's
macro once with the generic samplers and once with the learned ones from a checkpoint; with
``--loo`` it also trains with each object held out in turn and evaluates on that object (an
object the shipped checkpoint was not trained on, such as every hook tool but the l_stick, is
evaluated with the shipped checkpoint, without retraining).
Appends one row per (mechanism, split), with both sides' runs and every setting, to
``benchmarks/results/learned_vs_generic.jsonl`` as soon as the split is measured, and prints a
table; ``python -m benchmarks.report`` draws the per-sampler breakdown (like the seed's Fig. 9).
Besides samples to the first solution, each row has the rollouts per solution a one-at-a-time
search would need, from the per-step yields (:func:`one_at_a_time`), and the floor a precise
sampler's median sits at (:func:`learn.evaluate.floor_samples`, about particles x steps), with
generic's median over it: the most times fewer any sampler can show at the run's settings.

    python benchmarks/learned_vs_generic.py --mechanisms hook --seeds 20
    python benchmarks/learned_vs_generic.py --mechanisms edge --seeds 10 \
        --reuse-generic benchmarks/results/learned_vs_generic.jsonl   # a new checkpoint
    python benchmarks/learned_vs_generic.py --combine a.jsonl b.jsonl  # other runs' --out logs

``--reuse-generic`` takes the generic runs of each instance from the latest rows of the log
measured with the same budget, particles, first batch, survivors, backtracks and time limit.

With ``--workers N`` or ``--ray ADDRESS`` the instances of each side (and the self-play of a
leave-one-object-out checkpoint) are solved on Ray workers (:mod:`learn.sweep`,
docs/sweeps.md), the solves kept under the log's ``.sweeps/`` folder until the rows are written,
so that the same command resumes after an interruption; without them, here, as before.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
from pathlib import Path

import envs
from envs.macros import reference_macro
from learn import checkpoint, selfplay, sweep
from learn.evaluate import against_floor, against_generic, planner_config, solve_instances, summary
from learn.train import (
    LearnConfig,
    default_checkpoint,
    load_mechanism,
    sampler_source,
    train_mechanism,
)
from mjx_tamp.cli import add_batch_options
from mjx_tamp.errors import SweepError
from mjx_tamp.sim.cache import enable_compilation_cache

try:
    from benchmarks import rows
except ModuleNotFoundError:  # run as a file: python benchmarks/learned_vs_generic.py
    import rows

LOG = rows.RESULTS / "learned_vs_generic.jsonl"
HELD_OUT_SEEDS = 1000  # evaluation seeds start here; self-play uses 100 and up


def trained_objects(checkpoint_dir: Path, objects) -> tuple[str, ...]:
    """The objects a checkpoint's self-play used (its meta lists none when it used them all)."""
    meta = checkpoint.read_meta(checkpoint_dir)
    return tuple(meta.get("selfplay", {}).get("objects") or objects)


def search_settings(args) -> dict:
    """What generic runs depend on besides the instance: a reused one must share them."""
    return {"budget": args.budget, "particles": args.particles, "first_batch": args.first_batch,
            "survivors": args.survivors, "backtracks": args.backtracks,
            "time_limit_s": args.time_limit}


def stored_generic(path: Path, args) -> list[dict]:
    """The rows of the log at ``path`` measured with this run's budget, particles, first
    batch, survivors, backtracks and time limit (refused if there are none)."""
    want = search_settings(args)
    found = [r for r in rows.read(path)
             if {k: r.get(k, 0 if k == "backtracks" else None) for k in want} == want]
    if not found:
        raise SystemExit(f"learned_vs_generic: {path} has no row measured with {want}")
    return found


def reused(found: list[dict], mech: str, split: str, objects, seeds, path: Path) -> list[dict]:
    """The stored generic runs of (mech, split) on ``objects`` x ``seeds``, in that order, each
    instance's from the latest row that has it."""
    have = {(x["obj"], x["seed"]): x for r in found
            if (r["mechanism"], r["split"]) == (mech, split) for x in r["generic_runs"]}
    missing = [(o, s) for o in objects for s in seeds if (o, s) not in have]
    if missing:
        raise SystemExit(f"learned_vs_generic: {path} has no generic run of {mech} ({split}) "
                         f"for {len(missing)} instances, e.g. {missing[0]}")
    return [have[(o, s)] for o in objects for s in seeds]


def print_table(found) -> None:
    print(f"\n{'mechanism':<15}{'split':<28}{'generic ok':>11}{'median':>8}{'1-at-a-time':>12}"
          f"{'learned ok':>11}{'median':>8}{'1-at-a-time':>12}{'fewer >=':>9}{'floor':>7}"
          f"{'at floor':>9}")
    for r in found:
        print(f"{r['mechanism']:<15}{r['split']:<28}{r['generic_success']:>11.2f}"
              f"{r['generic_median_samples'] or '-':>8}{r['generic_one_at_a_time'] or '-':>12}"
              f"{r['learned_success']:>11.2f}{r['learned_median_samples'] or '-':>8}"
              f"{r['learned_one_at_a_time'] or '-':>12}{r.get('fewer_at_least') or '-':>9}"
              f"{r.get('floor_samples') or '-':>7}{r.get('fewer_at_floor') or '-':>9}")
    print("fewer >=: generic's median over every instance (an unsolved one counted at the "
          "samples it spent) over learned's (an unsolved one never finishing)\n"
          "floor: the samples a solve spends when every rollout succeeds; at floor: generic's "
          "median over it, the most times fewer a sampler can show at these settings")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--mechanisms", nargs="*", default=list(envs.ALL))
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--budget", type=int, default=2000)
    p.add_argument("--loo", action="store_true", help="also leave-one-object-out")
    p.add_argument("--particles", type=int, default=8,
                   help="particles per step: samples to the first solution cannot fall below "
                        "particles x steps, so a large batch hides a sampler's precision")
    add_batch_options(p)
    p.add_argument("--temperature", type=float, default=1.0,
                   help="spread of the learned samplers' mixture components (1: as fitted)")
    p.add_argument("--no-scorers", action="store_true",
                   help="the learned samplers without their success scorers (an ablation)")
    p.add_argument("--loo-seeds", type=int, default=6, help="self-play seeds per object for "
                   "each leave-one-object-out checkpoint")
    p.add_argument("--loo-data", type=Path, default=Path("out/selfplay_loo"),
                   help="self-play datasets of the leave-one-object-out checkpoints, one folder "
                        "per mechanism (resumable: a dataset collected by learn.train with the "
                        "same settings is reused instance by instance)")
    p.add_argument("--loo-procedural", type=int, default=0, metavar="SEEDS",
                   help="also train each leave-one-object-out checkpoint on this many instances "
                        "of the mechanism's procedural objects (each a new shape; the edge's "
                        "random_flat)")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="evaluate this checkpoint instead of the shipped one (one mechanism); "
                        "with --loo each object it was not trained on is a held-out object")
    p.add_argument("--loo-only", action="store_true",
                   help="skip the held-out-seeds split (with --loo)")
    p.add_argument("--objects", nargs="*", default=None,
                   help="evaluate on these objects only (default: all of the mechanism's)")
    p.add_argument("--time-limit", type=float, default=150.0, help="seconds per solve")
    p.add_argument("--out", type=Path, default=LOG, help="the log the rows are appended to")
    p.add_argument("--append", action="store_true",
                   help="(kept for old command lines: the log always appends)")
    p.add_argument("--variant", default=None, metavar="NAME",
                   help="label the rows as an experiment, kept apart from the main line in "
                        "docs/results.md")
    p.add_argument("--reuse-generic", type=Path, default=None, metavar="LOG",
                   help="take the generic runs from this log instead of running them (when "
                        "only the learned samplers changed): each instance's from the latest "
                        "row of the same budget, particles, first batch, survivors, backtracks "
                        "and time limit, which must exist; the rows name the log")
    p.add_argument("--combine", type=Path, nargs="+", default=None, metavar="LOG",
                   help="run nothing: append the rows of these logs to --out")
    sweep.add_sweep_arguments(p)
    args = p.parse_args(argv)
    if args.loo_only and not args.loo:
        p.error("--loo-only needs --loo")
    if args.combine:
        return rows.merge(args.combine, args.out)
    try:
        runner = sweep.runner_from_args(args)
    except SweepError as exc:
        p.error(str(exc))
    enable_compilation_cache()
    cfg = planner_config(args.budget, args.particles, args.time_limit, args.first_batch,
                         args.survivors, args.backtracks)
    seeds = list(range(HELD_OUT_SEEDS, HELD_OUT_SEEDS + args.seeds))
    argv = sys.argv[1:] if argv is None else list(argv)
    settings = {**search_settings(args), "temperature": args.temperature,
                "scorers": not args.no_scorers, "seeds": seeds,
                "checkpoint": None if args.checkpoint is None else str(args.checkpoint),
                "variant": args.variant,
                "command": shlex.join(["python", "benchmarks/learned_vs_generic.py", *argv])}
    stored = None
    if args.reuse_generic is not None:
        stored = stored_generic(args.reuse_generic, args)
        settings["generic_runs_from"] = str(args.reuse_generic)
    if args.checkpoint is not None and len(args.mechanisms) != 1:
        p.error("--checkpoint is one mechanism's: name that mechanism alone in --mechanisms")

    def base_checkpoint(mech):
        return args.checkpoint if args.checkpoint is not None else default_checkpoint(mech)

    jobs = []  # the result files of the sides solved on workers

    def on_workers(mech, split, label, source=None) -> dict:
        """What solve_instances takes to run a side on the workers (nothing: here)."""
        if runner.embedded:
            return {}
        jobs.append(rows.sweep_file(args.out, f"{mech}-{split}-{label}".replace(":", "-"),
                                    "learn.evaluate:instance_task",
                                    {"search": search_settings(args), "seeds": seeds,
                                     "source": source}))
        return {"runner": runner, "source": source, "out": jobs[-1]}

    def measure(mech: str) -> list[dict]:
        """The rows of one mechanism, each appended to the log as it is measured."""
        found = []
        objs = envs.variants(mech)
        evaluated = [o for o in objs if args.objects is None or o in args.objects]
        if not evaluated:
            p.error(f"none of --objects {args.objects} is an object of {mech}; allowed: "
                    f"{', '.join(objs)}")
        base = base_checkpoint(mech)
        base_objects = trained_objects(base, objs)
        splits = [] if args.loo_only else [("held_out_seeds", evaluated, base, base_objects)]
        if args.loo:
            # one dataset for all of the mechanism's splits: an object's instances are
            # collected once and each split trains on the instances of the other objects
            data = args.loo_data / mech
            sp_seeds = tuple(range(100, 100 + args.loo_seeds))
            extra = envs.training_variants(mech) if args.loo_procedural else ()
            for o in evaluated:
                if o not in base_objects:  # the checkpoint never saw it: no retraining
                    splits.append((f"held_out_object:{o}", [o], base, base_objects))
                    continue
                ck = Path(tempfile.mkdtemp()) / mech
                others = tuple(x for x in objs if x != o) + extra
                train_mechanism(mech, ck, LearnConfig(selfplay=selfplay.SelfPlayConfig(
                    seeds=sp_seeds, objects=others,
                    procedural_seeds=tuple(range(100, 100 + args.loo_procedural)))),
                    data_dir=data, runner=runner)
                splits.append((f"held_out_object:{o}", [o], ck, others))
        for split, objects, ck, trained in splits:
            trained_on = sorted(trained)
            if stored is None:
                generic = solve_instances(mech, objects, seeds, cfg, reference_macro(mech),
                                          None, "generic", **on_workers(mech, split, "generic"))
            else:
                generic = reused(stored, mech, split, objects, seeds, args.reuse_generic)
            macro, samplers = load_mechanism(ck, mech, cfg.candidates, args.temperature,
                                             use_scorers=not args.no_scorers)
            source = None if runner.embedded else sampler_source(
                ck, mech, cfg.candidates, args.temperature, not args.no_scorers)
            learned = solve_instances(mech, objects, seeds, cfg, macro, samplers, "learned",
                                      **on_workers(mech, split, "learned", source))
            gs, gm, g1 = summary(generic)
            ls, lm, l1 = summary(learned)
            row = {"mechanism": mech, "split": split, "budget": args.budget,
                   "n_instances": len(generic), "generic_success": gs,
                   "generic_median_samples": gm, "learned_success": ls,
                   "learned_median_samples": lm, "generic_one_at_a_time": g1,
                   "learned_one_at_a_time": l1, **against_generic(generic, learned),
                   **against_floor(generic, len(macro.steps), args.particles,
                                   args.first_batch, args.survivors),
                   "trained_on": trained_on, "objects": objects, **settings}
            if split != "held_out_seeds":
                row.update(loo_seeds=args.loo_seeds, loo_procedural=args.loo_procedural)
            row.update(generic_runs=generic, learned_runs=learned)
            found.append(rows.append(args.out, row))  # after every split: nothing lost
            print(json.dumps({k: v for k, v in row.items() if "runs" not in k}), flush=True)
        return found

    measured = []
    try:
        for mech in args.mechanisms:
            measured += measure(mech)
    except SweepError as exc:  # a solve failed: the rows before it are in the log
        print(f"learned_vs_generic: {exc}; run the same command again to retry",
              file=sys.stderr)
        return 1
    finally:
        runner.close()
    for job in jobs:  # every row is in the log
        rows.sweep_done(job)
    print_table(measured)
    print(f"appended {len(measured)} rows to {args.out}; python -m benchmarks.report rebuilds "
          "docs/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
