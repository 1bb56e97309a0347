"""The one place that writes benchmark result rows: one append-only JSONL log per benchmark.

Every row is one measured unit (a comparison, a table row, a throughput case) with all of its
settings, and with where it was measured: the git ``commit`` (``+dirty`` when tracked files had
uncommitted changes), the ``machine`` (cores, CPU model, memory, versions; no hostname) and the
UTC ``date``. A variant run is rows with their own settings in the same log, never a new file;
``python -m benchmarks.report`` turns the logs into ``docs/results.md``.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

from learn import provenance
from learn.provenance import machine, now  # re-exported: rows.machine(), rows.now()
from learn.sweep import append_line

RESULTS = Path(__file__).parent / "results"
REPO = Path(__file__).resolve().parent.parent


def commit() -> str | None:
    """HEAD's short hash of this checkout (:data:`REPO`), ``+dirty`` where tracked files have
    uncommitted changes; None outside a git checkout (:func:`learn.provenance.commit`)."""
    return provenance.commit(REPO)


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
    append_line(path, json.dumps(row) + "\n")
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


SWEEPS = ".sweeps"
"""The folder beside a log where a benchmark run on workers keeps its solves until its rows are
written (``learn.sweep`` result files)."""


def sweep_file(log: Path | str, name: str, function, settings: dict) -> Path:
    """The result file of a benchmark's sweep, ``<log's folder>/.sweeps/<log's stem>/<name>-<hash>
    .jsonl``: the hash of the function, its settings and the commit, so that the same command
    at the same commit resumes from it and any other run gets a file of its own."""
    from learn.sweep import function_name

    text = json.dumps([function_name(function), settings, commit()], sort_keys=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    log = Path(log)
    return log.parent / SWEEPS / log.stem / f"{name}-{digest}.jsonl"


def sweep_done(path: Path) -> None:
    """Deletes a sweep's result file once the rows made from it are in their log (and its
    folders where they are left empty)."""
    path.unlink(missing_ok=True)
    for folder in (path.parent, path.parent.parent):
        try:
            folder.rmdir()
        except OSError:  # not empty
            break
