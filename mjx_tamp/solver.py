"""One solve of a problem, end to end: plan, validate by native replay, write the results.

:func:`solve` is the library's entry point (and what ``mjx-tamp solve`` runs): it plans,
replays the plan from the initial state in native MuJoCo (the goal must hold at the end), and,
given a directory, writes ``plan.json`` (skeleton, parameters, accounting, timings, validation)
as soon as the replay is done, then ``plan.gif`` and ``plan.png`` (captioned key frames), whose
rendering time ``plan.json`` records apart from the solve's.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Protocol

from mjx_tamp.compile_stats import CompileStats
from mjx_tamp.planner import Planner, PlannerConfig, PlanResult
from mjx_tamp.playback import Replay, render_replay, replay_plan
from mjx_tamp.sim.cache import enable_compilation_cache
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import Atom, Macro


class ProblemLike(Protocol):
    """What :func:`solve` needs of a problem (``envs.make`` returns one)."""

    scene: Scene
    state: State
    goal: frozenset[Atom]


@dataclasses.dataclass(frozen=True)
class Solution:
    """A solve's outcome: the planner's result, the native replay of its plan (None when no
    plan was found) and the record written as ``plan.json``."""

    result: PlanResult
    replay: Replay | None
    record: dict

    @property
    def solved(self) -> bool:
        """A plan was found and its native replay reaches the goal."""
        return bool(self.result.success and self.record.get("validation", {}).get(
            "goal_reached"))


def solve(problem: ProblemLike, macros: Sequence[Macro] = (),
          samplers: Mapping | None = None, config: PlannerConfig = PlannerConfig(),
          out: str | Path | None = None, gif: bool = True, meta: dict | None = None,
          progress: Callable[[str], None] | None = None,
          planner: Planner | None = None) -> Solution:
    """Plans for ``problem``, validates the plan by native replay and writes the record.

    Args:
        problem: the scene, initial state and goal (e.g. ``envs.make("hook", seed=3)``).
        macros: mechanism macros to plan with besides the basis operators (e.g. from
            ``learn.library.mechanism_macros``).
        samplers: sampler tables by name, as the macros name them (learned samplers).
        config: the planner's settings.
        out: directory for ``plan.json``, ``plan.gif`` and ``plan.png`` (None: nothing written).
        gif: render the GIF and the key-frame PNG (with ``out``).
        meta: extra fields for the record (what was solved, with which settings).
        progress: called with one line per skeleton tried and operator searched.
        planner: a planner of the same scene and settings to reuse (its initial-state checks
            are kept), e.g. across the seeds of one task.

    Returns:
        The :class:`Solution`.
    """
    enable_compilation_cache()
    t0 = time.perf_counter()
    with CompileStats() as jit:
        if planner is None:
            planner = Planner(problem.scene, config, samplers)
        result = planner.solve(problem.state, problem.goal, macros, progress)
    replay = None
    record = {**(meta or {}), **result.to_json(),
              "goal": sorted(str(a) for a in problem.goal),
              "config": {k: v for k, v in vars(config).items() if k != "motion"},
              "timings": {"planner_s": round(result.wall_s, 3),
                          "physics_s": round(result.seconds("rollout_s"), 3),
                          **{k: round(result.seconds(k), 3)
                             for k in ("sample_s", "ik_s", "path_s", "effects_s")},
                          "jax": jit.to_json()}}
    if result.success:
        tv = time.perf_counter()
        replay = replay_plan(problem.scene, problem.state, result.steps)
        record["validation"] = {"backend": "mujoco",
                                "goal_reached": replay.reaches(problem.goal),
                                "end_atoms": sorted(str(a) for a in replay.atoms),
                                "seconds": round(time.perf_counter() - tv, 3)}
    record["total_s"] = round(time.perf_counter() - t0, 3)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        _write_json(out / "plan.json", record)
        if gif and replay is not None:
            tr = time.perf_counter()
            record["files"] = render_replay(problem.scene, replay, out / "plan.gif",
                                            out / "plan.png", labels=[st.op for st in result.steps])
            record["render_s"] = round(time.perf_counter() - tr, 3)
            _write_json(out / "plan.json", record)
    return Solution(result, replay, record)


def _write_json(path: Path, record: dict) -> None:
    """Writes ``record`` to ``path`` through a temporary file: a reader never sees half."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1))
    tmp.replace(path)
