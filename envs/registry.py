"""The registry of environments: ``make(name, obj=None, seed=0)``; ``ALL`` names the six
mechanism environments, ``COMPOSITES`` the tasks that need two of them, ``TASKS`` both."""

from __future__ import annotations

import os

from envs.base import EnvConfig, MechanismEnv, Problem
from envs.center_of_mass import CenterOfMassEnv
from envs.composites import COMPOSITES as _COMPOSITES
from envs.edge import EdgeEnv
from envs.hook import HookEnv
from envs.lever import LeverEnv
from envs.poke import PokeEnv
from envs.slope_blocker import SlopeBlockerEnv
from mjx_tamp.errors import check_choice
from mjx_tamp.geometry import Shape

ENVS: dict[str, type[MechanismEnv]] = {
    cls.name: cls
    for cls in (EdgeEnv, HookEnv, LeverEnv, PokeEnv, CenterOfMassEnv, SlopeBlockerEnv)
}
ALL: tuple[str, ...] = tuple(ENVS)
ENVS.update({cls.name: cls for cls in _COMPOSITES})
COMPOSITES: tuple[str, ...] = tuple(cls.name for cls in _COMPOSITES)
TASKS: tuple[str, ...] = ALL + COMPOSITES


def get(name: str) -> MechanismEnv:
    return ENVS[check_choice("environment", name, TASKS)]()


def mechanisms_of(name: str) -> tuple[str, ...]:
    """The mechanisms a task needs: itself for a mechanism environment."""
    cls = ENVS[check_choice("environment", name, TASKS)]
    return getattr(cls, "mechanisms", (name,))


def variants(name: str) -> tuple[str, ...]:
    return get(name).variants


def training_variants(name: str) -> tuple[str, ...]:
    """Procedural objects that self-play may train on besides :func:`variants`."""
    return get(name).training_variants


def make(name: str, obj: str | os.PathLike | Shape | None = None, seed: int = 0,
         config: EnvConfig | None = None) -> Problem:
    """A randomised instance of environment ``name`` with object ``obj`` in its varying role,
    reproducible from ``seed``: a variant's name (default: the first listed), or the user's
    own object, a :class:`~mjx_tamp.geometry.Shape` or the path of a mesh or description file
    (docs/objects.md; :meth:`MechanismEnv.make`)."""
    return get(name).make(obj, seed, config)
