"""Learned vs generic samplers: success within a sample budget and samples to first success.

Per mechanism, on held-out seeds (never used in self-play), the planner runs the mechanism's
macro once with the generic samplers and once with the learned ones from a checkpoint; with
``--loo`` it also trains with each object held out in turn and evaluates on that object.
Writes ``benchmarks/results/learned_vs_generic.json``, prints a table, and draws the
per-sampler breakdown (like the seed's Fig. 9) to ``learned_vs_generic_<mechanism>.png``.

    python benchmarks/learned_vs_generic.py --mechanisms hook --seeds 20
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import statistics
import tempfile
import time
from pathlib import Path

import envs
from envs.macros import reference_macro
from learn import selfplay
from learn.train import LearnConfig, default_checkpoint, load_mechanism, train_mechanism
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.sim.cache import enable_compilation_cache

RESULTS = Path(__file__).parent / "results"
HELD_OUT_SEEDS = 1000  # evaluation seeds start here; self-play uses 100 and up


def evaluate(mechanism, objects, seeds, cfg, macro, samplers) -> list[dict]:
    runs = []
    for obj in objects:
        for seed in seeds:
            p = envs.make(mechanism, obj, seed)
            r = Planner(p.scene, dataclasses.replace(cfg, seed=seed), samplers).solve(
                p.state, p.goal, [macro])
            runs.append({"obj": obj, "seed": seed, "success": r.success,
                         "samples": r.rolled_out,
                         "drawn": {k: v["candidates"] for k, v in r.sampler_counts.items()}})
    return runs


def summary(runs):
    ok = [r["samples"] for r in runs if r["success"]]
    return (len(ok) / len(runs), statistics.median(ok) if ok else None)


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
        for n in names:
            v = med(runs, n)
            ax.bar(x, v, bottom=bottom, label=n if x == 0 else None)
            bottom += v
    ax.set_xticks([0, 1], ["generic", "learned"])
    ax.set_ylabel("candidates drawn per sampler (median)")
    ax.set_title(f"{mechanism}: samples to the first solution")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--mechanisms", nargs="*", default=list(envs.ALL))
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--budget", type=int, default=2000)
    p.add_argument("--loo", action="store_true", help="also leave-one-object-out")
    args = p.parse_args(argv)
    enable_compilation_cache()
    cfg = PlannerConfig(particles=32, candidates=8, rounds=6, budget=args.budget,
                        backend="mujoco", max_skeletons=1, time_limit_s=600.0)
    seeds = list(range(HELD_OUT_SEEDS, HELD_OUT_SEEDS + args.seeds))
    rows = []
    for mech in args.mechanisms:
        objs = envs.variants(mech)
        splits = [("held_out_seeds", objs, default_checkpoint(mech))]
        if args.loo:
            for o in objs:
                ck = Path(tempfile.mkdtemp()) / mech
                train_mechanism(mech, ck, LearnConfig(selfplay=selfplay.SelfPlayConfig(
                    objects=tuple(x for x in objs if x != o))))
                splits.append((f"held_out_object:{o}", [o], ck))
        for split, objects, ck in splits:
            generic = evaluate(mech, objects, seeds, cfg, reference_macro(mech), None)
            macro, samplers = load_mechanism(ck, mech, cfg.candidates)
            learned = evaluate(mech, objects, seeds, cfg, macro, samplers)
            gs, gm = summary(generic)
            ls, lm = summary(learned)
            rows.append({"mechanism": mech, "split": split, "budget": args.budget,
                         "n_instances": len(generic), "generic_success": gs,
                         "generic_median_samples": gm, "learned_success": ls,
                         "learned_median_samples": lm, "generic_runs": generic,
                         "learned_runs": learned})
            if split == "held_out_seeds":
                plot(mech, generic, learned, RESULTS / f"learned_vs_generic_{mech}.png")
            print(json.dumps({k: v for k, v in rows[-1].items() if "runs" not in k}),
                  flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    header = {"machine": platform.platform(), "date": time.strftime("%Y-%m-%d"),
              "seeds": seeds}
    (RESULTS / "learned_vs_generic.json").write_text(json.dumps([{"header": header}] + rows,
                                                                indent=1))
    print(f"\n{'mechanism':<15}{'split':<28}{'generic ok':>11}{'median':>8}{'learned ok':>11}"
          f"{'median':>8}")
    for r in rows:
        print(f"{r['mechanism']:<15}{r['split']:<28}{r['generic_success']:>11.2f}"
              f"{r['generic_median_samples'] or '-':>8}{r['learned_success']:>11.2f}"
              f"{r['learned_median_samples'] or '-':>8}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
