"""The PNG plots of ``docs/results.md``, drawn from result rows (matplotlib, Agg backend).

Each function takes rows the report chose and returns the PNG's bytes, written without the
matplotlib version in its metadata, so the same rows give the same bytes and ``python -m
benchmarks.report --check`` can compare them.
"""

from __future__ import annotations

import io
import statistics


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    _plt().close(fig)
    return buf.getvalue()


def _median_drawn(runs: list[dict], sampler: str) -> float:
    v = [r.get("drawn", {}).get(sampler, 0) for r in runs if r["success"]]
    return statistics.median(v) if v else 0.0


def planning_samplers(rows: list[dict]) -> bytes:
    """Candidates each sampler drew to the first solution (median over solved seeds), one bar
    per environment, object and mode (like the seed paper's Fig. 9)."""
    plt = _plt()
    names = sorted({k for r in rows for k in r.get("drawn_median", {})})
    fig, ax = plt.subplots(figsize=(7, 0.28 * len(rows) + 1.2))
    labels = [f"{r['env']} {r['obj']} {r['mode']}" for r in rows]
    left = [0.0] * len(rows)
    for i, n in enumerate(names):
        v = [float(r.get("drawn_median", {}).get(n, 0)) for r in rows]
        ax.barh(labels, v, left=left, color=f"C{i % 10}", label=f"sampler {n}")
        left = [a + b for a, b in zip(left, v, strict=True)]
    ax.invert_yaxis()
    ax.set_xlabel("candidates drawn (median over solved seeds)")
    ax.set_title("Samples drawn per sampler to the first solution")
    ax.legend(loc="lower right")
    fig.tight_layout()
    return _png(fig)


def learned_vs_generic_samplers(rows: list[dict]) -> bytes:
    """Per mechanism, the candidates each sampler drew to the first solution (median over the
    solved instances), generic beside learned."""
    plt = _plt()
    cols = 3
    n_rows = max(1, -(-len(rows) // cols))
    fig, axes = plt.subplots(n_rows, cols, figsize=(3.2 * cols, 3.0 * n_rows), squeeze=False)
    for ax in axes.flat[len(rows):]:
        ax.axis("off")
    for ax, row in zip(axes.flat, rows, strict=False):
        runs = (row["generic_runs"], row["learned_runs"])
        names = sorted({k for side in runs for r in side for k in r.get("drawn", {})})
        for x, side in enumerate(runs):
            bottom = 0.0
            for i, n in enumerate(names):  # one colour per sampler in both bars
                v = _median_drawn(side, n)
                ax.bar(x, v, bottom=bottom, color=f"C{i % 10}", label=n if x == 0 else None)
                bottom += v
        ax.set_xticks([0, 1], ["generic", "learned"])
        ax.set_title(row["mechanism"], fontsize=10)
        ax.legend(fontsize=7)
    fig.supylabel("candidates drawn per sampler (median)")
    fig.tight_layout()
    return _png(fig)


def composition_samples(pairs: list[tuple[str, list[dict], list[dict]]]) -> bytes:
    """Per composite task, the samples of every seed both modes ran, generic and learned (an
    unsolved seed hollow, at what it had spent)."""
    plt = _plt()
    fig, axes = plt.subplots(1, max(1, len(pairs)), figsize=(3.6 * max(1, len(pairs)), 3.2),
                             squeeze=False)
    for ax, (task, generic, learned) in zip(axes.flat, pairs, strict=False):
        for side, label, colour, marker in ((generic, "generic", "C0", "o"),
                                            (learned, "learned", "C1", "s")):
            for solved in (True, False):
                pts = [(r["seed"], max(r["samples"], 1)) for r in side
                       if bool(r["success"]) == solved]
                if pts:
                    ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=marker,
                               facecolors=colour if solved else "none", edgecolors=colour,
                               label=label + ("" if solved else ", unsolved"))
        ax.set_yscale("log")
        ax.set_xlabel("seed")
        ax.set_title(task, fontsize=10)
        ax.legend(fontsize=7)
    axes.flat[0].set_ylabel("samples to the first solution")
    fig.tight_layout()
    return _png(fig)


def rollout_throughput(rows: list[dict]) -> bytes:
    """Rollouts per second against the batch size, per environment: native MuJoCo solid, MJX
    dashed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    envs = sorted({r["env"] for r in rows})
    for i, env in enumerate(envs):
        for backend, style in (("mujoco", "-"), ("mjx", "--")):
            pts = sorted((r["batch"], r["rollouts_per_s"]) for r in rows
                         if r["env"] == env and r["backend"] == backend)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], style, marker=".",
                        color=f"C{i % 10}", label=f"{env} {backend}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("batch (samples per call)")
    ax.set_ylabel("rollouts per second")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return _png(fig)
