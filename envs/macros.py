"""Hand-written reference macros, one per mechanism: what induction from a demonstration must
recover, and what the planner uses until learned mechanisms exist."""

from __future__ import annotations

from mjx_tamp.errors import check_choice
from mjx_tamp.symbolic import Macro, ObjType, Step

M, S = ObjType.MOVABLE, ObjType.SUPPORT

REFERENCE_MACROS: dict[str, Macro] = {
    "edge": Macro("edge", (("?target", M), ("?support", S)), (
        Step("push", ("?target", "?support")),
        Step("grasp", ("?target",)),
    )),
    "hook": Macro("hook", (("?tool", M), ("?target", M), ("?support", S)), (
        Step("grasp", ("?tool",)),
        Step("move-with-contact", ("?tool", "?target", "?support")),
        Step("place", ("?tool", "?support")),
        Step("grasp", ("?target",)),
    )),
    "lever": Macro("lever", (("?weight", M), ("?board", M)), (
        Step("grasp", ("?weight",)),
        Step("place", ("?weight", "?board")),
        Step("grasp", ("?board",)),
    )),
    "poke": Macro("poke", (("?tool", M), ("?target", M), ("?support", S)), (
        Step("grasp", ("?tool",)),
        Step("move-with-contact", ("?tool", "?target", "?support")),
        Step("place", ("?tool", "?support")),
        Step("grasp", ("?target",)),
    )),
    "center_of_mass": Macro("center_of_mass", (("?object", M), ("?block", S)), (
        Step("grasp", ("?object",)),
        Step("place", ("?object", "?block")),
    )),
    "slope_blocker": Macro("slope_blocker", (("?blocker", M), ("?object", M), ("?slope", S)), (
        Step("grasp", ("?blocker",)),
        Step("place", ("?blocker", "?slope")),
        Step("grasp", ("?object",)),
        Step("place", ("?object", "?slope")),
    )),
}


def reference_macro(mechanism: str) -> Macro:
    return REFERENCE_MACROS[check_choice("mechanism", mechanism, REFERENCE_MACROS)]
