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

from mjx_tamp.errors import ConfigError

ENV_VAR = "MJX_TAMP_JAX_CACHE"
_log = logging.getLogger(__name__)
_enabled: Path | None = None
_part = ""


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


def enable_compilation_cache(part: str | None = None) -> Path | None:
    """Points JAX's persistent compilation cache at :func:`cache_dir` (idempotent); returns the
    directory. ``part`` (kept for later calls): a subdirectory of it, for a process that must
    not share executables with others writing at the same time (a pytest-xdist worker: JAX
    writes its entries in place, and another process could read one half written)."""
    global _enabled, _part
    if part is not None:
        _part = part
    path = cache_dir()
    if path is not None and _part:
        path = path / _part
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
"""``1`` writes MJX executables to the persistent cache, ``0`` keeps them out; unset, they are
written on an accelerator and kept out on the CPU (:func:`writes_mjx`)."""


def writes_mjx() -> bool:
    """Whether MJX rollout executables go to the persistent cache. On the CPU they are kept
    out unless ``$MJX_TAMP_CACHE_MJX=1``: serialising one segfaulted inside jaxlib's
    ``put_executable_and_time`` in long cold-cache processes with jaxlib 0.9.2 and again with
    0.10.2 (a test process that had compiled many programs before), while MJX on a CPU is the
    slower backend that ``auto`` does not pick. ``benchmarks/rollout_throughput.py
    --cache-test`` writes and reloads them with the switch on."""
    v = os.environ.get(WRITE_MJX_VAR, "").strip()
    if v not in ("", "0", "1"):
        raise ConfigError(f"${WRITE_MJX_VAR} must be 0 or 1 (or unset), got {v!r}")
    if v:
        return v == "1"
    import jax

    return jax.default_backend() != "cpu"


@contextlib.contextmanager
def not_written():
    """Compiles inside are not written to the persistent cache (their compile time is below a
    raised minimum) unless :func:`writes_mjx`; otherwise nothing changes."""
    import jax

    if writes_mjx():
        yield
        return
    old = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1e9)
    try:
        yield
    finally:
        jax.config.update("jax_persistent_cache_min_compile_time_secs", old)


__all__ = ["ENV_VAR", "WRITE_MJX_VAR", "cache_dir", "enable_compilation_cache", "host_tag",
           "not_written", "writes_mjx"]
