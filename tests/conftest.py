"""Test-wide settings: CPU backend, two host devices, JAX's persistent compilation cache."""

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
os.environ.setdefault("MUJOCO_GL", "egl")

import jax  # noqa: E402

from mjx_tamp.sim.cache import cache_dir  # noqa: E402

if (_cache := cache_dir()) is not None:
    jax.config.update("jax_compilation_cache_dir", str(_cache))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
