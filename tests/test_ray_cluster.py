"""Sweeps on a real two-node Ray cluster on 127.0.0.1 (started with the venv's ``ray start``,
one CPU a node): a small self-play and a small planning-benchmark sweep joined by address, its
workers killed mid-run, and every row arriving exactly once and equal to the serial run's. The
cluster is stopped by killing the processes this test started (their process groups and
anything else under its own temp dir), never with ``ray stop``, which would stop every Ray on
the machine."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from learn import selfplay
from learn.induction import induce
from learn.sweep import Runner, Task, read_results
from learn.train import DEMOS, demo_problem
from mjx_tamp.sim.recording import Recording

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # benchmarks/ is not an installed package
    sys.path.insert(0, str(REPO))

from benchmarks import planning  # noqa: E402

pytestmark = pytest.mark.slow
RAY = Path(sys.executable).parent / "ray"
MECHANISM = "center_of_mass"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """A head and a second node started in the background, each ``ray start`` in a process
    group of its own, so that :meth:`stop` kills exactly what they started."""

    def __init__(self):
        self.temp = Path(tempfile.mkdtemp(prefix="rayc", dir="/tmp"))  # short: socket paths
        self.port = _free_port()
        self.token = secrets.token_hex(32)  # its own: nothing written to ~/.ray
        self.env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "token",
                    "RAY_AUTH_TOKEN": self.token}
        self.procs: list[subprocess.Popen] = []

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def _start(self, *args: str) -> None:
        self.procs.append(subprocess.Popen(
            [str(RAY), "start", "--num-cpus=1", "--disable-usage-stats", *args], env=self.env,
            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True))

    def start_head(self) -> None:
        self._start("--head", f"--port={self.port}", "--include-dashboard=false",
                    f"--temp-dir={self.temp}", f"--ray-client-server-port={_free_port()}",
                    f"--dashboard-port={_free_port()}")

    def start_node(self) -> None:
        self._start(f"--address={self.address}")

    def wait(self) -> None:
        """Waits for every ``ray start`` so far to return (its node is up)."""
        for p in self.procs:
            if p.wait(timeout=120) != 0:
                raise RuntimeError(f"ray start failed: {p.stderr.read()[-2000:]}")

    def stop(self) -> None:
        for p in self.procs:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)
        for proc in Path("/proc").glob("[0-9]*"):  # anything else under this cluster's temp dir
            with contextlib.suppress(OSError):
                if str(self.temp).encode() in (proc / "cmdline").read_bytes():
                    os.kill(int(proc.name), signal.SIGKILL)
        shutil.rmtree(self.temp, ignore_errors=True)


def _reload_auth() -> None:
    """Makes Ray in this process read its token settings again (it caches them)."""
    from ray._raylet import AuthenticationTokenLoader, Config

    Config.initialize("")
    AuthenticationTokenLoader.instance().reset_cache()


@pytest.fixture
def cluster(monkeypatch):
    c = Cluster()
    for k in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN", "RAY_USAGE_STATS_ENABLED"):
        monkeypatch.setenv(k, c.env[k])
    monkeypatch.delenv("RAY_AUTH_TOKEN_PATH", raising=False)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    _reload_auth()
    try:
        yield c
    finally:
        import ray

        if ray.is_initialized():
            ray.shutdown()
        c.stop()
        monkeypatch.undo()
        _reload_auth()


def _npz(path: Path) -> tuple[dict, dict]:
    with np.load(path) as z:
        return json.loads(str(z["header"])), {k: z[k] for k in z.files if k != "header"}


def _runs(path: Path) -> dict[str, dict]:
    """Each key's run as the result file holds it, wall time aside."""
    return {k: {f: v for f, v in r["run"].items() if f != "wall_s"}
            for k, r in read_results(path)[1].items()}


def test_a_two_node_cluster_gives_the_serial_rows_through_a_killed_worker(cluster, tmp_path):
    cluster.start_head()  # the serial runs go on meanwhile
    rec = Recording.load(DEMOS / f"{MECHANISM}.npz")
    demo = demo_problem(rec)
    macro = induce(MECHANISM, demo.scene, rec)
    base = selfplay.SelfPlayConfig()
    sp = dataclasses.replace(base, seeds=(100, 101), objects=("plate",), solutions=2,
                             planner=dataclasses.replace(base.planner, particles=8, budget=400))
    serial_files = selfplay.collect(MECHANISM, macro, demo.roles, tmp_path / "serial", sp)
    cluster.wait()
    cluster.start_node()
    shared = {"env": MECHANISM, "obj": "plate", "mode": "macro", "budget": 2000,
              "time_limit_s": 300.0, "sequential": False}
    tasks = [Task(f"s{seed}", {**shared, "seed": seed}) for seed in range(3)]
    list(Runner().run(planning.solve_seed, tasks, out=tmp_path / "serial.jsonl"))
    cluster.wait()

    with Runner(workers=2, address=cluster.address) as runner:
        runner.start()
        import ray

        assert len([n for n in ray.nodes() if n["Alive"]]) == 2
        files = selfplay.collect(MECHANISM, macro, demo.roles, tmp_path / "cluster", sp,
                                 runner=runner)
        for a, b in zip(serial_files, files, strict=True):
            (ha, xa), (hb, xb) = _npz(a), _npz(b)
            assert ha == hb and xa.keys() == xb.keys()
            for k in xa:
                np.testing.assert_array_equal(xa[k], xb[k], err_msg=f"{b.name} {k}")

        rows = runner.run(planning.solve_seed, tasks, out=tmp_path / "cluster.jsonl")
        keys = [next(rows)["key"]]
        # Both workers die mid-sweep. The one whose row came first is idle and is given the
        # third task next, so at least that task fails and is tried again on a fresh worker;
        # the other task, if still running, fails too (killing one worker alone raced with a
        # task that had already finished).
        for pid in runner._pool.pids:
            os.kill(pid, signal.SIGKILL)
        keys += [r["key"] for r in rows]
        assert 1 <= runner._pool.replaced <= 2, "a killed worker's task was not tried again"
    assert sorted(keys) == ["s0", "s1", "s2"], "a row lost or repeated"
    lines = (tmp_path / "cluster.jsonl").read_text().splitlines()[1:]
    assert sorted(json.loads(x)["key"] for x in lines) == ["s0", "s1", "s2"]
    assert _runs(tmp_path / "cluster.jsonl") == _runs(tmp_path / "serial.jsonl")
