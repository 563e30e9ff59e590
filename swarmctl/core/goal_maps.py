"""The linear maps C of the goals, applied in O(n) without forming C (``docs/goals.md``).

Every goal is ``V = 1/2 |C x - d|^2`` with ``x`` the positions ``(n_agents, d)`` read
agent-major. C is one of a few structured maps, each applied (``C x``) and transposed
(``C^T e``) in one pass over the agents; :meth:`GoalMap.dense` builds the
``(m, n d)`` matrix for the theory code that needs it, which only ever does so for small
swarms (ranks, the LP, the SDP). A dense C costs ``8 (n d)^2`` bytes: 7 GB at n = 10^4.

``apply_batch`` and ``adjoint_batch`` apply one map to a batch of swarms ``(runs, n_agents,
dim)`` (the Monte Carlo engine, ``docs/batching.md``); row ``b`` equals the one-swarm form of
row ``b`` to the bit, so a batched run reproduces its one-run twin exactly.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property

import numpy as np


class GoalMap(ABC):
    """A linear map from positions ``(n_agents, dim)`` to ``rows`` goal coordinates."""

    n_agents: int
    dim: int

    @property
    def rows(self) -> int:
        """m, the number of goal coordinates (by default one per coordinate of every agent)."""
        return self.n_agents * self.dim

    @abstractmethod
    def apply(self, x: np.ndarray) -> np.ndarray:
        """``C x`` for positions (or velocities) ``x`` of shape ``(n_agents, dim)``; ``(rows,)``."""

    @abstractmethod
    def adjoint(self, e: np.ndarray) -> np.ndarray:
        """``C^T e`` for ``e`` of shape ``(rows,)``, as ``(n_agents, dim)``."""

    @abstractmethod
    def dense(self) -> np.ndarray:
        """The matrix C, ``(rows, n_agents * dim)``. Quadratic in n: small swarms only."""

    #: True when ``|C x| = |x|`` for every x (the identity).
    isometry = False

    def rotation_invariant(self) -> bool:
        """True when ``|C (V R^T)|`` does not depend on the rotation R for any thrust V, i.e.
        ``C^T C = P kron I_dim``: so for every map that treats an agent's axes alike."""
        return True

    # A map without a vectorized form is applied run by run: exact, only slower.

    def apply_batch(self, x: np.ndarray) -> np.ndarray:
        """``C x_b`` for each swarm of ``x`` ``(runs, n_agents, dim)``; ``(runs, rows)``."""
        return np.stack([self.apply(row) for row in x]).reshape(len(x), self.rows)

    def adjoint_batch(self, e: np.ndarray) -> np.ndarray:
        """``C^T e_b`` for each row of ``e`` ``(runs, rows)``; ``(runs, n_agents, dim)``."""
        return np.stack([self.adjoint(row) for row in e]).reshape(len(e), self.n_agents, self.dim)


@dataclass(frozen=True)
class Identity(GoalMap):
    """``C = I``: every coordinate of every agent (fixed points, the origin, the start)."""

    n_agents: int
    dim: int
    isometry = True

    def apply(self, x):
        return x.reshape(-1)

    def adjoint(self, e):
        return e.reshape(self.n_agents, self.dim)

    def apply_batch(self, x):
        return x.reshape(len(x), -1)

    def adjoint_batch(self, e):
        return e.reshape(len(e), self.n_agents, self.dim)

    def dense(self):
        return np.eye(self.n_agents * self.dim)


@dataclass(frozen=True, eq=False)
class Mask(GoalMap):
    """``C`` = the rows ``index`` of I: chosen coordinates (``agent * dim + axis``, distinct)."""

    n_agents: int
    dim: int
    index: np.ndarray

    @property
    def rows(self) -> int:
        return len(self.index)

    def apply(self, x):
        return x.reshape(-1)[self.index]

    def adjoint(self, e):
        out = np.zeros(self.n_agents * self.dim)
        out[self.index] = e
        return out.reshape(self.n_agents, self.dim)

    def apply_batch(self, x):
        return x.reshape(len(x), -1)[:, self.index]

    def adjoint_batch(self, e):
        out = np.zeros((len(e), self.n_agents * self.dim))
        out[:, self.index] = e
        return out.reshape(len(e), self.n_agents, self.dim)

    def dense(self):
        return np.eye(self.n_agents * self.dim)[self.index]

    def rotation_invariant(self):
        # C^T C is the diagonal mask: rotation invariant iff each agent has all or none of its axes.
        counts = np.bincount(self.index // self.dim, minlength=self.n_agents)
        return bool(np.all((counts == 0) | (counts == self.dim)))


@dataclass(frozen=True)
class Centering(GoalMap):
    """``C = (I - 1 1^T / n) kron I``: each agent relative to the running mean (symmetric, ``C^2 = C``)."""

    n_agents: int
    dim: int

    def apply(self, x):
        return (x - x.mean(axis=0)).reshape(-1)

    def adjoint(self, e):
        e = e.reshape(self.n_agents, self.dim)
        return e - e.mean(axis=0)

    def apply_batch(self, x):
        return (x - x.mean(axis=1, keepdims=True)).reshape(len(x), -1)

    def adjoint_batch(self, e):
        e = e.reshape(len(e), self.n_agents, self.dim)
        return e - e.mean(axis=1, keepdims=True)

    def dense(self):
        n = self.n_agents
        return np.kron(np.eye(n) - np.full((n, n), 1.0 / n), np.eye(self.dim))


@dataclass(frozen=True, eq=False)
class Differences(GoalMap):
    """``C = D kron I`` with row r of D equal to ``e_first[r] - e_second[r]``: agent ``first[r]``
    relative to agent ``second[r]`` (chase one agent, two agents meeting)."""

    n_agents: int
    dim: int
    first: np.ndarray
    second: np.ndarray

    @property
    def rows(self) -> int:
        return len(self.first) * self.dim

    def apply(self, x):
        return (x[self.first] - x[self.second]).reshape(-1)

    @cached_property
    def _simple(self) -> bool:
        # Chase and pair goals: distinct first agents, one second agent. Then C^T e needs no
        # scatter-add (np.add.at is an order of magnitude slower than fancy indexing).
        return len(np.unique(self.first)) == len(self.first) and bool(np.all(self.second == self.second[0]))

    def adjoint(self, e):
        e = e.reshape(len(self.first), self.dim)
        out = np.zeros((self.n_agents, self.dim))
        if self._simple:
            out[self.first] = e
            out[self.second[0]] -= e.sum(axis=0)
        else:
            np.add.at(out, self.first, e)
            np.subtract.at(out, self.second, e)
        return out

    def apply_batch(self, x):
        return (x[:, self.first] - x[:, self.second]).reshape(len(x), -1)

    def adjoint_batch(self, e):
        if not self._simple:
            return super().adjoint_batch(e)
        e = e.reshape(len(e), len(self.first), self.dim)
        out = np.zeros((len(e), self.n_agents, self.dim))
        out[:, self.first] = e
        out[:, self.second[0]] -= e.sum(axis=1)
        return out

    def dense(self):
        D = np.zeros((len(self.first), self.n_agents))
        rows = np.arange(len(self.first))
        D[rows, self.first] += 1.0
        D[rows, self.second] -= 1.0
        return np.kron(D, np.eye(self.dim))
