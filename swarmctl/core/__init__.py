"""The model: rotations, the swarm state and its exact kinematics, goals, disturbances, sampling.

Everything above this layer is built on it; it imports nothing else of swarmctl
(``docs/model.md``, ``docs/goals.md``).
"""
