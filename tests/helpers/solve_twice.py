"""Solves one learned instance twice in this process and prints, per solve, its plan and what
JAX compiled (one JSON line each). Run by tests/test_compiles.py in fresh processes."""

import json
import sys

import envs
from learn.library import mechanism_macros
from mjx_tamp import PlannerConfig, solve
from mjx_tamp.compile_stats import CompileStats


def plan_of(record: dict) -> dict:
    """What must not change between runs: the skeleton, every step's values, the counts."""
    return {"skeleton": record["skeleton"], "rolled_out": record["rolled_out"],
            "steps": [(s["op"], s["values"]) for s in record["steps"]],
            "accounting": [[(o["op"], o["drawn"], o["rolled_out"], o["survived"])
                            for o in sk] for sk in record["accounting"]]}


def main(env: str, seed: int) -> None:
    config = PlannerConfig(particles=64, seed=seed, backend="mujoco", first_batch=2,
                           survivors=2, backtracks=3, time_limit_s=600)
    with CompileStats() as setup:
        macros, samplers = mechanism_macros(env, True, config.candidates)
    print(json.dumps({"setup": setup.to_json()}), flush=True)
    for _ in range(2):
        problem = envs.make(env, None, seed)
        with CompileStats() as stats:
            sol = solve(problem, macros, samplers, config)
        print(json.dumps({"solved": sol.solved, "plan": plan_of(sol.record),
                          "jax": stats.to_json()}), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
