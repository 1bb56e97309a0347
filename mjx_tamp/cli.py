"""The ``mjx-tamp`` command.

The CLI is the application layer: it is the one place in ``mjx_tamp`` that imports the ``envs``
package (lazily, inside the commands), so the library itself stays free of any mechanism.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mjx_tamp.errors import MjxTampError


def _cmd_envs(args: argparse.Namespace) -> int:
    import envs

    rows = [(name, envs.get(name)) for name in envs.ALL]
    if args.json:
        print(json.dumps({n: {"variants": list(e.variants), "role": e.variant_role,
                              "description": e.description} for n, e in rows}, indent=2))
        return 0
    width = max(len(n) for n, _ in rows)
    for name, env in rows:
        print(f"{name:<{width}}  {env.variant_role:<7} {', '.join(env.variants)}")
        print(f"{'':<{width}}  {env.description}")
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
    """Renders the initial scene of every environment (default objects) to PNGs under --out."""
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
    return 0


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
    d = sub.add_parser("demo", help="the README's main job")
    d.add_argument("--out", default="out")
    d.add_argument("--seed", type=int, default=0)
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
