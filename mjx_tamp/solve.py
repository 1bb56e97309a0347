"""One solve of a problem, end to end: plan, validate by native replay, write the results.

The library side of ``mjx-tamp solve``: :func:`solve_and_record` runs the planner, replays the
plan from the initial state in native MuJoCo (the goal must hold at the end), and writes
``plan.json`` (skeleton, parameters, accounting, timings, validation) and, on request,
``plan.gif`` and ``plan.png`` (key frames) into a directory.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from mjx_tamp.planner import Planner, PlannerConfig, PlanResult
from mjx_tamp.playback import Replay, render_replay, replay_plan
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import Atom, Macro


def solve_and_record(scene: Scene, init: State, goal: frozenset[Atom], macros: Sequence[Macro],
                     config: PlannerConfig, out: str | Path | None = None,
                     samplers: dict | None = None, render: bool = True,
                     meta: dict | None = None, progress: Callable[[str], None] | None = None
                     ) -> tuple[PlanResult, Replay | None, dict]:
    """Plans, validates and (with ``out``) writes the record; returns (result, replay, record)."""
    from mjx_tamp.sim.cache import enable_compilation_cache

    enable_compilation_cache()
    t0 = time.perf_counter()
    planner = Planner(scene, config, samplers)
    result = planner.solve(init, goal, macros, progress)
    replay = None
    record = {**(meta or {}), **result.to_json(),
              "goal": sorted(str(a) for a in goal),
              "config": {k: v for k, v in vars(config).items() if k != "motion"}}
    if result.success:
        tv = time.perf_counter()
        replay = replay_plan(scene, init, result.steps)
        record["validation"] = {"backend": "mujoco", "goal_reached": replay.reaches(goal),
                                "end_atoms": sorted(str(a) for a in replay.atoms),
                                "seconds": round(time.perf_counter() - tv, 3)}
    record["total_s"] = round(time.perf_counter() - t0, 3)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if render and replay is not None:
            record["files"] = render_replay(scene, replay, out / "plan.gif", out / "plan.png")
        (out / "plan.json").write_text(json.dumps(record, indent=1))
    return result, replay, record
