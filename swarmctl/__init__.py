"""swarmctl: experiments in broadcast control of self-propelled micro-robot swarms.

Array convention for the whole package: positions and thrust vectors are
``(n_agents, d)`` with ``d = 3`` (or 2 for the planar model), one row per agent;
batches are ``(runs, n_agents, d)`` and time series ``(steps, n_agents, d)``.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("swarmctl")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
