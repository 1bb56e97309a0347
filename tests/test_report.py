"""The result logs and their report (benchmarks.rows, benchmarks.report): rows written and read
back, what the benchmark scripts append (their solves replaced by stand-ins), the report's
tables and README block on a small made-up log set, and the committed docs in sync with the
committed logs. No solves: seconds."""

import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # benchmarks/ is not an installed package
    sys.path.insert(0, str(REPO))

from benchmarks import report, rows  # noqa: E402

STAMP = {"commit": "abc1234", "machine": {"cores": 2, "cpu": "Test CPU"},
         "date": "2030-01-02T03:04:05+00:00"}


def test_rows_round_trip_and_a_truncated_last_line(tmp_path):
    log = tmp_path / "new" / "x.jsonl"
    first = rows.append(log, {"k": 1})
    rows.append(log, {"k": 2, **STAMP})
    assert {"commit", "machine", "date"} <= set(first)
    got = rows.read(log)
    assert [r["k"] for r in got] == [1, 2] and got[1]["commit"] == "abc1234"
    with open(log, "a") as f:  # a write cut short
        f.write('{"k": 3, "runs": [1, ')
    with pytest.warns(UserWarning, match="truncated"):
        assert [r["k"] for r in rows.read(log)] == [1, 2]
    rows.append(log, {"k": 4, **STAMP})  # starts a line of its own
    with pytest.warns(UserWarning, match="truncated"):
        assert [r["k"] for r in rows.read(log)] == [1, 2, 4]
    assert rows.read(tmp_path / "none.jsonl") == []


def test_machine_names_no_host_and_commit_is_a_short_hash(tmp_path, monkeypatch):
    m = rows.machine()
    assert m["cores"] == os.cpu_count() and m["cpu"]
    assert {"memory_gib", "os", "python", "jax", "jaxlib", "mujoco"} <= set(m)
    assert platform.node() not in m.values()
    c = rows.commit()
    assert c is not None and re.fullmatch(r"[0-9a-f]{4,40}(\+dirty)?", c)
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    monkeypatch.setattr(rows, "REPO", tmp_path)
    assert rows.commit() is None


def _runs(samples, solved=None, **extra):
    solved = solved or [True] * len(samples)
    return [{"seed": i, "success": ok, "samples": n, "wall_s": 1.0, "drawn": {"G": n}, **extra}
            for i, (n, ok) in enumerate(zip(samples, solved, strict=True))]


def _lvg(mechanism, generic, learned, **settings):
    return {"mechanism": mechanism, "split": "held_out_seeds", "particles": 8,
            "generic_runs": generic, "learned_runs": learned,
            "command": f"python benchmarks/learned_vs_generic.py --mechanisms {mechanism} "
                       "--out /tmp/x.jsonl", **settings, **STAMP}


@pytest.fixture
def logs(tmp_path):
    """A made-up log set: an older and a newer hook comparison of the main line, a variant
    and a first-batch row; a composite task's generic and learned rows."""
    d = tmp_path / "results"
    rows.append(d / "learned_vs_generic.jsonl",
                _lvg("hook", _runs([900, 900, 900, 900, 900]), _runs([90, 90, 90, 90, 90])))
    rows.append(d / "learned_vs_generic.jsonl",
                _lvg("hook", _runs([100, 200, 300, 400, 500], [True, True, False, True, True]),
                     _runs([10, 20, 30, 40, 50])))
    rows.append(d / "learned_vs_generic.jsonl",
                _lvg("hook", _runs([7, 7, 7, 7, 7]), _runs([7, 7, 7, 7, 7]), variant="trial"))
    rows.append(d / "learned_vs_generic.jsonl",
                _lvg("hook", _runs([50] * 5), _runs([5] * 5), first_batch=2))
    for mode, samples in (("generic", [1000, 2000, 3000, 4000, 5000]),
                          ("learned", [100, 200, 300, 400, 500])):
        rows.append(d / "composition.jsonl",
                    {"task": "edge_lever", "mode": mode, "particles": 32, "budget": 8000,
                     "success_rate": 1.0, "median_samples": samples[2], "runs": _runs(samples),
                     **STAMP})
    return d


def test_report_tables_hold_the_latest_row_of_each_setting(logs):
    md, figures, block = report.render(logs)
    main = md.split("### Main line")[1].split("###")[0]  # learned_vs_generic's
    assert ("| hook | held-out seeds | 8 a round | 5 | 4/5 | 5/5 | 300 | 30 | 10 |" in main)
    assert "| 900 |" not in md  # superseded by the newer row of the same setting
    assert "| hook | held-out seeds | 8 a round, first batch 2 | 5 | 5/5 | 5/5 | 50 | 5 | 10 |" \
        in main
    assert "| trial | hook | held-out seeds |" in md.split("### Variants")[1]
    assert "`abc1234`" in main and "2 cores, Test CPU" in main
    assert "`python benchmarks/learned_vs_generic.py --mechanisms hook`" in main  # no --out
    assert "| edge_lever | learned | 32 a round | 0-4 | 5/5 | 300 |" in md
    assert set(figures) == {"learned_vs_generic_samplers.png", "composition_samples.png"}
    assert all(b.startswith(b"\x89PNG") for b in figures.values())
    # at a glance: the comparison over the most instances, the latest of those
    assert "| hook | 8 a round, first batch 2, held-out seeds | 5 | 5/5 | 5/5 | 50 | 5 | 10 (" \
        in block
    assert "| edge_lever | 32 a round, seeds 0-4 | 5 | 5/5 | 5/5 | 3,000 | 300 | 10 (" in block
    assert report.render(logs) == (md, figures, block)  # the same rows, the same bytes


def test_report_rewrites_only_the_readme_block(logs, tmp_path, capsys):
    readme = tmp_path / "README.md"
    before, after = "# Title\n\ntext\n", "\n\nmore text\n"
    readme.write_text(f"{before}{report.BEGIN}\nold table\n{report.END}{after}")
    assert report.main(["--results", str(logs), "--docs", str(tmp_path / "docs"),
                        "--readme", str(readme)]) == 0
    new = readme.read_text()
    assert new.startswith(before + report.BEGIN + "\n") and new.endswith(report.END + after)
    assert "old table" not in new and "| edge_lever |" in new
    assert (tmp_path / "docs" / "figures" / "composition_samples.png").exists()
    assert report.main(["--results", str(logs), "--docs", str(tmp_path / "docs"),
                        "--readme", str(readme), "--check"]) == 0
    readme.write_text("# no markers\n")
    out, _ = report.outputs(logs, tmp_path / "docs", readme)
    assert readme not in out and "no <!-- results-at-a-glance:begin -->" in capsys.readouterr().err


def test_report_check_passes_on_the_committed_logs():
    """docs/results.md, its figures and the README block are what the logs give: after a
    benchmark appends rows, ``python -m benchmarks.report`` must be run and its output kept."""
    done = subprocess.run([sys.executable, "-m", "benchmarks.report", "--check"], cwd=REPO,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_docs_name_every_logged_field_and_no_work_period():
    doc = (REPO / "docs" / "benchmarks.md").read_text()
    for bench in report.BENCHES:
        for key in {k for r in rows.read(rows.RESULTS / f"{bench}.jsonl") for k in r}:
            assert f"`{key}`" in doc, (bench, key)
    for path in ("docs/benchmarks.md", "docs/results.md"):
        assert not re.search(r"\bsessions?[- ]\d", (REPO / path).read_text(), re.I), path
    label = " ".join(("session", "34"))  # a work-period label, as old notes had them
    assert report.scrub(f"x (feature spec 3, {label})") == "x (feature spec 3)"


# ------------------------------------------------------------- what the scripts append


def test_planning_appends_a_row_per_setting_and_append_continues_its_seeds(tmp_path,
                                                                            monkeypatch):
    from benchmarks import planning

    monkeypatch.setattr(planning, "enable_compilation_cache", lambda: None)
    monkeypatch.setattr(planning.envs, "make", lambda env, obj, seed: seed)
    monkeypatch.setattr(planning, "batched", lambda seed, mode, cfg: {
        "success": True, "samples": 10 + seed, "wall_s": 1.0, "drawn": {"G": 4}, "skeletons": 1})
    log = tmp_path / "planning.jsonl"
    argv = ["--envs", "hook", "--first-object", "--modes", "macro", "--time-limit", "60",
            "--out", str(log)]
    assert planning.main([*argv, "--seeds", "2"]) == 0
    assert planning.main([*argv, "--seeds", "2", "--seed-start", "2", "--append"]) == 0
    first, second = rows.read(log)
    assert (first["env"], first["obj"], first["seeds"], first["time_limit_s"]) == \
        ("hook", "l_stick", [0, 1], 60.0)
    assert second["seeds"] == [0, 1, 2, 3] and [r["samples"] for r in second["runs"]] == \
        [10, 11, 12, 13]
    assert second["extends"]["seeds"] == [0, 1] and second["median_samples"] == 11.5
    assert {"commit", "machine", "date", "config", "command"} <= set(second)


def test_composition_compares_learned_with_generic_and_extends(tmp_path, monkeypatch, capsys):
    from benchmarks import composition

    monkeypatch.setattr(composition, "enable_compilation_cache", lambda: None)
    monkeypatch.setattr(composition.envs, "make", lambda task, obj, seed: seed)
    samples = {"generic": 1000, "learned": 100}
    monkeypatch.setattr(composition, "run", lambda seed, mode, cfg, ck, sc: (
        {"seed": seed, "success": True, "samples": samples[mode] * (1 + seed), "wall_s": 1.0,
         "skeletons_tried": 1}, None))
    log = tmp_path / "composition.jsonl"
    argv = ["--tasks", "edge_lever", "--no-gif", "--out", str(log)]
    assert composition.main([*argv, "--modes", "generic", "learned", "--seeds", "5"]) == 0
    assert composition.main([*argv, "--modes", "learned", "--seeds", "2", "--first-seed",
                             "5", "--extend"]) == 0
    generic, learned, extended = rows.read(log)
    assert learned["vs_generic"]["seeds"] == [0, 1, 2, 3, 4]
    assert learned["vs_generic"]["fewer_at_least"] == 10
    assert extended["seeds"] == [0, 1, 2, 3, 4, 5, 6] and extended["extends"]["seeds"] == \
        [0, 1, 2, 3, 4]
    assert (generic["particles"], generic["scorers"], generic["checkpoints"]) == (32, True, {})
    capsys.readouterr()
    assert composition.main(["--recount", "--out", str(log)]) == 0
    assert "edge_lever" in capsys.readouterr().out
    assert rows.read(log) == [generic, learned, extended]  # --recount writes nothing


def test_learned_vs_generic_rows_and_reused_generic_runs(tmp_path, monkeypatch):
    from benchmarks import learned_vs_generic as lvg

    calls = []

    def solve(mech, objects, seeds, cfg, macro, samplers, label):
        calls.append(label)
        base = 100 if label == "generic" else 10
        return [{"obj": o, "seed": s, "success": True, "samples": base + s % 5, "wall_s": 1.0,
                 "drawn": {"G": 8}, "step_yield": [[8, 2], [8, 8]]}
                for o in objects for s in seeds]

    monkeypatch.setattr(lvg, "enable_compilation_cache", lambda: None)
    monkeypatch.setattr(lvg, "solve_instances", solve)
    monkeypatch.setattr(lvg, "reference_macro", lambda mech: None)
    monkeypatch.setattr(lvg, "trained_objects", lambda ck, objs: tuple(objs))
    monkeypatch.setattr(lvg, "load_mechanism", lambda *a, **k: (SimpleNamespace(steps=[1, 2]),
                                                                {}))
    log = tmp_path / "lvg.jsonl"
    argv = ["--mechanisms", "hook", "--objects", "l_stick", "--seeds", "5", "--out", str(log)]
    assert lvg.main(argv) == 0
    assert lvg.main([*argv, "--reuse-generic", str(log), "--variant", "trial"]) == 0
    assert calls == ["generic", "learned", "learned"]
    first, second = rows.read(log)
    assert first["generic_runs"] == second["generic_runs"]
    assert (first["split"], first["seeds"], first["scorers"], first["checkpoint"]) == \
        ("held_out_seeds", [1000, 1001, 1002, 1003, 1004], True, None)
    assert first["fewer_at_least"] == 8.5 and second["generic_runs_from"] == str(log)
    assert second["variant"] == "trial" and json.loads(json.dumps(second)) == second
    with pytest.raises(SystemExit, match="no row measured"):
        lvg.main([*argv, "--reuse-generic", str(log), "--first-batch", "2"])


def test_the_throughput_benchmarks_append_a_row_per_case(tmp_path, monkeypatch):
    from benchmarks import placement_decode, samplers

    monkeypatch.setattr(placement_decode, "run_case", lambda env, obj, held, support, n, r: {
        "env": env, "held": held, "support": support, "trimmed_ms": 1.0, "padded_ms": 2.0,
        "speedup": 2.0, "valid": 1.0, "validity_agrees": 1.0, "dz_max_mm": 0.0})
    log = tmp_path / "placement_decode.jsonl"
    assert placement_decode.main(["--draws", "4", "--out", str(log)]) == 0
    found = rows.read(log)
    assert len(found) == len(placement_decode.CASES) and found[0]["draws_per_state"] == 4

    monkeypatch.setattr(samplers, "bench_ik", lambda n, reps: {
        "targets": n, "reps": reps, "speedup": 2.0,
        **{k: {"solves_per_s": 1.0, "solved_fraction": 1.0, "restarts": 1, "iterations": 1,
               "chunk": 1, "first_call_s": 0.0} for k in ("seed_first", "all_restarts")}})
    log = tmp_path / "samplers.jsonl"
    assert samplers.main(["--ik-only", "--quick", "--out", str(log)]) == 0
    (ik,) = rows.read(log)
    assert (ik["measure"], ik["targets"], ik["quick"]) == ("ik", 512, True)


def test_novel_objects_resumes_only_the_solves_of_its_own_commit():
    from benchmarks import novel_objects

    settings = {"budget": 2000, "variant": None}
    solve = {"task": "hook", "object_file": "a.toml", "seed": 2000, "sampler": "learned",
             **settings}
    log = [{**solve, "commit": "old", "samples": 5},
           {**solve, "seed": 2001, "commit": "new", "samples": 7},
           {**solve, "seed": 2002, "commit": "new", "budget": 10},  # other settings
           {**solve, "seed": 2003, "commit": "new+dirty"}]  # its own rows made it dirty
    latest, ran = novel_objects.logged(log, settings, "new")
    solves = {("hook", "a.toml", s, "learned") for s in (2000, 2001, 2003)}
    assert set(latest) == solves
    assert ran == solves - {("hook", "a.toml", 2000, "learned")}  # the old commit's: again
    log.append({**solve, "commit": "new", "samples": 6})
    latest, ran = novel_objects.logged(log, settings, "new+dirty")
    assert latest[("hook", "a.toml", 2000, "learned")]["samples"] == 6 and ran == solves


def test_novel_objects_rows_name_the_weights_of_a_checkpoint_given(tmp_path):
    import shutil

    from benchmarks import novel_objects
    from learn import checkpoint
    from learn.train import default_checkpoint

    assert novel_objects.checkpoint_provenance(None) == {}  # the shipped ones
    shipped = default_checkpoint("hook")
    copy = shutil.copytree(shipped, tmp_path / "hook")
    sha = checkpoint.read_meta(shipped)["weights_sha256"]
    assert novel_objects.checkpoint_provenance(str(copy)) == {
        "checkpoint_weights_sha256": sha, "checkpoint_shipped_as": "learn/checkpoints/hook"}
    meta = json.loads((copy / "meta.json").read_text())
    (copy / "meta.json").write_text(json.dumps({**meta, "weights_sha256": "0" * 64}))
    assert novel_objects.checkpoint_provenance(str(copy))["checkpoint_shipped_as"] is None
