"""The six mechanism environments, the composite tasks, and their registry."""

import mjx_tamp  # noqa: F401  (first: it chooses MuJoCo's GL backend before mujoco loads)

# isort: split

from envs.base import EnvConfig, MechanismEnv, Problem
from envs.registry import (
    ALL,
    COMPOSITES,
    ENVS,
    TASKS,
    get,
    make,
    mechanisms_of,
    training_variants,
    variants,
)

__all__ = ["ALL", "COMPOSITES", "ENVS", "EnvConfig", "MechanismEnv", "Problem", "TASKS", "get",
           "make", "mechanisms_of", "training_variants", "variants"]
