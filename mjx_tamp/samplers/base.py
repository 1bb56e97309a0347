"""The Sampler protocol every generic and learned sampler satisfies, and sample accounting.

A sampler is called as ``sampler(key, scene, roles, states)``: a PRNG key, the static
:class:`~mjx_tamp.sim.Scene`, a mapping from the sampler's role names to body names, and a batch
of states (``qpos`` (B, nq)). It returns :class:`Samples`: a parameter pytree whose leaves all
lead with (B, N) (N candidates per state) and a validity mask (B, N). Invalid candidates keep
finite values so that downstream batched code needs no special cases.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping
from typing import Any, NamedTuple, Protocol, runtime_checkable

import jax
import numpy as np

from mjx_tamp import keys
from mjx_tamp.errors import ConfigError, ParameterError, UnknownNameError
from mjx_tamp.sim.scene import Scene
from mjx_tamp.sim.state import State


class SamplerKind(enum.Enum):
    """What a sampler proposes (the continuous slot of a basis operator it fills)."""

    GRASP = "grasp"  # ?g: TCP pose in the object's frame
    PLACEMENT = "placement"  # ?p: object pose in the support's frame
    CONTACT = "contact"  # ?c: pose of the tool (or gripper) in the target's frame
    PUSH = "push"  # ?qt of move-with-contact: joint waypoints along a straight line
    MOTION = "motion"  # ?qt of move/grasp/place: a collision-free joint path


class Samples(NamedTuple):
    """``params``: a pytree of arrays, each leaf (B, N, ...); ``valid`` (B, N) bool."""

    params: Any
    valid: jax.Array


@runtime_checkable
class Sampler(Protocol):
    """Draws N candidate parameter sets per state.

    ``name`` identifies the sampler in :class:`SampleCounter`; ``kind`` is the slot it fills;
    ``roles`` lists the role names it reads from the ``roles`` mapping.
    """

    name: str
    kind: SamplerKind
    roles: tuple[str, ...]

    def __call__(self, key: jax.Array, scene: Scene, roles: Mapping[str, str],
                 states: State) -> Samples: ...


@dataclasses.dataclass
class SampleCounter:
    """Counts, per sampler name, the calls, the candidates drawn and the ones marked valid.

    The one mutable object here: the planner keeps one per solve and passes it along.
    """

    calls: dict[str, int] = dataclasses.field(default_factory=dict)
    candidates: dict[str, int] = dataclasses.field(default_factory=dict)
    valid: dict[str, int] = dataclasses.field(default_factory=dict)

    def record(self, name: str, samples: Samples) -> Samples:
        """Adds one call of ``name`` with its candidates; returns ``samples`` unchanged."""
        mask = np.asarray(samples.valid)
        self.calls[name] = self.calls.get(name, 0) + 1
        self.candidates[name] = self.candidates.get(name, 0) + int(mask.size)
        self.valid[name] = self.valid.get(name, 0) + int(mask.sum())
        return samples

    def draw(self, sampler: Sampler, key: jax.Array, scene: Scene, roles: Mapping[str, str],
             states: State) -> Samples:
        """Calls ``sampler`` and records the call."""
        return self.record(sampler.name, sampler(key, scene, roles, states))

    @property
    def total(self) -> int:
        return sum(self.candidates.values())

    def as_dict(self) -> dict[str, dict[str, int]]:
        """``{name: {"calls": c, "candidates": n, "valid": v}}`` sorted by name."""
        return {k: {"calls": self.calls[k], "candidates": self.candidates[k],
                    "valid": self.valid[k]} for k in sorted(self.calls)}


@dataclasses.dataclass(frozen=True)
class Mixture:
    """``primary``'s candidates followed by ``fallback``'s, as one sampler under ``primary``'s
    name: a learned sampler that misses the feasible region then still leaves the planner its
    generic partner's coverage of the whole space."""

    primary: Sampler
    fallback: Sampler

    def __post_init__(self):
        if self.primary.kind is not self.fallback.kind:
            raise ConfigError(f"a mixture needs two samplers of one kind, got "
                              f"{self.primary.kind.value} and {self.fallback.kind.value}")

    @property
    def name(self) -> str:
        return self.primary.name

    @property
    def kind(self) -> SamplerKind:
        return self.primary.kind

    @property
    def roles(self) -> tuple[str, ...]:
        return self.primary.roles

    @property
    def n(self) -> int:
        """Candidates per state, both parts' (8 for a part that does not say)."""
        return getattr(self.primary, "n", 8) + getattr(self.fallback, "n", 8)

    def __call__(self, key: jax.Array, scene: Scene, roles: Mapping[str, str],
                 states: State) -> Samples:
        k1, k2 = keys.split(key)
        a = self.primary(k1, scene, roles, states)
        b = self.fallback(k2, scene, roles, states)
        # joined in NumPy: no device program per shape pair
        cat = lambda x, y: jax.device_put(np.concatenate(  # noqa: E731
            [np.asarray(x), np.asarray(y)], axis=1))
        return Samples(jax.tree.map(cat, a.params, b.params), cat(a.valid, b.valid))

    @property
    def scored(self) -> bool:
        return bool(getattr(self.primary, "scored", False))

    def score(self, scene: Scene, roles: Mapping[str, str], qpos: np.ndarray,
              values: np.ndarray) -> np.ndarray | None:
        """``primary``'s scores of candidates from either part (None if it has none)."""
        fn = getattr(self.primary, "score", None)
        return None if fn is None else fn(scene, roles, qpos, values)


def check_count(n: int, what: str = "candidates per state") -> int:
    """``n`` if it is a positive int; :class:`ConfigError` otherwise."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ConfigError(f"{what} must be a positive integer, got {n!r}")
    return int(n)


def check_states(scene: Scene, states: State) -> np.ndarray:
    """The batch's ``qpos`` as (B, nq) float32; raises :class:`ParameterError` unless it is a
    non-empty batch of this scene's states."""
    qpos = np.asarray(states.qpos, dtype=np.float32)
    if qpos.ndim != 2 or qpos.shape[1] != scene.nq:
        raise ParameterError(f"states must have qpos of shape (B, {scene.nq}) for this scene, "
                             f"got {qpos.shape}")
    if qpos.shape[0] == 0:
        raise ParameterError("the batch of states is empty; at least one state is needed")
    if not np.all(np.isfinite(qpos)):
        raise ParameterError("states contain non-finite qpos")
    return qpos


def role_body(scene: Scene, roles: Mapping[str, str], role: str) -> str:
    """The body name bound to ``role``; raises :class:`UnknownNameError` for a missing role or a
    name that is not a body of ``scene``."""
    if role not in roles:
        raise UnknownNameError("role", role, roles)
    name = roles[role]
    if name not in scene.body_names:
        raise UnknownNameError(f"body (for role {role!r})", name, scene.body_names)
    return name


def check_unit(vectors: np.ndarray | jax.Array, what: str, tol: float = 1e-3) -> np.ndarray:
    """``vectors`` (..., 3) if every one has unit length within ``tol``; ParameterError
    otherwise."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise ParameterError(f"{what} must have a last axis of 3, got shape {v.shape}")
    if v.size == 0:
        raise ParameterError(f"{what} is empty; at least one vector is needed")
    norm = np.linalg.norm(v, axis=-1)
    if not np.all(np.abs(norm - 1.0) < tol):
        raise ParameterError(f"{what} must be unit vectors (|n| = 1 within {tol}); got norms "
                             f"from {norm.min():.4g} to {norm.max():.4g}")
    return v
