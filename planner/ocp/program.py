"""The nonlinear program under construction, its scales, and IPOPT.

Every decision variable is ``scale * raw`` with the raw variable O(1), and every
constraint row is divided by the size of its terms: the scaling is written once, here,
so IPOPT's own scaling is off.

IPOPT options (and why):

``mu_strategy = adaptive``
    the barrier parameter follows the progress; from a near-optimal first guess it
    needs markedly fewer iterations than the monotone default.
``adaptive_mu_globalization = never-monotone-mode``
    the adaptive barrier keeps choosing its own parameter instead of falling back to a
    monotone phase when its filter rejects progress.  On the WSC in days the fallback
    held the barrier at 6e-4 for some 40 iterations while the arrival went the wrong way:
    154 iterations (15.3 s) against 67 (6.9 s) without it, the same plan to 5e-14; the
    hilly road and the WSC survey take the same iterations either way
    (``benchmarks/bench_ipopt_options.py``).
``tol = 1e-8`` and ``acceptable_tol = 1e-6``
    the arrival time is the objective, scaled to ~1: 1e-8 is far below the mesh error.
``nlp_scaling_method = none``
    the program scales every variable and row itself.
``linear_solver = mumps``
    ships with CasADi's IPOPT; the KKT systems are banded, which it factorises in time
    linear in the nodes.
"""

from __future__ import annotations

import signal
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass
class Scales:
    """Typical sizes that make the raw NLP variables O(1).

    Attributes
    ----------
    speed_mps : typical speed [m s^-1]
    energy_j : battery capacity [J]
    time_s : expected driving time of the race [s]
    force_n : largest wheel force [N]
    typical_force_n : resisting force at the typical speed [N]
    """

    speed_mps: float
    energy_j: float
    time_s: float
    force_n: float
    typical_force_n: float = 50.0


class Program:
    """Decision variables and constraints with their scales, collected once."""

    def __init__(self):
        self._raw, self._lbx, self._ubx, self._x0, self._slices = [], [], [], [], {}
        self._g, self._lbg, self._ubg = [], [], []
        self._rows: dict = {}
        self._count = self._row_count = 0

    def variable(self, name, size, scale, lower, upper, guess):
        """A vector of ``size`` physical variables ``scale * raw`` [unit of scale]."""
        raw = ca.MX.sym(name, size)
        self._raw.append(raw)
        broadcast = lambda value: np.broadcast_to(np.asarray(value, dtype=float), (size,)) / scale
        self._lbx.append(broadcast(lower))
        self._ubx.append(broadcast(upper))
        self._x0.append(broadcast(guess))
        self._slices[name] = (slice(self._count, self._count + size), scale)
        self._count += size
        return scale * raw

    def constrain(self, expression, scale, lower=0.0, upper=0.0, name=None):
        """``lower <= expression <= upper``, divided by ``scale`` [unit of the expression];
        a ``name`` keeps where its rows are (their multipliers warm a later solve)."""
        size = expression.numel()
        scale = np.asarray(scale, dtype=float)
        if name is not None:
            self._rows[name] = (slice(self._row_count, self._row_count + size), np.broadcast_to(scale, (size,)))
        self._row_count += size
        self._g.append(expression / ca.DM(np.broadcast_to(scale, (size,))))
        self._lbg.append(np.broadcast_to(np.asarray(lower, dtype=float) / scale, (size,)))
        self._ubg.append(np.broadcast_to(np.asarray(upper, dtype=float) / scale, (size,)))

    def unpack(self, raw_solution) -> dict:
        """Physical values of every variable from a raw solution vector."""
        raw_solution = np.asarray(raw_solution, dtype=float).ravel()
        return {name: raw_solution[sl] * scale for name, (sl, scale) in self._slices.items()}

    def pack(self, values: dict) -> np.ndarray:
        """Raw vector from physical values (missing names keep the stored guess)."""
        x0 = np.concatenate(self._x0).copy()
        for name, (sl, scale) in self._slices.items():
            if name in values:
                x0[sl] = np.broadcast_to(np.asarray(values[name], dtype=float), (sl.stop - sl.start,)) / scale
        return x0

    @property
    def sizes(self) -> tuple[int, int]:
        """How many raw variables and rows the program has [-]."""
        return self._count, self._row_count

    def variable_groups(self) -> dict:
        """Every variable's name: (slice of the raw vector, scale [unit of the variable])."""
        return {name: (sl, np.full(sl.stop - sl.start, float(scale))) for name, (sl, scale) in self._slices.items()}

    def row_groups(self) -> dict:
        """Every named row group: (slice of the rows, each row's scale [unit of the row])."""
        return dict(self._rows)

    def nlp(self, objective) -> tuple[dict, dict]:
        """The problem for ``casadi.nlpsol`` and its bounds."""
        return (
            {"x": ca.vertcat(*self._raw), "f": objective, "g": ca.vertcat(*self._g)},
            {
                "lbx": np.concatenate(self._lbx),
                "ubx": np.concatenate(self._ubx),
                "lbg": np.concatenate(self._lbg),
                "ubg": np.concatenate(self._ubg),
            },
        )


def ipopt_options(quiet: bool, max_iterations: int, tolerance: float, max_wall_time_s=None, bound_push=None) -> dict:
    """IPOPT's options.

    Parameters
    ----------
    quiet : no IPOPT output
    max_iterations : iteration limit [-]
    tolerance : IPOPT's ``tol`` [-]
    max_wall_time_s : bound on one solve's wall time [s], none when None
    bound_push : IPOPT's ``bound_push`` and ``bound_frac`` [-] where the first guess sits
        on its bounds on purpose (a day's end at the window's close); default otherwise
    """
    options = {
        "ipopt.mu_strategy": "adaptive",
        "ipopt.adaptive_mu_globalization": "never-monotone-mode",
        "ipopt.tol": tolerance,
        "ipopt.acceptable_tol": 1e-6,
        # complementarity to the same tolerance: active speed limits are then met to ~1e-7
        "ipopt.compl_inf_tol": tolerance * 10.0,
        "ipopt.acceptable_iter": 10,
        "ipopt.max_iter": int(max_iterations),
        "ipopt.nlp_scaling_method": "none",
        "ipopt.linear_solver": "mumps",
        "ipopt.print_level": 0 if quiet else 5,
        "ipopt.print_frequency_iter": 1 if quiet else 5,
        "ipopt.sb": "yes",
        "print_time": False,
    }
    if max_wall_time_s is not None:
        options["ipopt.max_wall_time"] = float(max_wall_time_s)
    if bound_push is not None:
        options.update({"ipopt.bound_push": bound_push, "ipopt.bound_frac": bound_push})
    return options


SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

_STATUS_WORDS = {
    "Solve_Succeeded": "optimal",
    "Solved_To_Acceptable_Level": "optimal to the acceptable tolerance",
    "Infeasible_Problem_Detected": "the constraints cannot all be met",
    "Maximum_Iterations_Exceeded": "stopped at the iteration limit",
    "Restoration_Failed": "lost feasibility and could not regain it",
    "Error_In_Step_Computation": "numerical trouble in a step",
    "Maximum_CpuTime_Exceeded": "stopped at the time limit",
    "Maximum_WallTime_Exceeded": "stopped at the time limit",
    "Invalid_Number_Detected": "a non-finite number appeared",
}


def describe_status(status: str) -> str:
    """IPOPT's return status in words."""
    return _STATUS_WORDS.get(status, status.replace("_", " ").lower())


class _Interrupts:
    """Whether Ctrl-C was pressed during a solve (IPOPT swallows the signal's exception)."""

    pressed = False


@contextmanager
def interruptible():
    """Run IPOPT so that Ctrl-C ends the whole run at once.

    CasADi turns a KeyboardInterrupt inside IPOPT into a failed solve ("nonipopt exception
    thrown" or a user stop), which the driver would take for a hard problem and try
    again.  The handler records the press; :func:`run_solver` raises KeyboardInterrupt
    as soon as the solve returns.
    """
    previous = signal.getsignal(signal.SIGINT)

    def record(signum, frame):
        _Interrupts.pressed = True
        raise KeyboardInterrupt

    try:
        installed = signal.signal(signal.SIGINT, record) is not None
    except ValueError:  # not the main thread: leave the signal alone
        installed = False
    try:
        yield
    finally:
        if installed:
            signal.signal(signal.SIGINT, previous)


#: Solvers built last, held so that the derivatives CasADi made for them (kept by the
#: interval functions only as long as something uses them) serve the next build.
_RECENT_SOLVERS: deque = deque(maxlen=2)


def build_solver(nlp: dict, options: dict):
    """IPOPT through ``casadi.nlpsol`` for ``nlp`` with ``options``.

    A refinement round, an ordering, a sweep case or a re-plan lays a new NLP of the same
    interval functions (one object per structure in the process,
    :mod:`planner.ocp.compiled`); CasADi keeps a function's derivatives only while a
    solver refers to them, so the last solvers are held here, and the next build reuses
    their derivatives instead of making them again (most of a build's time).
    """
    solver = ca.nlpsol("race", "ipopt", nlp, options)
    _RECENT_SOLVERS.append(solver)
    return solver


def run_solver(solver, arguments: dict) -> tuple[dict, dict]:
    """Call a CasADi NLP solver; (result, stats).  Raises KeyboardInterrupt after Ctrl-C."""
    _Interrupts.pressed = False
    with interruptible():
        try:
            result = solver(**arguments)
        except RuntimeError:
            if _Interrupts.pressed:
                raise KeyboardInterrupt from None
            raise
    if _Interrupts.pressed:
        raise KeyboardInterrupt
    return result, solver.stats()
