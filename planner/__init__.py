"""Minimum-time speed profiles for solar-car races.

Three lines from a scenario to a plan::

    import planner
    plan = planner.solve(planner.load_scenario("routes/hilly_road.toml"))
    planner.plot_plan(plan)

The physics of the chapter (:mod:`planner.physics`) serves floats, numpy arrays and
CasADi symbols; a race is phases joined by links, transcribed by direct collocation over
distance and solved by IPOPT in the one optimal-control core (:mod:`planner.ocp`); every
plan is checked by an independent re-simulation (:mod:`planner.resimulate`).
:class:`Race` is the notebook-first way in.
"""

from . import api
from .api import Race
from .errors import InfeasibleError, InputError, PlannerError, SolverFailure
from .ocp.drive import SolveOptions
from .plan import Plan
from .route import Route
from .scenario import Scenario, load_scenario, scenario_from_dict

__version__ = "0.1.0"


def solve(scenario, route=None, **options):
    """The minimum-time plan of a scenario (see :func:`planner.api.solve` and
    :class:`planner.SolveOptions` for the options)."""
    return api.solve(scenario, route, SolveOptions(**options))


def plot_plan(plan, path=None):
    """The plan figure (see :func:`planner.plot.plan_figure`); saved to ``path`` if given."""
    from .plot import plan_figure  # matplotlib is imported only when a figure is drawn

    figure = plan_figure(plan)
    if path is not None:
        figure.savefig(path, dpi=120)
    return figure


def __getattr__(name):
    # ``planner.plan_figure`` without importing matplotlib with the package
    if name == "plan_figure":
        from .plot import plan_figure

        return plan_figure
    raise AttributeError(f"module 'planner' has no attribute {name!r}")


__all__ = [
    "Race",
    "Route",
    "SolveOptions",
    "InfeasibleError",
    "InputError",
    "Plan",
    "PlannerError",
    "Scenario",
    "SolverFailure",
    "load_scenario",
    "plot_plan",
    "scenario_from_dict",
    "solve",
]
