"""Self-play: run a mechanism's macro with generic samplers on randomised training instances and
keep every rolled-out sample's context, parameters and outcome.

For each (object, seed) instance the macro is bound to the instance's objects by role and its
skeleton searched with the batched planner in collect mode; the planner's recorder hands over
every rolled-out batch. A sample is a *success* when its own operator showed its effects and a
*winner* when it lies on a path of samples that reached the goal. One ``.npz`` file per instance
makes the dataset resumable: instances already on disk are skipped, but only in a directory
whose manifest (``selfplay.json``: macro, feature spec, planner settings) matches the run's.

A *refinement round* runs the same on further seeds with the samplers learned from the first
round: where a generic step rarely succeeds (the hook's generic pull), the first round leaves
a model few winners to fit, and the learned samplers find many more.

The instances are independent solves, run by a :class:`learn.sweep.Runner`: in this process
by default, or on Ray workers (:func:`instance_task` rebuilds an instance's macro, settings and
samplers from JSON). A worker returns the instance's arrays and this process writes the file,
so an instance is written once, whole, wherever it was solved.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from pathlib import Path

import numpy as np

import envs
from envs.objects import body_name, is_object_file
from learn import sweep
from learn.features import FeatureSpec, slot_name
from learn.induction import macro_from_json, macro_to_json
from learn.sampler import training_pairs
from mjx_tamp.actions import roles_of
from mjx_tamp.errors import ConfigError, SweepError
from mjx_tamp.planner import Planner, PlannerConfig
from mjx_tamp.symbolic import Macro, basis_schemas, ground_op


@dataclasses.dataclass(frozen=True)
class SelfPlayConfig:
    seeds: tuple[int, ...] = tuple(range(100, 112))
    objects: tuple[str, ...] = ()  # training variants; default: all of the environment's
    procedural_seeds: tuple[int, ...] = ()
    """Seeds of the procedural objects among ``objects`` (each seed is a new shape, so they
    may want more than the named objects' ``seeds``); default: ``seeds``."""
    planner: PlannerConfig = PlannerConfig(particles=32, candidates=8, rounds=4, budget=3000,
                                           backend="mujoco", collect_all=True)
    max_attempts: int = 12
    solutions: int = 4
    """Attempts go on after a success until this many reached the goal (each adds winners)."""

    def __post_init__(self):
        if not self.seeds:
            raise ConfigError("self-play needs at least one seed")
        if self.max_attempts < 1:
            raise ConfigError(f"self-play needs at least one attempt per instance, got "
                              f"max_attempts={self.max_attempts}")


def bind_macro(macro: Macro, demo_roles: dict[str, str], roles: dict[str, str]):
    """The macro ground on an instance: each variable named after a demonstration object is
    bound to the instance's object in the same role; fixtures keep their names."""
    by_name = {name: role for role, name in demo_roles.items()}
    args = []
    for var, _ in macro.params:
        name = var[1:]
        args.append(roles[by_name[name]] if name in by_name else name)
    schema = macro.to_schema(basis_schemas())
    return ground_op(schema, tuple(args))


MANIFEST = "selfplay.json"
"""What a dataset directory was collected with; instances are only reused under the same one."""


def manifest(mechanism: str, macro: Macro, config: SelfPlayConfig, spec: FeatureSpec,
             samplers_from: str | None = None) -> dict:
    """Everything an instance file depends on besides its object and seed (``samplers_from``:
    what identifies the learned samplers a refinement round draws from)."""
    import mjx_tamp

    planner = dataclasses.asdict(dataclasses.replace(config.planner, seed=0))
    for f in ("first_batch", "survivors"):  # unset, they search as before they existed
        if planner.get(f) is None:
            planner.pop(f)
    want = {"mechanism": mechanism, "mjx_tamp": mjx_tamp.__version__,
            "macro": [f"{s.schema}({', '.join(s.args)})" for s in macro.steps],
            "feature_spec": spec.to_dict(), "planner": planner,
            "max_attempts": config.max_attempts, "solutions": config.solutions}
    if samplers_from is not None:  # absent otherwise: generic datasets keep their manifest
        want["samplers_from"] = samplers_from
    return json.loads(json.dumps(want))


def _claim(out: Path, want: dict) -> None:
    """Writes ``out``'s manifest, or refuses a directory collected with anything else."""
    path = out / MANIFEST
    if path.exists():
        have = json.loads(path.read_text())
        if have != want:
            diff = sorted(k for k in want.keys() | have.keys() if have.get(k) != want.get(k))
            raise ConfigError(f"self-play dataset {out} was collected with other settings "
                              f"({', '.join(diff)} differ, see {path}); pass another data "
                              f"directory or delete this one")
    elif any(out.glob("*.npz")):
        raise ConfigError(f"self-play dataset {out} holds instance files but no {MANIFEST}, so "
                          f"what collected them is unknown; pass another data directory or "
                          f"delete this one")
    else:
        path.write_text(json.dumps(want, indent=1))


def instances(mechanism: str, config: SelfPlayConfig) -> list[tuple[str, int]]:
    """The (object, seed) instances self-play runs; a procedural object takes the
    ``procedural_seeds`` when given."""
    objects = config.objects or envs.variants(mechanism)
    procedural = envs.training_variants(mechanism)
    return [(o, s) for o in objects
            for s in ((config.procedural_seeds or config.seeds) if o in procedural
                      else config.seeds)]


def instance_label(obj: str) -> str:
    """An instance file's name for object ``obj``: a model's name as it is, an object file
    (a user's mesh or description) by its stem, as a body name (``my-tool.stl`` ->
    ``my_tool``)."""
    return body_name(Path(obj).stem) if is_object_file(obj) and obj not in envs.objects.LIBRARY \
        else obj


def collect(mechanism: str, macro: Macro, demo_roles: dict[str, str], out: str | Path,
            config: SelfPlayConfig = SelfPlayConfig(), spec: FeatureSpec = FeatureSpec(),
            progress=None, samplers: dict | None = None, samplers_from: str | None = None,
            runner: sweep.Runner | None = None, source: dict | None = None) -> list[Path]:
    """Runs self-play on every (object, seed) of ``config``; returns the instance files.
    With ``samplers`` (the planner's learned ones, named by ``macro``'s steps) it is a
    refinement round: the macro's steps draw from them, and ``samplers_from`` (required then)
    names them in the manifest, so that data drawn by other samplers is never reused. The
    instances not on disk are solved on ``runner`` (default: here, one after another); on
    workers, ``source`` (:func:`learn.train.sampler_source`) says how they load ``samplers``.
    An instance that fails is left out (:class:`SweepError` once the others are written)."""
    if samplers is not None and not samplers_from:
        raise ConfigError("self-play with learned samplers needs samplers_from, what names "
                          "them in the dataset's manifest")
    runner = runner or sweep.Runner()
    if samplers is not None and source is None and not runner.embedded:
        raise ConfigError("self-play with learned samplers on workers needs source, how a "
                          "worker loads them (learn.train.sampler_source)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _claim(out, manifest(mechanism, macro, config, spec,
                         samplers_from if samplers is not None else None))
    files = [out / f"{instance_label(obj)}_s{seed}.npz"
             for obj, seed in instances(mechanism, config)]
    shared = {"mechanism": mechanism, "macro": macro_to_json(macro), "demo_roles": demo_roles,
              "config": sweep.to_json(config), "spec": spec.to_dict(),
              "samplers": source if samplers is not None else None}
    tasks = {f.stem: sweep.Task(f.stem, {**shared, "obj": obj, "seed": seed})
             for f, (obj, seed) in zip(files, instances(mechanism, config), strict=True)
             if not f.exists()}

    def local(settings):  # here: the objects already in hand
        return _row(*play(mechanism, macro, demo_roles, settings["obj"], settings["seed"],
                          config, spec, samplers))

    lost = []
    for row in runner.run(instance_task, tasks.values(), local=local,
                          desc=f"self-play {mechanism}", unit="instance", progress=True):
        if row.get("failed"):
            lost.append(f"{row['key']}: {row['error']}")
            if progress:
                progress(f"{row['key']}: failed after {row['attempts']} tries: {row['error']}")
            continue
        head = row["head"]
        _save(out / f"{row['key']}.npz", head, row["arrays"])
        if progress:
            progress(f"{head['obj']} seed {head['seed']}: {head['solutions']} solutions, "
                     f"{row['winners']} winners, {head['rolled_out']} rolled out in "
                     f"{head['attempts']} attempts")
    if lost:
        raise SweepError(f"self-play {mechanism}: {len(lost)} instances failed ({lost[0]}); "
                         f"the others are in {out}, and a run again retries only those")
    return files


def play(mechanism: str, macro: Macro, demo_roles: dict[str, str], obj: str, seed: int,
         config: SelfPlayConfig, spec: FeatureSpec, samplers: dict | None = None
         ) -> tuple[dict, dict, int]:
    """Self-play on one instance: (header, arrays per step, winners)."""
    problem = envs.make(mechanism, obj, seed)
    rows: dict[int, dict[str, list]] = {}

    def record(k, op, slot, qpos, values, ok, ids):
        name = slot_name(slot)
        ctx, par = training_pairs(slot, problem.scene, roles_of(op), qpos, values[name], spec)
        r = rows.setdefault(k, {"slot": name, "ctx": [], "par": [], "ok": [], "id": []})
        r["ctx"].append(ctx)
        r["par"].append(par)
        r["ok"].append(np.asarray(ok))
        r["id"].append(np.asarray(ids))

    cfg = dataclasses.replace(config.planner, seed=seed)
    planner = Planner(problem.scene, cfg, samplers, recorder=record)
    op = bind_macro(macro, demo_roles, problem.roles)
    rolled, idle, solved = 0, 0, 0
    winners: set[int] = set()
    # Like the planner's round-robin: a skeleton that dies at a step is retried with fresh
    # samples; here also after a success, since every solution adds winners to learn from.
    for attempt in range(config.max_attempts):
        result = planner.solve_skeleton(problem.state, problem.goal, [op], [macro],
                                        attempt=attempt, budget=cfg.budget - rolled)
        rolled += result.rolled_out
        idle = idle + 1 if result.rolled_out == 0 else 0
        if result.success:
            solved += 1
            winners.update(result.success_ids)
        if solved >= config.solutions or rolled >= cfg.budget or idle >= 3:
            break
    arrays = {}
    for k, r in rows.items():
        ids = np.concatenate(r["id"])
        arrays[f"ctx{k}"] = np.concatenate(r["ctx"]).astype(np.float32)
        arrays[f"par{k}"] = np.concatenate(r["par"]).astype(np.float32)
        arrays[f"ok{k}"] = np.concatenate(r["ok"])
        arrays[f"win{k}"] = np.isin(ids, list(winners))
    head = {"mechanism": mechanism, "obj": obj, "seed": seed, "solved": solved > 0,
            "solutions": solved, "rolled_out": rolled, "attempts": attempt + 1,
            "slots": {str(k): r["slot"] for k, r in rows.items()}}
    return head, arrays, len(winners)


def _row(head: dict, arrays: dict, winners: int) -> dict:
    return {"head": head, "arrays": arrays, "winners": winners}


@functools.lru_cache(maxsize=16)
def _macro(text: str) -> Macro:
    return macro_from_json(json.loads(text))


def instance_task(settings: dict) -> dict:
    """A sweep task (:func:`collect` on workers): one instance's self-play from JSON settings
    (mechanism, macro, demo_roles, config, spec, samplers, obj, seed); the row holds the
    instance's header, arrays and winners. The macro and samplers are built once per worker."""
    from learn.train import samplers_of

    samplers = samplers_of(settings["samplers"]) if settings["samplers"] else None
    return _row(*play(settings["mechanism"], _macro(json.dumps(settings["macro"])),
                      settings["demo_roles"], settings["obj"], settings["seed"],
                      sweep.from_json(SelfPlayConfig, settings["config"]),
                      FeatureSpec.from_dict(settings["spec"]), samplers))


def _save(path: Path, head: dict, arrays: dict) -> None:
    """Writes an instance file whole or not at all (a temporary file renamed), so that an
    interrupted write never leaves a file that the next run would take as done."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez_compressed(f, header=np.array(json.dumps(head)), **arrays)
    os.replace(tmp, path)


def load(files: list[Path]) -> dict[int, dict[str, np.ndarray]]:
    """Step index -> {"slot", "ctx" (N, C), "par" (N, P), "ok" (N,), "win" (N,), "inst" (N,)}
    over files; "inst" is the row's file (instance) index in ``files``."""
    out: dict[int, dict] = {}
    for i, f in enumerate(files):
        with np.load(f, allow_pickle=False) as z:
            head = json.loads(str(z["header"]))
            for k, slot in head["slots"].items():
                k = int(k)
                d = out.setdefault(k, {"slot": slot, "ctx": [], "par": [], "ok": [], "win": [],
                                       "inst": []})
                for key in ("ctx", "par", "ok", "win"):
                    d[key].append(z[f"{key}{k}"])
                d["inst"].append(np.full(len(d["ok"][-1]), i))
    return {k: {"slot": d["slot"], **{key: np.concatenate(d[key]) for key in
                                      ("ctx", "par", "ok", "win", "inst")}}
            for k, d in out.items()}
