"""How much of a run JAX spends tracing, lowering and compiling, from its monitoring events.

JAX reports the duration of every trace, lowering to StableHLO and XLA compile (cache hits
included) through ``jax.monitoring``; :class:`CompileStats` adds them up while it is active::

    with CompileStats() as stats:
        solve(problem, ...)
    stats.fresh_compiles, stats.seconds

One listener serves every recorder (JAX offers no public way to remove a listener).
"""

from __future__ import annotations

import dataclasses
import threading

_EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "compile",
    "/jax/compilation_cache/cache_retrieval_time_sec": "cache_hit",
}
_active: list[CompileStats] = []
_lock = threading.Lock()
_installed = False


def _listener(event: str, seconds: float, **_kw) -> None:
    kind = _EVENTS.get(event)
    if kind is None:
        return
    with _lock:
        for rec in _active:
            rec.counts[kind] = rec.counts.get(kind, 0) + 1
            rec.durations[kind] = rec.durations.get(kind, 0.0) + seconds


def _install() -> None:
    global _installed
    if not _installed:
        import jax

        jax.monitoring.register_event_duration_secs_listener(_listener)
        _installed = True


@dataclasses.dataclass
class CompileStats:
    """Counts and seconds of JAX's traces, lowerings, XLA compiles and persistent-cache hits
    while active (a context manager; :meth:`start` and :meth:`stop` also work)."""

    counts: dict[str, int] = dataclasses.field(default_factory=dict)
    durations: dict[str, float] = dataclasses.field(default_factory=dict)

    def start(self) -> CompileStats:
        _install()
        with _lock:
            _active.append(self)
        return self

    def stop(self) -> None:
        with _lock:
            if self in _active:
                _active.remove(self)

    def __enter__(self) -> CompileStats:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def executables(self) -> int:
        """Executables JAX asked XLA for: each was lowered, then compiled or loaded."""
        return self.counts.get("compile", 0)

    @property
    def fresh_compiles(self) -> int:
        """XLA compiles not served by the persistent compilation cache."""
        return self.counts.get("compile", 0) - self.counts.get("cache_hit", 0)

    @property
    def seconds(self) -> float:
        """Seconds of tracing, lowering and compiling (or loading) added up: an upper bound on
        their wall time, since a trace nested in another (a jitted function called while
        tracing one) is inside its parent's time too."""
        return sum(self.durations.get(k, 0.0) for k in ("trace", "lower", "compile"))

    def to_json(self) -> dict:
        return {"executables": self.executables, "fresh_compiles": self.fresh_compiles,
                "traces": self.counts.get("trace", 0), "seconds": round(self.seconds, 3),
                **{f"{k}_s": round(v, 3) for k, v in sorted(self.durations.items())}}


__all__ = ["CompileStats"]
