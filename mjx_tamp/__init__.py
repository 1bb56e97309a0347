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

__all__ = [
    "CheckpointError",
    "ConfigError",
    "MjxTampError",
    "ModelError",
    "ParameterError",
    "PlanningError",
    "UnknownNameError",
    "__version__",
]
