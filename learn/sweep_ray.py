"""The Ray side of :mod:`learn.sweep`: a pool of long-lived worker actors.

Imported only when a sweep runs on workers, so that an embedded sweep never imports Ray. Each
worker is an actor holding one CPU; it solves one task at a time (a dead worker loses one task,
no more), and keeps its imports, JAX compilations and the task modules' caches (loaded
checkpoints) for every task after the first. A task that raises or whose worker dies is tried
again on a fresh worker; the one that failed is killed, since its state is suspect.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections import deque
from collections.abc import Iterator

from learn.sweep import THREAD_ENV, Task, call, describe, failed, import_root, resolve, retriable
from mjx_tamp.errors import SweepError

START_TIMEOUT_S = 300.0
"""How long the first workers may take to start (imports, JAX) before the sweep gives up."""


def one_xla_thread() -> None:
    """Creates JAX's CPU client with a thread pool of one thread. XLA sizes the pool by the
    CPUs the creating thread may run on, so the client is created while this thread may run on
    one CPU; then every thread of the process may run on all of them again (the pool's thread
    too, so that workers are not all stacked on one core). Single-threaded or not, XLA's
    multi-threaded kernels give the same numbers, unlike its single-threaded ones."""
    if not hasattr(os, "sched_setaffinity"):  # not Linux: XLA keeps a thread per core
        return
    allowed = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(allowed)})
    try:
        import jax

        jax.devices("cpu")
    finally:
        for tid in os.listdir("/proc/self/task"):
            try:
                os.sched_setaffinity(int(tid), allowed)
            except OSError:  # a thread that has ended
                pass


class Worker:
    """A Ray actor that runs sweep tasks by function name. Its process starts with
    :data:`~learn.sweep.THREAD_ENV` (one thread per library), one XLA thread
    (:func:`one_xla_thread`) and JAX's persistent compilation cache on, so that what one
    worker compiled another loads."""

    def __init__(self):
        from mjx_tamp.sim.cache import enable_compilation_cache

        one_xla_thread()
        enable_compilation_cache()
        self._fns: dict = {}

    def ready(self) -> int:
        return os.getpid()

    def run(self, name: str, root: str, task: Task) -> dict:
        if root not in sys.path:  # a script's package (benchmarks/) is not installed
            sys.path.insert(0, root)
        if name not in self._fns:
            self._fns[name] = resolve(name)
        return call(self._fns[name], task)


class Pool:
    """``workers`` actors on a local Ray started here, or on the cluster at ``address``
    (default one per CPU there); reuses a Ray this process already joined."""

    def __init__(self, workers: int | None, address: str | None):
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        import ray

        self._ray = ray
        self.actors: list = []
        self.running = 0
        self.replaced = 0  # workers replaced after a failure
        t0 = time.perf_counter()
        self._owns = not ray.is_initialized()
        if self._owns:
            try:
                if address is not None:
                    ray.init(address=address, logging_level=logging.WARNING)
                else:
                    ray.init(address="local", num_cpus=workers, include_dashboard=False,
                             logging_level=logging.WARNING)
            except (ConnectionError, RuntimeError, ValueError, ray.exceptions.RayError) as exc:
                # a token that does not match the cluster's, a port in use, ...
                raise SweepError(f"cannot start Ray ({describe(exc)[:300]})") from None
        cpus = int(ray.cluster_resources().get("CPU", 0))
        self.size = workers or cpus
        if self.size > cpus:
            self.close()
            raise SweepError(f"the Ray cluster has {cpus} CPUs, fewer than the {self.size} "
                             f"workers asked for")
        self._cls = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(Worker)
        self._top_up()
        try:
            self.pids = ray.get([a.ready.remote() for a in self.actors], timeout=START_TIMEOUT_S)
            """The process ids of the first workers (a test kills one)."""
        except ray.exceptions.RayError as exc:
            self.close()
            raise SweepError(f"the sweep's workers did not start ({describe(exc)[:300]})") \
                from None
        self.startup_s = time.perf_counter() - t0
        """Seconds from here to every worker answering (Ray's start, the workers' imports)."""

    def _fresh(self):
        actor = self._cls.options(runtime_env={"env_vars": dict(THREAD_ENV)},
                                  scheduling_strategy="SPREAD").remote()
        self.actors.append(actor)
        return actor

    def _top_up(self) -> None:
        while len(self.actors) < self.size:
            self._fresh()

    def _drop(self, actor) -> None:
        if actor in self.actors:
            self.actors.remove(actor)
        try:
            self._ray.kill(actor)
        except Exception:  # already dead
            pass

    def run(self, name: str, tasks: list[Task], retries: int) -> Iterator[dict]:
        """Yields each task's row as it finishes; a failed task is tried again on a fresh
        worker up to ``retries`` times, then yielded as a failed row."""
        ray = self._ray
        root = import_root(name)
        self._top_up()
        queue, free = deque(tasks), list(self.actors)
        pending: dict = {}  # result ref -> (actor, task, attempt)

        def submit(actor, task: Task, attempt: int) -> None:
            pending[actor.run.remote(name, root, task)] = (actor, task, attempt)

        try:
            while queue or pending:
                while free and queue:
                    submit(free.pop(0), queue.popleft(), 1)
                self.running = len(pending)
                [ref], _ = ray.wait(list(pending), num_returns=1)
                actor, task, attempt = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    cause = exc.cause if isinstance(exc.cause, BaseException) else exc
                    error, again = describe(cause), retriable(cause)
                except ray.exceptions.RayError as exc:  # the worker or its node died
                    error, again = f"worker died ({describe(exc)[:300]})", True
                else:
                    free.append(actor)
                    self.running = len(pending)
                    yield row
                    continue
                if not again:  # the input is wrong: the worker is fine
                    free.append(actor)
                    yield failed(task, error, attempt)
                    continue
                self._drop(actor)
                fresh = self._fresh()
                self.replaced += 1
                if attempt <= retries:
                    submit(fresh, task, attempt + 1)
                else:
                    free.append(fresh)
                    yield failed(task, error, attempt)
        finally:  # given up early (an error, an interrupt): no worker keeps a stale task
            for actor, _, _ in pending.values():
                self._drop(actor)
            self.running = 0

    def close(self) -> None:
        for actor in list(self.actors):
            self._drop(actor)
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()
