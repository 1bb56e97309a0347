"""Mechanism induction: a recorded demonstration -> a macro operator.

The recording is read frame by frame through the contact-mode abstraction. The frames are cut
where the contact mode changes: the gripper closes or opens (holding appears or goes), or the
gripper or held object starts or stops touching another movable object. Each change is named by
the basis operator whose effects it shows:

- ``holding(o)`` appears while the gripper is commanded closed -> ``grasp(o)``;
- ``holding(o)`` goes while it is commanded open, and ``on(o, s)`` holds once settled ->
  ``place(o, s)``;
- the held tool ``t`` (or the empty gripper) touches a movable ``x``, moves it by more than
  ``MIN_PUSH`` and lets go of it again, without grasping it in between ->
  ``move-with-contact(t, x, s)`` (``push(x, s)`` for the gripper), ``s`` the support ``x`` last
  stood on before the contact began. A contact that breaks and forms again is one operator; a
  touch that moves nothing, or a gripper push ending just before ``x`` is grasped, belongs to
  the approach of a grasp.

Before that, the frames must be consecutive states (no joint or object jumps faster than the
``MAX_*_SPEED`` limits), which refuses shuffled or spliced recordings.

The objects named are then lifted to typed role variables (movable or support), which makes the
mechanism a :class:`~mjx_tamp.symbolic.Macro`. A recording whose contact modes do not form such a
sequence is refused with an :class:`InductionError` that says where and why.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mjx_tamp.errors import MjxTampError
from mjx_tamp.sim import GRIPPER, Scene, State
from mjx_tamp.sim.recording import Recording
from mjx_tamp.symbolic import Atom, Macro, ObjType, Pred, Step, abstract, basis_schemas

MIN_MODE_S = 0.05
"""A contact mode must last this long to count (shorter flickers are contact noise)."""
CLOSED_BELOW = 0.02
"""A finger command below this (m) means "close"."""
MIN_PUSH = 0.01
"""A contact must move its object this far (m) to count as move-with-contact ..."""
GRASP_GAP_S = 0.5
"""... and a gripper push that ends this shortly (s) before the same object is grasped is the
grasp's approach brushing it."""
MAX_JOINT_SPEED = 10.0
"""Consecutive frames of a recording: no arm joint turns faster than this (rad/s) ..."""
MAX_OBJECT_SPEED = 5.0
"""... and no object moves faster than this (m/s) between them."""


class InductionError(MjxTampError):
    """The recording shows no consistent sequence of basis operators."""


def _modes(scene: Scene, rec: Recording, stride: int
           ) -> list[tuple[int, frozenset[Atom], frozenset[Atom]]]:
    """The contact modes of the recording: (first frame, its atoms, the atoms of the mode's last
    frame, i.e. once settled), frames taken at ``stride``; flickers shorter than ``MIN_MODE_S``
    are merged into the mode before them."""
    idx = np.arange(0, len(rec), stride)
    atoms = abstract(scene, State(rec.qpos[idx], rec.qvel[idx]))
    movable = set(scene.object_names)

    def key(a: frozenset[Atom]) -> frozenset[Atom]:
        held = {x.args[0] for x in a if x.pred is Pred.HOLDING}
        tools = held or {GRIPPER}
        keep = {x for x in a if x.pred in (Pred.HOLDING, Pred.HAND_EMPTY)}
        for x in a:
            if x.pred is Pred.IN_CONTACT:
                u, v = x.args
                for t, o in ((u, v), (v, u)):
                    if t in tools and o in movable and o not in held:
                        keep.add(x)
        return frozenset(keep)

    keys = [key(a) for a in atoms]
    min_len = max(1, int(round(MIN_MODE_S / (rec.dt * stride))))
    runs: list[list] = []  # [start, key, length]
    for i, k in enumerate(keys):
        if runs and runs[-1][1] == k:
            runs[-1][2] += 1
        else:
            runs.append([i, k, 1])
    stable: list[list] = []
    for r in runs:
        if r[2] < min_len and stable:
            stable[-1][2] += r[2]
        elif stable and stable[-1][1] == r[1]:
            stable[-1][2] += r[2]
        else:
            stable.append(list(r))
    return [(int(idx[s]), atoms[s], atoms[s + n - 1]) for s, _, n in stable]


def _held(a: frozenset[Atom]) -> str | None:
    for x in a:
        if x.pred is Pred.HOLDING:
            return x.args[0]
    return None


def _support(a: frozenset[Atom], obj: str) -> str | None:
    for x in sorted(a):
        if x.pred is Pred.ON and x.args[0] == obj:
            return x.args[1]
    return None


def _touching(a: frozenset[Atom], tool: str, movable: set[str]) -> set[str]:
    out = set()
    for x in a:
        if x.pred is Pred.IN_CONTACT and tool in x.args:
            other = x.args[0] if x.args[1] == tool else x.args[1]
            if other in movable and other != tool:
                out.add(other)
    return out


def check_continuity(scene: Scene, rec: Recording) -> None:
    """Raises :class:`InductionError` unless consecutive frames are consecutive states: no arm
    joint turns faster than ``MAX_JOINT_SPEED`` and no object moves faster than
    ``MAX_OBJECT_SPEED`` between two frames (a shuffled or spliced recording jumps)."""
    q = np.asarray(rec.qpos, np.float64)
    arm = np.abs(np.diff(q[:, scene.arm_qpos_adr], axis=0)).max(1) / rec.dt
    if len(arm) and arm.max() > MAX_JOINT_SPEED:
        k = int(arm.argmax())
        raise InductionError(f"frames {k} and {k + 1} are not consecutive states: the arm turns "
                             f"at {arm[k]:.0f} rad/s between them (at most {MAX_JOINT_SPEED})")
    for name, adr in zip(scene.object_names, scene.object_qpos_adr, strict=True):
        v = np.linalg.norm(np.diff(q[:, adr:adr + 3], axis=0), axis=1) / rec.dt
        if len(v) and v.max() > MAX_OBJECT_SPEED:
            k = int(v.argmax())
            raise InductionError(f"frames {k} and {k + 1} are not consecutive states: {name} "
                                 f"moves at {v[k]:.1f} m/s between them (at most "
                                 f"{MAX_OBJECT_SPEED})")


def _displacement(scene: Scene, rec: Recording, obj: str, f0: int, f1: int) -> float:
    adr = scene.object_qpos_adr[scene.object_index(obj)]
    p = np.asarray(rec.qpos[[f0, min(f1, len(rec) - 1)], adr:adr + 3], np.float64)
    return float(np.linalg.norm(p[1] - p[0]))


def segment(scene: Scene, rec: Recording, stride: int = 2) -> list[tuple[str, tuple[str, ...],
                                                                    int]]:
    """The ground basis operators the recording shows: (schema name, objects, end frame).

    A contact between the tool (held object or gripper) and another movable counts as
    move-with-contact (push) only if the contact moved that object by more than
    ``MIN_PUSH``; a contact that breaks and forms again (the target running ahead of the
    tool) continues the same operator."""
    if len(rec) < 2:
        raise InductionError("the recording has fewer than two frames")
    if rec.qpos.shape[1] != scene.nq:
        raise InductionError(f"the recording has nq={rec.qpos.shape[1]} but the scene has "
                             f"nq={scene.nq}: it was made in another scene")
    check_continuity(scene, rec)
    modes = _modes(scene, rec, stride)
    movable = set(scene.object_names)
    ops: list[tuple[str, tuple[str, ...], int]] = []
    episodes: dict[str, tuple[str, str | None, int]] = {}  # target -> (tool, support, start)

    def emit(op: tuple[str, tuple[str, ...], int]) -> None:
        if ops and ops[-1][:2] == op[:2] and op[0] in ("push", "move-with-contact"):
            ops[-1] = op  # the same contact, re-formed: one operator
        else:
            ops.append(op)

    def close(x: str, frame: int) -> None:
        t, s, f0 = episodes.pop(x)
        if _displacement(scene, rec, x, f0, frame) < MIN_PUSH:
            return  # a touch that moved nothing (a brush on the way to a grasp)
        if s is None:
            raise InductionError(f"frame {frame}: {t} moved {x}, which stood on nothing when "
                                 "the contact began")
        emit(("push", (x, s), frame) if t == GRIPPER else
             ("move-with-contact", (t, x, s), frame))

    def settled_support(i: int, obj: str) -> str | None:
        """Where ``obj`` rests at the end of the hand-empty stretch that mode ``i`` begins."""
        j = i
        while j + 1 < len(modes) and _held(modes[j + 1][1]) is None:
            j += 1
        return _support(modes[j][2], obj)

    def last_support(i: int, obj: str) -> str | None:
        """What ``obj`` rested on last, at the end of mode ``i`` or before."""
        for j in range(i, -1, -1):
            for atoms in (modes[j][2], modes[j][1]):
                s = _support(atoms, obj)
                if s is not None:
                    return s
        return None

    for i in range(1, len(modes)):
        _, prev, _ = modes[i - 1]
        frame, now_atoms, _ = modes[i]
        h0, h1 = _held(prev), _held(now_atoms)
        closed = rec.grip[min(frame, len(rec) - 1)] < CLOSED_BELOW
        if h0 != h1:
            if h0 is not None:
                if closed:
                    raise InductionError(f"frame {frame}: {h0} left the gripper while it was "
                                         "commanded closed (dropped, not placed)")
                for x in [x for x, e in episodes.items() if e[0] == h0]:
                    close(x, frame)
                settled = settled_support(i, h0) if h1 is None else None
                if settled is None:
                    raise InductionError(f"frame {frame}: {h0} was released but came to rest "
                                         "on nothing")
                ops.append(("place", (h0, settled), frame))
            if h1 is not None:
                if not closed:
                    raise InductionError(f"frame {frame}: {h1} became held while the gripper "
                                         "was commanded open")
                episodes.pop(h1, None)  # the approach contact was part of the grasp
                for x in list(episodes):
                    close(x, frame)
                if ops and ops[-1][0] == "push" and ops[-1][1][0] == h1 and \
                        (frame - ops[-1][2]) * rec.dt < GRASP_GAP_S:
                    ops.pop()  # a brush just before the grasp: part of the approach
                ops.append(("grasp", (h1,), frame))
            continue
        tool = h0 if h0 is not None else GRIPPER
        was = _touching(prev, tool, movable)
        now = _touching(now_atoms, tool, movable)
        for x in sorted(now - was):
            if x not in episodes:
                episodes[x] = (tool, last_support(i - 1, x), frame)
        for x in sorted(was - now):
            if x in episodes:
                close(x, frame)
    for x in list(episodes):
        close(x, len(rec) - 1)
    if not ops:
        raise InductionError("the recording shows no contact-mode change: nothing to learn")
    return ops


def lift(name: str, scene: Scene, ops: list[tuple[str, tuple[str, ...], int]]) -> Macro:
    """Lifts ground operators to a macro with one typed variable per object, in order of first
    appearance."""
    basis = basis_schemas()
    var: dict[str, str] = {}
    params: list[tuple[str, ObjType]] = []
    steps = []
    for schema, args, _ in ops:
        for a in args:
            if a not in var:
                var[a] = f"?{a}"
                kind = ObjType.MOVABLE if a in scene.object_names else ObjType.SUPPORT
                params.append((var[a], kind))
        steps.append(Step(schema, tuple(var[a] for a in args)))
    macro = Macro(name, tuple(params), tuple(steps))
    macro.to_schema(basis)  # raises if the steps cannot follow one another
    return macro


def induce(name: str, scene: Scene, rec: Recording) -> Macro:
    """The mechanism a recording demonstrates, as a macro named ``name``."""
    return lift(name, scene, segment(scene, rec))


def canonical(macro: Macro) -> tuple:
    """The macro's operator sequence and role structure, with variables renamed by first use:
    two macros with equal ``canonical`` forms are the same mechanism."""
    types = dict(macro.params)
    names: dict[str, str] = {}
    out = []
    for st in macro.steps:
        args = []
        for a in st.args:
            if a.startswith("?"):
                names.setdefault(a, f"?{len(names)}:{types[a].value}")
                args.append(names[a])
            else:
                args.append(a)
        out.append((st.schema, tuple(args)))
    return tuple(out)


def macro_to_json(macro: Macro) -> dict:
    return {"name": macro.name,
            "params": [[p, t.value] for p, t in macro.params],
            "steps": [{"schema": s.schema, "args": list(s.args),
                       "samplers": [[k.value, v] for k, v in s.samplers]} for s in macro.steps]}


def macro_from_json(data: dict) -> Macro:
    from mjx_tamp.symbolic import SlotKind

    try:
        return Macro(data["name"], tuple((p, ObjType(t)) for p, t in data["params"]),
                     tuple(Step(s["schema"], tuple(s["args"]),
                                tuple((SlotKind(k), v) for k, v in s.get("samplers", [])))
                           for s in data["steps"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InductionError(f"not a macro description: {exc}") from exc


def save_macro(macro: Macro, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(macro_to_json(macro), indent=2))
    return path


def load_macro(path: str | Path) -> Macro:
    try:
        return macro_from_json(json.loads(Path(path).read_text()))
    except (OSError, json.JSONDecodeError) as exc:
        raise InductionError(f"cannot read a macro from {path}: {exc}") from exc
