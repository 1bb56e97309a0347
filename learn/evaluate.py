"""Evaluate a checkpoint on validation seeds; choose per step between learned and generic.

A checkpoint is solved on instances it never trained on (:data:`EVAL_SEEDS` and up, apart from
self-play's 100 and the benchmark's 1000). A learned sampler is not better than the generic one
at every step (the lever's learned weight grasp survives its rollouts less often than the
generic one). Which one pays is decided end to end: :func:`select_steps` puts each learned step
back on the generic sampler in turn and keeps the change where the median samples to the first
solution fall to :data:`MIN_GAIN` of the best so far or below, with no more instances unsolved.
The weights stay in the checkpoint; only the macro stops naming the steps put back. The solves
of one configuration are independent: they run on a :class:`learn.sweep.Runner` (in this
process by default, or on Ray workers with ``--workers`` / ``--ray``).

    python -m learn.evaluate --mechanism lever                      # every solve, the median
    python -m learn.evaluate --mechanism lever --select --out D     # and write D with the choice
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shutil
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import envs
from learn import checkpoint, sweep
from learn.induction import macro_from_json, macro_to_json
from mjx_tamp.errors import ConfigError, MjxTampError, SweepError
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.symbolic import Macro

EVAL_SEEDS = 500
MIN_GAIN = 0.9
"""A step goes back to the generic sampler only where that takes the median to at most this
fraction of what it was: a few validation instances are noisy, and a tie keeps the learned."""


def _print(msg: str) -> None:
    print(msg, flush=True)


def planner_config(budget: int = 2000, particles: int = 8, time_limit_s: float = 150.0,
                   first_batch: int | None = None, survivors: int | None = None,
                   backtracks: int = 0) -> PlannerConfig:
    """The settings evaluations plan with: the macro's skeleton alone, native rollouts."""
    return PlannerConfig(particles=particles, candidates=8, rounds=6, budget=budget,
                         backend="mujoco", max_skeletons=1, grow_skeletons=False,
                         time_limit_s=time_limit_s, first_batch=first_batch,
                         survivors=survivors, backtracks=backtracks)


def solve_instance(mechanism: str, obj: str, seed: int, cfg: PlannerConfig, macro: Macro,
                   samplers) -> dict:
    """One solve of ``macro`` on (object, seed): its success, rolled-out samples, wall time,
    candidates drawn per sampler and per-step [rolled out, survived]."""
    p = envs.make(mechanism, obj, seed)
    r = Planner(p.scene, dataclasses.replace(cfg, seed=seed), samplers).solve(
        p.state, p.goal, [macro])
    return {"obj": obj, "seed": seed, "success": r.success, "samples": r.rolled_out,
            "wall_s": round(r.wall_s, 1),
            "drawn": {k: v["candidates"] for k, v in r.sampler_counts.items()},
            "step_yield": step_yields(r.accounting)}


def instance_task(settings: dict) -> dict:
    """A sweep task: :func:`solve_instance` from JSON settings (mechanism, obj, seed, config,
    macro, samplers: a :func:`learn.train.sampler_source` or None for the generic ones)."""
    from learn.train import samplers_of

    samplers = samplers_of(settings["samplers"]) if settings["samplers"] else None
    return solve_instance(settings["mechanism"], settings["obj"], settings["seed"],
                          sweep.from_json(PlannerConfig, settings["config"]),
                          macro_from_json(settings["macro"]), samplers)


def solve_instances(mechanism: str, objects, seeds, cfg: PlannerConfig, macro: Macro,
                    samplers, label: str, log=_print, runner: sweep.Runner | None = None,
                    source: dict | None = None, out: Path | None = None) -> list[dict]:
    """:func:`solve_instance` per (object, seed), in that order, on ``runner`` (default: here,
    one after another); on workers, ``source`` (:func:`learn.train.sampler_source`) says how
    they load ``samplers``. ``out``: the sweep's result file (resumable). A solve that fails
    raises :class:`SweepError` once the others are done."""
    runner = runner or sweep.Runner()
    if samplers and source is None and not runner.embedded:
        raise ConfigError("learned samplers on workers need source, how a worker loads them "
                          "(learn.train.sampler_source)")
    shared = {"mechanism": mechanism, "config": sweep.to_json(cfg),
              "macro": macro_to_json(macro), "samplers": source if samplers else None}
    tasks = [sweep.Task(f"{obj}_s{seed}", {**shared, "obj": obj, "seed": seed})
             for obj in objects for seed in seeds]

    def local(settings):  # here: the macro and samplers already in hand
        return solve_instance(mechanism, settings["obj"], settings["seed"], cfg, macro,
                              samplers)

    runs, lost = {}, []
    for row in runner.run(instance_task, tasks, out=out, settings=shared, local=local,
                          desc=f"{mechanism} {label}", unit="solve"):
        if row.get("failed"):
            lost.append(f"{row['key']}: {row['error']}")
            log(f"  {mechanism} {row['key']} ({label}): failed: {row['error']}")
            continue
        runs[row["key"]] = sweep.payload(row)
        r = runs[row["key"]]
        log(f"  {mechanism} {r['obj']} seed {r['seed']} ({label}): success={r['success']}, "
            f"{r['samples']} samples, {r['wall_s']:.0f} s")
    if lost:
        raise SweepError(f"{mechanism} ({label}): {len(lost)} of {len(tasks)} solves failed "
                         f"({lost[0]})")
    return [runs[t.key] for t in tasks]


def pooled(per_step: list) -> list[list[int]]:
    """[rolled out, survived] per step index, summed over sequences of (rolled out, survived)
    pairs, one pair per step."""
    out: list[list[int]] = []
    for seq in per_step:
        for k, (n, s) in enumerate(seq):
            if k == len(out):
                out.append([0, 0])
            out[k][0] += n
            out[k][1] += s
    return out


def step_yields(accounting) -> list[list[int]]:
    """[rolled out, survived] per step of the macro, summed over the solve's attempts."""
    return pooled([[(st.rolled_out, st.survived) for st in attempt] for attempt in accounting])


def one_at_a_time(runs) -> float | None:
    """Rollouts a one-sample-at-a-time search would need per solution, from the pooled per-step
    yields: sum over steps of rolled out / survived. Unlike samples to the first solution it
    has no floor at particles x steps, so it shows a sampler's precision where a batch of
    generic samples already holds a success; None if some step never survived."""
    steps = pooled([r["step_yield"] for r in runs])
    if not steps or any(s == 0 for _, s in steps):
        return None
    return round(sum(n / s for n, s in steps), 2)


def summary(runs):
    """(fraction solved, median samples of the solved runs or None, one at a time)."""
    ok = [r["samples"] for r in runs if r["success"]]
    return (len(ok) / len(runs), statistics.median(ok) if ok else None, one_at_a_time(runs))


def median_bounds(runs) -> tuple[float, float | None]:
    """Bounds on the median samples to the first solution over all of ``runs``, the unsolved
    ones included, where :func:`summary`'s median leaves them out (and so flatters a sampler
    that fails on the hard instances). An unsolved run would have needed at least what it had
    spent when it stopped, the lower bound; or it might never have finished, the upper bound
    (None where half the runs or more are unsolved)."""
    lower = statistics.median(r["samples"] for r in runs)
    upper = statistics.median(r["samples"] if r["success"] else math.inf for r in runs)
    return float(lower), None if math.isinf(upper) else float(upper)


def fewer_at_least(baseline, runs) -> float | None:
    """How many times fewer samples ``runs`` need than ``baseline`` at least, instance by
    instance the same (the median over all instances, baseline's lower bound over runs' upper
    bound); None where runs' upper bound is unknown."""
    return against_generic(baseline, runs)["fewer_at_least"]


def against_generic(generic, learned) -> dict:
    """The comparison the benchmarks record, instance by instance the same: generic's median
    over every instance at least, learned's at most, :func:`fewer_at_least`, and its
    :func:`ratio_interval`."""
    if len(generic) != len(learned):
        raise ValueError(f"{len(generic)} baseline runs against {len(learned)}")
    lower, _ = median_bounds(generic)
    _, upper = median_bounds(learned)
    return {"generic_median_at_least": lower, "learned_median_at_most": upper,
            "fewer_at_least": None if not upper else round(lower / upper, 2),
            "fewer_interval_90": ratio_interval(generic, learned)}


def ratio_interval(generic, learned, confidence: float = 0.9, resamples: int = 4000,
                   seed: int = 0) -> list[float] | None:
    """A paired bootstrap interval of :func:`fewer_at_least`: the instances drawn again with
    replacement, each with both of its runs, ``resamples`` times, and the central
    ``confidence`` of the ratios (percentiles; a draw whose learned median is unsolved counts
    as 0). Searches are chaotic: the same code, checkpoints and seeds on another machine can
    move a single instance several times either way, so a median of 10-20 instances is a
    coarse estimate.
    None for fewer than 5 instances."""
    if len(generic) != len(learned):
        raise ValueError(f"{len(generic)} baseline runs against {len(learned)}")
    if not 0 < confidence < 1 or resamples < 1:
        raise ConfigError(f"an interval needs a confidence in (0, 1) and at least one "
                          f"resample, got {confidence} and {resamples}")
    if len(generic) < 5:
        return None
    g = np.array([float(r["samples"]) for r in generic])
    lr = np.array([float(r["samples"]) if r["success"] else np.inf for r in learned])
    pick = np.random.default_rng(seed).integers(0, len(g), (resamples, len(g)))
    ratio = np.median(g[pick], axis=1) / np.median(lr[pick], axis=1)
    tail = (1 - confidence) / 2 * 100
    return [round(float(v), 2) for v in np.percentile(ratio, [tail, 100 - tail])]


def floor_samples(steps: int, particles: int, first_batch: int | None = None,
                  survivors: int | None = None) -> int:
    """The samples a ``steps``-step solve spends when every round rolls out its full width
    (:class:`PlannerConfig`: ``particles``, or ``first_batch`` doubling up to it) and every
    rollout succeeds: each step but the last rolls rounds until ``survivors`` (default a
    quarter of the particles) pass, the last one round. A precise sampler's median sits here,
    so generic's median over it is the most times fewer any sampler can show at these
    settings (a round with too few valid candidates rolls out fewer, so it is not a hard
    bound)."""
    if steps < 1 or particles < 1:
        raise ValueError(f"steps and particles must be positive, got {steps}, {particles}")
    cfg = PlannerConfig(particles=particles, first_batch=first_batch, survivors=survivors)
    spent, r = 0, 0
    while spent < cfg.survivors_needed:
        spent, r = spent + cfg.round_width(r), r + 1
    return (steps - 1) * spent + cfg.round_width(0)


def against_floor(generic, steps: int, particles: int, first_batch: int | None,
                  survivors: int | None) -> dict:
    """:func:`floor_samples` and generic's median over every instance (at least) over it."""
    floor = floor_samples(steps, particles, first_batch, survivors)
    lower, _ = median_bounds(generic)
    return {"floor_samples": floor, "fewer_at_floor": round(lower / floor, 2)}


def cost(runs, budget: int) -> tuple[int, float]:
    """(instances not solved, median samples with an unsolved instance counted as the whole
    budget): lower is better, in that order."""
    return (sum(not r["success"] for r in runs),
            float(statistics.median(r["samples"] if r["success"] else budget for r in runs)))


def with_generic(macro: Macro, steps) -> Macro:
    """``macro`` with the given step indices back on the generic samplers."""
    return dataclasses.replace(macro, steps=tuple(
        dataclasses.replace(s, samplers=()) if k in steps else s
        for k, s in enumerate(macro.steps)))


def learned_steps(macro: Macro) -> list[int]:
    return [k for k, s in enumerate(macro.steps) if s.samplers]


def generic_steps(macro: Macro) -> list[int]:
    return [k for k, s in enumerate(macro.steps) if not s.samplers]


def select_steps(evaluate_macro, macro: Macro, budget: int, log=_print) -> tuple[Macro, dict]:
    """Greedy, step by step: put each learned step of ``macro`` on the generic sampler and keep
    that where the solved count does not fall and the median (unsolved counted as ``budget``)
    falls to at most :data:`MIN_GAIN` of the best so far. ``evaluate_macro(macro, label)``
    returns the runs of one configuration. A step ``macro`` already leaves generic stays so.
    Returns (chosen macro, report)."""
    best_runs = evaluate_macro(macro, "learned")
    best, generic = cost(best_runs, budget), []
    tried = [{"generic_steps": generic_steps(macro), "failed": best[0], "median": best[1]}]
    log(f"as the checkpoint has it: {best[0]} unsolved, median {best[1]}")
    for k in learned_steps(macro):
        trial = generic + [k]
        candidate = with_generic(macro, trial)
        c = cost(evaluate_macro(candidate, f"generic steps {trial}"), budget)
        keep = c[0] <= best[0] and c[1] <= MIN_GAIN * best[1]
        tried.append({"generic_steps": generic_steps(candidate), "failed": c[0], "median": c[1],
                      "kept": keep})
        log(f"step {k} generic (with {generic or 'none'}): {c[0]} unsolved, median {c[1]}: "
            f"{'kept' if keep else 'learned stays'}")
        if keep:
            best, generic = c, trial
    chosen = with_generic(macro, generic)
    return chosen, {"generic_steps": generic_steps(chosen), "tried": tried}


def evaluated_objects(meta: dict, mechanism: str) -> tuple[str, ...]:
    """The named objects a checkpoint trained on (all of the mechanism's when its meta lists
    none, or only procedural shapes, which have no fixed instance to solve)."""
    named = tuple(envs.variants(mechanism))
    trained = meta.get("selfplay", {}).get("objects") or named
    return tuple(o for o in trained if o in named) or named


def evaluate_checkpoint(directory: str | Path, mechanism: str, seeds: int = 2,
                        select: bool = False, out: str | Path | None = None,
                        cfg: PlannerConfig | None = None, log=_print,
                        runner: sweep.Runner | None = None) -> dict:
    """Solves ``seeds`` validation seeds per trained object with the checkpoint's macro (and,
    with ``select``, with its steps put back on the generic sampler in turn) on ``runner``
    (default: here); writes the report (and the chosen macro) into ``out``'s meta.json,
    ``out`` a copy of ``directory`` unless they are the same. Returns the report."""
    from learn.train import load_mechanism, sampler_source  # train imports this module

    if seeds < 1:
        raise ConfigError(f"evaluation seeds must be at least 1, got {seeds}")
    t0 = time.perf_counter()
    cfg = cfg or planner_config()
    meta = checkpoint.read_meta(directory)
    objects = evaluated_objects(meta, mechanism)
    seed_list = list(range(EVAL_SEEDS, EVAL_SEEDS + seeds))
    macro, samplers = load_mechanism(directory, mechanism, cfg.candidates)
    source = sampler_source(directory, mechanism, cfg.candidates)

    def evaluate_macro(m, label):
        return solve_instances(mechanism, objects, seed_list, cfg, m, samplers, label, log,
                               runner, source)

    if select:
        chosen, report = select_steps(evaluate_macro, macro, cfg.budget, log)
    else:
        runs = evaluate_macro(macro, "learned")
        n_failed, median = cost(runs, cfg.budget)
        log(f"{len(runs) - n_failed} of {len(runs)} solved, median {median} samples")
        chosen, report = macro, {"generic_steps": generic_steps(macro),
                                 "tried": [{"generic_steps": generic_steps(macro),
                                            "failed": n_failed, "median": median}]}
    report.update({"objects": list(objects), "seeds": seed_list, "budget": cfg.budget,
                   "particles": cfg.particles, "first_batch": cfg.first_batch,
                   "survivors": cfg.survivors,
                   "evaluation_s": round(time.perf_counter() - t0, 1),
                   "date": time.strftime("%Y-%m-%d")})
    if out is not None:
        out = Path(out)
        if out.resolve() != Path(directory).resolve():
            shutil.copytree(directory, out, dirs_exist_ok=True)
        meta["macro"] = macro_to_json(chosen)
        meta["evaluation"] = report
        checkpoint.write_meta(out, meta)
        log(f"wrote {out} (steps on the generic sampler: {report['generic_steps']})")
    return report


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m learn.evaluate",
                                description=__doc__.split("\n")[0])
    p.add_argument("--mechanism", required=True, choices=envs.ALL)
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="checkpoint directory (default: the shipped one)")
    p.add_argument("--seeds", type=int, default=2, help="validation seeds per trained object")
    p.add_argument("--select", action="store_true",
                   help="put each learned step back on the generic sampler in turn and keep "
                        "what lowers the median samples (needs --out)")
    p.add_argument("--out", type=Path, default=None,
                   help="write the checkpoint with the report (and the choice) here")
    sweep.add_sweep_arguments(p)
    args = p.parse_args(argv)
    if args.select and args.out is None:
        p.error("--select needs --out (the checkpoint to write)")
    from learn.train import default_checkpoint
    from mjx_tamp.sim.cache import enable_compilation_cache

    enable_compilation_cache()
    try:
        with sweep.runner_from_args(args) as runner:
            evaluate_checkpoint(args.checkpoint or default_checkpoint(args.mechanism),
                                args.mechanism, args.seeds, args.select, args.out,
                                runner=runner)
    except MjxTampError as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
