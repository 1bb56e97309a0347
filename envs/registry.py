"""The registry of environments: ``make(name, obj=None, seed=0)`` and ``ALL``."""

from __future__ import annotations

from envs.base import EnvConfig, MechanismEnv, Problem
from envs.center_of_mass import CenterOfMassEnv
from envs.edge import EdgeEnv
from envs.hook import HookEnv
from envs.lever import LeverEnv
from envs.poke import PokeEnv
from envs.slope_blocker import SlopeBlockerEnv
from mjx_tamp.errors import check_choice

ENVS: dict[str, type[MechanismEnv]] = {
    cls.name: cls
    for cls in (EdgeEnv, HookEnv, LeverEnv, PokeEnv, CenterOfMassEnv, SlopeBlockerEnv)
}
ALL: tuple[str, ...] = tuple(ENVS)


def get(name: str) -> MechanismEnv:
    return ENVS[check_choice("environment", name, ALL)]()


def variants(name: str) -> tuple[str, ...]:
    return get(name).variants


def make(name: str, obj: str | None = None, seed: int = 0, config: EnvConfig | None = None
         ) -> Problem:
    """A randomised instance of environment ``name`` with object variant ``obj`` (default: the
    first listed), reproducible from ``seed``."""
    return get(name).make(obj, seed, config)
