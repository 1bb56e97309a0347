"""Test-wide settings: CPU backend, two host devices, JAX's persistent compilation cache."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("MUJOCO_GL", "egl")
# XLA logs a warning per executable loaded from the persistent cache (CPU tuning flags it
# cannot verify); it must be silenced before JAX loads XLA
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

import jax  # noqa: E402

from mjx_tamp.sim.cache import cache_dir  # noqa: E402

# `make test` runs the MJX modules in a second process beside the rest, each with its own
# directory: JAX writes cache entries in place, and the other process could read one half written
if (_cache := cache_dir()) is not None:
    _cache = _cache / os.environ.get("MJX_TAMP_TEST_CACHE_PART", "")
    jax.config.update("jax_compilation_cache_dir", str(_cache))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
