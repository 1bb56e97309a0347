"""How far an object lies from the objects a learned sampler's training saw, by its geometry.

A sampler maps an object's :func:`~learn.features.shape_features` (its extents, bounding-box
centre, surface-cloud moments and mass, in its own frame) to candidates. Where the features of
a new object lie inside the range the training objects spanned (widened by a tolerance), the
sampler has seen objects like it; far outside, its candidates are extrapolations. The planner
ranks skeletons by how many learned steps act on objects far outside (see
:func:`mjx_tamp.planner.untrained_steps`), so a new object whose geometry training covered is
treated like a named one, whatever its name.
"""

from __future__ import annotations

import numpy as np

from learn.features import SHAPE_DIM

FAMILIAR = 1.0
"""Novelty at or below which an object counts as one the sampler knows."""

# Tolerances per feature of shape_features: extents (3), bounding-box centre (3), cloud mean (3),
# cloud spread (3), skew (3), mass (1). An absolute part (m, kg; skew unitless) and a part
# relative to the training range's magnitude: a tool 25% longer than any seen is at the edge.
_ABS = np.array([0.01] * 3 + [0.01] * 3 + [0.01] * 3 + [0.005] * 3 + [0.75] * 3 + [0.03])
_REL = np.array([0.25] * 3 + [0.0] * 3 + [0.0] * 3 + [0.25] * 3 + [0.0] * 3 + [0.5])


def novelty(features: np.ndarray, seen: np.ndarray) -> float:
    """How far ``features`` (SHAPE_DIM,) lies outside the range of ``seen`` (k, SHAPE_DIM), in
    tolerances: 0 inside the range, 1 one tolerance beyond it in the worst feature."""
    f = np.asarray(features, np.float64)
    s = np.asarray(seen, np.float64).reshape(-1, SHAPE_DIM)
    lo, hi = s.min(0), s.max(0)
    tol = _ABS + _REL * np.maximum(np.abs(lo), np.abs(hi))
    return float(np.max(np.maximum(0.0, np.maximum(lo - f, f - hi)) / tol))
