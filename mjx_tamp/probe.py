"""Why a step fails: roll out the candidates of a few basis steps and say what became of each.

A solve that does not find a plan says at which operator its particles died, not why. The probe
answers that for a sequence of ground basis steps (the steps of a mechanism, say, or of a
skeleton the planner printed, :func:`parse_skeleton`): each step is run once as the planner runs
it (the sampler its macro names for it, generic for a bare basis step, the cheap checks, one
batched rollout, the planner's own tests of its effects and of what it must leave graspable),
the survivors are carried to the next step, and every rolled-out candidate gets an outcome:
``survived``, the rollout's failure reason (``ARM_COLLISION``, ...), the first effect test it
fails, or the object it left ungraspable. :func:`render_probe` films the first few of a step.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path

import jax
import numpy as np

from mjx_tamp.actions import slot_of
from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.planner import (
    GENERIC,
    Planner,
    atoms_after,
    effects_failure,
    expand,
    ground_operators,
    left_graspable,
)
from mjx_tamp.samplers.base import SampleCounter
from mjx_tamp.sim.rollout import Reason
from mjx_tamp.sim.scene import FLOOR_Z
from mjx_tamp.sim.state import State
from mjx_tamp.symbolic import (
    GroundOp,
    Macro,
    Schema,
    SlotKind,
    basis_schemas,
    ground_op,
    object_types,
)

SURVIVED = "survived"


@dataclasses.dataclass
class StepProbe:
    """One probed step: its cheap-check counts, and per rolled-out candidate its outcome, how
    far the step's object moved (m) and its slot values."""

    op: str
    obj: str  # the object the step moves (its target, or what it grasps or places)
    stats: dict[str, int]
    outcomes: list[str]
    moved_m: list[float]
    values: list[dict[str, list[float]]]
    call: object = dataclasses.field(default=None, repr=False)  # the rolled-out OperatorCall
    sampler: str = GENERIC

    @property
    def survived(self) -> int:
        return self.outcomes.count(SURVIVED)

    def to_json(self) -> dict:
        return {"op": self.op, "object": self.obj, "sampler": self.sampler, **self.stats,
                "rolled_out": len(self.outcomes),
                "survived": self.survived, "outcomes": dict(Counter(self.outcomes)),
                "samples": [{"outcome": o, "moved_m": round(m, 4), "values": v}
                            for o, m, v in zip(self.outcomes, self.moved_m, self.values,
                                               strict=True)]}


def parse_steps(text: str, scene) -> list[GroundOp]:
    """Ground basis steps from ``"grasp(spoon) move-with-contact(spoon, target, table)"``
    (separated by spaces or ``;``), checked against the basis operators and ``scene``'s
    bodies."""
    basis = basis_schemas()
    ops, rest = [], text.replace(";", " ").strip()
    while rest:
        name, sep, after = rest.partition("(")
        args, close, rest = after.partition(")")
        name = name.strip()
        if not sep or not close or not name:
            raise ConfigError(f"steps must read like 'grasp(spoon) place(spoon, table)', got "
                              f"{text!r}")
        if name not in basis:
            raise UnknownNameError("basis operator", name, basis)
        args_ = tuple(a.strip() for a in args.split(",") if a.strip())
        for a in args_:
            if a not in scene.body_names:
                raise UnknownNameError("body", a, scene.body_names)
        arity = len(basis[name].params)
        if len(args_) != arity:
            raise ConfigError(f"{name} takes {arity} arguments "
                              f"({', '.join(p for p, _ in basis[name].params)}), got "
                              f"{len(args_)}")
        ops.append(ground_op(basis[name], args_))
        rest = rest.strip()
    if not ops:
        raise ConfigError("no steps given")
    return ops


def parse_skeleton(text: str, scene, macros: Sequence[Macro],
                   basis: Mapping[str, Schema] | None = None
                   ) -> list[tuple[GroundOp, dict[SlotKind, str]]]:
    """The basis steps, each with the sampler names its macro gives it, of a skeleton written as
    the planner prints it (``"poke[:3](wooden_stick, target, table) -> slope_blocker(wooden_stick,
    slope, target)"``) over the basis operators, ``macros`` and their parts."""
    basis = basis or basis_schemas()
    ground, table = ground_operators(scene, macros, basis)
    ops = {str(o): o for o in ground}
    schemas = {**basis, **{name: m.to_schema(basis) for name, m in table.items()}}
    types = object_types(scene)
    out = []
    for item in (t.strip() for t in text.split("->")):
        name, sep, after = item.partition("(")
        args, close, rest = after.partition(")")
        name = name.strip()
        if not sep or not close or rest.strip() or not name:
            raise ConfigError(f"a skeleton must read like 'hook[:3](l_stick, target, table) -> "
                              f"place(target, block)', got {item!r} in {text!r}")
        if name not in schemas:
            raise UnknownNameError("operator", name, schemas)
        key = f"{name}({', '.join(a.strip() for a in args.split(',') if a.strip())})"
        if key not in ops:
            params = ", ".join(f"{v} - {t.value}" for v, t in schemas[name].params)
            of = "; ".join(f"{t.value}: {', '.join(types[t])}" for t in dict.fromkeys(
                t for _, t in schemas[name].params))
            raise ConfigError(f"{key} is not an operator of this scene: {name} takes ({params}) "
                              f"({of})")
        out += expand(ops[key], table, basis)
    return out


def _moved_object(op: GroundOp) -> str:
    return op.binding.get("?target", op.args[0])


def probe_steps(planner: Planner, init: State, steps: Sequence[GroundOp], seed: int = 0,
                candidates: int = 64, sampler_names: Sequence[Mapping[SlotKind, str]] | None = None
                ) -> list[StepProbe]:
    """Runs ``steps`` from ``init`` with the planner's particles, up to ``candidates`` rollouts
    per step; stops after the first step that nothing survives. ``sampler_names``: per step,
    the sampler names of its slots (as :func:`parse_skeleton` gives them; generic where
    absent)."""
    if candidates < 1:
        raise ConfigError(f"candidates must be a positive integer, got {candidates}")
    if sampler_names is not None and len(sampler_names) != len(steps):
        raise ConfigError(f"{len(sampler_names)} sampler choices for {len(steps)} steps")
    scene, n = planner.scene, planner.config.particles
    init = State(np.asarray(init.qpos, np.float64), np.asarray(init.qvel, np.float64))
    states = State(np.repeat(init.qpos[None], n, 0), np.repeat(init.qvel[None], n, 0))
    atoms = [planner.initial_atoms(init)] * n
    key = jax.random.PRNGKey(seed)
    out: list[StepProbe] = []
    for k, op in enumerate(steps):
        slot = slot_of(op)
        sname, sampler = planner._samplers_for(
            dict(sampler_names[k]) if sampler_names else {}, slot)
        key, k_prop, k_grasp = jax.random.split(key, 3)
        prop = planner.proposer.propose(k_prop, op, states, {slot: sampler}, SampleCounter(),
                                        candidates)
        stats = dict(prop.stats)
        if prop.call is None:
            out.append(StepProbe(str(op), _moved_object(op), stats, [], [], [], sampler=sname))
            break
        res = planner._rollout(scene, prop.call, planner.config.backend)
        end_q, end_v = np.asarray(res.state.qpos), np.asarray(res.state.qvel)
        parent = np.asarray(prop.parent, int)
        outcomes, moved, obj = [], [], _moved_object(op)
        for i, p in enumerate(parent):
            reason = Reason(int(res.reason[i]))
            why = reason.name if reason != Reason.OK else effects_failure(
                op, atoms[p], res.atoms[i], states.qpos[p], State(end_q[i], end_v[i]), scene)
            outcomes.append(why or SURVIVED)
            moved.append(float(np.linalg.norm(scene.object_pose(end_q[i], obj)[0]
                                              - scene.object_pose(states.qpos[p], obj)[0])))
        must = left_graspable(op, steps[k + 1] if k + 1 < len(steps) else None)
        shown = np.flatnonzero(np.array(outcomes) == SURVIVED)
        if must and len(shown):
            nxt = (steps[k + 1], dict(sampler_names[k + 1]) if sampler_names else {}) \
                if k + 1 < len(steps) else None
            ok = planner._left_graspable(k_grasp, must, op, init, end_q[shown], end_v[shown],
                                         nxt)
            for i in shown[~ok]:
                outcomes[i] = f"left {' '.join(must)} ungraspable"
        values = [{kk: np.asarray(v[i]).round(4).tolist() for kk, v in prop.values.items()}
                  for i in range(len(parent))]
        out.append(StepProbe(str(op), obj, stats, outcomes, moved, values, prop.call, sname))
        good = np.flatnonzero(np.array(outcomes) == SURVIVED)
        if len(good) == 0:
            break
        pick = good[np.arange(n) % len(good)]
        states = State(end_q[pick], end_v[pick])
        atoms = [atoms_after(op, atoms[parent[i]], res.atoms[i]) for i in pick]
    return out


def film_framing(where: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, float]:
    """Where a probe film's camera looks, and from how far: the middle of the positions
    ``where`` (N, 3) an object took, from far enough to see all of them (0.8-2 m; an object
    knocked off the table would otherwise shrink everything else), or ``start`` where none is
    usable. A rollout that blew up, or knocked the object off the table (it falls through the
    drawn floor, :data:`~mjx_tamp.sim.scene.FLOOR_Z`), shows as it can: framed on it, the camera
    would look at the sky below the floor."""
    where = np.asarray(where, np.float64)
    where = where[np.isfinite(where).all(1) & (where[:, 2] > FLOOR_Z)]
    if not len(where):
        where = np.asarray(start, np.float64)[None]
    lo, hi = where.min(0), where.max(0)
    distance = float(np.clip(0.4 + 1.2 * np.linalg.norm(hi[:2] - lo[:2]), 0.8, 2.0))
    return 0.5 * (lo + hi), distance


def render_probe(planner: Planner, step: StepProbe, path: str | Path, show: int = 6,
                 frames: int = 6, size: tuple[int, int] = (240, 180)) -> Path | None:
    """A PNG with one row per rolled-out candidate of ``step`` (the first ``show``): ``frames``
    frames of its rollout, re-simulated natively, labelled with the outcome. The camera looks
    at the middle of where the step's object went in the shown rollouts, from far enough to
    see all of it: framed on its start alone, a plate carried 45 cm to center_of_mass's block
    leaves the picture."""
    from PIL import Image, ImageDraw, ImageFont

    from mjx_tamp.render import Renderer, save_png
    from mjx_tamp.sim.replay import execute

    if step.call is None or not step.outcomes:
        return None
    scene, call = planner.scene, step.call
    filmed = []  # per shown rollout: its frames' states (frames, nq), (frames, nv)
    for i in range(min(show, len(step.outcomes))):
        start = State(np.asarray(call.start.qpos[i]), np.asarray(call.start.qvel[i]))
        _, traj = execute(scene, start, call.program[i], 1.0)
        ks = np.linspace(0, len(traj) - 1, frames).astype(int)
        filmed.append((np.asarray(traj.qpos)[ks], np.asarray(traj.qvel)[ks]))
    where = np.concatenate([scene.object_pose(q, step.obj)[0] for q, _ in filmed])
    look, distance = film_framing(where, scene.object_pose(np.asarray(call.start.qpos[:1]),
                                                           step.obj)[0][0])
    w, h = size
    font = ImageFont.load_default(size=14)
    rows = []
    with Renderer(scene, w, h, lookat=tuple(float(x) for x in look), distance=distance,
                  azimuth=210.0, elevation=-35.0) as r:
        for i, (qpos, qvel) in enumerate(filmed):
            row = Image.fromarray(np.concatenate(
                [r.frame(State(q, v)) for q, v in zip(qpos, qvel, strict=True)], 1))
            draw = ImageDraw.Draw(row)
            label = f"#{i}: {step.outcomes[i]} ({step.obj} moved {100 * step.moved_m[i]:.1f} cm)"
            draw.rectangle(draw.textbbox((6, 4), label, font=font), fill="white")
            draw.text((6, 4), label, fill="black", font=font)
            rows.append(np.asarray(row))
    return save_png(np.concatenate(rows, 0), path)
