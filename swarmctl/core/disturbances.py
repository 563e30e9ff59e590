"""Disturbances that act on the swarm after every control step (paper §III-G).

Each is a small callable ``(state, rng) -> state`` that the simulator applies after
the step's commands, with its own generator stream, so a perturbed run is as
reproducible as an unperturbed one. They wrap the plant, not the controller:
controllers see the perturbed state and never know the noise model.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from swarmctl.core.swarm import SwarmState


def _check_sigma(name: str, sigma: float) -> None:
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"Expected {name} sigma >= 0, got {sigma}")


@dataclass(frozen=True)
class ThrustPerturbation:
    """Eq. (36): ``v_i <- (v_i + delta_i) / |v_i + delta_i| * |v_i|``, ``delta_i ~ N(0, sigma^2 I)``.

    Independent per agent and step; each agent keeps its speed, only the direction of
    its body-frame thrust wanders. With ``sigma = 0`` it changes nothing.
    """

    sigma: float

    def __post_init__(self):
        _check_sigma("thrust", self.sigma)

    def __call__(self, state: SwarmState, rng: np.random.Generator) -> SwarmState:
        if self.sigma == 0:
            return state
        v = state.thrust
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        moved = v + self.sigma * rng.standard_normal(v.shape)
        norm = np.linalg.norm(moved, axis=1, keepdims=True)
        # v + delta = 0 has probability zero; keep the old vector rather than divide by 0.
        moved = np.where(norm > 0, moved / np.where(norm > 0, norm, 1.0) * speed, v)
        return replace(state, thrust=moved)


@dataclass(frozen=True)
class PositionNoise:
    """Process noise on positions (Fig. 7c): ``x_i <- x_i + eta_i``, ``eta_i ~ N(0, sigma^2 I)`` per step."""

    sigma: float

    def __post_init__(self):
        _check_sigma("position", self.sigma)

    def __call__(self, state: SwarmState, rng: np.random.Generator) -> SwarmState:
        if self.sigma == 0:
            return state
        return replace(state, positions=state.positions + self.sigma * rng.standard_normal(state.positions.shape))
