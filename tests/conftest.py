"""Test-wide settings: CPU backend, two host devices, JAX's persistent compilation cache."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("MUJOCO_GL", "egl")
# XLA logs a warning per executable loaded from the persistent cache (CPU tuning flags it
# cannot verify); it must be silenced before JAX loads XLA
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from mjx_tamp.sim.cache import enable_compilation_cache  # noqa: E402

# Under pytest-xdist each worker compiles into a directory of its own: JAX writes cache entries
# in place, and a worker could read one that another is still writing. The traced programs
# (mjx_tamp.persistent) are written whole, then renamed, and shared.
enable_compilation_cache(part=os.environ.get("PYTEST_XDIST_WORKER", ""))
