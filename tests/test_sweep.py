"""The sweep runner (learn.sweep): an embedded sweep runs here in order without Ray; a result
file resumes an interrupted sweep without losing or repeating a row and refuses another
sweep's; failed tasks are tried again, then recorded, and never stop the sweep; bad settings
are refused in one line; and real solves give the same rows serially and on two workers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from learn import evaluate, sweep
from learn.sweep import Runner, Task
from learn.train import default_checkpoint, load_mechanism, sampler_source
from mjx_tamp.errors import ConfigError, SweepError
from mjx_tamp.planner import PlannerConfig
from mjx_tamp.sim.rollout import native_threads

REPO = Path(__file__).resolve().parent.parent
HELPERS = REPO / "tests" / "helpers"
for _path in (REPO, HELPERS):  # benchmarks/ is not installed; the trivial tasks live in helpers/
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))
import sweep_tasks  # noqa: E402


def _flaky(tmp_path, key, fail=0, how="raise"):
    return Task(key, {"x": key, "log": str(tmp_path / f"{key}.log"), "fail": fail, "how": how})


def _tries(tmp_path, key) -> list[str]:
    path = tmp_path / f"{key}.log"
    return path.read_text().split() if path.exists() else []


def test_an_embedded_sweep_runs_here_in_task_order_without_ray():
    code = ("import os, sys; sys.path.insert(0, sys.argv[1]); import sweep_tasks\n"
            "import learn.selfplay, learn.evaluate, mjx_tamp\n"
            "from learn.sweep import Runner, Task\n"
            "rows = list(Runner().run(sweep_tasks.square, [Task(str(x), {'x': x}) "
            "for x in (3, 1, 2)]))\n"
            "assert [r['y'] for r in rows] == [9, 1, 4], rows\n"
            "assert {r['pid'] for r in rows} == {os.getpid()}\n"
            "assert {'commit', 'machine'} <= set(rows[0])\n"
            "assert 'ray' not in sys.modules, 'an embedded sweep imported Ray'\n")
    done = subprocess.run([sys.executable, "-c", code, str(HELPERS)], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.filterwarnings("ignore:.*truncated row")
def test_an_interrupted_sweep_resumes_without_losing_or_repeating_a_row(tmp_path):
    out = tmp_path / "results.jsonl"
    tasks = [_flaky(tmp_path, f"k{i}") for i in range(4)]
    keys = [t.key for t in tasks]
    rows = Runner().run(sweep_tasks.flaky, tasks, out=out, settings={"v": 1})
    assert [next(rows)["key"], next(rows)["key"]] == ["k0", "k1"]
    rows.close()  # interrupted after two tasks ...
    with open(out, "a") as f:  # ... while writing the third
        f.write('{"key": "k2", "y"')
    with pytest.warns(UserWarning, match="truncated"):
        again = list(Runner().run(sweep_tasks.flaky, tasks, out=out, settings={"v": 1}))
    assert [r["key"] for r in again] == keys
    assert [len(_tries(tmp_path, k)) for k in keys] == [1, 1, 1, 1]
    third = list(Runner().run(sweep_tasks.flaky, tasks, out=out, settings={"v": 1}))
    assert [r["key"] for r in third] == keys and third == again
    assert [len(_tries(tmp_path, k)) for k in keys] == [1, 1, 1, 1], "a row solved twice"
    header, found = sweep.read_results(out)
    assert header == {"sweep": {"function": "sweep_tasks:flaky", "settings": {"v": 1}}}
    assert sorted(found) == keys
    whole = [json.loads(x) for x in out.read_text().splitlines() if x.endswith("}")]
    assert sorted(r["key"] for r in whole[1:]) == keys, "a row written twice"
    with pytest.raises(SweepError, match=r"another sweep's results \(its settings v differ\)"):
        list(Runner().run(sweep_tasks.flaky, tasks, out=out, settings={"v": 2}))
    with pytest.raises(SweepError, match="of sweep_tasks:flaky, not sweep_tasks:square"):
        list(Runner().run(sweep_tasks.square, tasks, out=out, settings={"v": 1}))
    with pytest.raises(SweepError, match="unique"):
        list(Runner().run(sweep_tasks.flaky, tasks + tasks[:1]))


def test_a_failed_task_is_tried_again_then_recorded_and_the_sweep_goes_on(tmp_path):
    tasks = [_flaky(tmp_path, "once", fail=1), _flaky(tmp_path, "always", fail=9),
             _flaky(tmp_path, "input", fail=9, how="config"), _flaky(tmp_path, "fine")]
    out = tmp_path / "r.jsonl"
    rows = {r["key"]: r for r in Runner(retries=2).run(sweep_tasks.flaky, tasks, out=out)}
    assert rows["once"]["tries"] == 2 and rows["fine"]["tries"] == 1
    assert rows["always"] == {"key": "always", "failed": True, "attempts": 3,
                              "error": "RuntimeError: try 3 failed"}
    assert rows["input"]["attempts"] == 1, "a ConfigError says what is wrong: not tried again"
    assert rows["input"]["error"] == "ConfigError: bad input input"
    assert len(_tries(tmp_path, "always")) == 3
    # a failed row is not finished: the sweep started again tries it again
    again = {r["key"]: r for r in Runner(retries=0).run(
        sweep_tasks.flaky, [_flaky(tmp_path, "always", fail=3)], out=out)}
    assert again["always"]["tries"] == 4 and not again["always"].get("failed")
    assert sweep.read_results(out)[1]["always"]["tries"] == 4


@pytest.mark.parametrize("kwargs, match", [
    ({"workers": 0}, "workers must be a positive integer, got 0"),
    ({"workers": "2"}, "workers must be a positive integer"),
    ({"retries": -1}, "retries must be a non-negative integer, got -1"),
    ({"address": "nohost"}, "a Ray cluster address is HOST:PORT"),
    ({"address": "127.0.0.1:1"}, "no Ray cluster answers at 127.0.0.1:1")])
def test_bad_sweep_settings_are_refused_in_one_line(kwargs, match):
    with pytest.raises(SweepError, match=match) as info:
        Runner(**kwargs)
    assert "\n" not in str(info.value)


def test_the_commands_refuse_bad_sweep_flags(capsys):
    from benchmarks import planning
    from learn import train

    assert train.main(["--mechanism", "hook", "--workers", "0"]) == 2
    assert "learn: error: workers must be a positive integer" in capsys.readouterr().err
    assert train.main(["--mechanism", "hook", "--ray", "127.0.0.1:1"]) == 2
    assert "no Ray cluster answers at 127.0.0.1:1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        planning.main(["--retries", "-1"])
    assert "retries must be a non-negative integer" in capsys.readouterr().err
    with pytest.raises(SweepError, match="top-level"):
        sweep.function_name(lambda s: s)


def test_native_rollout_threads_come_from_the_environment(monkeypatch):
    monkeypatch.delenv("MJX_TAMP_THREADS", raising=False)
    assert native_threads() == (os.cpu_count() or 1)
    monkeypatch.setenv("MJX_TAMP_THREADS", "3")
    assert native_threads() == 3
    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("MJX_TAMP_THREADS", bad)
        with pytest.raises(ConfigError, match="MJX_TAMP_THREADS must be a positive integer"):
            native_threads()


def test_planner_settings_survive_json():
    from learn.selfplay import SelfPlayConfig

    cfg = evaluate.planner_config(first_batch=2, survivors=2, backtracks=3)
    assert sweep.from_json(PlannerConfig, json.loads(json.dumps(sweep.to_json(cfg)))) == cfg
    sp = SelfPlayConfig(seeds=(100, 101), objects=("plate",))
    assert sweep.from_json(SelfPlayConfig, sweep.to_json(sp)) == sp


# ------------------------------------------------------------------- on two local workers

@pytest.fixture(scope="module")
def workers():
    with Runner(workers=2) as runner:
        runner.start()
        yield runner


def test_workers_pin_their_threads_and_survive_a_killed_worker(workers, tmp_path):
    (env,) = workers.run(sweep_tasks.threads, [Task("t", {})])
    assert env["MJX_TAMP_THREADS"] == env["OMP_NUM_THREADS"] == "1"
    assert env["native_threads"] == 1
    assert env["cpus"] == sorted(os.sched_getaffinity(0)), "a worker left on one core"
    assert {"commit", "machine"} <= set(env) and env["pid"] != os.getpid()
    tasks = [_flaky(tmp_path, "killed", fail=1, how="exit"), _flaky(tmp_path, "always", fail=9),
             _flaky(tmp_path, "input", fail=9, how="config"), _flaky(tmp_path, "fine")]
    rows = {r["key"]: r for r in workers.run(sweep_tasks.flaky, tasks)}
    assert rows["killed"]["tries"] == 2 and not rows["killed"].get("failed")
    first, second = _tries(tmp_path, "killed")
    assert first != second, "the try after a worker died ran on the same worker"
    assert rows["always"]["failed"] and rows["always"]["attempts"] == 3
    assert len(set(_tries(tmp_path, "always"))) == 3, "each try again on a fresh worker"
    assert rows["input"]["attempts"] == 1 and rows["fine"]["tries"] == 1
    assert len(workers._pool.actors) == 2


@pytest.mark.slow
def test_real_solves_give_the_same_rows_serially_and_on_two_workers(workers):
    """The shipped center_of_mass samplers on plate seeds 7 and 8: the same samples, draws,
    step yields and successes wherever they ran (the workers rebuild the macro, settings and
    samplers from JSON, one thread each)."""
    mech = "center_of_mass"
    cfg = evaluate.planner_config(first_batch=2, survivors=2, backtracks=3, time_limit_s=600)
    macro, samplers = load_mechanism(default_checkpoint(mech), mech, cfg.candidates)
    args = (mech, ["plate"], [7, 8], cfg, macro, samplers, "learned", lambda _: None)
    serial = evaluate.solve_instances(*args)
    spread = evaluate.solve_instances(*args, runner=workers, source=sampler_source(
        default_checkpoint(mech), mech, cfg.candidates))

    def same(runs):
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in runs]

    assert same(serial) == same(spread)
    assert all(r["success"] for r in serial)
