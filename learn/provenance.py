"""Where a result was measured: the machine (without its host name) and the git commit.

Every benchmark row and every sweep row carries both, so that a number can be traced to the
code and hardware that produced it. The helpers live in an installed package (not in
``benchmarks/``, which is not installed) because a sweep's workers stamp the rows they solve:
a row then says which node's checkout and CPU measured it. ``benchmarks.rows`` re-exports them.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
"""The checkout this package was imported from (an editable install's repository)."""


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


def _git(repo: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                              timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def commit(repo: Path | str | None = None) -> str | None:
    """HEAD's short hash of the checkout at ``repo`` (default :data:`REPO`), with ``+dirty``
    where tracked files have uncommitted changes (the row then came from code no commit
    holds); None outside a git checkout."""
    repo = Path(repo) if repo is not None else REPO
    head = _git(repo, "rev-parse", "--short", "HEAD")
    if head is None:
        return None
    dirty = _git(repo, "status", "--porcelain", "--untracked-files=no")
    return head + ("+dirty" if dirty else "")


def now() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
