"""The one place that writes benchmark result rows: one append-only JSONL log per benchmark.

Every row is one measured unit (a comparison, a table row, a throughput case) with all of its
settings, and with where it was measured: the git ``commit`` (``+dirty`` when tracked files had
uncommitted changes), the ``machine`` (cores, CPU model, memory, versions; no hostname) and the
UTC ``date``. A variant run is rows with their own settings in the same log, never a new file;
``python -m benchmarks.report`` turns the logs into ``docs/results.md``.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
import warnings
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
REPO = Path(__file__).resolve().parent.parent


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str | None:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def machine() -> dict:
    """Where a row was measured, without the host's name: cores, CPU model, memory (GiB), OS,
    Python and the jax, jaxlib and mujoco versions; the accelerator kind when jax is already
    imported (importing it here would cost seconds and could claim a device)."""
    try:
        memory = round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (AttributeError, OSError, ValueError):
        memory = None
    out = {"cores": os.cpu_count(), "cpu": _cpu_model(), "memory_gib": memory,
           "os": platform.platform(terse=True), "python": platform.python_version(),
           **{p: _version(p) for p in ("jax", "jaxlib", "mujoco")}}
    if "jax" in sys.modules:
        try:
            device = sys.modules["jax"].devices()[0]
            kind = str(device.device_kind)
            out["device"] = (device.platform if kind.lower() == device.platform
                             else f"{device.platform}: {kind}")
        except Exception:  # a broken backend must not lose the row
            pass
    return out


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True,
                              timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def commit() -> str | None:
    """HEAD's short hash, with ``+dirty`` where tracked files have uncommitted changes (the
    row then came from code no commit holds); None outside a git checkout."""
    head = _git("rev-parse", "--short", "HEAD")
    if head is None:
        return None
    dirty = _git("status", "--porcelain", "--untracked-files=no")
    return head + ("+dirty" if dirty else "")


def now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


STARTED = now()
"""When this process started: every row it appends says so (``run_started``), which tells the
rows of one run from those of another."""


def append(path: Path | str, row: dict) -> dict:
    """Appends ``row`` as one line of the log at ``path`` (created with its folder), filling
    ``commit``, ``machine``, ``date`` and ``run_started`` where the row has none. One write,
    flushed and synced, so that an interrupted run leaves at most a truncated last line (which
    :func:`read` skips); a truncated line already there is ended first, so it does not swallow
    this one. Returns the row as written."""
    path = Path(path)
    row = dict(row)
    row.setdefault("commit", commit())
    row.setdefault("machine", machine())
    row.setdefault("date", now())
    row.setdefault("run_started", STARTED)
    line = json.dumps(row) + "\n"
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
    return row


def read(path: Path | str) -> list[dict]:
    """Every row of the log at ``path``, in the order appended (so the last of several rows of
    the same settings is the latest); none if there is no log. A line that does not parse (a
    write cut short: the last line, or one that :func:`append` ended before adding a row) is
    skipped with a warning."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as e:
            warnings.warn(f"{path}:{i}: skipped a truncated row ({e})", stacklevel=2)
    return out


def merge(paths: list[Path], out: Path) -> int:
    """Appends every row of the logs at ``paths`` (other runs' ``--out``) to ``out``, each
    keeping its commit, machine and date (a benchmark's ``--combine``)."""
    n = 0
    for path in paths:
        for row in read(path):
            append(out, row)
            n += 1
    print(f"appended {n} rows from {len(paths)} logs to {out}")
    return 0


def line(row: dict, benchmark: str) -> str | None:
    """The experiment a row belongs to: its ``variant``, or None for the benchmark's main line
    (no variant, or the benchmark's own name: the rows folded from its old result file)."""
    v = row.get("variant")
    return None if v in (None, benchmark) else v


def latest(found: list[dict], benchmark: str, variant: str | None = None,
           **settings) -> dict | None:
    """The last of ``found`` of that variant (None: the main line) whose fields equal
    ``settings`` (a missing field counts as None), or None."""
    for row in reversed(found):
        if line(row, benchmark) == variant and all(row.get(k) == v
                                                   for k, v in settings.items()):
            return row
    return None
