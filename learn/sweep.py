"""One runner for sweeps of independent solves: self-play, evaluation, benchmark grids.

A *sweep* is one function and many tasks. A task (:class:`Task`) is a key, unique in the
sweep, and a small JSON-serialisable dict of settings; the function is top-level and
importable (given as ``"module:function"`` or as the function itself), takes a task's settings
and returns one result row (a dict). :meth:`Runner.run` yields the rows as they finish, each
with its ``key`` and where it ran (``commit``, ``machine``, :mod:`learn.provenance`).

Where the tasks run (docs/sweeps.md):

- embedded (the default: no workers, no cluster): in the calling process, one after another in
  task order, exactly as the loops this replaced; Ray is not even imported;
- ``workers=N``: a local Ray with N workers;
- ``address=HOST:PORT``: an existing Ray cluster (the command-line flags also take
  ``$RAY_ADDRESS``).

With Ray every worker is an actor that solves many tasks, so its imports, JAX compilations and
loaded checkpoints are paid once; it pins its thread counts (:data:`THREAD_ENV`, one XLA
thread), so that N workers on N cores do not each start a thread per core.

Given a result file (``out``), every row is appended to it as it arrives (one line, flushed and
synced) after a header naming the function and the sweep's settings; a sweep started again on
that file skips the keys it holds, so an interrupted sweep resumes where it stopped and never
loses or repeats a finished row. A task that raises, or whose worker dies, is tried again on a
fresh worker up to ``retries`` times (an :class:`~mjx_tamp.errors.MjxTampError` says what is
wrong and is not tried again), then recorded as ``{"key", "failed": true, "error"}``: it never
stops the sweep.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import functools
import importlib
import importlib.util
import json
import os
import socket
import sys
import types
import typing
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from mjx_tamp.errors import MjxTampError, SweepError

DEFAULT_RETRIES = 2
RUNNER_FIELDS = ("key", "failed", "error", "attempts", "commit", "machine")
"""What the runner adds to a task function's row (:func:`payload` takes them off again)."""

THREAD_ENV = {
    "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
    "MJX_TAMP_THREADS": "1",  # native MuJoCo rollouts (mjx_tamp.sim.rollout.native_threads)
}
"""A Ray worker's environment, set before its process starts: one thread each for the BLAS
libraries and native rollouts. XLA's thread pool is pinned apart (``learn.sweep_ray``):
``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false`` would pin it too, but XLA's single-threaded
Eigen kernels round differently, so a worker's features would differ from a serial run's in
their last bits (and a chaotic search could then part ways)."""


@dataclasses.dataclass(frozen=True)
class Task:
    """One solve of a sweep: its ``key`` (unique in the sweep, the row's name in the result
    file) and its ``settings`` (JSON-serialisable; what the function is called with)."""

    key: str
    settings: dict


def _script() -> tuple[str, str] | None:
    """(module name, the folder above its package) of the script run as a file, where it lies
    in a package (``python benchmarks/planning.py`` is ``benchmarks.planning``)."""
    main = getattr(sys.modules.get("__main__"), "__file__", None)
    if main is None:
        return None
    path = Path(main).resolve()
    parts = [path.stem]
    while (path.parent / "__init__.py").exists():
        path = path.parent
        parts.insert(0, path.name)
    return ".".join(parts), str(path.parent)


def function_name(fn: str | Callable) -> str:
    """``"module:function"`` of a top-level function, as a worker imports it. A function of a
    script run as a file (``__main__``) is named by the package path of that file."""
    if isinstance(fn, str):
        if fn.count(":") != 1:
            raise SweepError(f"a sweep function is named 'module:function', got {fn!r}")
        return fn
    module, qual = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if module is None or "." in qual or "<" in qual:
        raise SweepError(f"a sweep function must be a top-level function, got {fn!r}")
    if module == "__main__" and (script := _script()) is not None:
        module = script[0]
    return f"{module}:{qual}"


def resolve(name: str) -> Callable:
    """The function a ``"module:function"`` name stands for."""
    module, _, attr = function_name(name).partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise SweepError(f"cannot import the sweep function {name!r}: {exc}") from exc


def import_root(name: str) -> str:
    """The folder a worker must have on ``sys.path`` to import ``name``'s module (a script's
    package, such as ``benchmarks``, is not installed)."""
    module = name.partition(":")[0]
    script = _script()
    if script is not None and script[0] == module:
        return script[1]
    spec = importlib.util.find_spec(module.split(".")[0])
    if spec is None or spec.origin is None:
        raise SweepError(f"cannot import the sweep function's package {module!r}")
    origin = Path(spec.origin).resolve()
    return str(origin.parent.parent if origin.name == "__init__.py" else origin.parent)


def payload(row: dict) -> dict:
    """A row without what the runner added (key, failure, provenance): what the task
    function returned."""
    return {k: v for k, v in row.items() if k not in RUNNER_FIELDS}


@functools.cache
def _provenance() -> dict:
    from learn import provenance

    return {"commit": provenance.commit(), "machine": provenance.machine()}


def call(fn: Callable, task: Task) -> dict:
    """Runs one task: the function's row with the task's key and where it ran."""
    row = fn(task.settings)
    if not isinstance(row, dict):
        raise SweepError(f"task {task.key}: a sweep function returns a dict, got "
                         f"{type(row).__name__}")
    return {"key": task.key, **row, **_provenance()}


def failed(task: Task, error: str, attempts: int) -> dict:
    """The row of a task given up on."""
    return {"key": task.key, "failed": True, "error": error, "attempts": attempts}


def describe(exc: BaseException) -> str:
    """An exception in one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def retriable(exc: BaseException) -> bool:
    """Whether trying again may help: not for the project's own errors, which say what is
    wrong with the input."""
    return not isinstance(exc, MjxTampError)


# ----------------------------------------------------------------------------- result files

def _header(function: str, settings: dict) -> dict:
    return {"sweep": {"function": function, "settings": json.loads(json.dumps(settings))}}


def _lines(path: Path) -> list[dict]:
    out = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as e:  # a write cut short
                warnings.warn(f"{path}:{i}: skipped a truncated row ({e})", stacklevel=3)
    return out


def read_results(path: str | Path) -> tuple[dict, dict[str, dict]]:
    """(header, {key: its last row}) of a sweep's result file (a failed row is replaced by the
    row of a later try)."""
    path = Path(path)
    found = _lines(path) if path.exists() else []
    if not found:
        return {}, {}
    if "sweep" not in found[0]:
        raise SweepError(f"{path} is not a sweep's result file (its first line is no header)")
    return found[0], {r["key"]: r for r in found[1:] if "key" in r}


def _append(path: Path, record: dict) -> None:
    """One line, flushed and synced; a line cut short before is ended first."""
    try:
        line = json.dumps(record) + "\n"
    except TypeError as exc:
        raise SweepError(f"{path}: row {record.get('key')} is not JSON ({exc})") from exc
    append_line(path, line)


def append_line(path: Path, line: str) -> None:
    """Appends ``line`` (ending in a newline) to the file at ``path`` (created with its folder)
    in one write, flushed and synced, so that an interrupted run leaves at most a truncated
    last line; a truncated line already there is ended first, so it does not swallow this
    one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+b") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() > 0:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                line = "\n" + line
        f.write(line.encode())
        f.flush()
        os.fsync(f.fileno())


def _claim(path: Path, function: str, settings: dict) -> dict[str, dict]:
    """The finished rows of the result file at ``path``; writes its header where it is new,
    refuses a file of another sweep."""
    header, rows = read_results(path)
    want = _header(function, settings)
    if not header:
        _append(path, want)
        return {}
    if header != want:
        have = header["sweep"]
        if have.get("function") != function:
            what = f"of {have.get('function')}, not {function}"
        else:
            old, new = have.get("settings", {}), want["sweep"]["settings"]
            what = "its settings " + ", ".join(sorted(k for k in old.keys() | new.keys()
                                                      if old.get(k) != new.get(k))) + " differ"
        raise SweepError(f"{path} holds another sweep's results ({what}); pass another result "
                         f"file or delete it")
    return {k: r for k, r in rows.items() if not r.get("failed")}


# ----------------------------------------------------------------------------------- runner

class Runner:
    """Runs sweeps: embedded (default), on ``workers`` local Ray workers, or on the Ray
    cluster at ``address`` (with ``workers`` actors there, default one per CPU of the
    cluster). A failed task is tried ``retries`` more times. One runner serves several sweeps
    (self-play, then the evaluation) with the same warm workers; :meth:`close` (or a ``with``
    block) gives them back."""

    def __init__(self, workers: int | None = None, address: str | None = None,
                 retries: int = DEFAULT_RETRIES):
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                    or workers < 1):
            raise SweepError(f"workers must be a positive integer, got {workers!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise SweepError(f"retries must be a non-negative integer, got {retries!r}")
        if address is not None:
            check_address(address)
        self.workers, self.address, self.retries = workers, address, retries
        self._pool = None

    @property
    def embedded(self) -> bool:
        """Tasks run in this process (no workers, no cluster)."""
        return self.workers is None and self.address is None

    def __repr__(self) -> str:
        where = ("embedded" if self.embedded else f"cluster {self.address}" if self.address
                 else f"{self.workers} local workers")
        return f"Runner({where}, retries={self.retries})"

    def start(self) -> None:
        """Starts (or joins) Ray and every worker, and waits until each answers; the first
        sweep does it otherwise."""
        if not self.embedded and self._pool is None:
            from learn.sweep_ray import Pool

            self._pool = Pool(self.workers, self.address)

    def close(self) -> None:
        """Stops the workers (and the local Ray this runner started)."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, fn: str | Callable, tasks: Iterable[Task], *, out: str | Path | None = None,
            settings: dict | None = None, local: Callable | None = None, desc: str = "sweep",
            unit: str = "task", progress: bool | None = None) -> Iterator[dict]:
        """Yields a row per task: first those ``out`` already holds (in task order), then each
        as it finishes (embedded: in task order). ``out``: the result file; ``settings``: what
        every task shares, its header. ``local``: a callable of the same settings that an
        embedded sweep calls instead of ``fn`` (one that uses objects the caller already
        holds, such as loaded samplers). ``progress``: a tqdm line (done, failed, running;
        default: with workers only). A row's fields named ``_...`` (objects such as a plan's
        replay) come back to the caller but are not written to ``out``."""
        name = function_name(fn)
        tasks = list(tasks)
        keys = [t.key for t in tasks]
        if len(set(keys)) != len(keys):
            dup = sorted({k for k in keys if keys.count(k) > 1})
            raise SweepError(f"a sweep's task keys must be unique, got {dup[:3]} more than once")
        out = Path(out) if out is not None else None
        done = _claim(out, name, settings or {}) if out is not None else {}
        todo = [t for t in tasks if t.key not in done]
        yield from (done[t.key] for t in tasks if t.key in done)
        if not todo:
            return
        from tqdm.auto import tqdm

        show = (not self.embedded) if progress is None else progress
        bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc=desc, unit=unit,
                   disable=not show)
        n_failed, rows = 0, iter(())
        try:
            if self.embedded:
                fn = local or (fn if callable(fn) else resolve(name))
                rows = self._embedded(fn, todo)
            else:
                self.start()
                rows = self._pool.run(name, todo, self.retries)
            for row in rows:
                if out is not None:
                    _append(out, {k: v for k, v in row.items() if not k.startswith("_")})
                n_failed += bool(row.get("failed"))
                bar.update(1)
                running = 0 if self.embedded else self._pool.running
                bar.set_postfix_str(f"{n_failed} failed, {running} running")
                yield row
        finally:  # given up early: the workers drop what they still run
            if hasattr(rows, "close"):
                rows.close()
            bar.close()

    def _embedded(self, fn: Callable, tasks: list[Task]) -> Iterator[dict]:
        for task in tasks:
            for attempt in range(1, self.retries + 2):
                try:
                    row = call(fn, task)
                except Exception as exc:
                    if attempt > self.retries or not retriable(exc):
                        row = failed(task, describe(exc), attempt)
                        break
                else:
                    break
            yield row


def check_address(address: str) -> None:
    """Refuses, in one line, a cluster address that is malformed or where nothing listens
    (``ray.init`` would wait minutes); ``auto`` is left to Ray."""
    if address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        raise SweepError(f"a Ray cluster address is HOST:PORT (or auto), got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as exc:
        raise SweepError(f"no Ray cluster answers at {address} ({exc.strerror or exc})") from None


# ------------------------------------------------------------------------- command line

def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags every sweep's command takes: ``--workers N``, ``--ray ADDRESS``,
    ``--retries K``."""
    g = parser.add_argument_group("sweep (docs/sweeps.md)")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="solve on N workers of a local Ray, or N workers of the --ray cluster "
                        "(default: in this process, one solve after another)")
    g.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="join the Ray cluster at HOST:PORT (default: $RAY_ADDRESS when set)")
    g.add_argument("--retries", type=int, default=DEFAULT_RETRIES, metavar="K",
                   help=f"tries again of a solve that fails or whose worker dies, before it "
                        f"is recorded as failed (default {DEFAULT_RETRIES})")


def runner_from_args(args: argparse.Namespace) -> Runner:
    """The :class:`Runner` the flags of :func:`add_sweep_arguments` ask for."""
    address = args.ray or os.environ.get("RAY_ADDRESS") or None
    return Runner(args.workers, address, args.retries)


# --------------------------------------------------------------- settings of dataclasses

def to_json(value) -> dict:
    """A config dataclass as JSON-serialisable settings (:func:`from_json` reverses it)."""
    return json.loads(json.dumps(dataclasses.asdict(value)))


def from_json(cls: type, data: dict):
    """The dataclass ``cls`` from :func:`to_json`'s settings: nested dataclasses, tuples and
    enums rebuilt from their JSON forms."""
    hints = typing.get_type_hints(cls)
    return cls(**{f.name: _typed(hints[f.name], data[f.name])
                  for f in dataclasses.fields(cls) if f.name in data})


def _typed(hint, value):
    if value is None:
        return None
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _typed(inner[0], value) if len(inner) == 1 else value
    if dataclasses.is_dataclass(hint) and isinstance(value, dict):
        return from_json(hint, value)
    if origin is tuple or hint is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_typed(args[0], v) for v in value)
        return tuple(_typed(a, v) for a, v in zip(args, value, strict=True)) if args \
            else tuple(value)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return hint(value)
    return value
