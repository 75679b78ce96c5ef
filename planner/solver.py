"""The solve entry points under their first module name (see :mod:`planner.api`)."""

from .api import SLOWEST_SPEED_MPS, load_route_for, solve
from .environment import models_for
from .ocp.drive import SolveOptions

__all__ = ["SLOWEST_SPEED_MPS", "SolveOptions", "load_route_for", "models_for", "solve"]
