"""The ``mjx-tamp`` command.

The CLI is the application layer: it is the one place in ``mjx_tamp`` that imports the ``envs``
package (lazily, inside the commands), so the library itself stays free of any mechanism.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import time
from collections import Counter
from pathlib import Path

from mjx_tamp.errors import ConfigError, MjxTampError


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

    out = args.out or Path("out")
    folder = out.is_dir() or not out.suffix  # the PNG gets its default name there
    if not folder and out.suffix.lower() != ".png":
        raise ConfigError(f"render writes a PNG: --out must end in .png or name a folder, "
                          f"got {str(args.out)!r}")
    problem = envs.make(args.env, args.obj, args.seed)
    if folder:
        out = out / f"{args.env}_{problem.variant}_s{args.seed}.png"
    path = render_png(problem.scene, problem.state, out, width=args.width, height=args.height)
    print(f"wrote {path}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """The README's main job: a composite task solved with the shipped learned mechanisms
    (plan, native replay, GIF, captioned key frames), the same instance with generic samplers
    beside it (within a time limit, no GIF), and a summary; ``--scenes`` first renders every
    environment's initial scene."""
    import envs
    from mjx_tamp.render import render_png

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.scenes:
        record = []
        for name in envs.ALL:
            problem = envs.make(name, None, args.seed)
            path = render_png(problem.scene, problem.state, out / f"{name}.png")
            record.append({"env": name, "obj": problem.variant, "seed": args.seed,
                           "png": str(path), "goal": sorted(str(a) for a in problem.goal)})
            print(f"{name:<20} {problem.variant:<12} goal {' '.join(record[-1]['goal'])}  "
                  f"-> {path}")
        (out / "demo.json").write_text(json.dumps(record, indent=2))
        print(f"wrote {len(record)} scenes and {out / 'demo.json'}")
    if args.task == "none":
        return 0
    runs = {}
    for sampler, extra in (("learned", []),
                           ("generic", ["--no-gif", "--time-limit", str(args.generic_limit)])):
        if sampler == "generic" and args.generic_limit <= 0:
            break
        print(f"\n== {args.task}, seed {args.seed}: the mechanisms with {sampler} samplers ==")
        solve_args = build_parser().parse_args(
            ["solve", args.task, "--seed", str(args.seed), "--sampler", sampler,
             "--backend", args.backend, "--out", str(out / args.task / sampler), *extra])
        (_, runs[sampler]), = _solve_all(solve_args)
    learned = runs["learned"]
    print(f"\n== summary: {args.task}, seed {args.seed} ==")
    for sampler, sol in runs.items():
        r, t = sol.result, sol.record["timings"]
        what = " -> ".join(r.skeleton) if r.success else f"no plan ({r.failure.name.lower()})"
        print(f"  {sampler:<8} {what}\n           {r.rolled_out} samples rolled out, "
              f"{r.wall_s:.1f} s of search ({t['physics_s']:.1f} s of physics, at most "
              f"{t['jax']['seconds']:.1f} s of JAX tracing and compiling)"
              + (", replay reaches the goal" if sol.solved else ""))
    if "generic" in runs and learned.solved:
        g = runs["generic"].result
        if runs["generic"].solved:
            print(f"  learned mechanisms: {g.rolled_out / max(1, learned.result.rolled_out):.1f}x "
                  f"fewer samples on this seed (the first solve of a process pays most of the "
                  f"compiling; docs/results.md has the benchmarks)")
        else:
            print(f"  generic samplers found no plan within {args.generic_limit:.0f} s "
                  f"({g.rolled_out} samples)")
    files = learned.record.get("files", {})
    print(f"  pictures: {files.get('gif', '-')}, {files.get('png', '-')}")
    return 0 if learned.solved else 1


SAMPLER_DEFAULTS = {
    "generic": {"first_batch": None, "survivors": None, "backtracks": 0},
    "learned": {"first_batch": 2, "survivors": 2, "backtracks": 3},
}
"""Per sampler kind, the search settings ``solve`` uses unless given: a learned sampler is
precise, so a few candidates a round and a few survivors a step cost the fewest samples (a
full round of 64 would put every solve on the 64 x steps floor); a generic one needs the full
width. Chosen from the learned-vs-generic and composition benchmarks (docs/benchmarks.md)."""


def parse_seeds(text: str) -> list[int]:
    """``"0-4"``, ``"3"`` or ``"0,2,5-7"`` -> the seeds, in order, without repeats."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            rng = range(int(lo), int(hi) + 1) if sep else [int(lo)]
        except ValueError:
            raise MjxTampError(f"--seeds must be integers or ranges like 0-19, separated by "
                               f"commas; got {text!r}") from None
        if not rng or min(rng) < 0:
            raise MjxTampError(f"--seeds must be non-negative with ranges low-high; got {text!r}")
        seeds += [x for x in rng if x not in seeds]
    return seeds


def batch_settings(args: argparse.Namespace) -> dict:
    """``first_batch``, ``survivors``, ``backtracks`` for ``solve``: as given, else
    :data:`SAMPLER_DEFAULTS` of ``--sampler``."""
    return {k: v if getattr(args, k) is None else getattr(args, k)
            for k, v in SAMPLER_DEFAULTS[args.sampler].items()}


def _cmd_solve(args: argparse.Namespace) -> int:
    rows = _solve_all(args)
    if len(rows) > 1:
        print(f"{sum(s.solved for _, s in rows)} of {len(rows)} solved:")
        for tag, sol in rows:
            r = sol.result
            print(f"  {tag:<36} {'solved' if sol.solved else 'not solved':<10} "
                  f"{r.rolled_out:6d} samples {r.wall_s:7.1f} s")
    return 0 if all(s.solved for _, s in rows) else 1


def _solve_all(args: argparse.Namespace) -> list:
    """Solves every task in ``args.env`` at every seed, in this one process (the checkpoints
    load once per task and the compiled functions serve every solve); returns (tag,
    :class:`~mjx_tamp.solver.Solution`) per solve."""
    import envs
    from learn.library import mechanism_macros
    from mjx_tamp.planner import PlannerConfig
    from mjx_tamp.sim.rollout import choose_backend
    from mjx_tamp.solver import solve

    if args.sampler == "learned" and args.mode != "macro":
        raise MjxTampError("--sampler learned needs --mode macro: the learned samplers "
                           "belong to the mechanisms' macros")
    if args.checkpoint and any(e in envs.COMPOSITES for e in args.env):
        raise MjxTampError("--checkpoint names one mechanism's checkpoint; a composite task "
                           "loads the shipped checkpoints of all six")
    seeds = parse_seeds(args.seeds) if args.seeds is not None else [args.seed]
    for name in args.env:
        envs.get(name)  # an unknown name fails before any solve
    base = PlannerConfig(particles=args.particles, budget=args.budget, backend=args.backend,
                         rounds=args.rounds, max_skeleton_length=args.max_length,
                         time_limit_s=args.time_limit, **batch_settings(args))
    backend, why = choose_backend(args.backend)
    # one solve writes into --out itself; several, each into a subdirectory of it
    one_dir = args.out is not None and len(args.env) * len(seeds) == 1
    root = Path(args.out or "out")
    rows = []
    for name in args.env:
        macros, samplers = [], None
        if args.mode == "macro":  # loaded once per task, for all its seeds
            ckpt = {name: args.checkpoint} if args.checkpoint else None
            macros, samplers = mechanism_macros(name, args.sampler == "learned",
                                                base.candidates, ckpt)
        for seed in seeds:
            problem = envs.make(name, args.obj, seed)
            config = dataclasses.replace(base, seed=seed)
            tag = f"{name}_{problem.variant}_s{seed}"
            out = root if one_dir else root / tag
            print(f"solving {name} (object {problem.variant}, seed {seed}), goal "
                  f"{' '.join(sorted(str(a) for a in problem.goal))}; {args.mode} operators, "
                  f"{args.sampler} samplers, backend {backend.value} ({why})")
            t0 = time.perf_counter()
            sol = solve(problem, macros, samplers, config, out, gif=not args.no_gif,
                        meta={"env": name, "obj": problem.variant, "seed": seed,
                              "mode": args.mode, "sampler": args.sampler},
                        progress=lambda line, t0=t0: print(
                            f"  [{time.perf_counter() - t0:6.1f}s] {line}", flush=True))
            _report(sol, args, name, problem.variant, seed, out)
            rows.append((tag, sol))
    return rows


def _report(sol, args: argparse.Namespace, env: str, obj: str, seed: int, out: Path) -> None:
    """Prints a solve's outcome; for a failure, where its tries stopped and how to look."""
    result, record = sol.result, sol.record
    if not result.success:
        print(f"no plan: {result.message}; wrote {out / 'plan.json'}")
        blocking = result.blocking_step()
        if blocking is not None:
            op, count, skel = blocking
            print(f"  the step that stopped most tries: {op} ({count} of "
                  f"{len(result.skeletons_tried)}); to see why its candidates fail:")
            learned = " --sampler learned" if args.sampler == "learned" else ""
            obj_arg = f" --obj {shlex.quote(str(args.obj))}" if args.obj else ""
            print(f"  mjx-tamp probe {env}{obj_arg} --seed {seed}{learned} "
                  f"--skeleton \"{' -> '.join(skel)}\"")
        return
    ok = record["validation"]["goal_reached"]
    print(f"plan: {' -> '.join(result.skeleton)} ({len(result.steps)} basis steps), "
          f"{result.rolled_out} samples rolled out, {result.wall_s:.1f} s")
    files = ", ".join([str(out / "plan.json"), *record.get("files", {}).values()])
    render = f" (rendering {record['render_s']:.1f} s)" if "render_s" in record else ""
    print(f"native replay {'reaches' if ok else 'DOES NOT reach'} the goal; wrote "
          f"{files}{render}")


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


def add_batch_options(p: argparse.ArgumentParser, by_sampler: bool = False) -> None:
    """``--first-batch``, ``--survivors`` and ``--backtracks`` (:class:`PlannerConfig`'s
    ``first_batch``, ``survivors`` and ``backtracks``), the same in ``solve`` and the
    benchmarks. ``by_sampler``: unset, they take :data:`SAMPLER_DEFAULTS` of ``--sampler``."""

    def default(planner: str, learned: int) -> str:
        if not by_sampler:
            return f" (default: {planner})"
        return f" (default: by --sampler: learned {learned}, generic {planner})"

    p.add_argument("--first-batch", type=int, default=None, metavar="K",
                   help="roll out K candidates in each operator's first round and twice as "
                        "many in each later one, up to --particles (fewer samples with a "
                        "precise sampler, and a lower particles x steps floor)"
                        + default("--particles every round", 2))
    p.add_argument("--survivors", type=int, default=None, metavar="S",
                   help="samples that must pass an operator before the next one starts; "
                        "fewer cost less with a precise sampler" + default("--particles // 4", 2))
    p.add_argument("--backtracks", type=int, default=None if by_sampler else 0, metavar="B",
                   help="where an operator passes nothing from its start states, draw the "
                        "operators before it again, up to B times a try, instead of giving "
                        "the try up" + (" (default: by --sampler: learned 3, generic 0)"
                                        if by_sampler else " (default 0)"))


OBJ_HELP = ("the object in the environment's varying role: a variant's name (default: the "
            "first listed; mjx-tamp envs lists them) or a path to your own object, a mesh file "
            "(.obj, .stl, .ply, .off, .glb, .gltf) or a description (.toml, .json); see "
            "docs/objects.md")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mjx-tamp", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("envs", help="list environments and their object variants")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=_cmd_envs)
    r = sub.add_parser("render", help="render an environment's initial state to a PNG")
    r.add_argument("env")
    r.add_argument("--obj", default=None, help=OBJ_HELP)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--out", type=Path, default=None,
                   help="a .png file, or a folder for it (default: out/)")
    r.add_argument("--width", type=int, default=640)
    r.add_argument("--height", type=int, default=480)
    r.set_defaults(func=_cmd_render)
    s = sub.add_parser("solve", help="plan for environment instances, replay, write a GIF")
    s.add_argument("env", nargs="+", help="one or more environments or composite tasks")
    s.add_argument("--obj", default=None, help=OBJ_HELP)
    seed = s.add_mutually_exclusive_group()
    seed.add_argument("--seed", type=int, default=0)
    seed.add_argument("--seeds", default=None, metavar="SPEC",
                      help="several seeds solved in one process, e.g. 0-19 or 0,3,5-7: one "
                           "result directory each, under --out")
    s.add_argument("--mode", choices=("macro", "basis"), default="macro",
                   help="plan with the environment's mechanism macro (all six mechanisms for a "
                        "composite task) or basis operators only")
    s.add_argument("--sampler", choices=("generic", "learned"), default="generic")
    s.add_argument("--checkpoint", default=None,
                   help="learned-sampler checkpoint directory (default: the shipped one)")
    s.add_argument("--backend", choices=("auto", "mjx", "mujoco"), default="auto")
    s.add_argument("--particles", type=int, default=64)
    s.add_argument("--rounds", type=int, default=6)
    add_batch_options(s, by_sampler=True)
    s.add_argument("--max-length", type=int, default=4,
                   help="longest skeleton searched (operators; a macro counts as one)")
    s.add_argument("--budget", type=int, default=20_000, help="rolled-out samples")
    s.add_argument("--time-limit", type=float, default=300.0, metavar="S",
                   help="seconds of search per solve before it gives up (default 300)")
    s.add_argument("--no-gif", action="store_true",
                   help="write plan.json only (no GIF or key-frame PNG)")
    s.add_argument("--out", default=None,
                   help="result directory (several solves: one subdirectory each under it; "
                        "default out/<env>_<object>_s<seed>)")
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
    pr.add_argument("--obj", default=None, help=OBJ_HELP)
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
    d = sub.add_parser("demo", help="a composite task solved with the learned mechanisms, "
                                    "and with generic samplers beside it")
    d.add_argument("--out", default="out")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--task", default="hook_center_of_mass",
                   help="environment or composite task to solve ('none': skip)")
    d.add_argument("--generic-limit", type=float, default=60.0, metavar="S",
                   help="seconds for the generic samplers' solve (0: skip it; default 60)")
    d.add_argument("--scenes", action="store_true",
                   help="first render every environment's initial scene to OUT/<env>.png")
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
