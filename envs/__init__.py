"""The six mechanism environments and their registry."""

import mjx_tamp  # noqa: F401  (first: it chooses MuJoCo's GL backend before mujoco loads)

# isort: split

from envs.base import EnvConfig, MechanismEnv, Problem
from envs.registry import ALL, ENVS, get, make, variants

__all__ = ["ALL", "ENVS", "EnvConfig", "MechanismEnv", "Problem", "get", "make", "variants"]
