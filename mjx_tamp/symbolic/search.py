"""Skeleton search: ground operator sequences from the initial atoms to the goal, lazily.

Best-first search over (state, path) with a cost of one per operator (a macro counts as one) and a
pluggable heuristic; among paths of one cost, those using fewer parts of mechanisms come first
(a mechanism as demonstrated before a piece of it), then those standing for fewer basis steps.
Every distinct path within ``max_length`` that reaches the goal is yielded, cheapest first, so the
planner can move on to the next skeleton when continuous search fails on one. With an admissible
heuristic (``h_zero``, ``h_max``) skeletons come shortest first. An operator that leaves the
state unchanged is never placed (a push of what is already graspable, a pull of what is already
within reach), nor one that returns to a state the path has been in (picking a tool up only to
put it back): the atoms say what each operator is for, and such steps only dilute the continuous
search.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Iterable, Iterator, Sequence

from mjx_tamp.errors import ConfigError
from mjx_tamp.symbolic.atoms import Atom
from mjx_tamp.symbolic.operators import GroundOp, ObjType

Heuristic = Callable[[frozenset[Atom], frozenset[Atom], Sequence[GroundOp]], float]


def h_zero(state, goal, ops) -> float:
    return 0.0


def _relaxed_costs(state: frozenset[Atom], goal: frozenset[Atom], ops: Sequence[GroundOp],
                   combine: Callable[[Iterable[float]], float]) -> float:
    cost = {a: 0.0 for a in state}
    changed = True
    while changed:
        changed = False
        for op in ops:
            if all(p in cost for p in op.pre):
                c = 1.0 + combine(cost[p] for p in op.pre)
                for a in op.add:
                    if c < cost.get(a, float("inf")):
                        cost[a] = c
                        changed = True
    if any(g not in cost for g in goal):
        return float("inf")
    return combine(cost[g] for g in goal)


def h_max(state, goal, ops) -> float:
    """Admissible: the costliest goal atom in the delete relaxation."""
    return _relaxed_costs(state, goal, ops, lambda xs: max(xs, default=0.0))


def h_add(state, goal, ops) -> float:
    """Informative but inadmissible: the sum of goal atom costs in the delete relaxation."""
    return _relaxed_costs(state, goal, ops, lambda xs: sum(xs))


def movables(op: GroundOp) -> tuple[str, ...]:
    return tuple(a for a, (_, t) in zip(op.args, op.schema.params, strict=True)
                 if t is not ObjType.SUPPORT)


def skeletons(init: frozenset[Atom], goal: frozenset[Atom], ops: Sequence[GroundOp],
              max_length: int = 6, heuristic: Heuristic = h_max,
              max_expansions: int = 200_000) -> Iterator[tuple[GroundOp, ...]]:
    """Yields ground operator sequences that take ``init`` to a state containing ``goal``.

    Only applicable operators are ever placed in a sequence; sequences are yielded in order of
    ``len + heuristic`` (shortest first for admissible heuristics), each at most ``max_length``.
    """
    if max_length < 1:
        raise ConfigError(f"max_length must be >= 1, got {max_length}")
    tie = itertools.count()
    h0 = heuristic(init, goal, ops)
    if h0 == float("inf"):
        return
    frontier: list = [(h0, 0, 0, next(tie), init, (), frozenset({init}))]
    expansions = 0
    while frontier and expansions < max_expansions:
        _, parts, steps, _, state, path, seen = heapq.heappop(frontier)
        if goal <= state and path:
            yield path
            continue
        if len(path) >= max_length:
            continue
        expansions += 1
        for op in ops:
            if not op.applicable(state):
                continue
            nxt = op.apply(state)
            # changes nothing (an operator repeated back to back among them), or undoes what
            # the path did
            if nxt in seen:
                continue
            h = heuristic(nxt, goal, ops)
            if h == float("inf") or len(path) + 1 + h > max_length:
                continue
            heapq.heappush(frontier, (len(path) + 1 + h, parts + op.schema.part,
                                      steps + op.schema.n_steps, next(tie), nxt, path + (op,),
                                      seen | {nxt}))
