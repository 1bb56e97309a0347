"""Versioned checkpoint directories of learned samplers.

A checkpoint is a directory holding ``weights.msgpack`` (the Flax parameters and data
standardisers of every slot's model, serialised with ``flax.serialization``) and ``meta.json``
(format version, mechanism, feature specification, model configs, library versions, training
metrics, and the weights file's SHA-256). :func:`load` refuses, with a :class:`CheckpointError`
that says why, a missing or corrupted file, another format version, another mechanism, or
another feature specification than the caller expects.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np
from flax import serialization

from learn import mdn
from learn.scorer import FittedScorer, ScorerConfig
from learn.training import Fitted, Standardizer
from mjx_tamp.errors import CheckpointError, ConfigError

FORMAT_VERSION = 1
WEIGHTS, META = "weights.msgpack", "meta.json"


def library_versions() -> dict[str, str]:
    import flax
    import jax
    import mujoco
    import optax

    import mjx_tamp

    return {"mjx_tamp": mjx_tamp.__version__, "jax": jax.__version__, "flax": flax.__version__,
            "optax": optax.__version__, "mujoco": mujoco.__version__}


def _norm_state(n: Standardizer) -> dict:
    return {"mean": np.asarray(n.mean), "std": np.asarray(n.std)}


def _norm(d: dict) -> Standardizer:
    return Standardizer(np.asarray(d["mean"]), np.asarray(d["std"]))


def _state(f: Fitted) -> dict:
    return {"params": f.params, "context_norm": _norm_state(f.context_norm),
            "param_norm": _norm_state(f.param_norm)}


def _scorer_state(f: FittedScorer) -> dict:
    return {"params": f.params, "norm": _norm_state(f.norm)}


def save(directory: str | Path, models: dict[str, Fitted], mechanism: str,
         feature_spec: dict, extra: dict[str, Any] | None = None,
         scorers: dict[str, FittedScorer] | None = None) -> Path:
    """Writes one checkpoint directory; ``models`` maps a slot name to its fitted model,
    ``scorers`` a slot name to its success classifier (for the slots that have one)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    scorers = scorers or {}
    unknown = sorted(set(scorers) - set(models))
    if unknown:
        raise CheckpointError(f"scorers for slots without a model: {unknown}")
    state = {k: _state(f) for k, f in models.items()}
    for k, f in scorers.items():
        state[k]["scorer"] = _scorer_state(f)
    blob = serialization.to_bytes(state)
    (directory / WEIGHTS).write_bytes(blob)
    meta = {
        "format_version": FORMAT_VERSION,
        "mechanism": mechanism,
        "feature_spec": feature_spec,
        "models": {k: {"context_dim": f.config.context_dim, "param_dim": f.config.param_dim,
                       "components": f.config.components, "hidden": list(f.config.hidden),
                       "metrics": f.metrics} for k, f in models.items()},
        "scorers": {k: {"context_dim": f.config.context_dim, "param_dim": f.config.param_dim,
                        "hidden": list(f.config.hidden), "metrics": f.metrics}
                    for k, f in scorers.items()},
        "versions": library_versions(),
        "weights_sha256": hashlib.sha256(blob).hexdigest(),
        **(extra or {}),
    }
    (directory / META).write_text(json.dumps(meta, indent=2, default=_json_default))
    return directory


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")


def read_meta(directory: str | Path) -> dict:
    path = Path(directory) / META
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {directory}: {META} is missing")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path} is corrupted: {exc}") from exc
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: format version {meta.get('format_version')!r}, this "
                              f"mjx_tamp reads version {FORMAT_VERSION}")
    return meta


def _weights_of(directory: Path, meta: dict, mismatch: str) -> bytes:
    """The weights file's bytes, refused (``mismatch`` says why) unless their SHA-256 is the
    one ``meta`` records."""
    wpath = directory / WEIGHTS
    if not wpath.is_file():
        raise CheckpointError(f"{directory}: {WEIGHTS} is missing")
    blob = wpath.read_bytes()
    if hashlib.sha256(blob).hexdigest() != meta.get("weights_sha256"):
        raise CheckpointError(f"{directory}: {mismatch}")
    return blob


def write_meta(directory: str | Path, meta: dict) -> Path:
    """Rewrites a checkpoint's meta.json (a new macro or evaluation report beside the same
    weights); refuses a meta whose weights hash is not that of the weights file there."""
    directory = Path(directory)
    _weights_of(directory, meta, "this meta.json belongs to other weights")
    (directory / META).write_text(json.dumps(meta, indent=2, default=_json_default))
    return directory


def load(directory: str | Path, mechanism: str | None = None,
         feature_spec: dict | None = None) -> tuple[dict[str, Fitted], dict]:
    """Reads a checkpoint; returns (slot -> Fitted, meta). Checks mechanism and feature spec
    against the caller's expectation when given."""
    models, _, meta = load_with_scorers(directory, mechanism, feature_spec)
    return models, meta


def load_with_scorers(directory: str | Path, mechanism: str | None = None,
                      feature_spec: dict | None = None
                      ) -> tuple[dict[str, Fitted], dict[str, FittedScorer], dict]:
    """:func:`load`, and the slots' success classifiers (slot -> FittedScorer; empty for a
    checkpoint without)."""
    directory = Path(directory)
    meta = read_meta(directory)
    if mechanism is not None and meta.get("mechanism") != mechanism:
        raise CheckpointError(f"{directory} is a checkpoint of mechanism "
                              f"{meta.get('mechanism')!r}, not {mechanism!r}")
    if feature_spec is not None and meta.get("feature_spec") != feature_spec:
        raise CheckpointError(f"{directory} was trained with feature spec "
                              f"{meta.get('feature_spec')!r}; expected {feature_spec!r}")
    blob = _weights_of(directory, meta,
                       f"{WEIGHTS} is corrupted: its SHA-256 does not match meta.json")
    models = {}
    try:
        raw = serialization.msgpack_restore(blob)
        for slot, m in meta["models"].items():
            cfg = mdn.MDNConfig(m["context_dim"], m["param_dim"], m["components"],
                                tuple(m["hidden"]))
            s = raw[slot]
            models[slot] = Fitted(cfg, s["params"], _norm(s["context_norm"]),
                                  _norm(s["param_norm"]), m.get("metrics", {}))
        scorers = {}
        for slot, m in meta.get("scorers", {}).items():
            s = raw[slot]["scorer"]
            scorers[slot] = FittedScorer(
                ScorerConfig(m["context_dim"], m["param_dim"], tuple(m["hidden"])),
                s["params"], _norm(s["norm"]), m.get("metrics", {}))
    except (KeyError, TypeError, ValueError, ConfigError) as exc:
        raise CheckpointError(f"{directory}: weights do not match meta.json ({exc})") from exc
    return models, scorers, meta
