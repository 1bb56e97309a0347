"""Maximum-likelihood training of a conditional density model with optax.

``fit`` standardises the data, holds out a validation split, trains with Adam in minibatches and
stops early when the validation negative log-likelihood has not improved for ``patience``
epochs, returning the best parameters. Everything is deterministic from the seed.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from learn import mdn
from mjx_tamp.batching import bucket_size, pad_rows
from mjx_tamp.errors import ConfigError
from mjx_tamp.persistent import persistent_jit


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    epochs: int = 200
    batch_size: int = 256
    learning_rate: float = 2e-3
    weight_decay: float = 1e-5
    val_fraction: float = 0.15
    patience: int = 20
    seed: int = 0

    def __post_init__(self):
        if self.epochs < 1 or self.batch_size < 1 or self.patience < 1:
            raise ConfigError("epochs, batch_size and patience must be >= 1")
        if not 0 < self.val_fraction < 0.5:
            raise ConfigError(f"val_fraction must be in (0, 0.5), got {self.val_fraction}")
        if not 0 < self.learning_rate < 1:
            raise ConfigError(f"learning_rate must be in (0, 1), got {self.learning_rate}")


STD_FLOOR = 1e-4
"""A feature that varied less than this in training is constant to the model."""


class Standardizer(NamedTuple):
    mean: np.ndarray
    std: np.ndarray

    @staticmethod
    def fit(x: np.ndarray) -> Standardizer:
        x = np.asarray(x, np.float32)
        if len(x) == 0 or x.shape[-1] == 0:
            return Standardizer(np.zeros(x.shape[-1], np.float32), np.ones(x.shape[-1],
                                                                          np.float32))
        return Standardizer(x.mean(0), np.maximum(x.std(0), STD_FLOOR).astype(np.float32))

    def forward(self, x):
        return (x - self.mean) / self.std

    def bounded(self, x, bound: float):
        """:meth:`forward`, with values beyond ``bound`` deviations held at the bound, and
        those of features constant in training at their training value: the network never
        learnt what such a feature's change means (a held-out object's asymmetry, where every
        training shape is symmetric, can lie hundreds of deviations out and send the drawn
        contacts far off the object). Within the bound it is :meth:`forward` exactly."""
        z = self.forward(x)
        constant = jnp.asarray(self.std) <= STD_FLOOR * (1 + 1e-6)
        held = jnp.where(constant, 0.0, jnp.clip(z, -bound, bound))
        return jnp.where(jnp.abs(z) > bound, held, z)

    def inverse(self, z):
        return z * self.std + self.mean


class Fitted(NamedTuple):
    """A trained model: network parameters, the data standardisers and the training metrics."""

    config: mdn.MDNConfig
    params: Any
    context_norm: Standardizer
    param_norm: Standardizer
    metrics: dict


def fit(context: np.ndarray, params: np.ndarray, model_config: mdn.MDNConfig,
        config: TrainConfig = TrainConfig(), log=None) -> Fitted:
    """Fits p(params | context) on successes: ``context`` (N, C), ``params`` (N, P)."""
    context = np.asarray(context, np.float32).reshape(len(params), -1)
    params = np.asarray(params, np.float32)
    if len(params) < 10:
        raise ConfigError(f"need at least 10 successful samples to train, got {len(params)}")
    if context.shape[1] != model_config.context_dim or params.shape[1] != model_config.param_dim:
        raise ConfigError(f"data has context {context.shape[1]} and params {params.shape[1]} "
                          f"dims, the model expects {model_config.context_dim} and "
                          f"{model_config.param_dim}")
    rng = np.random.default_rng(config.seed)
    order = rng.permutation(len(params))
    n_val = max(1, int(round(config.val_fraction * len(params))))
    val, tr = order[:n_val], order[n_val:]
    cn, pn = Standardizer.fit(context[tr]), Standardizer.fit(params[tr])
    cz, pz = cn.forward(context), pn.forward(params)
    net = mdn.MDN(model_config)
    key = jax.random.PRNGKey(config.seed)
    weights = net.init(key, jnp.zeros((1, model_config.context_dim)))
    opt = optax.adamw(config.learning_rate, weight_decay=config.weight_decay)
    opt_state = opt.init(weights)

    def nll(w, c, p):
        return -jnp.mean(mdn.log_prob(net.apply(w, c), p))

    @jax.jit
    def step(w, s, c, p):
        loss, grads = jax.value_and_grad(nll)(w, c, p)
        updates, s = opt.update(grads, s, w)
        return optax.apply_updates(w, updates), s, loss

    val_nll = jax.jit(nll)
    best_w, best, history = early_stopping(
        lambda w, s, idx: step(w, s, cz[idx], pz[idx]),
        lambda w: float(val_nll(w, cz[val], pz[val])), weights, opt_state, tr, rng, config, log)
    metrics = {"epochs": len(history), "best_val_nll": best, "train_nll": history[-1][0],
               "n_train": int(len(tr)), "n_val": int(n_val),
               "history": [[round(a, 4), round(b, 4)] for a, b in history]}
    return Fitted(model_config, best_w, cn, pn, metrics)


def early_stopping(step, validate, weights, opt_state, train_rows: np.ndarray,
                   rng: np.random.Generator, config: TrainConfig, log=None):
    """Epochs of minibatch ``step(weights, opt_state, rows) -> (weights, opt_state, loss)``
    over ``train_rows`` until ``validate(weights)`` has not improved for ``config.patience``
    epochs; returns (the best weights, their validation loss, [(train, validation)] per
    epoch)."""
    bs = min(config.batch_size, len(train_rows))
    best, best_w, since, history = np.inf, weights, 0, []
    for epoch in range(config.epochs):
        perm = rng.permutation(train_rows)
        losses = []
        for i in range(0, len(perm) - bs + 1, bs):  # fixed batch shape: one compile
            weights, opt_state, loss = step(weights, opt_state, perm[i:i + bs])
            losses.append(float(loss))
        v = validate(weights)
        history.append((float(np.mean(losses)), v))
        if log is not None:
            log(epoch, history[-1])
        if v < best - 1e-4:
            best, best_w, since = v, weights, 0
        else:
            since += 1
            if since >= config.patience:
                break
    return best_w, best, history


def context_z(fitted: Fitted, context) -> jax.Array:
    """Standardised contexts, bounded at sqrt(n_train - 1) deviations: no training row lies
    further from the mean than that (Samuelson's inequality), so every context within the
    training data's reach is the model's input unchanged, and only those beyond are held."""
    return fitted.context_norm.bounded(jnp.asarray(context, jnp.float32),
                                       reach(fitted.metrics))


def reach(metrics: dict) -> float:
    """sqrt(n_train - 1): by Samuelson's inequality no training row lies more standard
    deviations from the mean (unbounded for a model whose metrics do not say n_train)."""
    n = metrics.get("n_train")
    return float(np.sqrt(max(int(n), 2) - 1)) if n else np.inf


def sample(fitted: Fitted, key: jax.Array, context: np.ndarray, temperature: float = 1.0
           ) -> jax.Array:
    """Draws one parameter vector (B, P) per context row (B, C), in the data's units.

    One jitted program per model and bucket of rows (:func:`mjx_tamp.batching.bucket_size`):
    the rows are padded to the bucket and the draws of the padding dropped."""
    context = np.asarray(context, np.float32).reshape(len(context), -1)
    b = len(context)
    rows = pad_rows(context, bucket_size(b))
    z = _sample(fitted.config, float(temperature), fitted.params, fitted.context_norm,
                fitted.param_norm, reach(fitted.metrics), key, rows)
    return z[:b]


@persistent_jit(static_argnames=("config", "temperature"))
def _sample(config: mdn.MDNConfig, temperature: float, params, context_norm: Standardizer,
            param_norm: Standardizer, bound: float, key: jax.Array, context: jax.Array
            ) -> jax.Array:
    cz = context_norm.bounded(context, bound)
    z = mdn.sample(key, mdn.MDN(config).apply(params, cz), temperature)
    return param_norm.inverse(z)


def log_likelihood(fitted: Fitted, context: np.ndarray, params: np.ndarray) -> jax.Array:
    """log p(params | context) (B,) in standardised units (comparable across models of one
    dataset, not across datasets)."""
    net = mdn.MDN(fitted.config)
    cz = context_z(fitted, context)
    pz = fitted.param_norm.forward(jnp.asarray(params, jnp.float32))
    return mdn.log_prob(net.apply(fitted.params, cz), pz)
