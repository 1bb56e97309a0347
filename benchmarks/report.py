"""Rebuild ``docs/results.md``, its plots and README.md's results at a glance from the logs.

    python -m benchmarks.report            # writes docs/results.md, docs/figures/*.png, README
    python -m benchmarks.report --check    # exit 1 where any of them differs from the disk

Per benchmark, the tables hold the latest row (the last appended: logs are in the order
measured) of every distinct setting: the main line first (rows without a ``variant``, or folded
from the benchmark's own old file), then the variants (rows folded from the old per-variant
files, or run with ``--variant``), leaving out variant rows whose runs a main-line row holds
too. Each table names its rows' commits and machines and the command of every row.
Learned-vs-generic ratios and their 90% intervals are computed here from the rows' runs with
``learn.evaluate.against_generic``, so that every row, old or new, is counted the same way.
Nothing of the report's own run (time, host) enters the output, so ``--check`` can compare.
README.md's text between the lines ``<!-- results-at-a-glance:begin -->`` and
``<!-- results-at-a-glance:end -->`` is rewritten; without them the README is left alone, with
a warning.
"""

from __future__ import annotations

import argparse
import ast
import json
import re
import shlex
import statistics
import sys
from pathlib import Path

try:
    from benchmarks import novel_objects, plots, rows
except ModuleNotFoundError:  # run as a file
    import novel_objects
    import plots
    import rows

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BENCHES = ("planning", "learned_vs_generic", "composition", "rollout_throughput",
           "rollout_pieces", "samplers", "placement_decode", "solve_profile", "novel_objects",
           "scaling")
TITLES = {"planning": "Planning", "learned_vs_generic": "Learned vs generic samplers",
          "composition": "Composition", "rollout_throughput": "Rollout throughput",
          "rollout_pieces": "Rollouts in pieces",
          "samplers": "Samplers, IK and BiRRT", "placement_decode": "Placement decoding",
          "solve_profile": "Where a solve's time goes",
          "novel_objects": "Objects no training saw",
          "scaling": "Sweeps on Ray workers"}
BEGIN, END = "<!-- results-at-a-glance:begin -->", "<!-- results-at-a-glance:end -->"


# ------------------------------------------------------------------------------ helpers


SESSION = r"sessions?[- ]\d+(?:-\d+)?(?:'s)?"


def scrub(text: str) -> str:
    """Free text as rendered: no phrases naming a numbered work period."""
    text = re.sub(rf"\b(?:before|until) {SESSION}", "earlier", text, flags=re.I)
    text = re.sub(rf"\bthe {SESSION}(?= [a-z])", "the earlier", text, flags=re.I)
    text = re.sub(rf",?\s*\b(?:since |in |after |of |from )?(?:the )?{SESSION}", "", text,
                  flags=re.I)
    return re.sub(r"\(\s*[,;]?\s*\)", "", text).strip(" ,;:")


def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int) or (isinstance(v, float) and v.is_integer() and abs(v) >= 1):
        return f"{int(v):,}"
    if isinstance(v, float):
        a = abs(v)
        if a >= 1000:
            return f"{v:,.0f}"
        if a >= 100:
            return f"{v:,.1f}".removesuffix(".0")
        return f"{v:.1f}" if a >= 10 else f"{v:.3g}"
    return scrub(str(v))


def solved(runs: list[dict]) -> str:
    return f"{sum(bool(r['success']) for r in runs)}/{len(runs)}"


def interval(iv) -> str:
    return "-" if not iv else f"{fmt(iv[0])}-{fmt(iv[1])}"


def variant_of(row: dict, bench: str) -> str | None:
    return rows.line(row, bench)


def latest_per(found: list[dict], key) -> list[dict]:
    """The last row of every distinct ``key(row)``, in the order of their first rows."""
    out: dict[str, dict] = {}
    for r in found:
        out[json.dumps(key(r), sort_keys=True, default=str)] = r
    return list(out.values())


_COMPARED: dict[str, dict | None] = {}


def compare(generic: list[dict], learned: list[dict]) -> dict | None:
    """learn.evaluate's comparison of the same instances, or None where they do not pair."""
    from learn.evaluate import against_generic  # heavy (jax): only when a table needs it

    if not generic or len(generic) != len(learned):
        return None
    key = json.dumps([[r["samples"], bool(r["success"])] for r in (*generic, *learned)])
    if key not in _COMPARED:  # the tables, the glance and the plots ask for the same ones
        _COMPARED[key] = against_generic(generic, learned)
    return _COMPARED[key]


def search(r: dict, default_particles: int) -> str:
    """How a row searched, in words (what its setting differs in)."""
    parts = [f"{r.get('particles') or default_particles} a round"]
    if r.get("first_batch") is not None:
        parts.append(f"first batch {r['first_batch']}")
    if r.get("survivors") is not None:
        parts.append(f"{r['survivors']} survivors")
    if r.get("backtracks"):
        parts.append(f"{r['backtracks']} backtracks")
    if r.get("temperature") not in (None, 1, 1.0):
        parts.append(f"temperature {fmt(r['temperature'])}")
    if r.get("scorers") is False:
        parts.append("no scorers")
    if r.get("checkpoint"):
        parts.append(f"checkpoint {r['checkpoint']}")
    for mech, ck in sorted((r.get("checkpoints") or {}).items()):
        parts.append(f"{mech} checkpoint: {ck}")
    return scrub(", ".join(parts))


def describe_machine(m: dict | None) -> str:
    if not m:
        return "not recorded"
    if m.get("cpu"):
        s = f"{m.get('cores')} cores, {m['cpu']}"
        s += f", {fmt(m['memory_gib'])} GiB" if m.get("memory_gib") else ""
        return s + (f", {m['device']}" if m.get("device") else "")
    s = m.get("platform") or "platform not recorded"
    return s + (f", {m['cores']} cores" if m.get("cores") else "")


def command_of(row: dict, bench: str) -> str | None:
    """The row's command line to rerun it: without ``--out`` (rows now go to the log) and
    ``--append`` (the log always appends); a reused file of generic runs is the log."""
    if not row.get("command"):
        return None
    argv, out, skip = shlex.split(row["command"]), [], False
    for i, a in enumerate(argv):
        if skip:
            skip = False
        elif a == "--out":
            skip = True
        elif a != "--append":
            out.append(a)
            if a == "--reuse-generic" and i + 1 < len(argv):
                out.append(f"benchmarks/results/{bench}.jsonl")
                skip = True
    return scrub(shlex.join(out))


class Table:
    """A Markdown table whose rows name their commands by footnote, with its provenance."""

    def __init__(self, bench: str, head: list[str]):
        self.bench, self.head, self.body, self.rows, self.commands = bench, head, [], [], []
        self.intro = ""

    def add(self, row: dict, cells: list, members: list[dict] | None = None) -> None:
        """A table row of ``row`` (and of ``members``, the rows it sums up, if several)."""
        cmd = command_of(row, self.bench)
        note = "-"
        if cmd:
            if cmd not in self.commands:
                self.commands.append(cmd)
            note = f"[{self.commands.index(cmd) + 1}]"
        self.rows += members or [row]
        self.body.append([fmt(c) if not isinstance(c, str) else scrub(c) for c in cells]
                         + [fmt((row.get("date") or "")[:10]), note])

    def render(self) -> str:
        if not self.body:
            return "No rows.\n"
        head = self.head + ["date", "cmd"]
        lines = [self.intro] if self.intro else []
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(c.replace("|", "/") for c in b) + " |" for b in self.body]
        lines += ["", provenance(self.rows), ""]
        lines += [f"[{i}] `{c}`  " for i, c in enumerate(self.commands, 1)]
        return "\n".join(lines).rstrip() + "\n"


def provenance(found: list[dict]) -> str:
    commits = sorted({r["commit"] for r in found if r.get("commit")})
    folded = sorted({r["recorded_in_commit"] for r in found
                     if not r.get("commit") and r.get("recorded_in_commit")})
    unknown = sum(1 for r in found if not r.get("commit") and not r.get("recorded_in_commit"))
    parts = []
    if commits:
        parts.append("Measured at commit " + ", ".join(f"`{c}`" for c in commits) + ".")
    if folded:
        parts.append("Rows folded from the old result files carry no commit of their own; "
                     "the commits that recorded them: "
                     + ", ".join(f"`{c}`" for c in folded) + ".")
    if unknown:
        parts.append(f"{unknown} rows name no commit.")
    machines = sorted({describe_machine(r.get("machine")) for r in found})
    parts.append("Machines: " + "; ".join(scrub(m) for m in machines) + ".")
    return " ".join(parts)


# ------------------------------------------------------------------------------ benchmarks


def planning_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    def key(r):
        return r["env"], r["obj"], r["mode"], variant_of(r, bench)

    def order(r):
        return variant_of(r, bench) or "", r["env"], r["obj"], r["mode"]

    head = ["env", "object", "mode", "solved", "median samples", "p90 samples",
            "median wall s", "sequential solved", "sequential median wall s", "time limit s"]
    picked = sorted(latest_per(found, key), key=order)
    main = [r for r in picked if variant_of(r, bench) is None]
    figures = {"planning_samplers.png": plots.planning_samplers(main)} if main else {}

    def cells(r):
        seq = r.get("sequential_runs")
        return [r["env"], r["obj"], r["mode"], solved(r["runs"]), r.get("median_samples"),
                r.get("p90_samples"), r.get("median_wall_s"), solved(seq) if seq else "-",
                (r.get("sequential") or {}).get("median_wall_s"), r.get("time_limit_s")]

    return split_tables(bench, picked, head, cells, lambda r: r["runs"]), figures


def lvg_key(r: dict, bench: str) -> tuple:
    return (r["mechanism"], r["split"], r.get("particles"), r.get("first_batch"),
            r.get("survivors"), r.get("backtracks") or 0,
            1.0 if r.get("temperature") is None else r["temperature"],
            r.get("scorers") is not False, r.get("checkpoint"), variant_of(r, bench))


def lvg_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    def order(r):
        return (variant_of(r, bench) or "", r["mechanism"], r["split"] != "held_out_seeds",
                r["split"], search(r, 8))

    head = ["mechanism", "split", "search", "instances", "generic solved", "learned solved",
            "generic median, at least", "learned median, at most", "fewer, at least",
            "90% interval", "one at a time, generic / learned", "floor", "at floor"]
    picked = sorted(latest_per(found, lambda r: lvg_key(r, bench)), key=order)

    def cells(r):
        c = compare(r["generic_runs"], r["learned_runs"]) or {}
        return [r["mechanism"], r["split"].replace("held_out_", "held-out "), search(r, 8),
                len(r["learned_runs"]), solved(r["generic_runs"]), solved(r["learned_runs"]),
                c.get("generic_median_at_least"), c.get("learned_median_at_most"),
                c.get("fewer_at_least"), interval(c.get("fewer_interval_90")),
                f"{fmt(r.get('generic_one_at_a_time'))} / {fmt(r.get('learned_one_at_a_time'))}",
                r.get("floor_samples"), r.get("fewer_at_floor")]

    glance = glance_mechanisms(found, bench)
    figures = ({"learned_vs_generic_samplers.png": plots.learned_vs_generic_samplers(glance)}
               if glance else {})
    return split_tables(bench, picked, head, cells,
                        lambda r: (r["generic_runs"], r["learned_runs"])), figures


def composition_search_key(r: dict) -> tuple:
    return (r["task"], r.get("particles") or 32, r.get("first_batch"), r.get("survivors"),
            r.get("backtracks") or 0)


def composition_vs(r: dict, found: list[dict], bench: str):
    """(generic row, the comparison on the seeds both ran) for a learned row: the latest
    generic row of its task searched the same way, of its own variant, else of the main line."""
    if r["mode"] != "learned":
        return None, None
    for line in dict.fromkeys((variant_of(r, bench), None)):
        for g in reversed(found):
            if (g["mode"] == "generic" and variant_of(g, bench) == line
                    and composition_search_key(g) == composition_search_key(r)):
                by_seed = {x["seed"]: x for x in g["runs"]}
                learned = [x for x in r["runs"] if x["seed"] in by_seed]
                base = [by_seed[x["seed"]] for x in learned]
                return g, (compare(base, learned) or {}) | {"paired": (base, learned)}
    return None, None


def composition_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    def key(r):
        return (r["task"], r["mode"], *composition_search_key(r)[1:], r.get("scorers") is not False,
                r.get("checkpoints") or {}, variant_of(r, bench))

    modes = {"basis": 0, "generic": 1, "learned": 2}

    def order(r):
        return variant_of(r, bench) or "", r["task"], modes.get(r["mode"], 3), search(r, 32)

    head = ["task", "mode", "search", "seeds", "solved", "median samples", "median wall s",
            "median skeletons tried", "budget", "vs generic: seeds", "fewer, at least",
            "90% interval"]
    picked = sorted(latest_per(found, key), key=order)

    def cells(r):
        g, c = composition_vs(r, found, bench)
        c = c or {}
        seeds = [x["seed"] for x in r["runs"]]
        return [r["task"], r["mode"], search(r, 32), seed_range(seeds), solved(r["runs"]),
                r.get("median_samples"), r.get("median_wall_s"),
                r.get("median_skeletons_tried"), r.get("budget"),
                seed_range([x["seed"] for x in c["paired"][1]]) if c else "-",
                c.get("fewer_at_least"), interval(c.get("fewer_interval_90"))]

    glance = glance_composites(found, bench)
    figures = ({"composition_samples.png": plots.composition_samples(
        [(r["task"], *c["paired"]) for r, _, c in glance])} if glance else {})
    return split_tables(bench, picked, head, cells, lambda r: r["runs"]), figures


def seed_range(seeds: list[int]) -> str:
    if not seeds:
        return "-"
    s = sorted(seeds)
    if s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}-{s[-1]}" if len(s) > 1 else str(s[0])
    return ", ".join(map(str, s))


def run_of(r: dict) -> tuple:
    """Which run measured a row (folded rows: their file's commit, day and command)."""
    if r.get("run_started"):
        return (r["run_started"],)
    return r.get("recorded_in_commit") or "", r.get("date", "")[:10], r.get("command") or ""


def rollout_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    """Rollouts per second per batch size (a row per environment, backend, collision model
    and run), and the fresh-process compile rows of ``--cache-test``."""
    cache_rows = [r for r in found if r.get("measure") == "cache"]
    found = [r for r in found if "batch" in r]

    def backend(r: dict) -> str:
        model = r.get("collision_model")
        return r["backend"] + (f" ({model} collisions)" if model and r["backend"] == "mjx"
                               else "")

    def jax_of(r: dict) -> str | None:  # rows of two jax versions are not one measurement
        return (r.get("machine") or {}).get("jax")

    picked = latest_per(found, lambda r: (r["env"], backend(r), r["batch"],
                                          r.get("mjx_chunk"), variant_of(r, bench), jax_of(r)))
    batches = sorted({r["batch"] for r in picked})
    groups: dict[tuple, list[dict]] = {}  # a table row per environment, backend and run
    for r in picked:
        groups.setdefault((variant_of(r, bench) or "", r["env"], backend(r), jax_of(r) or "",
                           run_of(r)), []).append(r)
    t = Table(bench, ["env", "backend", "jax", *[f"rollouts/s, batch {b}" for b in batches],
                      "steps/s, largest batch", "compile s, cold / warm", "peak RSS MB"])
    for (_, env, name, jax_v, _), rs in sorted(groups.items()):
        by = {r["batch"]: r for r in rs}
        big = by[max(by)]
        comp = big.get("compile_s")
        comp = (f"{fmt(comp.get('cold'))} / {fmt(comp.get('warm'))}" if isinstance(comp, dict)
                else "-")
        t.add(big, [env, name, jax_v or None, *[(by[b]["rollouts_per_s"] if b in by else None)
                                 for b in batches],
                    big.get("steps_per_s"), comp, max(r.get("peak_rss_mb") or 0 for r in rs)],
              members=rs)
    tables = [("Rollouts per second per batch size", t)]
    if cache_rows:
        c = Table(bench, ["env", "backend", "jax", "cache", "compile s", "process s"])
        for r in latest_per(cache_rows, lambda r: (r["env"], backend(r), r["cache"],
                                                   variant_of(r, bench), jax_of(r))):
            c.add(r, [r["env"], backend(r), jax_of(r), r["cache"], r.get("compile_s"),
                      r.get("process_s")])
        c.intro = ("A fresh process's MJX rollout compile, with the persistent cache empty "
                   "(cold) and filled by the process before (warm).\n")
        tables.append(("MJX compile in a fresh process", c))
    main_line = [r for r in picked if not variant_of(r, bench)]  # one run per line, no mixes
    figures = ({"rollout_throughput.png": plots.rollout_throughput(main_line)} if main_line
               else {})
    return tables, figures


def sampler_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    picked = latest_per(found, lambda r: (r["measure"], r.get("sampler"), r.get("case"),
                                      r.get("env"), variant_of(r, bench)))
    s = Table(bench, ["sampler", "case", "candidates/s", "valid fraction", "first call s"])
    for r in sorted((r for r in picked if r["measure"] == "sampler"),
                    key=lambda r: (r["sampler"], r["case"])):
        s.add(r, [r["sampler"], r["case"], r["candidates_per_s"], r["valid_fraction"],
                  r["first_call_s"]])
    ik = Table(bench, ["IK", "targets", "solves/s", "solved fraction", "restarts",
                       "iterations", "first call s"])
    for r in (r for r in picked if r["measure"] == "ik"):
        for name in ("seed_first", "all_restarts"):
            k = r[name]
            ik.add(r, [name.replace("_", " "), r["targets"], k["solves_per_s"],
                       k["solved_fraction"], k["restarts"], k["iterations"], k["first_call_s"]])
    b = Table(bench, ["env", "queries", "solved", "straight line", "median ms", "p90 ms",
                      "max ms", "time budget s"])
    for r in sorted((r for r in picked if r["measure"] == "birrt"), key=lambda r: r["env"]):
        b.add(r, [r["env"], r["queries"], r["solved"], r["straight_line"],
                  1e3 * r["median_s"], 1e3 * r["p90_s"], 1e3 * r["max_s"], r["time_budget_s"]])
    return [("Generic samplers", s), ("Batched IK", ik), ("BiRRT", b)], {}


def placement_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    picked = latest_per(found, lambda r: (r["env"], r["held"], r["support"], variant_of(r, bench)))
    t = Table(bench, ["env", "held", "support", "draws", "trimmed ms", "padded ms", "speedup",
                      "valid", "validity agrees", "max dz mm"])
    for r in picked:
        t.add(r, [r["env"], r["held"], r["support"], r["draws"], r["trimmed_ms"],
                  r["padded_ms"], r["speedup"], r["valid"], r["validity_agrees"],
                  r["dz_max_mm"]])
    return [("Trimmed against padded face planes", t)], {}


def split_tables(bench, picked, head, cells, measured) -> list:
    """A main-line table and a variants table; a variant row measuring what a main-line row
    holds (the same runs) is counted, not repeated."""
    main, variants = Table(bench, head), Table(bench, ["variant", *head])
    held = set()
    for r in picked:
        if variant_of(r, bench) is None:
            main.add(r, cells(r))
            held.add(json.dumps(measured(r), sort_keys=True))
    repeated = 0
    for r in picked:
        if variant_of(r, bench) is not None:
            if json.dumps(measured(r), sort_keys=True) in held:
                repeated += 1
            else:
                variants.add(r, [variant_of(r, bench), *cells(r)])
    tables = [("Main line", main)]
    if variants.body or repeated:
        variants.intro = (f"{repeated} more variant rows hold the same runs as a main-line row "
                          "and are not repeated.\n" if repeated else "")
        tables.append(("Variants", variants))
    return tables


PROFILE_PHASES = ("wall_s", "planner_s", "physics_s", "sample_s", "ik_s", "path_s",
                  "effects_s", "compile_s", "render_s", "pipeline_efficiency")


def profile_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    """Medians per task, sampler and process over the latest run of each."""
    groups: dict[tuple, list[dict]] = {}
    for r in found:
        groups.setdefault((r["task"], r["sampler"], r["process"], variant_of(r, bench)),
                          []).append(r)
    t = Table(bench, ["task", "sampler", "process", "solved", "median samples",
                      *(f"median {c[:-2] if c.endswith('_s') else 'efficiency'}"
                        + (" s" if c.endswith("_s") else "") for c in PROFILE_PHASES)])
    for key in sorted(groups, key=lambda k: (k[0], k[1], k[2] != "cold", k[3] or "")):
        rs = groups[key]
        latest = [r for r in rs if r.get("run_started") == rs[-1].get("run_started")]
        med = [statistics.median([r[c] for r in latest if r.get(c) is not None] or [None])
               if any(r.get(c) is not None for r in latest) else None
               for c in ("samples", *PROFILE_PHASES)]
        t.add(latest[-1], [key[0], key[1], key[2],
                           f"{sum(r['solved'] for r in latest)}/{len(latest)}", *med], latest)
    t.intro = ("`cold`: a fresh `mjx-tamp solve` process, launch to exit; `warm`: the same "
               "solve in a process that has solved the task before. compile overlaps the "
               "phases before it (JAX traces and compiles inside them); efficiency is physics "
               "over planner.\n")
    return [("Medians per task, sampler and process", t)], {}


def novel_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    """Per task, checkpoint and settings, the learned runs against the generic runs of the same
    instances and search settings (:func:`novel_objects.table`), those of the same variant
    where it has them, else the main line's (a variant that changed only the checkpoint), else
    another variant's at the same settings."""
    def setting(r: dict) -> str:
        return search({**r, "checkpoint": None}, 8)

    generic: dict[tuple, dict] = {}
    learned: dict[tuple, dict] = {}
    for r in found:  # the latest row of each solve
        if r["sampler"] == "generic":
            group = (r["task"], variant_of(r, bench), setting(r))
            generic.setdefault(group, {})[novel_objects.key(r)] = r
        else:
            group = (r["task"], variant_of(r, bench), search(r, 8), setting(r))
            learned.setdefault(group, {})[novel_objects.key(r)] = r
    t = Table(bench, ["task", "search", "objects", "instances",
                      "solved learned", "solved generic", "median samples L / G",
                      "x fewer samples [90%]", "median wall s L / G", "x faster [90%]"])
    for key in sorted(learned, key=lambda k: tuple(str(x) for x in k)):
        # the generic runs of the same run (variant), else the main line's, else those of any
        # variant at the same settings (generic samplers use no checkpoint)
        pool = (generic.get((key[0], key[1], key[3])) or generic.get((key[0], None, key[3]))
                or next((g for (task, _, st), g in sorted(generic.items(), key=str)
                         if task == key[0] and st == key[3]), {}))
        runs = [*learned[key].values(), *pool.values()]
        for s in novel_objects.table(runs):
            cells = [key[0] + (f" ({key[1]})" if key[1] else ""), key[2], s["objects"],
                     s["instances"], s["learned_solved"], s["generic_solved"]]
            for m in ("samples", "wall_s"):
                r = s[m]
                cells += [f"{fmt(r['learned_median'])} / {fmt(r['generic_median'])}",
                          f"{fmt(r['ratio'])} {interval(r['interval_90'])}".strip()]
            t.add(list(learned[key].values())[-1], cells, runs)
    t.intro = ("Unsolved learned runs count as unsolved in the medians (a median that is "
               "unsolved reads -); generic's unsolved runs count at their samples and time "
               "when cut off, so its medians are lower bounds.\n")
    return [("Learned against generic on the held-out suite", t)], {}


def scaling_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    """One table row per worker count of each run, in the order run."""
    t = Table(bench, ["run started", "workers", "tasks", "solved", "wall s", "speedup",
                      "median s a task", "Ray start-up s", "Ray s a task", "same rows",
                      "load before / after"])
    for r in found:
        t.add(r, [(r.get("run_started") or "")[:16], r["workers"], r["tasks"], r.get("solved"),
                  r["wall_s"], r.get("speedup"), r.get("per_task_s"), r.get("ray_startup_s"),
                  r.get("ray_overhead_per_task_s"), r.get("same_rows_as_first"),
                  f"{fmt(r.get('load_avg_1min_before'))} / {fmt(r.get('load_avg_1min_after'))}"])
    t.intro = ("The same sweep on 1 and on 2 workers, side by side in one run; the load "
               "average says what else the machine was running.\n")
    return [("One sweep on 1 and 2 workers", t)], {}


def pieces_tables(found: list[dict], bench: str) -> tuple[list, dict]:
    """Per task and sampler, the latest run's seeds summed: wall and steps of one piece against
    pieces, with the outcome agreement."""
    groups: dict[tuple, list[dict]] = {}
    for r in found:
        groups.setdefault((r["task"], r["sampler"], variant_of(r, bench)), []).append(r)
    t = Table(bench, ["task", "sampler", "seeds", "calls", "samples", "one piece s", "pieces s",
                      "speedup", "steps ratio", "reasons agree", "end diff > 1e-6"])
    for key in sorted(groups, key=lambda k: (k[0], k[1], k[2] or "")):
        rs = groups[key]
        latest = [r for r in rs if r.get("run_started") == rs[-1].get("run_started")]
        one, pieces = sum(r["one_piece_s"] for r in latest), sum(r["pieces_s"] for r in latest)
        steps = sum(r["one_piece_steps"] for r in latest) / max(
            sum(r["pieces_steps"] for r in latest), 1)
        n = sum(r["samples"] for r in latest)
        t.add(latest[-1], [key[0], key[1], seed_range([r["seed"] for r in latest]),
                           sum(r["calls"] for r in latest), n, round(one, 2), round(pieces, 2),
                           round(one / pieces, 2) if pieces else None, round(steps, 2),
                           round(sum(r["reasons_agree"] * r["samples"] for r in latest) / n, 4),
                           round(sum(r["end_diff_over_1e6"] * r["samples"] for r in latest)
                                 / n, 4)], latest)
    t.intro = ("The same calls rolled out both ways in one process, alternating; wall times are "
               "medians over the repeats, summed over seeds.\n")
    return [("One piece against pieces", t)], {}


TABLES = {"planning": planning_tables, "learned_vs_generic": lvg_tables,
          "composition": composition_tables, "rollout_throughput": rollout_tables,
          "rollout_pieces": pieces_tables,
          "samplers": sampler_tables, "placement_decode": placement_tables,
          "solve_profile": profile_tables, "novel_objects": novel_tables,
          "scaling": scaling_tables}


# ------------------------------------------------------------------------------ at a glance


def glance_mechanisms(found: list[dict], bench: str) -> list[dict]:
    """Per mechanism, its held-out-seeds comparison over the most instances (the latest of
    those), ablations (no scorers, another temperature, another checkpoint) left out."""
    best: dict[str, tuple] = {}
    for i, r in enumerate(found):
        if (r["split"] != "held_out_seeds" or r.get("scorers") is False or r.get("checkpoint")
                or r.get("temperature") not in (None, 1, 1.0)):
            continue
        rank = (len(r["learned_runs"]), i)
        if r["mechanism"] not in best or rank > best[r["mechanism"]][0]:
            best[r["mechanism"]] = (rank, r)
    return [best[m][1] for m in sorted(best)]


def glance_composites(found: list[dict], bench: str) -> list[tuple]:
    """Per composite task, (learned row, generic row, comparison) over the most seeds both ran
    (the latest of those), with the shipped checkpoints and their scorers."""
    best: dict[str, tuple] = {}
    for i, r in enumerate(found):
        if r["mode"] != "learned" or r.get("scorers") is False or r.get("checkpoints"):
            continue
        g, c = composition_vs(r, found, bench)
        if not c or not c["paired"][0]:
            continue
        rank = (len(c["paired"][0]), i)
        if r["task"] not in best or rank > best[r["task"]][0]:
            best[r["task"]] = (rank, (r, g, c))
    return [best[t][1] for t in sorted(best)]


def glance(logs: dict[str, list[dict]]) -> str:
    head = ["mechanism or task", "searched", "instances", "solved, generic", "solved, learned",
            "median samples, generic (at least)", "median samples, learned (at most)",
            "fewer samples, at least (90% interval)", "log"]
    body = []

    def log(bench, r):
        v = variant_of(r, bench)
        return f"`benchmarks/results/{bench}.jsonl`" + (f", variant `{v}`" if v else "")

    for r in glance_mechanisms(logs.get("learned_vs_generic", []), "learned_vs_generic"):
        c = compare(r["generic_runs"], r["learned_runs"]) or {}
        body.append([r["mechanism"], search(r, 8) + ", held-out seeds", len(r["learned_runs"]),
                     solved(r["generic_runs"]), solved(r["learned_runs"]),
                     c.get("generic_median_at_least"), c.get("learned_median_at_most"),
                     c.get("fewer_at_least"), c.get("fewer_interval_90"),
                     log("learned_vs_generic", r)])
    for r, _, c in glance_composites(logs.get("composition", []), "composition"):
        base, learned = c["paired"]
        seeds = seed_range([x["seed"] for x in learned])
        body.append([r["task"], search(r, 32) + f", seeds {seeds}",
                     len(learned), solved(base), solved(learned),
                     c.get("generic_median_at_least"), c.get("learned_median_at_most"),
                     c.get("fewer_at_least"), c.get("fewer_interval_90"),
                     log("composition", r)])
    lines = ["Generated by `python -m benchmarks.report` from the result logs (details: "
             "[docs/results.md](docs/results.md)). Per mechanism on held-out seeds and per "
             "composite task, the learned-vs-generic comparison over the most instances (the "
             "latest of those): medians over every instance, an unsolved generic one counted "
             "at the samples it had spent, an unsolved learned one as never finishing; their "
             "ratio, with its 90% paired bootstrap interval.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for b in body:
        b[7] = fmt(b[7]) + (f" ({interval(b[8])})" if b[8] else "")
        del b[8]
        lines.append("| " + " | ".join(c if isinstance(c, str) else fmt(c) for c in b) + " |")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ the report


def script_doc(bench: str, scripts: Path) -> tuple[str, list[str]]:
    """(the script docstring's first paragraph, its command lines)."""
    path = scripts / f"{bench}.py"
    doc = ast.get_docstring(ast.parse(path.read_text())) if path.exists() else ""
    doc = doc or ""
    para = " ".join(doc.split("\n\n")[0].split())
    cmds, lines = [], iter(doc.splitlines())
    for ln in lines:
        ln = ln.strip()
        if ln.startswith(("python ", ".venv/bin/python ")):
            while ln.endswith("\\"):  # a command continued on the next line
                ln = ln[:-1] + next(lines, "").strip()
            cmds.append(" ".join(ln.split("  #")[0].split()) + ("  #" + ln.split("  #", 1)[1]
                                                                 if "  #" in ln else ""))
    return scrub(para), [scrub(c) for c in cmds]


def render(results: Path, scripts: Path = HERE) -> tuple[str, dict[str, bytes], str]:
    """(docs/results.md, its figures by file name, the README's block) from the logs in
    ``results``."""
    logs = {b: rows.read(results / f"{b}.jsonl") for b in BENCHES}
    md = ["# Benchmark results", "",
          "Generated by `python -m benchmarks.report` from `benchmarks/results/*.jsonl`; do not "
          "edit by hand. What each benchmark measures and the fields of its rows: "
          "[benchmarks.md](benchmarks.md). Each table holds the latest row of every distinct "
          "setting; `cmd` names the command that reproduces a row (listed under its table).",
          ""]
    figures: dict[str, bytes] = {}
    for bench in BENCHES:
        found = logs[bench]
        para, cmds = script_doc(bench, scripts)
        md += [f"## {TITLES[bench]}", "", para, "",
               f"Log: `benchmarks/results/{bench}.jsonl`, {len(found)} rows. Script: "
               f"`benchmarks/{bench}.py`:", "", "```", *cmds, "```", ""]
        if not found:
            md += ["No rows yet.", ""]
            continue
        tables, figs = TABLES[bench](found, bench)
        for title, t in tables:
            md += [f"### {title}", "", t.render()]
        for name in sorted(figs):
            md += [f"![{name}](figures/{name})", ""]
        figures.update(figs)
    return "\n".join(md).rstrip() + "\n", figures, glance(logs)


def with_glance(readme: str, block: str) -> str | None:
    """``readme`` with the text between the marker lines replaced by ``block``; None without
    both markers."""
    i = readme.find(BEGIN)
    j = readme.find(END, i + len(BEGIN)) if i >= 0 else -1
    if i < 0 or j < 0:
        return None
    return readme[:i + len(BEGIN)] + "\n" + block + "\n" + readme[j:]


def outputs(results: Path, docs: Path, readme: Path) -> tuple[dict[Path, bytes], list[Path]]:
    """(every file the report writes with its bytes, stale figures to remove)."""
    md, figures, block = render(results)
    out = {docs / "results.md": md.encode()}
    out.update({docs / "figures" / n: b for n, b in figures.items()})
    if readme.exists():
        new = with_glance(readme.read_text(), block)
        if new is None:
            print(f"warning: {readme} has no {BEGIN} ... {END} lines: left alone",
                  file=sys.stderr)
        else:
            out[readme] = new.encode()
    stale = [p for p in sorted((docs / "figures").glob("*.png")) if p not in out]
    return out, stale


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 where a generated file differs from the disk")
    p.add_argument("--results", type=Path, default=rows.RESULTS, help="folder of the logs")
    p.add_argument("--docs", type=Path, default=REPO / "docs")
    p.add_argument("--readme", type=Path, default=REPO / "README.md")
    args = p.parse_args(argv)
    out, stale = outputs(args.results, args.docs, args.readme)
    if args.check:
        differ = [p for p, b in out.items() if not p.exists() or p.read_bytes() != b] + stale
        for path in differ:
            print(f"out of date: {path}", file=sys.stderr)
        if differ:
            print("run: python -m benchmarks.report", file=sys.stderr)
        return 1 if differ else 0
    for path, b in out.items():
        if not path.exists() or path.read_bytes() != b:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b)
            print(f"wrote {path}")
    for path in stale:
        path.unlink()
        print(f"removed {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
