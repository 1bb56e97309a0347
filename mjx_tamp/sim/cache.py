"""JAX's persistent compilation cache in a per-user directory.

Compiling one MJX rollout costs seconds to tens of seconds on a CPU; the cache keeps the compiled
executables on disk so the next process reuses them. The directory is ``$MJX_TAMP_JAX_CACHE``
when set (``off`` disables the cache), else ``$XDG_CACHE_HOME/mjx_tamp/jax`` (``~/.cache/...``),
in a subdirectory per host CPU: JAX's cache key leaves out the CPU's features, and a home
directory carried to another machine would load executables compiled for instructions its CPU
lacks (XLA warns that they may raise SIGILL).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import platform
from pathlib import Path

ENV_VAR = "MJX_TAMP_JAX_CACHE"
_log = logging.getLogger(__name__)
_enabled: Path | None = None


def cache_dir() -> Path | None:
    """The cache directory to use, or None when disabled by ``MJX_TAMP_JAX_CACHE=off``."""
    v = os.environ.get(ENV_VAR)
    if v is not None and v.strip().lower() in ("", "0", "off", "none", "false"):
        return None
    if v:
        return Path(v).expanduser() / host_tag()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "mjx_tamp" / "jax" / host_tag()


@functools.cache
def host_tag() -> str:
    """A name for this machine's CPU: its architecture and a hash of its feature flags."""
    flags = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                flags = " ".join(sorted(line.split(":", 1)[1].split()))
                break
    flags = flags or platform.processor()
    return f"{platform.machine()}-{hashlib.sha1(flags.encode()).hexdigest()[:10]}"


def enable_compilation_cache() -> Path | None:
    """Points JAX's persistent compilation cache at :func:`cache_dir` (idempotent); returns it."""
    global _enabled
    path = cache_dir()
    if path is None or _enabled == path:
        return _enabled if path is not None else None
    import jax

    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _enabled = path
    _log.debug("JAX persistent compilation cache at %s", path)
    return path


WRITE_MJX_VAR = "MJX_TAMP_CACHE_MJX"
"""Set to 1 to let :func:`not_written` write MJX executables to the persistent cache anyway (to
test whether a jaxlib still segfaults there; ``benchmarks/rollout_throughput.py --cache-test``)."""


@contextlib.contextmanager
def not_written():
    """Compiles inside are not written to the persistent cache (their compile time is below
    the raised minimum). Serialising MJX executables can segfault inside jaxlib 0.9.2
    (``executable.serialize()`` in ``put_executable_and_time``) when the cache is cold; the
    rollout module keeps its compiled functions in memory for the process instead.
    ``$MJX_TAMP_CACHE_MJX=1`` turns this off."""
    import jax

    if os.environ.get(WRITE_MJX_VAR, "").strip() == "1":
        yield
        return
    old = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1e9)
    try:
        yield
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", old)


__all__ = ["ENV_VAR", "WRITE_MJX_VAR", "cache_dir", "enable_compilation_cache", "host_tag",
           "not_written"]
