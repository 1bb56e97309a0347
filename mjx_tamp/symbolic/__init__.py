"""Typed atoms and the contact-mode abstraction."""

from mjx_tamp.symbolic.abstraction import (
    abstract,
    atoms_from_contacts,
    finger_gap,
    leaning_on_hand,
)
from mjx_tamp.symbolic.atoms import (
    Atom,
    Pred,
    graspable,
    hand_empty,
    holding,
    in_contact,
    on,
    reachable,
)

__all__ = [
    "Atom",
    "Pred",
    "abstract",
    "atoms_from_contacts",
    "finger_gap",
    "graspable",
    "hand_empty",
    "holding",
    "in_contact",
    "leaning_on_hand",
    "on",
    "reachable",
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
    macro_parts,
    object_types,
    planning_atoms,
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
    "macro_parts",
    "object_types",
    "planning_atoms",
    "h_add",
    "h_max",
    "h_zero",
    "skeletons",
    "symbolic_state",
]
