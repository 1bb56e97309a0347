"""The project's one exception hierarchy.

Every error a user can provoke (a bad name, config value, checkpoint, MJCF or parameter batch) is
raised as a subclass of :class:`MjxTampError` with a message that says what was wrong and what is
allowed, before anything reaches JAX or MuJoCo internals.
"""

from __future__ import annotations

from collections.abc import Iterable


class MjxTampError(Exception):
    """Root of every error raised on purpose by mjx_tamp, envs and learn."""


class ConfigError(MjxTampError, ValueError):
    """A configuration value or argument is out of its allowed range or of the wrong kind."""


class UnknownNameError(MjxTampError, KeyError):
    """A name (environment, object, body, mechanism, backend, ...) that is not defined."""

    def __init__(self, kind: str, name: object, allowed: Iterable[str]):
        self.kind, self.name, self.allowed = kind, name, tuple(sorted(allowed))
        super().__init__(f"unknown {kind} {name!r}; allowed: {', '.join(self.allowed)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return str(self.args[0])


class ModelError(MjxTampError):
    """A scene or MJCF that MuJoCo or MJX cannot compile or does not support."""


class ParameterError(MjxTampError, ValueError):
    """A batch of continuous parameters with a wrong shape or values outside their limits."""


class CheckpointError(MjxTampError):
    """A checkpoint that is missing, corrupted, or made for another mechanism or feature spec."""


class ObjectError(MjxTampError, ValueError):
    """An object that cannot be built: a file that is not a mesh, a degenerate or open mesh, a
    description with unknown keys, or a size, mass or friction outside what the robot handles."""


class SweepError(MjxTampError):
    """A sweep of independent solves that cannot run: a bad worker count or cluster address, or
    a result file written by another sweep."""


class PlanningError(MjxTampError):
    """The planner was asked something it cannot answer (as opposed to a plan that failed)."""


def check_choice(kind: str, value: str, allowed: Iterable[str]) -> str:
    """Returns ``value`` if it is one of ``allowed``; raises :class:`UnknownNameError` otherwise."""
    allowed = tuple(allowed)
    if value not in allowed:
        raise UnknownNameError(kind, value, allowed)
    return value
