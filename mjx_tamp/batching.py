"""Fixed batch sizes for jitted work whose batch varies from call to call.

XLA compiles a jitted function once per input shape. Host-side batches in the planner (IK
targets, candidates that passed the sampler's checks, end states to check for grasps) change
size every call, so each is padded to a *bucket*: the next power of two, at least
:data:`MIN_BUCKET`. A function then compiles for a handful of sizes per process, and the
persistent compilation cache keeps them across processes.
"""

from __future__ import annotations

import numpy as np

MIN_BUCKET = 8


def bucket_size(n: int, cap: int | None = None) -> int:
    """The bucket for ``n`` rows: the next power of two (>= :data:`MIN_BUCKET`), at most
    ``cap`` (then the caller processes its rows in chunks of ``cap``)."""
    size = max(MIN_BUCKET, 1 << int(np.ceil(np.log2(max(n, 1)))))
    return size if cap is None else min(cap, size)


def pad_rows(x: np.ndarray, size: int) -> np.ndarray:
    """``x`` (n, ...) padded to ``size`` rows by repeating its first row (real values, so a
    padded row cannot produce NaN or a failure that a real one would not)."""
    x = np.asarray(x)
    n = x.shape[0]
    if n == size:
        return x
    return np.concatenate([x, np.repeat(x[:1], size - n, 0)])
