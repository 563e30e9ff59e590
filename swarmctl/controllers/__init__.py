"""Controllers, one module per family, all with the signature of :class:`Controller`.

* ``feedback``: ``Greedy`` (exact or Nelder–Mead), ``RandomRotation``;
* ``lp_select``: ``LPSelect``, feedback over LP-selected rotations;
* ``openloop``: ``LPPlan``, the minimum-time LP of eq. (27);
* ``orbit``: ``Orbit``, station keeping by revolutions;
* ``steer``: ``SteerOne``, single-agent steering (eq. 4-6).

The LP controllers import cvxpy (about a second), so they are not imported here:
``from swarmctl.controllers.openloop import LPPlan``.
"""

from .base import Command, Controller, Report, Revolve, Rotate, Translate, apply
from .feedback import Greedy, RandomRotation, best_rotation
from .orbit import Orbit
from .steer import SteerOne

__all__ = ["Command", "Controller", "Greedy", "Orbit", "RandomRotation", "Report", "Revolve", "Rotate",
           "SteerOne", "Translate", "apply", "best_rotation"]
