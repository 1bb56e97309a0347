"""A conditional mixture density network: p(params | context) as K diagonal Gaussians.

Chosen over a conditional normalising flow because the successful parameters of a mechanism
slot are multi-modal (a hook can be grasped at either end of its handle, a board pushed from
either side) but low-dimensional (3-9 numbers): a mixture captures separate modes directly, trains
in seconds on a CPU and samples in one step. The model is a pair of pure functions (``init``,
``apply``) from Flax linen; inputs and outputs are standardised with statistics kept beside the
weights, so one network serves contexts and parameters of any scale.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp

from mjx_tamp.errors import ConfigError

LOG_STD_MIN, LOG_STD_MAX = -7.0, 2.0


@dataclasses.dataclass(frozen=True)
class MDNConfig:
    context_dim: int
    param_dim: int
    components: int = 8
    hidden: tuple[int, ...] = (128, 128)

    def __post_init__(self):
        if self.context_dim < 0 or self.param_dim < 1:
            raise ConfigError(f"context_dim must be >= 0 and param_dim >= 1, got "
                              f"{self.context_dim}, {self.param_dim}")
        if not 1 <= self.components <= 64:
            raise ConfigError(f"components must be in [1, 64], got {self.components}")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ConfigError(f"hidden must be a non-empty tuple of positive ints, "
                              f"got {self.hidden}")


class MDN(nn.Module):
    """context (B, C) -> (logits (B, K), means (B, K, P), log_stds (B, K, P)), standardised."""

    config: MDNConfig

    @nn.compact
    def __call__(self, context: jax.Array):
        c = self.config
        h = context
        for width in c.hidden:
            h = nn.gelu(nn.Dense(width)(h))
        k, p = c.components, c.param_dim
        logits = nn.Dense(k)(h)
        means = nn.Dense(k * p)(h).reshape(h.shape[:-1] + (k, p))
        log_stds = nn.Dense(k * p)(h).reshape(h.shape[:-1] + (k, p))
        log_stds = jnp.clip(log_stds, LOG_STD_MIN, LOG_STD_MAX)
        return logits, means, log_stds


def log_prob(outputs, params: jax.Array) -> jax.Array:
    """Log density (B,) of standardised ``params`` (B, P) under the mixture ``outputs``."""
    logits, means, log_stds = outputs
    z = (params[..., None, :] - means) * jnp.exp(-log_stds)
    comp = -0.5 * jnp.sum(z * z + 2 * log_stds + jnp.log(2 * jnp.pi), axis=-1)
    return jax.nn.logsumexp(jax.nn.log_softmax(logits, -1) + comp, axis=-1)


def sample(key: jax.Array, outputs, temperature: float = 1.0) -> jax.Array:
    """One draw (B, P) per row of the mixture ``outputs``; ``temperature`` scales the spread."""
    logits, means, log_stds = outputs
    k1, k2 = jax.random.split(key)
    comp = jax.random.categorical(k1, logits, axis=-1)
    mu = jnp.take_along_axis(means, comp[..., None, None], axis=-2)[..., 0, :]
    sd = jnp.exp(jnp.take_along_axis(log_stds, comp[..., None, None], axis=-2)[..., 0, :])
    return mu + temperature * sd * jax.random.normal(k2, mu.shape)
