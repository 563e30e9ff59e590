"""Benchmarks of the engine, measured side by side (``swarmctl bench``, docs/performance.md).

One module per benchmark (``step``, ``batch``, ``controllers``, ``lp``, ``sweep``, ``startup``);
``timing`` interleaves the candidates of a comparison, ``table`` holds the rows and
writes ``bench.md`` and ``bench.csv``, ``machine`` describes where they ran, and
``run`` ties them together. This layer sits above ``paper`` and below ``cli``.
"""
