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

from mjx_tamp.symbolic.operators import (  # noqa: E402
    GroundOp,
    Lit,
    Macro,
    ObjType,
    OpKind,
    Schema,
    SlotKind,
    Step,
    basis_schemas,
    ground,
    ground_all,
    ground_op,
    object_types,
    symbolic_state,
)
from mjx_tamp.symbolic.search import h_add, h_max, h_zero, skeletons  # noqa: E402

__all__ += [
    "GroundOp",
    "Lit",
    "Macro",
    "ObjType",
    "OpKind",
    "Schema",
    "SlotKind",
    "Step",
    "basis_schemas",
    "ground",
    "ground_all",
    "ground_op",
    "object_types",
    "h_add",
    "h_max",
    "h_zero",
    "skeletons",
    "symbolic_state",
]
