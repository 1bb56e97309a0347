"""A learned success classifier p(success | context, params) that ranks a step's candidates.

The mixture density network of a slot is fit on successes alone; self-play also records every
failure, and for the hard steps nearly all rows are failures. A small classifier fit on both
(class-balanced logistic loss, Adam, early stopping on a validation split) tells a good
candidate from a bad one within an instance, so the planner rolls out the candidates it scores
highest first (:meth:`mjx_tamp.actions.Proposer.propose`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from learn.training import Standardizer, TrainConfig, early_stopping, reach
from mjx_tamp.batching import bucket_size, pad_rows
from mjx_tamp.errors import ConfigError
from mjx_tamp.persistent import persistent_jit

MIN_EACH = 10
"""A scorer needs at least this many successes and as many failures."""
MIN_AUC = 0.75
"""A scorer is kept only if it ranks its validation rows at least this well (a step with few
failures can give a scorer worse than chance), and the candidates of held-out instances too
(:func:`instance_auc`)."""
FOLDS = 3
"""Instance folds of :func:`instance_auc`."""


@dataclasses.dataclass(frozen=True)
class ScorerConfig:
    context_dim: int
    param_dim: int
    hidden: tuple[int, ...] = (64, 64)

    def __post_init__(self):
        if self.context_dim < 0 or self.param_dim < 1:
            raise ConfigError(f"context_dim must be >= 0 and param_dim >= 1, got "
                              f"{self.context_dim}, {self.param_dim}")
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ConfigError(f"hidden must be a non-empty tuple of positive ints, "
                              f"got {self.hidden}")


class Classifier(nn.Module):
    """(context, params) standardised, concatenated (B, C + P) -> success logit (B,)."""

    config: ScorerConfig

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.config.hidden:
            x = nn.gelu(nn.Dense(width)(x))
        return nn.Dense(1)(x)[..., 0]


class FittedScorer(NamedTuple):
    config: ScorerConfig
    params: Any
    norm: Standardizer  # over [context, params]
    metrics: dict


def _split(ok: np.ndarray, fraction: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """Validation and training indices, stratified: both classes in both."""
    val, tr = [], []
    for cls in (True, False):
        idx = rng.permutation(np.flatnonzero(ok == cls))
        k = max(1, int(round(fraction * len(idx))))
        val.append(idx[:k])
        tr.append(idx[k:])
    return np.concatenate(val), np.concatenate(tr)


def fit_scorer(context: np.ndarray, params: np.ndarray, ok: np.ndarray, config: ScorerConfig,
               train: TrainConfig = TrainConfig()) -> FittedScorer:
    """Fits the classifier on every recorded row of a step: ``ok`` (N,) its label."""
    x = np.concatenate([np.asarray(context, np.float32).reshape(len(params), -1),
                        np.asarray(params, np.float32)], -1)
    ok = np.asarray(ok, bool)
    if x.shape[1] != config.context_dim + config.param_dim:
        raise ConfigError(f"data has {x.shape[1]} features, the scorer expects "
                          f"{config.context_dim} + {config.param_dim}")
    n_ok = int(ok.sum())
    if min(n_ok, len(ok) - n_ok) < MIN_EACH:
        raise ConfigError(f"a scorer needs at least {MIN_EACH} successes and {MIN_EACH} "
                          f"failures, got {n_ok} and {len(ok) - n_ok}")
    rng = np.random.default_rng(train.seed)
    val, tr = _split(ok, train.val_fraction, rng)
    norm = Standardizer.fit(x[tr])
    z, y = norm.forward(x), ok.astype(np.float32)
    # each class weighs half: a scorer that calls everything a failure learns nothing
    w_pos = 0.5 * len(tr) / max(1, int(ok[tr].sum()))
    w_neg = 0.5 * len(tr) / max(1, int((~ok[tr]).sum()))
    weight = np.where(ok, w_pos, w_neg).astype(np.float32)
    net = Classifier(config)
    weights = net.init(jax.random.PRNGKey(train.seed), jnp.zeros((1, x.shape[1])))
    opt = optax.adamw(train.learning_rate, weight_decay=train.weight_decay)
    state = opt.init(weights)

    def loss(w, xb, yb, wb):
        return jnp.mean(wb * optax.sigmoid_binary_cross_entropy(net.apply(w, xb), yb))

    @jax.jit
    def step(w, s, xb, yb, wb):
        value, grads = jax.value_and_grad(loss)(w, xb, yb, wb)
        updates, s = opt.update(grads, s, w)
        return optax.apply_updates(w, updates), s, value

    val_loss = jax.jit(loss)
    best_w, best, history = early_stopping(
        lambda w, s, idx: step(w, s, z[idx], y[idx], weight[idx]),
        lambda w: float(val_loss(w, z[val], y[val], weight[val])), weights, state, tr, rng,
        train)
    logits = np.asarray(net.apply(best_w, z[val]))
    metrics = {"epochs": len(history), "best_val_loss": round(best, 4), "n_train": int(len(tr)),
               "n_val": int(len(val)), "n_success": n_ok, "val_auc": round(auc(logits,
                                                                                  ok[val]), 4)}
    return FittedScorer(config, best_w, norm, metrics)


def instance_auc(context: np.ndarray, params: np.ndarray, ok: np.ndarray, instance: np.ndarray,
                 config: ScorerConfig, train: TrainConfig = TrainConfig(),
                 folds: int = FOLDS) -> float:
    """How well a scorer ranks the candidates of instances it never saw: the instances are dealt
    into ``folds`` folds, a scorer fit on the others scores each fold, and the result is the
    median over held-out instances (with a success and a failure each) of their own AUC. The
    planner ranks one instance's candidates against each other, so rows of the same instance
    in both the training and the validation split (as in :func:`fit_scorer`) flatter it: a
    scorer can rank its validation split well and still not help the planner.

    Args:
        context: (N, C) context rows of one step (or (N, ...), flattened per row).
        params: (N, P) parameter vectors of the same rows.
        ok: (N,) whether each row's candidate succeeded.
        instance: (N,) the self-play instance each row came from.

    Returns:
        The median held-out AUC; NaN when no fold can be held out (too few instances, or too
        few successes outside one).
    """
    ok, instance = np.asarray(ok, bool), np.asarray(instance)
    ids = np.unique(instance)
    mixed = [i for i in ids if 0 < ok[instance == i].sum() < (instance == i).sum()]
    aucs = []
    for f in range(folds):
        held = np.isin(instance, mixed[f::folds])
        rest = ~held
        if not held.any() or min(ok[rest].sum(), (~ok[rest]).sum()) < MIN_EACH:
            continue
        fs = fit_scorer(context[rest], params[rest], ok[rest], config, train)
        s = score(fs, np.asarray(context, np.float32)[held].reshape(int(held.sum()), -1),
                  params[held])
        aucs += [auc(s[instance[held] == i], ok[held][instance[held] == i])
                 for i in mixed[f::folds]]
    return round(float(np.median(aucs)), 4) if aucs else float("nan")


def auc(scores: np.ndarray, ok: np.ndarray) -> float:
    """The chance that a success scores above a failure (ties count half)."""
    pos, neg = scores[ok], scores[~ok]
    if len(pos) == 0 or len(neg) == 0:
        return float("nan")
    return float((pos[:, None] > neg[None]).mean() + 0.5 * (pos[:, None] == neg[None]).mean())


def score(fitted: FittedScorer, context: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Success logits (B,) of (context (B, C), params (B, P)); inputs beyond the training
    data's reach are held at its bound (:meth:`Standardizer.bounded`)."""
    x = np.concatenate([np.asarray(context, np.float32), np.asarray(params, np.float32)], -1)
    b = len(x)
    logits = _score(fitted.config, fitted.params, fitted.norm, reach(fitted.metrics),
                    pad_rows(x, bucket_size(b)))
    return np.asarray(logits, np.float64)[:b]


@persistent_jit(static_argnames=("config",))
def _score(config: ScorerConfig, params, norm: Standardizer, bound: float, x: jax.Array
           ) -> jax.Array:
    """Success logits of standardised-and-bounded rows ``x`` (B, C + P): one program per
    model and bucket of rows."""
    return Classifier(config).apply(params, norm.bounded(x, bound))
