"""One-off: fold the old per-variant result files into one JSONL log per benchmark.

Until the logs, every benchmark run wrote a whole JSON file, and each variant of an experiment
a file of its own, named after it (``composition_first_batch_backtracks_20.json``, ...), none
recording the commit that produced it. This script read those files as commit
:data:`FOLD_FROM` holds them (from git, so it reads the same bytes after they are removed) and
wrote their rows to ``benchmarks/results/<benchmark>.jsonl`` through :mod:`benchmarks.rows`:

- each old row stays whole (its runs included), with the settings that distinguished its file
  (from the file's header or the row's own run record) added as fields of the row;
- ``variant`` is the old file's stem and ``source`` its name; rows of the benchmark's own file
  (``planning.json``, ...) are the benchmark's main line, the others its variants;
- ``commit`` is null (no old file recorded one); ``recorded_in_commit`` is the last commit that
  changed the file, the commit that added the numbers; ``date`` and ``machine`` are the file's
  where it recorded them (a header's platform string), else the date of that commit and null;
- settings that did not exist yet when a row was measured get the value the code then behaved
  as (no first batch, no backtracks, temperature 1, scorers not turned off); a composition
  row's ``checkpoints`` setting leaves out the recorded descriptions of the shipped checkpoints
  of the time (they stay in the row's ``run``);
- free-text notes of a file's header are kept under ``note``.

Rows are appended in the order they were measured (their date, then the commit that recorded
them, then the file name), so the last row of a setting is the latest. It was run once:

    python -m benchmarks.fold_legacy_results [--force]   # --force: rewrite existing logs
"""

from __future__ import annotations

import argparse
import functools
import json
import shlex
import subprocess
from pathlib import Path

from benchmarks import rows
from benchmarks.report import scrub

FOLD_FROM = "bbca343919eecea3bf61eaf087f0043fe66f917f"
"""The commit whose ``benchmarks/results/*.json`` were folded."""
OLD = "benchmarks/results"
SINGLE = ("placement_decode", "rollout_throughput", "samplers")
FAMILIES = ("learned_vs_generic", "composition", "planning")
COMPOSITION_BOILERPLATE = "the config of the last run; each row's 'run' has its own settings"


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=rows.REPO, check=True, capture_output=True,
                          text=True).stdout


def benchmark_of(stem: str) -> str:
    if stem in SINGLE:
        return stem
    for family in FAMILIES:
        if stem == family or stem.startswith(family + "_"):
            return family
    raise ValueError(f"no benchmark for {stem}.json")


def legacy_files() -> list[str]:
    names = git("ls-tree", "--name-only", FOLD_FROM, OLD + "/").split()
    return sorted(Path(n).name for n in names if n.endswith(".json"))


@functools.cache
def load(name: str):
    return json.loads(git("show", f"{FOLD_FROM}:{OLD}/{name}"))


def provenance(name: str) -> tuple[str, str]:
    """(short hash, committer date) of the last commit up to FOLD_FROM that changed ``name``."""
    return tuple(git("log", "-1", "--format=%h %cI", FOLD_FROM, "--", f"{OLD}/{name}").split())


def flag(argv: list[str], name: str, default=None):
    return argv[argv.index(name) + 1] if name in argv else default


def platform_machine(platform: str | None, **extra) -> dict | None:
    if not platform:
        return None
    return {"platform": platform, **{k: v for k, v in extra.items() if v}}


# ---------------------------------------------------------------- one function per benchmark


def fold_planning(name: str, data: list) -> list[dict]:
    header, out = data[0]["header"], []
    sources = header.get("combined_from")
    for row in data[1:]:
        h, combined = header, None
        key = (row["env"], row["obj"], row["mode"])
        for src in reversed(sources or []):  # the last file holding the row gave it
            if any((r["env"], r["obj"], r["mode"]) == key for r in load(src["file"])[1:]):
                h, combined = src["header"], src["file"]
                break
        argv, config = h.get("argv", []), h.get("config", {})
        n = int(flag(argv, "--seeds", 2 if h.get("quick") else 20))
        start = int(flag(argv, "--seed-start", 0))
        settings = {"budget": config.get("budget"), "time_limit_s": config.get("time_limit_s"),
                    "particles": config.get("particles"),
                    "seeds": list(range(start, start + n)) if len(row["runs"]) == n else None,
                    "sequential_baseline": "sequential_runs" in row, "quick": h.get("quick"),
                    "config": config,
                    "command": shlex.join(["python", "benchmarks/planning.py", *argv])}
        if combined:
            settings["combined_from"] = combined
        out.append(with_settings(row, settings, h.get("date"),
                                 platform_machine(h.get("machine"), processor=h.get("processor")),
                                 h.get("note")))
    return out


def attributed_run(runs: list[dict], row: dict) -> dict | None:
    """The last run of a learned_vs_generic file's header that could have written ``row``:
    its mechanism, held-out objects or seeds, and the same seeds (a later run replaced an
    earlier one's row)."""
    loo = row["split"].startswith("held_out_object:")
    seeds = {r["seed"] for r in row["learned_runs"]}
    for run in reversed(runs):
        argv = shlex.split(run.get("command", ""))
        if (row["mechanism"] in run.get("mechanisms", []) and ("--loo" in argv) >= loo
                and not (not loo and "--loo-only" in argv) and set(run["seeds"]) == seeds):
            return run
    return None


def fold_learned_vs_generic(name: str, data: list) -> list[dict]:
    head = data[0]["header"]
    runs, out = head.get("runs", [head]), []
    for row in data[1:]:
        run = attributed_run(runs, row) or {}
        settings = {"particles": run.get("particles"), "first_batch": run.get("first_batch"),
                    "survivors": run.get("survivors"), "backtracks": run.get("backtracks", 0),
                    "temperature": run.get("temperature", 1.0),
                    "scorers": run.get("scorers", True), "budget": run.get("budget"),
                    "time_limit_s": run.get("time_limit_s"), "seeds": run.get("seeds"),
                    "command": run.get("command"),
                    "generic_runs_from": run.get("generic_runs_from"), "run": run or None}
        out.append(with_settings(row, settings, run.get("date"),
                                 platform_machine(run.get("machine")),
                                 run.get("checkpoint_note")))
    return out


def composition_command(row: dict, s: dict) -> str:
    seeds = s["seeds"]
    argv = ["--tasks", row["task"], "--modes", row["mode"], "--seeds", str(len(seeds)),
            "--first-seed", str(min(seeds)), "--budget", str(s["budget"]),
            "--time-limit", f"{s['time_limit_s']:g}", "--particles", str(s["particles"])]
    for k in ("first_batch", "survivors"):
        if s[k] is not None:
            argv += [f"--{k.replace('_', '-')}", str(s[k])]
    if s["backtracks"]:
        argv += ["--backtracks", str(s["backtracks"])]
    if not s["scorers"]:
        argv.append("--no-scorers")
    return shlex.join(["python", "benchmarks/composition.py", *argv])


def fold_composition(name: str, data: list) -> list[dict]:
    h, out = data[0]["header"], []
    note = None if h.get("note") == COMPOSITION_BOILERPLATE else h.get("note")
    for row in data[1:]:
        run = row.get("run") or {"date": h.get("date"), "budget": h["config"]["budget"],
                                 "time_limit_s": h["config"]["time_limit_s"],
                                 "seeds": row.get("n_seeds")}
        settings = {"budget": run["budget"], "time_limit_s": run["time_limit_s"],
                    "particles": run.get("particles", 32), "first_batch": run.get("first_batch"),
                    "survivors": run.get("survivors"), "backtracks": run.get("backtracks", 0),
                    "scorers": run.get("scorers", True),
                    # a description naming the shipped folder was the shipped checkpoint then
                    "checkpoints": {m: d for m, d in run.get("checkpoints", {}).items()
                                    if not d.startswith("learn/checkpoints/")},
                    "seeds": sorted(r["seed"] for r in row["runs"])}
        if row["mode"] == "basis":
            settings["basis_max_skeleton_length"] = h.get("basis_max_skeleton_length")
        settings["command"] = composition_command(row, settings)
        # the header's machine is its last run's: only rows measured that day are known to be
        machine = platform_machine(h.get("machine")) if run.get("date") == h.get("date") else None
        out.append(with_settings(row, settings, run.get("date"), machine, note))
    return out


def fold_rollout_throughput(name: str, data: list) -> list[dict]:
    h = data[0]
    settings = {k: h.get(k) for k in ("quick", "mjx_chunk", "mjx_max_batch", "mjx_batching",
                                      "devices")}
    settings["command"] = shlex.join(
        ["python", "benchmarks/rollout_throughput.py", *(["--quick"] if h.get("quick") else []),
         "--mjx-chunk", str(h.get("mjx_chunk")), "--mjx-max-batch", str(h.get("mjx_max_batch"))])
    settings["run_total_s"] = h.get("total_s")
    machine = {"platform": h.get("machine"), "cores": h.get("cpus"), "python": h.get("python"),
               "jax": h.get("jax"), "mujoco": h.get("mujoco")}
    return [with_settings(r, settings, h.get("date"), machine, None) for r in data[1:]]


def fold_samplers(name: str, data: dict) -> list[dict]:
    m = data.get("machine", {})
    machine = {"platform": m.get("platform"), "cores": m.get("cpus"), "jax": m.get("jax"),
               "device": m.get("backend")}
    batch = data.get("batch", {})
    common = {"run_total_s": data.get("total_s"),
              "command": "python benchmarks/samplers.py" + (" --quick" if batch.get("reps") == 2
                                                            else "")}
    found = [{"measure": "sampler", "sampler": kind, **case, **batch}
             for kind, cases in data.get("samplers", {}).items() for case in cases]
    if "ik" in data:
        found.append({"measure": "ik", **data["ik"]})
    birrt = data.get("birrt", {})
    found += [{"measure": "birrt", "env": env, **v, "time_budget_s": birrt.get("time_budget_s")}
              for env, v in birrt.get("per_env", {}).items()]
    return [with_settings(r, common, None, machine, None) for r in found]


def fold_placement_decode(name: str, data: dict) -> list[dict]:
    h = data["header"]
    settings = {k: h.get(k) for k in ("draws_per_state", "states", "repeats", "command")}
    return [with_settings(r, settings, h.get("date"), platform_machine(h.get("machine")), None)
            for r in data["rows"]]


def with_settings(row: dict, settings: dict, date, machine, note) -> dict:
    """The old row, its settings added where it lacks them, and what is known of where and
    when it was measured (completed by :func:`fold`)."""
    out = dict(row)
    for k, v in settings.items():
        out.setdefault(k, v)
    if note:
        out["note"] = note
    out["date"], out["machine"] = date, machine
    return out


FOLDERS = {"planning": fold_planning, "learned_vs_generic": fold_learned_vs_generic,
           "composition": fold_composition, "rollout_throughput": fold_rollout_throughput,
           "samplers": fold_samplers, "placement_decode": fold_placement_decode}


def scrubbed(value):
    """``value`` with every string in it rid of numbered work-period labels (the old files'
    notes named the work period that measured them; the repository does not)."""
    if isinstance(value, str):
        return scrub(value)
    if isinstance(value, dict):
        return {k: scrubbed(v) for k, v in value.items()}
    if isinstance(value, list):
        return [scrubbed(v) for v in value]
    return value


def fold() -> dict[str, list[dict]]:
    """Every old file's rows, by benchmark, in the order measured."""
    logs: dict[str, list[tuple]] = {b: [] for b in FOLDERS}
    for name in legacy_files():
        stem = Path(name).stem
        bench = benchmark_of(stem)
        commit, committed = provenance(name)
        for i, row in enumerate(FOLDERS[bench](name, load(name))):
            row = scrubbed(row)
            row.update(variant=stem, source=name, commit=None, recorded_in_commit=commit,
                       run_started=None)
            row["date"] = row["date"] or committed
            logs[bench].append(((row["date"][:10], committed, name, i), row))
    return {b: [r for _, r in sorted(found, key=lambda x: x[0])] for b, found in logs.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--force", action="store_true", help="rewrite logs that exist")
    args = p.parse_args(argv)
    folded = fold()
    there = [rows.RESULTS / f"{b}.jsonl" for b in folded if (rows.RESULTS / f"{b}.jsonl").exists()]
    if there and not args.force:
        p.error(f"{', '.join(map(str, there))} exist (--force rewrites them)")
    for bench, found in folded.items():
        path = rows.RESULTS / f"{bench}.jsonl"
        path.unlink(missing_ok=True)
        for row in found:
            rows.append(path, row)
        print(f"{path}: {len(found)} rows from {len({r['source'] for r in found})} files")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
