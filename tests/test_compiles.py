"""Compile once, persist, stay deterministic: a learned solve in fresh processes.

Two processes solve the same instance twice each, the first with an empty persistent
compilation cache, the second with the cache the first left. Every executable the second
process needs must come from the cache, its programs from the store of traced programs (few
traces), the second solve of a process must compile nothing,
and all four solves must find the same plan, sample for sample."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HELPER = Path(__file__).parent / "helpers" / "solve_twice.py"
TASK, SEED = "center_of_mass", 7

MAX_FRESH = 2
"""XLA compiles a process with a warm cache may still make: every jitted function is padded
to a few batch buckets and persisted, so none should be needed; two leave room for an
executable that JAX declines to cache (its compile under the cache's minimum time)."""
MAX_EXECUTABLES = 64
"""Executables (lowered, then compiled or loaded from the cache) of a first solve: one per
jitted function and batch bucket, 48 for this instance; an eager jnp op in host-side pose
math, which compiles for every new shape, would push it past this."""
MAX_TRACES = 250
"""Functions a process with a warm cache traces in its first solve: the jitted functions' programs
are loaded from the store (mjx_tamp.persistent), so what is traced is one small wrapper per
loaded program and the eager ops left in host code (random keys, a few casts). Without the store
a warm-cache process traced every function again: 1,673 traces in a learned hook solve."""


def _run(cache: Path) -> list[dict]:
    env = {**os.environ, "MJX_TAMP_JAX_CACHE": str(cache), "TF_CPP_MIN_LOG_LEVEL": "3"}
    out = subprocess.run([sys.executable, str(HELPER), TASK, str(SEED)], env=env,
                         capture_output=True, text=True, timeout=900, check=True)
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


@pytest.mark.slow
def test_a_warm_cache_compiles_nothing_and_plans_do_not_change(tmp_path):
    _, cold1, cold2 = _run(tmp_path)
    _, warm1, warm2 = _run(tmp_path)
    assert all(r["solved"] for r in (cold1, cold2, warm1, warm2))
    assert warm1["jax"]["fresh_compiles"] <= MAX_FRESH, warm1["jax"]
    assert warm1["jax"]["executables"] <= MAX_EXECUTABLES, warm1["jax"]
    assert warm1["jax"]["traces"] <= MAX_TRACES, warm1["jax"]
    assert cold2["jax"]["executables"] == 0 and warm2["jax"]["executables"] == 0
    assert cold1["plan"] == cold2["plan"] == warm1["plan"] == warm2["plan"]
