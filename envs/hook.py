"""hook: the target lies beyond the arm's reach; pull it closer with a tool, then grasp it."""

from __future__ import annotations

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from mjx_tamp.symbolic import holding

TARGET_X = 1.0  # beyond reach (IK fails), and within reach after a 25 cm pull


class HookEnv(MechanismEnv):
    name = "hook"
    variants = ("l_stick", "ladle", "hammer", "spoon", "caliper")
    training_variants = ("hook_tool",)
    variant_role = "tool"
    description = "grasp a tool, pull an out-of-reach target closer with it, grasp the target"

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        slots = (
            # In line with the lane beside the target: the teacher slides the tool out along its
            # axis, held near the end of its handle (dragged sideways over a long way, a tool
            # held there turns in the pinch).
            Slot(variant, variant, xy=(0.55, -0.12)),
            Slot("target", "cube", xy=(TARGET_X, 0.05)),
        )
        return Layout(slots, (), frozenset({holding("target")}),
                      {"tool": variant, "target": "target"})
