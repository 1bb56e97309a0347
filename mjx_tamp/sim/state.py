"""The dynamic state of a scene, as a pytree."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    """Joint positions ``qpos`` (..., nq) and velocities ``qvel`` (..., nv); leading axes batch."""

    qpos: jax.Array | np.ndarray
    qvel: jax.Array | np.ndarray

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return tuple(np.shape(self.qpos)[:-1])

    def __getitem__(self, idx) -> State:
        return State(self.qpos[idx], self.qvel[idx])

    def numpy(self) -> State:
        return State(np.asarray(self.qpos), np.asarray(self.qvel))
