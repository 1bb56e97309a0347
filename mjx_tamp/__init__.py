"""mjx_tamp: task-and-motion planning with learned mechanisms, batched in MuJoCo."""

import os

# MuJoCo picks its GL backend when first imported; headless EGL unless the user chose another.
os.environ.setdefault("MUJOCO_GL", "egl")
# XLA logs a multi-kilobyte warning per executable loaded from the persistent compilation cache
# (CPU tuning flags it cannot verify) at error level; failures still raise Python exceptions.
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

# isort: split

from mjx_tamp.errors import (
    CheckpointError,
    ConfigError,
    MjxTampError,
    ModelError,
    ParameterError,
    PlanningError,
    UnknownNameError,
)

__version__ = "0.1.0"

# The planner's names load on first use (PEP 562): importing the package, its errors or its
# command line does not import JAX.
_LAZY = {"Planner": "mjx_tamp.planner", "PlannerConfig": "mjx_tamp.planner",
         "PlanResult": "mjx_tamp.planner", "Solution": "mjx_tamp.solver",
         "solve": "mjx_tamp.solver"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mjx_tamp' has no attribute {name!r}")

__all__ = [
    "CheckpointError",
    "ConfigError",
    "MjxTampError",
    "ModelError",
    "ParameterError",
    "PlanResult",
    "Planner",
    "PlannerConfig",
    "PlanningError",
    "Solution",
    "UnknownNameError",
    "__version__",
    "solve",
]
