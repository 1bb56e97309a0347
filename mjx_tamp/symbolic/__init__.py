"""Typed atoms and the contact-mode abstraction."""

from mjx_tamp.symbolic.abstraction import abstract, atoms_from_contacts, finger_gap
from mjx_tamp.symbolic.atoms import Atom, Pred, hand_empty, holding, in_contact, on

__all__ = [
    "Atom",
    "Pred",
    "abstract",
    "atoms_from_contacts",
    "finger_gap",
    "hand_empty",
    "holding",
    "in_contact",
    "on",
]
