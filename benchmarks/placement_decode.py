"""Cost of the learned placement decoder's first-touch search, with the support's face planes
trimmed of their padding and without.

    .venv/bin/python benchmarks/placement_decode.py [--draws N] [--repeats N]

A learned placement is lowered onto its support until it first touches it: the decoder looks
for the held object's surface point (of 2,048) with the least height above the support's top
beneath it, testing every point against every face plane of every convex piece of the support.
``bodies.hull_planes`` pads each piece to 32 planes by repeating its own;
``bodies.distinct_faces`` cuts them to the most any piece has. Both run here on the same
draws (8 states x ``--draws`` poses near the support, tilted by ~20 degrees), side by side in
one process: the median time of warm calls, and whether the two agree (they must: repeated
planes change no top). Appends one row per case, with its settings, to
``benchmarks/results/placement_decode.jsonl``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import jax
import numpy as np
from scipy.spatial.transform import Rotation

import envs
from learn import features, sampler

try:
    from benchmarks import rows as log
except ModuleNotFoundError:  # run as a file: python benchmarks/placement_decode.py
    import rows as log

OUT = log.RESULTS / "placement_decode.jsonl"
CASES = [("slope_blocker", "wooden_stick", "cube", "slope"),
         ("slope_blocker", "wooden_stick", "wooden_stick", "slope"),
         ("center_of_mass", "document", "document", "block"),
         ("center_of_mass", "plate", "plate", "block"),
         ("lever", "box", "box", "board")]
STATES = 8


def draws(n: int, seed: int) -> np.ndarray:
    """(STATES, n, 9) pose vectors in the support frame: around its origin, 5 cm up, yawed
    anywhere and tilted by a normal draw of 20 degrees about x and y."""
    rng = np.random.default_rng(seed)
    m = STATES * n
    pos = rng.normal([0.0, 0.0, 0.05], [0.05, 0.05, 0.02], (m, 3))
    euler = np.stack([rng.normal(0, 0.35, m), rng.normal(0, 0.35, m),
                      rng.uniform(-np.pi, np.pi, m)], -1)
    quat = Rotation.from_euler("xyz", euler).as_quat(scalar_first=True)
    return features.pose_to_vector(pos, quat).reshape(STATES, n, 9)


def timed(fn, repeats: int) -> tuple[float, object]:
    out = fn()  # compiles
    jax.block_until_ready(out.valid)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        jax.block_until_ready(out.valid)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def run_case(env: str, obj: str, held: str, support: str, n: int, repeats: int) -> dict:
    problem = envs.make(env, obj, 0)
    scene = problem.scene
    qpos = np.repeat(np.asarray(problem.state.qpos)[None], STATES, 0)
    vec = draws(n, 0)
    t_trim, trim = timed(lambda: sampler.decode_placements(scene, held, support, qpos, vec),
                         repeats)
    t_pad, pad = timed(lambda: sampler.decode_placements(scene, held, support, qpos, vec,
                                                         trim_faces=False), repeats)
    vt, vp = np.asarray(trim.valid), np.asarray(pad.valid)
    both = vt & vp
    dz = np.abs(np.asarray(trim.params.world.pos)[..., 2]
                - np.asarray(pad.params.world.pos)[..., 2])[both]
    return {"env": env, "held": held, "support": support, "draws": int(vt.size),
            "trimmed_ms": round(1e3 * t_trim, 1), "padded_ms": round(1e3 * t_pad, 1),
            "speedup": round(t_pad / t_trim, 1), "valid": round(float(vt.mean()), 4),
            "validity_agrees": round(float(np.mean(vt == vp)), 4),
            "dz_max_mm": round(float(dz.max() * 1e3), 3) if dz.size else None}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--draws", type=int, default=320, help="poses per state")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", type=Path, default=OUT, help="the log the rows are appended to")
    p.add_argument("--variant", default=None, metavar="NAME",
                   help="label the rows as an experiment, kept apart from the main line in "
                        "docs/results.md")
    args = p.parse_args(argv)
    settings = {"draws_per_state": args.draws, "states": STATES, "repeats": args.repeats,
                "variant": args.variant,
                "command": shlex.join(["python", "benchmarks/placement_decode.py",
                                       *(sys.argv[1:] if argv is None else argv)])}
    for case in CASES:
        r = log.append(args.out, {**run_case(*case, args.draws, args.repeats), **settings})
        print(f"{r['env']:15s} {r['held']:13s} on {r['support']:6s} trimmed "
              f"{r['trimmed_ms']:7.1f} ms  padded {r['padded_ms']:7.1f} ms  x{r['speedup']:<5} "
              f"valid {r['valid']:.3f}  agree {r['validity_agrees']:.4f}  "
              f"max |dz| {r['dz_max_mm']} mm", flush=True)
    print(f"appended {len(CASES)} rows to {args.out}; python -m benchmarks.report rebuilds "
          "docs/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
