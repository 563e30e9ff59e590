"""Outputs at the edge: Parquet tables, the results store, Rerun recordings and the manifest.

Nothing under ``swarmctl`` below this layer writes files; the simulation hands
:class:`swarmctl.sim.loop.RunResult` objects here.
"""
