"""STRIPS operator schemas over contact-mode atoms, their grounding, and mechanism macros.

A :class:`Schema` has typed parameters, preconditions, add and delete effects written as
:class:`Lit` templates (``?x`` variables, other arguments constants; ``*`` in a delete effect
matches any argument) and the continuous slots its sampler fills. Grounding binds the variables to
objects of the right type; a :class:`GroundOp` is applicable when ``pre <= state`` and its
application is ``(state - delete) | add``.

A :class:`Macro` is data: an ordered list of basis steps over shared role variables, with a
sampler named per continuous slot. Its net preconditions and effects are the sequential
composition of its steps, so the search treats it as one more schema.
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
from collections.abc import Iterable, Mapping

from mjx_tamp.errors import ConfigError, UnknownNameError
from mjx_tamp.sim.scene import GRIPPER
from mjx_tamp.symbolic.atoms import ARITY, Atom, Pred


class OpKind(enum.Enum):
    MOVE = "move"
    GRASP = "grasp"
    PLACE = "place"
    MOVE_WITH_CONTACT = "move-with-contact"
    MACRO = "macro"


class SlotKind(enum.Enum):
    """The continuous parameters an operator needs (docs/algorithm.md, generic samplers)."""

    GRASP = "grasp"  # end-effector pose in the object's frame
    PLACEMENT = "placement"  # object pose in the support's frame
    CONTACT = "contact"  # tool pose in the target's frame, with a push direction and distance
    TRAJECTORY = "trajectory"  # joint-space waypoints


class ObjType(enum.Enum):
    MOVABLE = "movable"  # free bodies
    SUPPORT = "support"  # anything something can rest on: table, fixtures, movables
    TOOL = "tool"  # a held movable
    GRIPPER = "gripper"  # the hand itself, as a tool


WILDCARD = "*"


@dataclasses.dataclass(frozen=True)
class Lit:
    """An atom template: arguments are ``?var``, a constant name, or ``*`` (deletes only)."""

    pred: Pred
    args: tuple[str, ...] = ()

    def __post_init__(self):
        if len(self.args) != ARITY[self.pred]:
            raise ConfigError(f"{self.pred.value} takes {ARITY[self.pred]} arguments, "
                              f"got {self.args}")

    def bind(self, binding: Mapping[str, str]) -> Atom | Lit:
        args = tuple(binding.get(a, a) for a in self.args)
        if WILDCARD in args:
            return Lit(self.pred, args)
        return Atom(self.pred, args)

    def __str__(self) -> str:
        return "(" + " ".join((self.pred.value,) + self.args) + ")"


@dataclasses.dataclass(frozen=True)
class Schema:
    name: str
    kind: OpKind
    params: tuple[tuple[str, ObjType], ...]
    pre: tuple[Lit, ...]
    add: tuple[Lit, ...]
    delete: tuple[Lit, ...]
    slots: tuple[SlotKind, ...] = ()
    n_steps: int = 1  # basis operators it stands for (a macro's step count)
    part: bool = False  # a prefix or suffix of a demonstrated mechanism, not the whole

    def __post_init__(self):
        names = [p for p, _ in self.params]
        if len(set(names)) != len(names) or not all(p.startswith("?") for p in names):
            raise ConfigError(f"schema {self.name!r}: parameters must be distinct ?variables, "
                              f"got {names}")
        for lit in self.pre + self.add + self.delete:
            for a in lit.args:
                if a.startswith("?") and a not in names:
                    raise ConfigError(f"schema {self.name!r}: {lit} uses unbound {a}")
        for lit in self.pre + self.add:
            if WILDCARD in lit.args:
                raise ConfigError(f"schema {self.name!r}: '*' is allowed in deletes only")


@dataclasses.dataclass(frozen=True)
class GroundOp:
    """A schema with its parameters bound: ``args`` in the order of ``schema.params``."""

    schema: Schema
    args: tuple[str, ...]
    pre: frozenset[Atom]
    add: frozenset[Atom]
    delete: tuple[Atom | Lit, ...]

    @property
    def binding(self) -> dict[str, str]:
        return {p: a for (p, _), a in zip(self.schema.params, self.args, strict=True)}

    def applicable(self, state: frozenset[Atom]) -> bool:
        return self.pre <= state

    def apply(self, state: frozenset[Atom]) -> frozenset[Atom]:
        gone = {a for a in state if any(_matches(d, a) for d in self.delete)}
        return frozenset((state - gone) | self.add)

    def __str__(self) -> str:
        return f"{self.schema.name}({', '.join(self.args)})"


def _matches(pattern: Atom | Lit, atom: Atom) -> bool:
    if isinstance(pattern, Atom):
        return pattern == atom
    return pattern.pred is atom.pred and all(
        p == WILDCARD or p == a for p, a in zip(pattern.args, atom.args, strict=True))


def ground_op(schema: Schema, args: tuple[str, ...]) -> GroundOp:
    binding = {p: a for (p, _), a in zip(schema.params, args, strict=True)}
    return GroundOp(schema, tuple(args),
                    frozenset(lit.bind(binding) for lit in schema.pre),
                    frozenset(lit.bind(binding) for lit in schema.add),
                    tuple(lit.bind(binding) for lit in schema.delete))


def ground(schema: Schema, objects: Mapping[ObjType, Iterable[str]]) -> list[GroundOp]:
    """Every binding of ``schema``'s parameters to objects of their types."""
    pools = []
    for _, t in schema.params:
        if t not in objects:
            raise UnknownNameError("object type", t.value, [k.value for k in objects])
        pools.append(tuple(objects[t]))
    # Different parameters name different objects, except that two supports may coincide
    # (a tool put back on the table its target stands on).
    keyed = [i if t is not ObjType.SUPPORT else None for i, (_, t) in enumerate(schema.params)]
    out = []
    for args in itertools.product(*pools):
        firm = [a for a, k in zip(args, keyed, strict=True) if k is not None]
        if len(set(firm)) != len(firm) or any(
                a in firm for a, k in zip(args, keyed, strict=True) if k is None):
            continue
        out.append(ground_op(schema, args))
    return out


def object_types(scene) -> dict[ObjType, tuple[str, ...]]:
    """The objects of a :class:`~mjx_tamp.sim.Scene` by type."""
    supports = tuple(n for n in scene.body_names if n != GRIPPER)
    return {ObjType.MOVABLE: scene.object_names, ObjType.TOOL: scene.object_names,
            ObjType.SUPPORT: supports, ObjType.GRIPPER: (GRIPPER,)}


def ground_all(schemas: Iterable[Schema], objects: Mapping[ObjType, Iterable[str]]
               ) -> list[GroundOp]:
    return [op for s in schemas for op in ground(s, objects)]


def _v(*names: str) -> tuple[str, ...]:
    return tuple(names)


def basis_schemas() -> dict[str, Schema]:
    """The basis operations (docs/algorithm.md). ``move`` is folded into each operator's
    trajectory."""
    grasp = Schema(
        "grasp", OpKind.GRASP, (("?o", ObjType.MOVABLE),),
        pre=(Lit(Pred.HAND_EMPTY), Lit(Pred.REACHABLE, _v("?o")), Lit(Pred.GRASPABLE, _v("?o"))),
        add=(Lit(Pred.HOLDING, _v("?o")),),
        delete=(Lit(Pred.HAND_EMPTY), Lit(Pred.ON, _v("?o", WILDCARD))),
        slots=(SlotKind.GRASP, SlotKind.TRAJECTORY),
    )
    # What was just released can be taken again.
    place = Schema(
        "place", OpKind.PLACE, (("?o", ObjType.MOVABLE), ("?s", ObjType.SUPPORT)),
        pre=(Lit(Pred.HOLDING, _v("?o")),),
        add=(Lit(Pred.ON, _v("?o", "?s")), Lit(Pred.HAND_EMPTY), Lit(Pred.REACHABLE, _v("?o")),
             Lit(Pred.GRASPABLE, _v("?o"))),
        delete=(Lit(Pred.HOLDING, _v("?o")),),
        slots=(SlotKind.PLACEMENT, SlotKind.TRAJECTORY),
    )
    # With a held tool; the target stays on its support, moved along it (an add effect, so that
    # the rollout must show it still there), and ends within reach (a tool is what moves things
    # the hand cannot reach) and, optimistically, graspable.
    contact = Schema(
        "move-with-contact", OpKind.MOVE_WITH_CONTACT,
        (("?tool", ObjType.TOOL), ("?target", ObjType.MOVABLE), ("?support", ObjType.SUPPORT)),
        pre=(Lit(Pred.HOLDING, _v("?tool")), Lit(Pred.ON, _v("?target", "?support"))),
        add=(Lit(Pred.ON, _v("?target", "?support")), Lit(Pred.REACHABLE, _v("?target")),
             Lit(Pred.GRASPABLE, _v("?target"))),
        delete=(),
        slots=(SlotKind.CONTACT, SlotKind.TRAJECTORY),
    )
    # The gripper itself as the tool (the edge push).
    push = Schema(
        "push", OpKind.MOVE_WITH_CONTACT,
        (("?target", ObjType.MOVABLE), ("?support", ObjType.SUPPORT)),
        pre=(Lit(Pred.HAND_EMPTY), Lit(Pred.ON, _v("?target", "?support")),
             Lit(Pred.REACHABLE, _v("?target"))),
        add=(Lit(Pred.ON, _v("?target", "?support")), Lit(Pred.GRASPABLE, _v("?target"))),
        delete=(),
        slots=(SlotKind.CONTACT, SlotKind.TRAJECTORY),
    )
    return {s.name: s for s in (grasp, place, contact, push)}


@dataclasses.dataclass(frozen=True)
class Step:
    """One basis operator of a macro: its schema name, arguments (macro variables or constants)
    and, per continuous slot, the sampler to use (``"generic"`` or a learned sampler's name)."""

    schema: str
    args: tuple[str, ...]
    samplers: tuple[tuple[SlotKind, str], ...] = ()


@dataclasses.dataclass(frozen=True)
class Macro:
    """A mechanism as data: typed role variables and an ordered list of basis steps."""

    name: str
    params: tuple[tuple[str, ObjType], ...]
    steps: tuple[Step, ...]
    part: bool = False  # made by :func:`macro_parts`
    context: tuple[Lit, ...] = ()  # preconditions beyond its steps' (a suffix's, see macro_parts)

    def to_schema(self, basis: Mapping[str, Schema]) -> Schema:
        """The macro as one schema whose pre/add/delete compose its steps in order.

        A planning-only precondition (``graspable``) of a step about an object an earlier step
        acted on is not the macro's: the demonstration showed the mechanism bringing it about
        (a load on the lever's far end makes its near end graspable)."""
        pre: list[Lit] = []
        add: list[Lit] = []
        dele: list[Lit] = []
        touched: set[str] = set()
        for step in self.steps:
            if step.schema not in basis:
                raise UnknownNameError("basis operator", step.schema, basis)
            s = basis[step.schema]
            if len(step.args) != len(s.params):
                raise ConfigError(f"macro {self.name!r}: {step.schema} takes "
                                  f"{len(s.params)} arguments, got {step.args}")
            rename = {p: a for (p, _), a in zip(s.params, step.args, strict=True)}
            sp = [_rename(lit, rename) for lit in s.pre]
            sa = [_rename(lit, rename) for lit in s.add]
            sd = [_rename(lit, rename) for lit in s.delete]
            for lit in sp:
                if any(_lit_matches(d, lit) for d in dele) and lit not in add:
                    raise ConfigError(f"macro {self.name!r}: step {step.schema}{step.args} "
                                      f"needs {lit}, which an earlier step deletes")
                if lit.pred in PLANNING_ONLY and set(lit.args) <= touched:
                    continue
                if lit not in add and lit not in pre:
                    pre.append(lit)
            add = [a for a in add if not any(_lit_matches(d, a) for d in sd)] + \
                  [a for a in sa if a not in add]
            dele = [d for d in dele if d not in sa] + [d for d in sd if d not in dele]
            touched |= set(step.args)
        pre += [lit for lit in self.context if lit not in pre]
        return Schema(self.name, OpKind.MACRO, self.params, tuple(pre), tuple(add), tuple(dele),
                      slots=tuple(k for st in self.steps for k in basis[st.schema].slots),
                      n_steps=len(self.steps), part=self.part)


def macro_parts(macro: Macro, basis: Mapping[str, Schema]) -> list[Macro]:
    """The parts of a mechanism that hand over to, or take over from, other operators.

    Prefixes of two or more steps that leave the hand empty (``name[:k]``: a hook's pull without
    taking the target) and suffixes that start right after a grasp (``name[k:]``: a lever
    entered with the weight already in hand). Each is a macro with the same step samplers.
    A suffix also needs what its prefix put where (its ``on`` effects): the demonstration, and
    the training of its samplers, showed it only there. Without that, slope_blocker's last
    step alone would stand in for placing poke_slope_blocker's cube on a slope with no blocker
    on it: such a placement never holds (the cube slides off), and skeletons built on it only
    spend rollouts.
    """
    out = []
    n = len(macro.steps)
    empty = Lit(Pred.HAND_EMPTY)
    for k in range(1, n):
        last = basis[macro.steps[k - 1].schema]
        if k >= 2 and (empty in last.add or (empty in last.pre and empty not in last.delete)):
            out.append(_part(macro, f"{macro.name}[:{k}]", macro.steps[:k]))
        if last.kind is OpKind.GRASP:
            before = Macro(macro.name, macro.params, macro.steps[:k]).to_schema(basis)
            out.append(_part(macro, f"{macro.name}[{k}:]", macro.steps[k:],
                             tuple(lit for lit in before.add if lit.pred is Pred.ON)))
    return out


def _part(macro: Macro, name: str, steps: tuple[Step, ...],
          context: tuple[Lit, ...] = ()) -> Macro:
    used = {a for st in steps for a in st.args} | {a for lit in context for a in lit.args}
    return Macro(name, tuple((v, t) for v, t in macro.params if v in used), steps, part=True,
                 context=context)


def _rename(lit: Lit, rename: Mapping[str, str]) -> Lit:
    return Lit(lit.pred, tuple(rename.get(a, a) for a in lit.args))


def _lit_matches(pattern: Lit, lit: Lit) -> bool:
    return pattern.pred is lit.pred and all(
        p == WILDCARD or p == a for p, a in zip(pattern.args, lit.args, strict=True))


SEARCH_PREDS = frozenset({Pred.ON, Pred.HOLDING, Pred.HAND_EMPTY, Pred.REACHABLE,
                          Pred.GRASPABLE})
"""The predicates operators speak about; in-contact atoms are observations only."""
PLANNING_ONLY = frozenset({Pred.GRASPABLE})
"""Predicates no rollout observes: the planner derives them for the initial state from its cheap
checks and carries them forward through the operators' effects; a grasp's own checks are what
verify them."""


def planning_atoms(atoms: Iterable[Atom]) -> frozenset[Atom]:
    return frozenset(a for a in atoms if a.pred in PLANNING_ONLY)


def symbolic_state(atoms: Iterable[Atom]) -> frozenset[Atom]:
    return frozenset(a for a in atoms if a.pred in SEARCH_PREDS)
