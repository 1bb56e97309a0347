"""Typed atoms: a predicate and a tuple of object names, frozen and hashable."""

from __future__ import annotations

import dataclasses
import enum
import functools


class Pred(enum.Enum):
    ON = "on"
    HOLDING = "holding"
    HAND_EMPTY = "hand-empty"
    IN_CONTACT = "in-contact"
    REACHABLE = "reachable"  # some point of the object lies within the arm's top-down reach
    GRASPABLE = "graspable"  # some generic grasp passes the cheap checks (not in rollout atoms)


ARITY = {Pred.ON: 2, Pred.HOLDING: 1, Pred.HAND_EMPTY: 0, Pred.IN_CONTACT: 2,
         Pred.REACHABLE: 1, Pred.GRASPABLE: 1}


@functools.total_ordering
@dataclasses.dataclass(frozen=True)
class Atom:
    pred: Pred
    args: tuple[str, ...] = ()

    def __post_init__(self):
        if len(self.args) != ARITY[self.pred]:
            raise ValueError(f"{self.pred.value} takes {ARITY[self.pred]} arguments, "
                             f"got {self.args}")

    def __str__(self) -> str:
        return "(" + " ".join((self.pred.value,) + self.args) + ")"

    def __lt__(self, other: Atom) -> bool:  # enums do not order; order by text
        return (self.pred.value, self.args) < (other.pred.value, other.args)


def on(obj: str, support: str) -> Atom:
    return Atom(Pred.ON, (obj, support))


def holding(obj: str) -> Atom:
    return Atom(Pred.HOLDING, (obj,))


def hand_empty() -> Atom:
    return Atom(Pred.HAND_EMPTY)


def reachable(obj: str) -> Atom:
    return Atom(Pred.REACHABLE, (obj,))


def graspable(obj: str) -> Atom:
    return Atom(Pred.GRASPABLE, (obj,))


def in_contact(a: str, b: str) -> Atom:
    """Symmetric: the arguments are stored sorted."""
    return Atom(Pred.IN_CONTACT, tuple(sorted((a, b))))
