"""The project's benchmarks and tuning records: scripts, not part of the installed package ``mcs``.

Run from the repository's root: ``python -m benchmarks.bench env|sb3|sb3-tune|train`` and
``python -m benchmarks.networks_bench``; each writes its report into ``book/results/`` (the
reproducibility page of the book quotes them).
"""
