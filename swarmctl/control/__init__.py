"""Controllers, one module per family, all with the signature of :class:`Controller`.

* ``feedback``: ``Greedy`` (exact or Nelder–Mead), ``RandomRotation``;
* ``lp_select``: ``LPSelect``, feedback over LP-selected rotations;
* ``lp_plan``: ``LPPlan``, the minimum-time LP of eq. (27);
* ``time_optimal``: ``OptimalPlan``, the minimum-time planner beyond the paper;
* ``orbit``: ``Orbit``, station keeping by revolutions;
* ``steer``: ``SteerOne``, single-agent steering (eq. 4-6).

Shared pieces: ``base`` (the protocol and :class:`ControllerReport`), ``playback`` (one
plan playback and report for every open-loop planner), ``settings`` and ``metrics`` (what a spec
section and a runs-table column look like) and ``registry`` (every kind by its spec name).
"""

from swarmctl.control.base import Controller
from swarmctl.control.feedback import Greedy, best_rotation
from swarmctl.control.orbit import Orbit

__all__ = ["Controller", "Greedy", "Orbit", "best_rotation"]
