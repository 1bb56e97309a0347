"""Learned vs generic samplers: success within a sample budget and samples to first success.

Per mechanism, on held-out seeds (never used in self-play), the planner runs the mechanism's
macro once with the generic samplers and once with the learned ones from a checkpoint; with
``--loo`` it also trains with each object held out in turn and evaluates on that object (an
object the shipped checkpoint was not trained on, such as every hook tool but the l_stick, is
evaluated with the shipped checkpoint, without retraining).
Writes ``benchmarks/results/learned_vs_generic.json`` (after every split, so an interrupted run
keeps what it measured), prints a table, and draws the per-sampler breakdown (like the seed's
Fig. 9) to ``learned_vs_generic_<mechanism>.png``. Besides samples to the first solution, each
row has the rollouts per solution a one-at-a-time search would need, from the per-step yields
(:func:`one_at_a_time`), and the floor a precise sampler's median sits at
(:func:`learn.evaluate.floor_samples`, about particles x steps), with generic's median over it:
the most times fewer any sampler can show at the run's settings.

    python benchmarks/learned_vs_generic.py --mechanisms hook --seeds 20
    python benchmarks/learned_vs_generic.py --mechanisms poke --append   # add rows to the file
    python benchmarks/learned_vs_generic.py --combine a.json b.json      # merge runs' files
    python benchmarks/learned_vs_generic.py --mechanisms edge --seeds 10 \
        --reuse-generic results/learned_vs_generic.json   # a retrained checkpoint, learned side

The file's header lists every run that wrote into it (its command line, seeds, particles,
budget and time limit); a row is kept per (mechanism, split), a later run's replacing an
earlier one's.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import envs
from envs.macros import reference_macro
from learn import checkpoint, selfplay
from learn.evaluate import (
    against_floor,
    against_generic,
    planner_config,
    solve_instances,
    summary,
)
from learn.train import LearnConfig, default_checkpoint, load_mechanism, train_mechanism
from mjx_tamp.cli import add_batch_options
from mjx_tamp.sim.cache import enable_compilation_cache

RESULTS = Path(__file__).parent / "results"
HELD_OUT_SEEDS = 1000  # evaluation seeds start here; self-play uses 100 and up


def trained_objects(checkpoint_dir: Path, objects) -> tuple[str, ...]:
    """The objects a checkpoint's self-play used (its meta lists none when it used them all)."""
    meta = checkpoint.read_meta(checkpoint_dir)
    return tuple(meta.get("selfplay", {}).get("objects") or objects)


def plot(mechanism, generic, learned, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def med(runs, k):
        v = [r["drawn"].get(k, 0) for r in runs if r["success"]]
        return statistics.median(v) if v else 0

    names = sorted({k for r in generic + learned for k in r["drawn"]})
    fig, ax = plt.subplots(figsize=(5, 4))
    for x, runs in enumerate((generic, learned)):
        bottom = 0.0
        for i, n in enumerate(names):  # one colour per sampler in both bars
            v = med(runs, n)
            ax.bar(x, v, bottom=bottom, color=f"C{i % 10}", label=n if x == 0 else None)
            bottom += v
    ax.set_xticks([0, 1], ["generic", "learned"])
    ax.set_ylabel("candidates drawn per sampler (median)")
    ax.set_title(f"{mechanism}: samples to the first solution")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def read_results(path: Path) -> tuple[list[dict], dict[tuple[str, str], dict]]:
    """A result file's runs (one header each) and its rows by (mechanism, split)."""
    try:
        data = json.loads(path.read_text())
        head = data[0]["header"]
        return head.get("runs", [head]), {(r["mechanism"], r["split"]): r for r in data[1:]}
    except (OSError, ValueError, KeyError, IndexError, TypeError) as e:
        raise SystemExit(f"learned_vs_generic: {path} is not a result file of this benchmark "
                         f"({type(e).__name__}: {e})") from None


def stored_generic(path: Path, args) -> dict:
    """The rows of result file ``path``, refused unless every run that wrote it used this
    run's budget, particles, first batch, survivors, backtracks and time limit."""
    runs, rows = read_results(path)
    want = (args.budget, args.particles, args.first_batch, args.survivors, args.backtracks,
            args.time_limit)
    for r in runs:
        have = (r.get("budget"), r.get("particles"), r.get("first_batch"), r.get("survivors"),
                r.get("backtracks", 0), r.get("time_limit_s"))
        if have != want:
            raise SystemExit(f"learned_vs_generic: {path} was measured with (budget, particles, "
                             f"first batch, survivors, backtracks, time limit) {have}, not "
                             f"{want}")
    return rows


def reused(rows: dict, mech: str, split: str, objects, seeds, path: Path) -> list[dict]:
    """The stored generic runs of (mech, split) on ``objects`` x ``seeds``, in that order."""
    have = {(r["obj"], r["seed"]): r for r in rows.get((mech, split), {}).get("generic_runs", [])}
    missing = [(o, s) for o in objects for s in seeds if (o, s) not in have]
    if missing:
        raise SystemExit(f"learned_vs_generic: {path} has no generic run of {mech} ({split}) "
                         f"for {len(missing)} instances, e.g. {missing[0]}")
    return [have[(o, s)] for o in objects for s in seeds]


def write_results(path: Path, runs: list[dict], rows: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([{"header": {"runs": runs}}, *rows.values()], indent=1))


def plot_path(out: Path, mechanism: str) -> Path:
    return out.with_name(f"{out.stem}_{mechanism}.png")


def print_table(rows) -> None:
    print(f"\n{'mechanism':<15}{'split':<28}{'generic ok':>11}{'median':>8}{'1-at-a-time':>12}"
          f"{'learned ok':>11}{'median':>8}{'1-at-a-time':>12}{'fewer >=':>9}{'floor':>7}"
          f"{'at floor':>9}")
    for r in rows:
        print(f"{r['mechanism']:<15}{r['split']:<28}{r['generic_success']:>11.2f}"
              f"{r['generic_median_samples'] or '-':>8}{r['generic_one_at_a_time'] or '-':>12}"
              f"{r['learned_success']:>11.2f}{r['learned_median_samples'] or '-':>8}"
              f"{r['learned_one_at_a_time'] or '-':>12}{r.get('fewer_at_least') or '-':>9}"
              f"{r.get('floor_samples') or '-':>7}{r.get('fewer_at_floor') or '-':>9}")
    print("fewer >=: generic's median over every instance (an unsolved one counted at the "
          "samples it spent) over learned's (an unsolved one never finishing)\n"
          "floor: the samples a solve spends when every rollout succeeds; at floor: generic's "
          "median over it, the most times fewer a sampler can show at these settings")


def combine(paths: list[Path], out: Path) -> int:
    """One result file (and its plots) from several runs' files."""
    runs, rows = [], {}
    for path in paths:
        file_runs, file_rows = read_results(path)
        runs += file_runs
        rows.update(file_rows)
    settings = {(r.get("particles"), r.get("first_batch"), r.get("survivors")) for r in runs}
    for r in rows.values():  # files written before the bounds were recorded get them too
        r.update(against_generic(r["generic_runs"], r["learned_runs"]))
        if len(settings) == 1 and "floor_samples" not in r:  # one setting: the floor is known
            r.update(against_floor(r["generic_runs"], len(reference_macro(r["mechanism"]).steps),
                                   *next(iter(settings))))
    write_results(out, runs, rows)
    for r in rows.values():
        if r["split"] == "held_out_seeds":
            plot(r["mechanism"], r["generic_runs"], r["learned_runs"],
                 plot_path(out, r["mechanism"]))
    print(f"wrote {out} ({len(rows)} rows from {len(paths)} files)")
    print_table(rows.values())
    return 0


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
    p.add_argument("--out", type=Path, default=RESULTS / "learned_vs_generic.json")
    p.add_argument("--append", action="store_true",
                   help="merge into --out: keep its rows and runs, replace those re-measured")
    p.add_argument("--reuse-generic", type=Path, default=None, metavar="FILE",
                   help="take the generic runs from this result file instead of running them "
                        "(when only the learned samplers changed); each instance must be there "
                        "under the same budget, particles and time limit; the header names it")
    p.add_argument("--combine", type=Path, nargs="+", default=None,
                   help="run nothing: write the rows and runs of these result files into --out")
    args = p.parse_args(argv)
    if args.loo_only and not args.loo:
        p.error("--loo-only needs --loo")
    if args.combine:
        return combine(args.combine, args.out)
    enable_compilation_cache()
    cfg = planner_config(args.budget, args.particles, args.time_limit, args.first_batch,
                         args.survivors, args.backtracks)
    seeds = list(range(HELD_OUT_SEEDS, HELD_OUT_SEEDS + args.seeds))
    argv = sys.argv[1:] if argv is None else list(argv)
    header = {"machine": platform.platform(), "date": time.strftime("%Y-%m-%d"),
              "seeds": seeds, "particles": args.particles, "first_batch": args.first_batch,
              "survivors": args.survivors, "backtracks": args.backtracks,
              "temperature": args.temperature, "scorers": not args.no_scorers,
              "budget": args.budget,
              "time_limit_s": args.time_limit,
              "command": " ".join(["python benchmarks/learned_vs_generic.py", *argv]),
              "mechanisms": args.mechanisms}
    stored = None
    if args.reuse_generic is not None:
        stored = stored_generic(args.reuse_generic, args)
        header["generic_runs_from"] = str(args.reuse_generic)
    runs, rows = read_results(args.out) if args.append and args.out.exists() else ([], {})
    runs = runs + [header]
    if args.checkpoint is not None and len(args.mechanisms) != 1:
        p.error("--checkpoint is one mechanism's: name that mechanism alone in --mechanisms")

    def base_checkpoint(mech):
        return args.checkpoint if args.checkpoint is not None else default_checkpoint(mech)

    for mech in args.mechanisms:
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
                    data_dir=data)
                splits.append((f"held_out_object:{o}", [o], ck, others))
        for split, objects, ck, trained in splits:
            trained_on = sorted(trained)
            if stored is None:
                generic = solve_instances(mech, objects, seeds, cfg, reference_macro(mech),
                                          None, "generic")
            else:
                generic = reused(stored, mech, split, objects, seeds, args.reuse_generic)
            macro, samplers = load_mechanism(ck, mech, cfg.candidates, args.temperature,
                                             use_scorers=not args.no_scorers)
            learned = solve_instances(mech, objects, seeds, cfg, macro, samplers, "learned")
            gs, gm, g1 = summary(generic)
            ls, lm, l1 = summary(learned)
            row = {"mechanism": mech, "split": split, "budget": args.budget,
                   "n_instances": len(generic), "generic_success": gs,
                   "generic_median_samples": gm, "learned_success": ls,
                   "learned_median_samples": lm, "generic_one_at_a_time": g1,
                   "learned_one_at_a_time": l1, **against_generic(generic, learned),
                   **against_floor(generic, len(macro.steps), args.particles,
                                   args.first_batch, args.survivors),
                   "trained_on": trained_on,
                   "generic_runs": generic, "learned_runs": learned}
            rows[(mech, split)] = row
            if split == "held_out_seeds":
                plot(mech, generic, learned, plot_path(args.out, mech))
            print(json.dumps({k: v for k, v in row.items() if "runs" not in k}), flush=True)
            write_results(args.out, runs, rows)
    print_table(rows.values())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
