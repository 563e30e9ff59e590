"""Controllers, one module per family, all with the signature of :class:`Controller`."""

from .base import Command, Controller, Revolve, Rotate, Translate, apply
from .feedback import Greedy, best_rotation

__all__ = ["Command", "Controller", "Greedy", "Revolve", "Rotate", "Translate", "apply", "best_rotation"]
