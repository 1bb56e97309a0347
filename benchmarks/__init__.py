"""The benchmarks: scripts that append result rows to ``benchmarks/results/*.jsonl`` and the
report that turns those rows into ``docs/results.md`` (``python -m benchmarks.report``)."""
