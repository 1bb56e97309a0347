"""Throughput of the generic samplers G, P, C, of batched IK, and BiRRT planning times.

    .venv/bin/python benchmarks/samplers.py [--quick]
    .venv/bin/python benchmarks/samplers.py --ik-only    # the IK measurement alone

Appends one row per measurement (``measure``: a sampler case, the IK comparison, or one
environment's BiRRT queries), with its settings, to ``benchmarks/results/samplers.jsonl``, and
prints a table. Times exclude the first (compiling) call of every jitted function, which is
reported separately.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import envs
from mjx_tamp.geometry import Pose
from mjx_tamp.robot import ik, panda
from mjx_tamp.robot.birrt import BiRRTConfig, plan_birrt
from mjx_tamp.samplers import contact_object, grasp_object, place_object
from mjx_tamp.sim import State, collision

try:
    from benchmarks import rows
except ModuleNotFoundError:  # run as a file: python benchmarks/samplers.py
    import rows

OUT = rows.RESULTS / "samplers.jsonl"

G_CASES = [("hook", "l_stick", "target"), ("hook", "l_stick", "l_stick"),
           ("lever", "box", "box"), ("poke", "wooden_stick", "wooden_stick")]
P_CASES = [("hook", "l_stick", "l_stick", "table"), ("center_of_mass", "plate", "plate", "block"),
           ("slope_blocker", "wooden_stick", "cube", "slope")]
C_CASES = [("hook", "l_stick", "l_stick", "target", "table"),
           ("edge", "plate", "gripper", "plate", "table"),
           ("poke", "wooden_stick", "wooden_stick", "target", "table")]


def states_of(problem, b: int) -> State:
    return State(np.repeat(problem.state.qpos[None], b, 0), np.zeros((b, problem.scene.nv)))


def throughput(draw, reps: int) -> dict:
    """Calls ``draw(key)`` once to compile, then ``reps`` times; candidates per second."""
    t = time.perf_counter()
    s = draw(jax.random.PRNGKey(0))
    s.valid.block_until_ready()
    first = time.perf_counter() - t
    n = valid = 0
    t = time.perf_counter()
    for i in range(reps):
        s = draw(jax.random.PRNGKey(i + 1))
        s.valid.block_until_ready()
        n += s.valid.size
        valid += int(s.valid.sum())
    dt = time.perf_counter() - t
    return {"candidates_per_s": n / dt, "valid_fraction": valid / n, "candidates": n,
            "seconds": dt, "first_call_s": first}


def bench_samplers(b: int, n: int, reps: int) -> dict:
    out: dict[str, list] = {"G": [], "P": [], "C": []}
    for env, variant, obj in G_CASES:
        p = envs.make(env, variant, 0)
        r = throughput(lambda k, p=p, obj=obj: grasp_object(k, p.scene, obj, states_of(p, b), n),
                       reps)
        out["G"].append({"case": f"{env}/{obj}", **r})
    for env, variant, held, support in P_CASES:
        p = envs.make(env, variant, 0)
        r = throughput(lambda k, p=p, h=held, s=support: place_object(
            k, p.scene, h, s, states_of(p, b), n), reps)
        out["P"].append({"case": f"{env}/{held}->{support}", **r})
    for env, variant, tool, target, support in C_CASES:
        p = envs.make(env, variant, 0)
        r = throughput(lambda k, p=p, a=tool, t=target, s=support: contact_object(
            k, p.scene, a, t, s, states_of(p, b), n), reps)
        out["C"].append({"case": f"{env}/{tool}->{target}", **r})
    return out


def bench_ik(n: int, reps: int) -> dict:
    """Solves/s of batched IK on ``n`` random reachable targets seeded at home, with and without
    ``seed_first`` (side by side, median of ``reps`` calls each; first calls compile)."""
    lo, hi = panda.JOINT_LIMITS.T
    qs = np.random.default_rng(0).uniform(lo, hi, (n, panda.N_ARM))
    target = ik.fk_pose(jnp.asarray(qs))
    out = {"targets": n, "reps": reps}
    for name, cfg in (("seed_first", ik.IKConfig()),
                      ("all_restarts", ik.IKConfig(seed_first=False))):
        t = time.perf_counter()
        ik.solve_ik(jax.random.PRNGKey(0), target, config=cfg).q.block_until_ready()
        first = time.perf_counter() - t
        times, solved = [], []
        for r in range(reps):
            t = time.perf_counter()
            res = ik.solve_ik(jax.random.PRNGKey(1 + r), target, config=cfg)
            res.q.block_until_ready()
            times.append(time.perf_counter() - t)
            solved.append(float(np.asarray(res.ok).mean()))
        out[name] = {"solves_per_s": n / float(np.median(times)),
                     "solved_fraction": float(np.mean(solved)), "restarts": cfg.restarts,
                     "iterations": cfg.iterations, "chunk": cfg.chunk, "first_call_s": first}
    out["speedup"] = out["seed_first"]["solves_per_s"] / out["all_restarts"]["solves_per_s"]
    return out


def print_ik(k: dict) -> None:
    for name in ("seed_first", "all_restarts"):
        r = k[name]
        print(f"IK {name:12}: {r['solves_per_s']:7.0f} solves/s ({r['restarts']} restarts x "
              f"{r['iterations']} steps), solved {r['solved_fraction']:.3f} of {k['targets']} "
              f"random reachable targets; first call {r['first_call_s']:.1f} s")
    print(f"IK seed_first / all_restarts: {k['speedup']:.1f}x")


def grasp_goals(problem, key, max_goals: int) -> list[tuple[np.ndarray, str]]:
    """Up to ``max_goals`` collision-free, reachable grasp configurations per object of the
    scene (allowed: the grasped object)."""
    qpos = np.asarray(problem.state.qpos)
    goals = []
    for obj in problem.scene.object_names:
        s = grasp_object(key, problem.scene, obj, states_of(problem, 1), 256)
        pos, quat = problem.scene.object_pose(qpos, obj)
        tcp = Pose(jnp.asarray(pos)[None], jnp.asarray(quat)[None]) @ s.params.tcp[0]
        res = ik.solve_ik(key, tcp)
        ok = np.nonzero(np.asarray(res.ok & s.valid[0]))[0]
        checker = collision.make_checker(problem.scene, qpos, allowed=(obj,))
        for i in ok:
            q = np.clip(np.asarray(res.q[i], np.float64), *panda.JOINT_LIMITS.T)
            if not checker.collides(q):
                goals.append((q, obj))
            if len([g for g in goals if g[1] == obj]) >= max_goals:
                break
    return goals


def low_goals(problem, key, count: int) -> list[tuple[np.ndarray, str | None]]:
    """Collision-free top-down configurations with the TCP 3-15 cm over the table's middle."""
    qpos = np.asarray(problem.state.qpos)
    rng = np.random.default_rng(0)
    pos = np.stack([rng.uniform(0.3, 0.7, 64), rng.uniform(-0.3, 0.3, 64),
                    rng.uniform(0.03, 0.15, 64)], 1)
    down = np.stack([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]], 1)
    res = ik.solve_ik(key, Pose.from_rotation_translation(
        jnp.asarray(np.tile(down, (64, 1, 1))), jnp.asarray(pos, jnp.float32)))
    checker = collision.make_checker(problem.scene, qpos)
    goals = []
    for i in np.nonzero(np.asarray(res.ok))[0]:
        q = np.clip(np.asarray(res.q[i], np.float64), *panda.JOINT_LIMITS.T)
        if not checker.collides(q):
            goals.append((q, None))
        if len(goals) >= count:
            break
    return goals


def bench_birrt(queries: int, budget: float) -> dict:
    out = {}
    config = BiRRTConfig(time_budget=budget)
    for env in envs.ALL:
        problem = envs.make(env, None, 0)
        qpos = np.asarray(problem.state.qpos)
        goals = grasp_goals(problem, jax.random.PRNGKey(0), queries // 2)
        n_grasp = len(goals)
        goals += low_goals(problem, jax.random.PRNGKey(1), queries - n_grasp)
        times, solved, direct = [], 0, 0
        rng = np.random.default_rng(0)
        arm_scene = collision.collision_scene(problem.scene)
        for k in range(queries):
            if not goals:
                break
            q_goal, obj = goals[k % len(goals)]
            start = panda.HOME if k % 2 == 0 else goals[rng.integers(len(goals))][0]
            allowed = tuple(sorted({obj, *(g[1] for g in goals if g[0] is start)} - {None}))
            checker = collision.make_checker(problem.scene, qpos, allowed, arm_scene)
            plan = plan_birrt(checker, start, q_goal, seed=k, config=config)
            times.append(plan.seconds)
            solved += plan.success
            direct += plan.success and plan.iterations == 0
        t = np.asarray(times) if times else np.zeros(1)
        out[env] = {"queries": len(times), "grasp_goals": n_grasp,
                    "low_goals": len(goals) - n_grasp, "solved": solved,
                    "straight_line": direct, "median_s": float(np.median(t)),
                    "p90_s": float(np.percentile(t, 90)), "max_s": float(t.max())}
    all_t = [v for v in out.values() if v["queries"]]
    return {"per_env": out, "time_budget_s": budget,
            "median_of_medians_s": float(np.median([v["median_s"] for v in all_t])),
            "max_p90_s": float(max(v["p90_s"] for v in all_t))}


def measurements(result: dict) -> list[dict]:
    """The rows of one run: a sampler case each, the IK comparison, BiRRT per environment."""
    out = [{"measure": "sampler", "sampler": kind, **case, **result["batch"]}
           for kind, cases in result.get("samplers", {}).items() for case in cases]
    if "ik" in result:
        out.append({"measure": "ik", **result["ik"]})
    birrt = result.get("birrt", {})
    out += [{"measure": "birrt", "env": env, **v, "time_budget_s": birrt["time_budget_s"]}
            for env, v in birrt.get("per_env", {}).items()]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--ik-only", action="store_true", help="only the IK measurement")
    parser.add_argument("--out", type=Path, default=OUT, help="the log the rows are appended to")
    parser.add_argument("--variant", default=None, metavar="NAME",
                        help="label the rows as an experiment, kept apart from the main line in "
                             "docs/results.md")
    args = parser.parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    common = {"quick": args.quick, "variant": args.variant,
              "command": shlex.join(["python", "benchmarks/samplers.py", *argv])}
    b, n, reps = 8, 1024, (2 if args.quick else 5)
    t0 = time.perf_counter()
    if args.ik_only:
        result = {"ik": bench_ik(512 if args.quick else 1024, reps)}
        for row in measurements(result):
            rows.append(args.out, {**row, **common})
        print_ik(result["ik"])
        return 0
    result = {
        "batch": {"states": b, "candidates_per_state": n, "reps": reps},
        "samplers": bench_samplers(b, n, reps),
        "ik": bench_ik(512 if args.quick else 1024, reps),
        "birrt": bench_birrt(6 if args.quick else 12, budget=5.0),
    }
    total_s = time.perf_counter() - t0
    for row in measurements(result):
        rows.append(args.out, {**row, **common, "run_total_s": round(total_s, 1)})
    print(f"{'sampler':8} {'case':40} {'cand/s':>10} {'valid':>7} {'compile s':>9}")
    for kind, found in result["samplers"].items():
        for r in found:
            print(f"{kind:8} {r['case']:40} {r['candidates_per_s']:10.0f} "
                  f"{r['valid_fraction']:7.3f} {r['first_call_s']:9.1f}")
    print()
    print_ik(result["ik"])
    print(f"\n{'BiRRT env':16} {'queries':>7} {'solved':>6} {'direct':>6} {'median s':>9} "
          f"{'p90 s':>7}")
    for env, r in result["birrt"]["per_env"].items():
        print(f"{env:16} {r['queries']:7d} {r['solved']:6d} {r['straight_line']:6d} "
              f"{r['median_s']:9.4f} {r['p90_s']:7.4f}")
    print(f"\nappended to {args.out} in {total_s:.0f} s; python -m benchmarks.report rebuilds "
          "docs/results.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
