"""Outputs at the edge: Parquet tables, Rerun recordings and the manifest.

Nothing under ``swarmctl`` outside this package (and the CLI) writes files; the
simulation hands :class:`swarmctl.simulate.RunResult` objects here.
"""
