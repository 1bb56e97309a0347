"""Trivial sweep task functions for tests/test_sweep.py: importable by name on Ray workers
(the runner puts this folder on their path), each as cheap as a task can be."""

import os
from pathlib import Path

from mjx_tamp.errors import ConfigError


def square(settings: dict) -> dict:
    """The square of ``x``, and the process that computed it."""
    return {"y": settings["x"] ** 2, "pid": os.getpid()}


def flaky(settings: dict) -> dict:
    """Notes each try in the file ``log``; raises (``how``: "raise"), kills its own process
    ("exit") or refuses its input ("config") on the first ``fail`` tries, then succeeds."""
    log = Path(settings["log"])
    with open(log, "a") as f:
        f.write(f"{os.getpid()}\n")
    tries = len(log.read_text().split())
    if tries <= settings["fail"]:
        if settings["how"] == "exit":
            os._exit(1)
        if settings["how"] == "config":
            raise ConfigError(f"bad input {settings['x']}")
        raise RuntimeError(f"try {tries} failed")
    return {"y": settings["x"], "tries": tries}


def threads(settings: dict) -> dict:
    """The thread settings the task ran under."""
    from mjx_tamp.sim.rollout import native_threads

    return {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MJX_TAMP_THREADS")} | {
        "native_threads": native_threads(), "pid": os.getpid(),
        "cpus": sorted(os.sched_getaffinity(0))}
