"""The shipped demonstrations: ``python -m envs.demos [ENV ...]`` regenerates them.

For each environment (all six by default) the scripted teacher (:mod:`envs.teachers`) performs
its mechanism on the canonical instance; the recording is saved to ``envs/demos/<env>.npz`` and,
for inspection, a GIF and a PNG strip of key frames to ``out/demos/``. :func:`load` reads a
shipped demonstration back with the problem it was recorded in.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from envs.base import Problem
from envs.registry import ALL
from mjx_tamp.errors import MjxTampError
from mjx_tamp.sim.recording import Recording
from mjx_tamp.sim.state import State

DEMO_DIR = Path(__file__).parent / "demos"
GIF_FPS = 20


def demo_path(name: str) -> Path:
    return DEMO_DIR / f"{name}.npz"


def load(name: str) -> tuple[Recording, Problem]:
    """The shipped demonstration of environment ``name`` and the canonical problem it shows."""
    from envs.teachers import canonical_problem

    rec = Recording.load(demo_path(name))
    problem = canonical_problem(name)
    if rec.header.get("env") != name or rec.header.get("variant") != problem.variant:
        raise MjxTampError(f"{demo_path(name)} was recorded in {rec.header}, not in the "
                           f"canonical {name}/{problem.variant}")
    return rec, problem


def render(problem: Problem, rec: Recording, out: Path, width: int = 480, height: int = 360
           ) -> tuple[Path, Path]:
    """A GIF (every ``1 / GIF_FPS`` s of the recording) and a strip of 8 frames (PNG)."""
    from mjx_tamp.render import Renderer, save_gif, save_png

    step = max(1, int(round(1.0 / (GIF_FPS * rec.dt))))
    gif_idx = np.arange(0, len(rec), step)
    strip_idx = np.linspace(0, len(rec) - 1, 8).astype(int)
    with Renderer(problem.scene, width, height) as r:
        frames = [r.frame(State(rec.qpos[i], rec.qvel[i])) for i in gif_idx]
        strip = [r.frame(State(rec.qpos[i], rec.qvel[i])) for i in strip_idx]
    name = problem.env
    gif = save_gif(frames, out / f"{name}.gif", fps=GIF_FPS)
    png = save_png(np.concatenate([np.concatenate(strip[:4], 1), np.concatenate(strip[4:], 1)],
                                  0), out / f"{name}.png")
    return gif, png


def main(argv: list[str] | None = None) -> int:
    from envs.teachers import demonstrate

    p = argparse.ArgumentParser(prog="python -m envs.demos", description=__doc__.splitlines()[0])
    p.add_argument("envs", nargs="*", default=list(ALL), help=f"any of {', '.join(ALL)}")
    p.add_argument("--out", type=Path, default=Path("out/demos"), help="GIFs and PNG strips")
    p.add_argument("--no-render", action="store_true")
    args = p.parse_args(argv)
    bad = [e for e in args.envs if e not in ALL]
    if bad:
        p.error(f"unknown environments {bad}; choose from {', '.join(ALL)}")
    failed = 0
    for name in args.envs:
        t0 = time.perf_counter()
        try:
            rec, run = demonstrate(name)
        except MjxTampError as exc:
            print(f"{name:<15} FAILED: {exc}", file=sys.stderr)
            failed += 1
            continue
        path = rec.save(demo_path(name))
        line = (f"{name:<15} {len(rec)} frames ({len(rec) * rec.dt:.1f} s), "
                f"{path.stat().st_size / 1e6:.2f} MB -> {path}")
        if not args.no_render:
            gif, png = render(run.problem, rec, args.out)
            line += f", {gif}, {png}"
        print(f"{line}  [{time.perf_counter() - t0:.1f} s]")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
