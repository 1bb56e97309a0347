"""The ``mjx-tamp`` command.

The CLI is the application layer: it is the one place in ``mjx_tamp`` that imports the ``envs``
package (lazily, inside the commands), so the library itself stays free of any mechanism.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

from mjx_tamp.errors import MjxTampError


def _cmd_envs(args: argparse.Namespace) -> int:
    import envs

    rows = [(name, envs.get(name)) for name in envs.TASKS]
    if args.json:
        print(json.dumps({n: {"variants": list(e.variants),
                              "training_variants": list(e.training_variants),
                              "role": e.variant_role,
                              "description": e.description,
                              "mechanisms": list(envs.mechanisms_of(n))} for n, e in rows},
                         indent=2))
        return 0
    width = max(len(n) for n, _ in rows)
    for name, env in rows:
        drawn = (f" (self-play also: {', '.join(env.training_variants)}, a new shape per seed)"
                 if env.training_variants else "")
        print(f"{name:<{width}}  {env.variant_role:<7} {', '.join(env.variants)}{drawn}")
        extra = f" ({' + '.join(envs.mechanisms_of(name))})" if name in envs.COMPOSITES else ""
        print(f"{'':<{width}}  {env.description}{extra}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import envs
    from mjx_tamp.render import render_png

    problem = envs.make(args.env, args.obj, args.seed)
    out = args.out or Path("out") / f"{args.env}_{problem.variant}_s{args.seed}.png"
    path = render_png(problem.scene, problem.state, out, width=args.width, height=args.height)
    print(f"wrote {path}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """The README's main job: every environment's initial scene as a PNG, then one full solve
    (plan, native replay, GIF) of ``--env``."""
    import envs
    from mjx_tamp.render import render_png

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record = []
    for name in envs.ALL:
        t0 = time.perf_counter()
        problem = envs.make(name, None, args.seed)
        path = render_png(problem.scene, problem.state, out / f"{name}.png")
        record.append({"env": name, "obj": problem.variant, "seed": args.seed,
                       "png": str(path), "goal": sorted(str(a) for a in problem.goal),
                       "seconds": round(time.perf_counter() - t0, 3)})
        print(f"{name:<15} {problem.variant:<12} goal {' '.join(record[-1]['goal'])}  -> {path}")
    (out / "demo.json").write_text(json.dumps(record, indent=2))
    print(f"wrote {len(record)} scenes and {out / 'demo.json'}")
    if args.env == "none":
        return 0
    solve = build_parser().parse_args(["solve", args.env, "--seed", str(args.seed),
                                       "--particles", "32", "--backend", args.backend,
                                       "--out", str(out / args.env)])
    return _cmd_solve(solve)


def _cmd_solve(args: argparse.Namespace) -> int:
    import envs
    from learn.library import mechanism_macros
    from mjx_tamp.planner import PlannerConfig
    from mjx_tamp.solve import solve_and_record

    problem = envs.make(args.env, args.obj, args.seed)
    config = PlannerConfig(particles=args.particles, budget=args.budget, backend=args.backend,
                           seed=args.seed, rounds=args.rounds,
                           max_skeleton_length=args.max_length, first_batch=args.first_batch,
                           survivors=args.survivors, backtracks=args.backtracks)
    if args.sampler == "learned" and args.mode != "macro":
        raise MjxTampError("--sampler learned needs --mode macro: the learned samplers "
                           "belong to the mechanisms' macros")
    if args.checkpoint and args.env in envs.COMPOSITES:
        raise MjxTampError("--checkpoint names one mechanism's checkpoint; a composite task "
                           "loads the shipped checkpoints of all six")
    macros, samplers = [], None
    if args.mode == "macro":
        ckpt = {args.env: args.checkpoint} if args.checkpoint else None
        macros, samplers = mechanism_macros(args.env, args.sampler == "learned",
                                            config.candidates, ckpt)
    from mjx_tamp.sim.rollout import choose_backend

    out = Path(args.out or Path("out") / f"{args.env}_{problem.variant}_s{args.seed}")
    backend, why = choose_backend(args.backend)
    print(f"solving {args.env} (object {problem.variant}, seed {args.seed}), goal "
          f"{' '.join(sorted(str(a) for a in problem.goal))}; {args.mode} operators, "
          f"{args.sampler} samplers, backend {backend.value} ({why})")
    t0 = time.perf_counter()
    result, replay, record = solve_and_record(
        problem.scene, problem.state, problem.goal, macros, config, out, samplers=samplers,
        meta={"env": args.env, "obj": problem.variant, "seed": args.seed, "mode": args.mode,
              "sampler": args.sampler},
        progress=lambda line: print(f"  [{time.perf_counter() - t0:6.1f}s] {line}", flush=True))
    if not result.success:
        print(f"no plan: {result.message}; wrote {out / 'plan.json'}")
        return 1
    ok = record["validation"]["goal_reached"]
    print(f"plan: {' -> '.join(result.skeleton)} ({len(result.steps)} basis steps), "
          f"{result.rolled_out} samples rolled out, {result.wall_s:.1f} s")
    print(f"native replay {'reaches' if ok else 'DOES NOT reach'} the goal; wrote "
          f"{out / 'plan.json'}, {out / 'plan.gif'}, {out / 'plan.png'}")
    return 0 if ok else 1


def _cmd_probe(args: argparse.Namespace) -> int:
    import envs
    from learn.library import mechanism_macros
    from mjx_tamp.planner import Planner, PlannerConfig
    from mjx_tamp.probe import parse_skeleton, parse_steps, probe_steps, render_probe

    if args.show < 0:
        raise MjxTampError(f"--show must be a non-negative integer, got {args.show}")
    if args.sampler == "learned" and args.skeleton is None:
        raise MjxTampError("--sampler learned needs --skeleton: the learned samplers belong to "
                           "the mechanisms' macros, and bare basis steps have none")
    problem = envs.make(args.env, args.obj, args.seed)
    config = PlannerConfig(particles=args.particles, candidates=args.draw,
                           backend=args.backend, seed=args.seed)
    names = None
    if args.skeleton is None:
        steps, samplers = parse_steps(args.steps, problem.scene), None
    else:
        macros, samplers = mechanism_macros(args.env, args.sampler == "learned", args.draw)
        expanded = parse_skeleton(args.skeleton, problem.scene, macros)
        steps, names = [op for op, _ in expanded], [n for _, n in expanded]
    planner = Planner(problem.scene, config, samplers)
    out = Path(args.out or Path("out") / f"probe_{args.env}_{problem.variant}_s{args.seed}")
    print(f"probing {args.env} (object {problem.variant}, seed {args.seed}): "
          f"{' -> '.join(map(str, steps))}")
    probes = probe_steps(planner, problem.state, steps, args.seed, args.rollouts, names)
    for pr in probes:
        st = pr.stats
        which = "" if pr.sampler == "generic" else f" [{pr.sampler}]"
        print(f"  {pr.op}{which}: {st['drawn']} drawn, {st['sampler_rejected']} invalid, "
              f"{st['ik_rejected']} no IK, {st['path_rejected']} path blocked, "
              f"{len(pr.outcomes)} rolled out, {pr.survived} survived")
        for outcome, count in sorted(Counter(pr.outcomes).items(), key=lambda kv: -kv[1]):
            print(f"    {count:4d}  {outcome}")
    out.mkdir(parents=True, exist_ok=True)
    record = {"env": args.env, "obj": problem.variant, "seed": args.seed,
              "skeleton": args.skeleton, "sampler": args.sampler,
              "steps": [str(s) for s in steps], "config": {
                  "particles": args.particles, "draw": args.draw, "rollouts": args.rollouts},
              "probes": [pr.to_json() for pr in probes]}
    (out / "probe.json").write_text(json.dumps(record, indent=1))
    png = render_probe(planner, probes[-1], out / "probe.png", args.show) if args.show else None
    print(f"wrote {out / 'probe.json'}" + (f", {png} (the last step's first {args.show} "
                                           f"rollouts)" if png else ""))
    done = len(probes) == len(steps) and probes[-1].survived > 0
    return 0 if done else 1


def add_batch_options(p: argparse.ArgumentParser) -> None:
    """``--first-batch``, ``--survivors`` and ``--backtracks`` (:class:`PlannerConfig`'s
    ``first_batch``, ``survivors`` and ``backtracks``), the same in ``solve`` and the
    benchmarks."""
    p.add_argument("--first-batch", type=int, default=None, metavar="K",
                   help="roll out K candidates in each operator's first round and twice as "
                        "many in each later one, up to --particles (fewer samples with a "
                        "precise sampler, and a lower particles x steps floor; default: "
                        "--particles every round)")
    p.add_argument("--survivors", type=int, default=None, metavar="S",
                   help="samples that must pass an operator before the next one starts "
                        "(default: --particles // 4); fewer cost less with a precise sampler")
    p.add_argument("--backtracks", type=int, default=0, metavar="B",
                   help="where an operator passes nothing from its start states, draw the "
                        "operators before it again, up to B times a try, instead of giving "
                        "the try up (default 0)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mjx-tamp", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("envs", help="list environments and their object variants")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=_cmd_envs)
    r = sub.add_parser("render", help="render an environment's initial state to a PNG")
    r.add_argument("env")
    r.add_argument("--obj", default=None, help="object variant (default: the first listed)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", type=Path, default=None)
    r.add_argument("--width", type=int, default=640)
    r.add_argument("--height", type=int, default=480)
    r.set_defaults(func=_cmd_render)
    s = sub.add_parser("solve", help="plan for an environment instance, replay, write a GIF")
    s.add_argument("env")
    s.add_argument("--obj", default=None)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--mode", choices=("macro", "basis"), default="macro",
                   help="plan with the environment's mechanism macro (all six mechanisms for a "
                        "composite task) or basis operators only")
    s.add_argument("--sampler", choices=("generic", "learned"), default="generic")
    s.add_argument("--checkpoint", default=None,
                   help="learned-sampler checkpoint directory (default: the shipped one)")
    s.add_argument("--backend", choices=("auto", "mjx", "mujoco"), default="auto")
    s.add_argument("--particles", type=int, default=64)
    s.add_argument("--rounds", type=int, default=6)
    add_batch_options(s)
    s.add_argument("--max-length", type=int, default=4,
                   help="longest skeleton searched (operators; a macro counts as one)")
    s.add_argument("--budget", type=int, default=20_000, help="rolled-out samples")
    s.add_argument("--out", default=None)
    s.set_defaults(func=_cmd_solve)
    pr = sub.add_parser("probe", help="roll out the candidates of given basis steps and say "
                                      "why each failed (JSON and a film strip)")
    pr.add_argument("env")
    what = pr.add_mutually_exclusive_group(required=True)
    what.add_argument("--steps",
                      help="ground basis steps, e.g. 'grasp(spoon) move-with-contact(spoon, "
                           "target, table)'; operators: grasp(o), place(o, s), "
                           "move-with-contact(tool, target, s), push(target, s)")
    what.add_argument("--skeleton",
                      help="a skeleton as the solver prints it, over basis operators and the "
                           "environment's mechanisms (all six for a composite task) and their "
                           "parts, e.g. 'poke[:3](wooden_stick, target, table) -> "
                           "slope_blocker(wooden_stick, slope, target)'")
    pr.add_argument("--sampler", choices=("generic", "learned"), default="generic",
                    help="the mechanisms' samplers, with --skeleton (learned: the shipped "
                         "checkpoints)")
    pr.add_argument("--obj", default=None)
    pr.add_argument("--seed", type=int, default=0)
    pr.add_argument("--particles", type=int, default=32)
    pr.add_argument("--draw", type=int, default=64, help="candidates drawn per particle")
    pr.add_argument("--rollouts", type=int, default=64, help="rolled out per step, at most")
    pr.add_argument("--show", type=int, default=6,
                    help="the last probed step's rollouts filmed (0: no PNG)")
    pr.add_argument("--backend", choices=("auto", "mjx", "mujoco"), default="auto")
    pr.add_argument("--out", default=None)
    pr.set_defaults(func=_cmd_probe)
    lrn = sub.add_parser("learn", help="demonstration -> mechanism -> self-play -> samplers "
                                       "-> evaluation")
    lrn.add_argument("mechanism")
    lrn.add_argument("rest", nargs=argparse.REMAINDER, help="options of python -m learn.train")
    lrn.set_defaults(func=lambda a: __import__("learn.train", fromlist=["main"]).main(
        ["--mechanism", a.mechanism, *a.rest]))
    d = sub.add_parser("demo", help="the README's main job")
    d.add_argument("--out", default="out")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--env", default="slope_blocker", help="environment to solve ('none': skip)")
    d.add_argument("--backend", choices=("auto", "mjx", "mujoco"), default="auto")
    d.set_defaults(func=_cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except MjxTampError as exc:
        print(f"mjx-tamp: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
