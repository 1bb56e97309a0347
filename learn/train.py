"""Learn a mechanism: demonstration -> induction -> self-play -> samplers -> evaluation.

``python -m learn.train --mechanism hook`` (or ``mjx-tamp learn hook``) reads the shipped
demonstration ``envs/demos/<mechanism>.npz``, induces the macro, runs self-play on training
instances, fits one mixture density network per continuous slot of the macro's steps on the
samples that reached the goal (or, while those are few, on those whose step succeeded), with
``--refine-seeds`` runs a second self-play round that draws from those samplers and refits on
both rounds (where generic self-play rarely succeeds at a step, it leaves few winners to fit),
with ``--samplers-from CHECKPOINT`` draws the first round from that checkpoint's samplers instead
of the generic ones (to train over a family from what a mechanism already knows), and writes a
versioned checkpoint directory: weights, the macro (with its steps naming the learned samplers),
the feature specification, library versions and training metrics. It then solves
validation seeds with the checkpoint (``--eval-seeds``; :mod:`learn.evaluate`) and records the
report, and with ``--select-steps`` keeps a step's learned sampler only where the planner spends
fewer samples with it than with the generic one. :func:`load_mechanism` turns a checkpoint back
into what the planner takes.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import time
from pathlib import Path

import numpy as np

import envs
from envs.objects import make_object, resolve_object
from learn import checkpoint, evaluate, mdn, scorer, selfplay, sweep
from learn.features import FeatureSpec, context_dim, param_dim, shape_features
from learn.induction import induce, macro_from_json, macro_to_json
from learn.sampler import LearnedSampler
from learn.training import TrainConfig, fit
from mjx_tamp.errors import CheckpointError, ConfigError, MjxTampError
from mjx_tamp.sim.recording import Recording
from mjx_tamp.symbolic import Macro, SlotKind, Step

DEMOS = Path(envs.__file__).parent / "demos"
CHECKPOINTS = Path(__file__).parent / "checkpoints"
MIN_WINNERS = 10
"""Below this many goal-reaching samples a step trains on its step-level successes (10 is also
the fewest a model is fit on). Few winners beat many step successes, so the threshold is low:
the poke's winning stick grasps hold it at the far end, most of its successful grasps do not,
and a contact step learned from the latter rarely pushes the target out."""


@dataclasses.dataclass(frozen=True)
class LearnConfig:
    selfplay: selfplay.SelfPlayConfig = selfplay.SelfPlayConfig()
    train: TrainConfig = TrainConfig(epochs=300, patience=25)
    components: int = 8
    hidden: tuple[int, ...] = (128, 128)
    scorers: bool = True  # fit a success classifier per slot, on its successes and failures
    eval_seeds: int = 0  # validation seeds per object solved after training (learn.evaluate)
    select_steps: bool = False  # and keep a step learned only where that spends fewer samples
    refine: selfplay.SelfPlayConfig | None = None
    """A refinement round: self-play on these seeds with the samplers fit on the first round's
    data, then every step refit on both rounds' (None: one round, generic samplers only)."""
    samplers_from: str | Path | None = None
    """A checkpoint of the same mechanism whose learned samplers the first self-play round draws
    from instead of the generic ones (None: generic): a mechanism whose generic samplers rarely
    succeed on new objects (the hook's pull) gets its training data over a family from what it
    already knows. The new samplers are fit on that round's data only."""


def demo_problem(rec: Recording):
    cfg = envs.get(rec.header["env"]).default_config()
    if rec.header.get("jitter", None) == 0:
        cfg = dataclasses.replace(cfg, jitter_xy=0.0, jitter_yaw=0.0)
    return envs.make(rec.header["env"], rec.header["variant"], int(rec.header["seed"]), cfg)


def learned_name(mechanism: str, step: int) -> str:
    return f"learned:{mechanism}/{step}"


def dataset_dir(mechanism: str, data_dir: str | Path | None) -> Path:
    """Where a mechanism's self-play dataset goes: ``data_dir``, else out/selfplay/<mechanism>."""
    return Path(data_dir) if data_dir is not None else Path("out/selfplay") / mechanism


def _self_play(mechanism, config, log, data_dir, runner=None):
    """Demonstration -> induced macro -> self-play dataset (resumable; on ``runner``'s
    workers); returns (macro, demo problem, rows per step, induction seconds, self-play
    seconds)."""
    t0 = time.perf_counter()
    data_dir = dataset_dir(mechanism, data_dir)
    rec = Recording.load(DEMOS / f"{mechanism}.npz")
    demo = demo_problem(rec)
    macro = induce(mechanism, demo.scene, rec)
    log(f"induced {mechanism}: " + " -> ".join(f"{s.schema}({', '.join(s.args)})"
                                               for s in macro.steps))
    t_ind = time.perf_counter()
    drawn = {}
    if config.samplers_from is not None:  # the first round draws from a checkpoint's samplers
        ck, candidates = config.samplers_from, config.selfplay.planner.candidates
        lmacro, samplers = load_mechanism(ck, mechanism, candidates)
        sha = checkpoint.read_meta(ck)["weights_sha256"]
        log(f"self-play draws from the learned samplers of {ck} ({sha[:12]})")
        drawn = dict(samplers=samplers, samplers_from=sha,
                     source=sampler_source(ck, mechanism, candidates))
    files = selfplay.collect(mechanism, lmacro if drawn else macro, demo.roles, data_dir,
                             config.selfplay, progress=log, runner=runner, **drawn)
    return macro, demo, selfplay.load(files), t_ind - t0, time.perf_counter() - t_ind


def _labels(d: dict) -> tuple[np.ndarray, str]:
    """A step's rows to fit on: its winners, or its step successes where winners are few."""
    if d["win"].sum() >= MIN_WINNERS:
        return d["win"], "winners"
    return d["ok"], "step successes"


def gated_scorer(d: dict, label: np.ndarray, config: scorer.ScorerConfig, train: TrainConfig):
    """A step's success scorer, or None where it does not rank well enough: its validation
    AUC and its median AUC on held-out instances (:func:`scorer.instance_auc`) must both reach
    :data:`scorer.MIN_AUC`. Returns (scorer or None, {val_auc, instance_auc, verdict})."""
    fs = scorer.fit_scorer(d["ctx"], d["par"], label, config, train)
    why = {"val_auc": fs.metrics["val_auc"], "instance_auc": float("nan")}
    if why["val_auc"] < scorer.MIN_AUC:
        return None, {**why, "verdict": f"dropped (validation AUC below {scorer.MIN_AUC})"}
    why["instance_auc"] = scorer.instance_auc(d["ctx"], d["par"], label, d["inst"], config,
                                              train)
    if not why["instance_auc"] >= scorer.MIN_AUC:  # NaN too: no evidence across instances
        return None, {**why, "verdict": f"dropped (held-out-instance AUC not >= "
                                        f"{scorer.MIN_AUC})"}
    return fs, {**why, "verdict": "kept"}


def _step_scorer(d: dict, use: np.ndarray, slot: str, version: int, train: TrainConfig,
                 metrics: dict, log, prefix: str):
    """:func:`gated_scorer` of one step, or None (also where its rows hold too few successes
    or failures); records both AUCs in the step's ``metrics`` and logs the verdict."""
    n = int(use.sum())
    if min(n, len(use) - n) < scorer.MIN_EACH:
        log(f"{prefix}no scorer: {n} of {len(use)} rows to fit on")
        return None
    fs, why = gated_scorer(d, use, scorer.ScorerConfig(context_dim(slot, version),
                                                       param_dim(slot, version)), train)
    metrics["scorer_val_auc"] = why["val_auc"]
    metrics["scorer_instance_auc"] = (None if np.isnan(why["instance_auc"])
                                      else why["instance_auc"])
    log(f"{prefix}scorer: validation AUC {why['val_auc']}, on held-out instances "
        f"{why['instance_auc']}: {why['verdict']}")
    return fs


def _fit_steps(mechanism: str, macro: Macro, data: dict, config: LearnConfig, spec: FeatureSpec,
               log) -> tuple[Macro, dict, dict, dict]:
    """One mixture network (and gated scorer) per step of ``macro`` with at least 10 rows to
    fit on in ``data``; returns (the macro naming them, models, scorers, metrics)."""
    models, scorers, metrics, steps = {}, {}, {}, []
    for k, st in enumerate(macro.steps):
        d = data.get(k)
        samplers = st.samplers
        if d is not None:
            win, ok = d["win"], d["ok"]
            use, label = _labels(d)
            n = int(use.sum())
            log(f"step {k} {st.schema}: {len(ok)} samples, {int(ok.sum())} step successes, "
                f"{int(win.sum())} winners; training on {n} {label}")
            if n >= 10:
                slot = d["slot"]
                cfg = mdn.MDNConfig(context_dim(slot, spec.version), param_dim(slot, spec.version),
                                    config.components, config.hidden)
                fitted = fit(d["ctx"][use], d["par"][use], cfg, config.train)
                key = f"{k}:{slot}"
                models[key] = fitted
                metrics[key] = {"n_samples": int(len(ok)), "n_success": int(ok.sum()),
                                "n_winners": int(win.sum()), "trained_on": label,
                                **{m: fitted.metrics[m] for m in ("epochs", "best_val_nll",
                                                                   "n_train", "n_val")}}
                if "round" in d:
                    metrics[key]["n_winners_refine"] = int((win & (d["round"] == 1)).sum())
                fs = (_step_scorer(d, use, slot, spec.version, config.train, metrics[key],
                                   log, "  ") if config.scorers else None)
                if fs is not None:
                    scorers[key] = fs
                samplers = ((SlotKind(slot), learned_name(mechanism, k)),)
        steps.append(Step(st.schema, st.args, samplers))
    return Macro(macro.name, macro.params, tuple(steps)), models, scorers, metrics


def merge_rounds(first: dict, refine: dict) -> dict:
    """The rows of both self-play rounds per step, the refinement's instances numbered after
    the first round's, each row's ``round`` (0 or 1) kept."""
    offset = 1 + max((int(d["inst"].max()) for d in first.values() if len(d["inst"])),
                     default=-1)
    out = {}
    for k in sorted(first.keys() | refine.keys()):
        parts = [(r, d) for r, d in ((0, first.get(k)), (1, refine.get(k))) if d is not None]
        slots = {d["slot"] for _, d in parts}
        if len(slots) != 1:
            raise ConfigError(f"self-play rounds disagree on step {k}'s slot: {sorted(slots)}")
        out[k] = {"slot": slots.pop(),
                  **{key: np.concatenate([d[key] for _, d in parts])
                     for key in ("ctx", "par", "ok", "win")},
                  "inst": np.concatenate([d["inst"] + (offset if r else 0) for r, d in parts]),
                  "round": np.concatenate([np.full(len(d["ok"]), r) for r, d in parts])}
    return out


def _selfplay_meta(sp: selfplay.SelfPlayConfig) -> dict:
    return {"seeds": list(sp.seeds), "objects": list(sp.objects),
            "procedural_seeds": list(sp.procedural_seeds)}


def _shapes_meta(mechanism: str, extra: dict, spec: FeatureSpec) -> dict[str, list]:
    """The checkpoint's record of the shapes its training saw (:func:`trained_shapes`)."""
    shapes = trained_shapes({"mechanism": mechanism, **extra, "trained_shapes": None}, spec)
    return {var: np.round(rows, 6).tolist() for var, rows in shapes.items()}


def train_mechanism(mechanism: str, workdir: str | Path, config: LearnConfig = LearnConfig(),
                    log=print, data_dir: str | Path | None = None,
                    runner: sweep.Runner | None = None) -> Path:
    """Runs the whole pipeline; returns the checkpoint directory ``workdir``. The self-play
    dataset goes to ``data_dir`` (default ``out/selfplay/<mechanism>``; it is resumable), a
    refinement round's (``config.refine``) to its ``refine`` subdirectory. Self-play and the
    evaluation solve their instances on ``runner`` (default: in this process)."""
    t0 = time.perf_counter()
    workdir = Path(workdir)
    data_dir = dataset_dir(mechanism, data_dir)
    macro, demo, data, t_ind, t_sp = _self_play(mechanism, config, log, data_dir, runner)
    spec = FeatureSpec()
    learned, models, scorers, metrics = _fit_steps(mechanism, macro, data, config, spec, log)
    timing = {"induction_s": round(t_ind, 2), "selfplay_s": round(t_sp, 2),
              "training_s": round(time.perf_counter() - t0 - t_ind - t_sp, 2)}
    extra = {"macro": macro_to_json(learned), "metrics": metrics, "timing": timing,
             "demo_roles": demo.roles, "selfplay": _selfplay_meta(config.selfplay)}
    if config.samplers_from is not None:
        extra["selfplay"]["samplers_from"] = checkpoint.read_meta(
            config.samplers_from)["weights_sha256"]
    extra["trained_shapes"] = _shapes_meta(mechanism, extra, spec)
    checkpoint.save(workdir, models, mechanism, spec.to_dict(), extra, scorers)
    if config.refine is not None:
        t1 = time.perf_counter()
        first = checkpoint.read_meta(workdir)["weights_sha256"]
        lmacro, samplers = load_mechanism(workdir, mechanism, config.refine.planner.candidates)
        log(f"refinement round: self-play with the samplers just learned ({first[:12]})"
            if samplers else "refinement round: no step was learned in the first round, so "
                             "it draws from the generic samplers")
        files = selfplay.collect(mechanism, lmacro, demo.roles, data_dir / "refine",
                                 config.refine, spec, progress=log, samplers=samplers,
                                 samplers_from=first, runner=runner,
                                 source=sampler_source(workdir, mechanism,
                                                       config.refine.planner.candidates))
        t_ref = time.perf_counter() - t1
        merged = merge_rounds(data, selfplay.load(files))
        learned, models, scorers, metrics = _fit_steps(mechanism, macro, merged, config, spec,
                                                       log)
        timing["refine_selfplay_s"] = round(t_ref, 2)
        timing["refine_training_s"] = round(time.perf_counter() - t1 - t_ref, 2)
        extra.update(macro=macro_to_json(learned), metrics=metrics,
                     refine={**_selfplay_meta(config.refine), "samplers_from": first})
        extra["trained_shapes"] = _shapes_meta(mechanism, extra, spec)
        checkpoint.save(workdir, models, mechanism, spec.to_dict(), extra, scorers)
    log(f"wrote {workdir} ({timing})")
    if config.eval_seeds:
        evaluate.evaluate_checkpoint(workdir, mechanism, config.eval_seeds, config.select_steps,
                                     out=workdir, log=log, runner=runner)
    return workdir


def add_scorers(mechanism: str, base: str | Path, workdir: str | Path,
                config: LearnConfig = LearnConfig(), log=print,
                data_dir: str | Path | None = None, runner: sweep.Runner | None = None) -> Path:
    """Keeps the mixture networks of checkpoint ``base`` and fits its success scorers afresh
    on the self-play dataset of ``config`` (collected where missing); writes ``workdir``. A
    scorer is fit on generic rollouts, so it does not depend on the networks: a dataset
    collected later serves a checkpoint trained on an earlier one."""
    t0 = time.perf_counter()
    models, _, meta = checkpoint.load_with_scorers(base, mechanism)
    _, _, data, t_ind, t_sp = _self_play(mechanism, config, log, data_dir, runner)
    spec = FeatureSpec.from_dict(meta.get("feature_spec") or {})
    scorers, metrics = {}, {k: dict(v) for k, v in meta.get("metrics", {}).items()}
    for key in models:
        k, slot = key.split(":")
        d = data.get(int(k))
        if d is None or d["slot"] != slot:
            raise CheckpointError(f"{base}: step {key} has no rows of slot {slot!r} in the "
                                  f"self-play data")
        use, label = _labels(d)
        m = metrics.setdefault(key, {})
        for stale in ("scorer_val_auc", "scorer_instance_auc"):
            m.pop(stale, None)
        fs = _step_scorer(d, use, slot, spec.version, config.train, m, log,
                          f"step {key}, {int(use.sum())} {label} of {len(use)} rows: ")
        if fs is not None:
            scorers[key] = fs
    extra = {k: meta[k] for k in ("macro", "timing", "demo_roles", "selfplay") if k in meta}
    extra["metrics"] = metrics
    extra["scorers_from"] = {
        "selfplay": _selfplay_meta(config.selfplay),
        "timing": {"selfplay_s": round(t_sp, 2),
                   "training_s": round(time.perf_counter() - t0 - t_ind - t_sp, 2)},
        "networks_from": str(base)}
    checkpoint.save(workdir, models, mechanism, meta["feature_spec"], extra, scorers)
    log(f"wrote {workdir}: the networks of {base}, scorers for {sorted(scorers) or 'no step'}")
    return Path(workdir)


def load_mechanism(directory: str | Path, mechanism: str | None = None,
                   candidates: int = 8, temperature: float = 1.0, use_scorers: bool = True
                   ) -> tuple[Macro, dict]:
    """(macro naming its learned samplers, samplers {name: {SlotKind: Sampler}}) of a
    checkpoint, for :class:`mjx_tamp.planner.Planner`; ``temperature`` scales the spread of
    every drawn mixture component; the samplers rank their candidates with the checkpoint's
    success classifiers unless ``use_scorers`` is off."""
    if not temperature > 0:
        raise ConfigError(f"temperature must be positive, got {temperature}")
    models, scorers, meta = checkpoint.load_with_scorers(directory, mechanism)
    spec = FeatureSpec.from_dict(meta.get("feature_spec") or {})  # version 1 is still read
    try:
        macro = macro_from_json(meta["macro"])
    except (KeyError, MjxTampError) as exc:
        raise CheckpointError(f"{directory}: no valid macro in meta.json ({exc})") from exc
    samplers = {}
    trained, shapes = trained_objects(meta), trained_shapes(meta, spec)
    for key, fitted in models.items():
        k, slot = key.split(":")
        name = learned_name(meta["mechanism"], int(k))
        args = macro.steps[int(k)].args if int(k) < len(macro.steps) else ()
        try:
            sampler = LearnedSampler(slot, fitted, spec, name, candidates,
                                     temperature=temperature,
                                     scorer=scorers.get(key) if use_scorers else None,
                                     trained_on=tuple(trained.get(a) for a in args),
                                     trained_shapes=tuple(shapes.get(a) for a in args))
        except ConfigError as exc:  # weights of another spec version, or a hand-edited meta
            raise CheckpointError(f"{directory}: model {key!r} does not fit the checkpoint's "
                                  f"feature spec version {spec.version} ({exc})") from exc
        samplers[name] = {SlotKind(slot): sampler}
    return macro, samplers


def sampler_source(directory: str | Path, mechanism: str, candidates: int = 8,
                   temperature: float = 1.0, use_scorers: bool = True) -> dict:
    """How a sweep's worker loads the samplers of :func:`load_mechanism` (JSON settings): the
    checkpoint's absolute path (the same on every node: a shared install or filesystem), the
    other arguments, and its weights' SHA-256, so that a checkpoint rewritten in place is
    loaded again rather than served from a worker's cache."""
    return {"checkpoint": str(Path(directory).resolve()), "mechanism": mechanism,
            "candidates": candidates, "temperature": temperature, "use_scorers": use_scorers,
            "sha256": checkpoint.read_meta(directory)["weights_sha256"]}


@functools.lru_cache(maxsize=16)
def _cached_samplers(checkpoint_dir: str, mechanism: str, candidates: int, temperature: float,
                     use_scorers: bool, sha256: str) -> dict:
    found = checkpoint.read_meta(checkpoint_dir)["weights_sha256"]
    if found != sha256:
        raise CheckpointError(f"{checkpoint_dir} holds other weights ({found[:12]}) than the "
                              f"sweep was given ({sha256[:12]}): is it the same path on every "
                              f"node?")
    return load_mechanism(checkpoint_dir, mechanism, candidates, temperature, use_scorers)[1]


def samplers_of(source: dict) -> dict:
    """The samplers a :func:`sampler_source` names, loaded once per process (a sweep's worker
    keeps them for every task after its first)."""
    return _cached_samplers(source["checkpoint"], source["mechanism"], source["candidates"],
                            source["temperature"], source["use_scorers"], source["sha256"])


def trained_objects(meta: dict) -> dict[str, frozenset[str]]:
    """{macro variable: the objects self-play bound it to}, from a checkpoint's meta: for the
    variable of the role whose objects training varied (the environment's ``variant_role``),
    those objects; for each support (the table, block or slope a step acts on: fixtures of the
    scene, one and the same in every training instance), that support. Empty where the meta
    does not say. Other movables (a target, a cube) go by scene-specific names and are not
    told apart."""
    mechanism, roles = meta.get("mechanism"), meta.get("demo_roles") or {}
    if mechanism not in envs.ALL or "selfplay" not in meta:
        return {}
    out = {var: frozenset({var.removeprefix("?")})
           for var, kind in (meta.get("macro") or {}).get("params", ()) if kind == "support"}
    role = envs.ENVS[mechanism].variant_role
    if role in roles:
        objects: set[str] = set()
        for r in (meta["selfplay"], meta.get("refine")):
            if r:  # a round that named no objects drew all of the environment's
                objects |= set(r.get("objects") or envs.variants(mechanism))
        out[f"?{roles[role]}"] = frozenset(objects)
    return out


def trained_shapes(meta: dict, spec: FeatureSpec = FeatureSpec()) -> dict[str, np.ndarray]:
    """{macro variable: :func:`~learn.features.shape_features` (k, SHAPE_DIM) of the objects
    self-play bound it to}, for the variable of the environment's varying role: the meta's
    ``trained_shapes`` where it has them (what training saw, whatever the objects were),
    else rebuilt from its object names and seeds (a procedural object: one shape per seed of
    its round). Empty where the meta does not say."""
    if meta.get("trained_shapes"):
        return {var: np.asarray(rows, np.float32).reshape(len(rows), -1)
                for var, rows in meta["trained_shapes"].items()}
    mechanism, roles = meta.get("mechanism"), meta.get("demo_roles") or {}
    role = envs.ENVS[mechanism].variant_role if mechanism in envs.ALL else None
    if role not in roles or "selfplay" not in meta:
        return {}
    procedural = set(envs.training_variants(mechanism))
    rows = []
    for r in (meta["selfplay"], meta.get("refine")):
        if not r:
            continue
        for name in r.get("objects") or envs.variants(mechanism):
            if name in procedural:
                seeds = r.get("procedural_seeds") or r.get("seeds") or ()
                rows += [shape_features(make_object(name, int(s)), spec) for s in seeds]
            else:  # a model of the library, or a user's object file
                rows.append(shape_features(resolve_object(name)[1] or make_object(name), spec))
    return {f"?{roles[role]}": np.unique(np.stack(rows), axis=0)} if rows else {}


def default_checkpoint(mechanism: str) -> Path:
    return CHECKPOINTS / mechanism


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m learn.train", description=__doc__.split("\n")[0])
    p.add_argument("--mechanism", required=True, choices=envs.ALL)
    p.add_argument("--out", type=Path, default=None, help="checkpoint directory")
    p.add_argument("--data", type=Path, default=None,
                   help="self-play dataset directory (default out/selfplay/MECHANISM)")
    p.add_argument("--seeds", type=int, default=12, help="training seeds per object")
    p.add_argument("--objects", nargs="*", default=None,
                   help="training objects: names of the environment's variants or procedural "
                        "families (e.g. hook_tool), or object files (meshes, descriptions; "
                        "docs/objects.md); default: all that are evaluated on, families only "
                        "when named")
    p.add_argument("--procedural-seeds", type=int, default=None,
                   help="seeds per procedural object (each seed a new shape; default --seeds)")
    p.add_argument("--particles", type=int, default=32)
    p.add_argument("--epochs", type=int, default=300)
    p.add_argument("--scorers-for", type=Path, default=None, metavar="CHECKPOINT",
                   help="keep this checkpoint's mixture networks and fit only its success "
                        "scorers on the self-play data (written to --out)")
    p.add_argument("--eval-seeds", type=int, default=1,
                   help="validation seeds per object solved with the new checkpoint, its report "
                        "in meta.json (0: none; python -m learn.evaluate does it later)")
    p.add_argument("--select-steps", action="store_true",
                   help="on those seeds, put each learned step back on the generic sampler in "
                        "turn and keep that where it spends fewer samples")
    p.add_argument("--attempts", type=int, default=selfplay.SelfPlayConfig().max_attempts,
                   help="skeleton attempts per self-play instance (more where a step rarely "
                        "succeeds, such as the hook's pull)")
    p.add_argument("--refine-seeds", type=int, default=0,
                   help="seeds per object of a refinement round: self-play on further seeds "
                        "with the samplers just learned, then every step refit on both "
                        "rounds (0: none)")
    p.add_argument("--refine-solutions", type=int, default=8,
                   help="solutions per instance the refinement round collects")
    p.add_argument("--samplers-from", type=Path, default=None, metavar="CHECKPOINT",
                   help="self-play draws from this checkpoint's learned samplers instead of the "
                        "generic ones (for training over a family what transfers from it)")
    sweep.add_sweep_arguments(p)
    args = p.parse_args(argv)
    try:  # bad settings (no seeds, no attempts, ...) are refused with a message, not a traceback
        sp = selfplay.SelfPlayConfig(
            seeds=tuple(range(100, 100 + args.seeds)), objects=tuple(args.objects or ()),
            procedural_seeds=tuple(range(100, 100 + (args.procedural_seeds or 0))),
            max_attempts=args.attempts,
            planner=dataclasses.replace(selfplay.SelfPlayConfig().planner,
                                        particles=args.particles))
        refine = None
        if args.refine_seeds < 0 or args.refine_solutions < 1:
            raise ConfigError(f"--refine-seeds must be >= 0 and --refine-solutions >= 1, got "
                              f"{args.refine_seeds} and {args.refine_solutions}")
        if args.samplers_from is not None and args.scorers_for is not None:
            raise ConfigError("--samplers-from trains the networks again; --scorers-for keeps "
                              "them: use one or the other")
        if args.refine_seeds and args.scorers_for is not None:
            raise ConfigError("--refine-seeds trains the networks again; --scorers-for keeps "
                              "them: use one or the other")
        if args.refine_seeds:  # after every seed of the first round, procedural ones too
            start = 100 + max(args.seeds, args.procedural_seeds or 0)
            refine = dataclasses.replace(sp, seeds=tuple(range(start, start + args.refine_seeds)),
                                         procedural_seeds=(), solutions=args.refine_solutions)
        if args.eval_seeds < 0 or (args.select_steps and not args.eval_seeds):
            raise ConfigError(f"--eval-seeds must be >= 1 with --select-steps and >= 0 "
                              f"otherwise, got {args.eval_seeds}")
        cfg = LearnConfig(selfplay=sp, train=dataclasses.replace(LearnConfig().train,
                                                                 epochs=args.epochs),
                          eval_seeds=args.eval_seeds, select_steps=args.select_steps,
                          refine=refine, samplers_from=args.samplers_from)
        out = args.out or default_checkpoint(args.mechanism)
        with sweep.runner_from_args(args) as runner:
            if args.scorers_for is not None:
                add_scorers(args.mechanism, args.scorers_for, out, cfg, data_dir=args.data,
                            runner=runner)
            else:
                train_mechanism(args.mechanism, out, cfg, data_dir=args.data, runner=runner)
    except MjxTampError as exc:
        print(f"learn: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
