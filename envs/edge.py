"""edge: a thin object lies flat and cannot be grasped; push it over the table edge, then grasp."""

from __future__ import annotations

import dataclasses

from envs.base import EnvConfig, Layout, MechanismEnv, Slot
from mjx_tamp.sim import Table
from mjx_tamp.symbolic import holding

EDGE_Y = 0.42  # the table's +y edge, within the arm's reach


def edge_config() -> EnvConfig:
    """The default config with the table's +y edge at ``EDGE_Y``, within the arm's reach."""
    return dataclasses.replace(EnvConfig(), table=Table(y=(-0.5, EDGE_Y)))


class EdgeEnv(MechanismEnv):
    name = "edge"
    variants = ("plate", "calculator", "caliper", "document")
    training_variants = ("random_flat",)
    variant_role = "target"
    description = "push a flat object to overhang the table edge, then grasp the overhang"

    @classmethod
    def default_config(cls) -> EnvConfig:
        return edge_config()

    def layout(self, variant: str, config: EnvConfig) -> Layout:
        slots = (Slot(variant, variant, xy=(0.5, 0.22)),)
        return Layout(slots, (), frozenset({holding(variant)}), {"target": variant})
