"""Global minimum-time speed plan by dynamic programming over distance and speed.

This module is independent of CasADi and IPOPT.  It has two jobs: a near-optimal first
guess for the collocation problem, and an independent global reference that the tests
compare the NLP optimum with.

The discrete model is exactly the trapezoidal transcription of the NLP with a net wheel
force held constant over each interval.  For the interval from node k to node k+1
(length ds, speeds v_k and v_{k+1})::

    M_e (v_{k+1}^2 - v_k^2) / (2 ds) = u - (Load_k(v_k) + Load_{k+1}(v_{k+1})) / 2
    dt = 2 ds / (v_k + v_{k+1})

with ``Load = D + R + W_x`` from :func:`planner.physics.road_load` in still air.  A
positive ``u`` is drive force (at most ``max_drive_force_n``, and ``u max(v_k, v_{k+1})``
at most ``max_drive_power_w``), drawing ``u ds / drive_efficiency`` from the battery.  A
negative ``u`` is split into regeneration ``min(-u, max_regen_force_n)``, returning
``regen_efficiency`` times its work, and friction braking (the rest, at most
``max_brake_force_n``).  The battery also feeds ``aux_power_w`` and receives a constant
``solar_power_w`` over ``dt``.

The method is a Lagrangian relaxation: for a multiplier ``lam`` [s J^-1] the sum of
``dt + lam * consumed`` over the intervals is minimised exactly over a speed grid by a
backward recursion, one (n_from x n_to) matrix of transition costs per interval, and
``lam`` is searched (a safeguarded regula falsi) until the plan's energy meets the budget.
The Lagrangian reaches only plans on the lower convex hull of (energy, time); the gap
it leaves below the budget is closed by splicing in stretches of the plan just above
the budget.  Accuracy beyond the grid comes from repeated passes on finer grids
restricted to a band around the previous plan, until the time changes by less than
``1e-5`` relative.

Measured on the project's 2-core machine (CPU time, 60-300 km routes of hills to 8 %,
201 speeds per node, final speed fixed or free): 120 intervals 0.3 to 0.4 s, 2,000
intervals 5 to 8 s; laps (``final_speed="initial"``) 0.6 s and 9 to 12 s.  Transition
matrices are kept between multiplier evaluations up to ``CACHE_LIMIT_BYTES`` and
recomputed in chunks of intervals beyond.  Against IPOPT started from the DP plan on the
same discretisation, the DP time was 3e-6 (120 intervals) to 2e-5 (2,000 intervals)
relative above the NLP optimum.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import InputError
from .limits import top_speed_bound_mps
from .physics import road_load

_WHO = "dp_minimum_time"

#: A refinement pass searches +-BAND_HALF_WIDTH_STEPS steps of the previous grid [-].
BAND_HALF_WIDTH_STEPS = 3
#: Each refinement pass divides the speed step by this factor [-].
REFINE_RATIO = 4
#: Refinement stops once the time changes by less than this, relative [-].
RELATIVE_TIME_TOLERANCE = 1e-5
#: Upper bound on the number of refinement passes [-].
MAX_REFINEMENT_PASSES = 8
#: The scouting pass that brackets the multiplier uses this many times the speed step [-].
SCOUT_RATIO = 4
#: Transition matrices are kept between multiplier evaluations up to this size [bytes].
CACHE_LIMIT_BYTES = 256 * 2**20
#: Transition matrices are built this many elements at a time [-].
CHUNK_ELEMENTS = 2**16
#: Relative spread below which batched lap values count as separated [-].
SEPARABLE_RELATIVE_TOLERANCE = 1e-11
#: Relative slack on the force and power limits, against rounding at the limit [-].
LIMIT_SLACK = 1e-9
#: The multiplier search gives up this many times above its natural scale T/E [-].
MULTIPLIER_CEILING_FACTOR = 1e9
#: Largest number of multiplier evaluations in one search [-].
MAX_MULTIPLIER_EVALUATIONS = 80
#: The speed grids end at this many times the speed the car cannot drive past (its power
#: against drag on the steepest descent, :func:`planner.limits.top_speed_bound_mps`),
#: however high the limits: the margin covers the interval rule's mean forces [-].
TOP_SPEED_MARGIN = 1.05


@dataclass
class DPResult:
    """Outcome of :func:`dp_minimum_time`.

    Attributes
    ----------
    feasible : True when a plan meets every constraint and the energy budget.
    speed_mps : speed per node [m s^-1]; the least-energy plan when the budget is too
        small, NaN everywhere when no plan exists at all.
    time_s : total driving time [s].
    energy_used_j : battery energy consumed, drive minus regeneration plus auxiliaries
        minus sun [J].
    multiplier_s_per_j : the Lagrange multiplier of the energy budget [s J^-1]; 0 when the
        budget does not bind, inf for a least-energy plan.
    min_energy_j : least energy over all grid paths [J], or None when not computed
        (it is computed only when the budget could not be met).
    reason : one sentence saying why there is no plan, empty when feasible.
    """

    feasible: bool
    speed_mps: np.ndarray
    time_s: float
    energy_used_j: float
    multiplier_s_per_j: float
    min_energy_j: float | None
    reason: str = ""


@dataclass
class IntervalForces:
    """Forces, time and energy of trapezoidal intervals (arrays broadcast alike).

    Attributes
    ----------
    net_force_n : u, the net wheel force held over the interval; positive drives [N]
    drive_force_n : max(u, 0) [N]
    regen_force_n : regenerative braking force, non-negative [N]
    brake_force_n : friction braking force, non-negative [N]
    time_s : 2 ds / (v_from + v_to); inf where both speeds are zero [s]
    energy_j : battery energy consumed over the interval; not finite where the time is
        inf [J]
    feasible : force, power and brake limits met and the time finite [-]
    """

    net_force_n: np.ndarray
    drive_force_n: np.ndarray
    regen_force_n: np.ndarray
    brake_force_n: np.ndarray
    time_s: np.ndarray
    energy_j: np.ndarray
    feasible: np.ndarray


# --------------------------------------------------------------------------------------
# The discrete model
# --------------------------------------------------------------------------------------
def road_load_total(
    speed, grade_angle_rad, *, mass_kg, drag_area_m2, lift_area_m2, mu1, mu2_s_per_m,
    density_kg_m3,
):
    """Sum D + R + W_x of :func:`planner.physics.road_load` in still air.

    Parameters
    ----------
    speed : car speed [m s^-1]
    grade_angle_rad : road angle, positive uphill [rad]
    mass_kg : total mass M [kg]
    drag_area_m2 : c_D A_D [m^2]
    lift_area_m2 : c_L A_D, positive up [m^2]
    mu1 : rolling coefficient [-]
    mu2_s_per_m : rolling speed coefficient [s m^-1]
    density_kg_m3 : air density [kg m^-3]

    Returns
    -------
    Load [N], positive opposing the motion
    """
    drag, rolling, weight_along = road_load(
        speed, grade_angle_rad, mass=mass_kg, drag_area=drag_area_m2,
        lift_area=lift_area_m2, mu1=mu1, mu2=mu2_s_per_m, density=density_kg_m3,
    )
    return drag + rolling + weight_along


def interval_forces(
    v_from, v_to, length_m, load_from_n, load_to_n, *, effective_mass_kg,
    drive_efficiency, regen_efficiency, max_drive_power_w, max_drive_force_n,
    max_regen_force_n, max_brake_force_n, aux_power_w, solar_power_w,
) -> IntervalForces:
    """Net force, its split, time and battery energy of trapezoidal intervals.

    All array arguments broadcast (the dynamic programme passes a column of ``v_from``
    and a row of ``v_to`` to get a whole transition matrix at once).

    Parameters
    ----------
    v_from, v_to : speeds at the start and the end of the interval [m s^-1]
    length_m : interval length ds [m]
    load_from_n, load_to_n : road load D + R + W_x at those speeds and nodes [N]
    effective_mass_kg : M_e [kg]
    drive_efficiency : battery to wheel while driving [-]
    regen_efficiency : wheel to battery while regenerating [-]
    max_drive_power_w : limit on u max(v_from, v_to) while driving [W]
    max_drive_force_n : limit on the drive force [N]
    max_regen_force_n : largest regenerative braking force [N]
    max_brake_force_n : largest friction braking force [N]
    aux_power_w : constant electrical load [W]
    solar_power_w : constant solar power into the battery bus [W]

    Returns
    -------
    IntervalForces
    """
    v_from = np.asarray(v_from, dtype=float)
    v_to = np.asarray(v_to, dtype=float)
    # The terms of each end are formed before they meet, so a row of v_to and a column
    # of v_from cost one full-size operation for the net force.
    inertia = effective_mass_kg / (2.0 * length_m)
    arriving = inertia * v_to * v_to + 0.5 * load_to_n
    leaving = inertia * v_from * v_from - 0.5 * load_from_n
    net = arriving - leaving
    drive = np.maximum(net, 0.0)
    braking = drive - net
    regen = np.minimum(braking, max_regen_force_n)
    friction = braking - regen
    with np.errstate(divide="ignore", invalid="ignore"):
        time = (2.0 * length_m) / (v_from + v_to)
        energy = (
            drive * (length_m / drive_efficiency)
            - regen * (length_m * regen_efficiency)
            + time * (aux_power_w - solar_power_w)
        )
    feasible = (
        np.isfinite(time)
        & (drive <= max_drive_force_n * (1.0 + LIMIT_SLACK))
        & (drive * np.maximum(v_from, v_to) <= max_drive_power_w * (1.0 + LIMIT_SLACK))
        & (friction <= max_brake_force_n * (1.0 + LIMIT_SLACK) + LIMIT_SLACK)
    )
    return IntervalForces(net, drive, regen, friction, time, energy, feasible)


@dataclass(frozen=True)
class _Car:
    """The car, the sun and the auxiliaries: everything the interval model needs."""

    mass_kg: float
    effective_mass_kg: float
    drag_area_m2: float
    lift_area_m2: float
    mu1: float
    mu2_s_per_m: float
    density_kg_m3: float
    drive_efficiency: float
    regen_efficiency: float
    max_drive_power_w: float
    max_drive_force_n: float
    max_regen_force_n: float
    max_brake_force_n: float
    aux_power_w: float
    solar_power_w: float

    def load(self, speed, grade_angle_rad):
        """Road load [N] at speed [m s^-1] on a grade [rad]."""
        return road_load_total(
            speed, grade_angle_rad, mass_kg=self.mass_kg, drag_area_m2=self.drag_area_m2,
            lift_area_m2=self.lift_area_m2, mu1=self.mu1, mu2_s_per_m=self.mu2_s_per_m,
            density_kg_m3=self.density_kg_m3,
        )

    def interval(self, v_from, v_to, length_m, load_from_n, load_to_n) -> IntervalForces:
        """:func:`interval_forces` with this car's limits."""
        return interval_forces(
            v_from, v_to, length_m, load_from_n, load_to_n,
            effective_mass_kg=self.effective_mass_kg,
            drive_efficiency=self.drive_efficiency,
            regen_efficiency=self.regen_efficiency,
            max_drive_power_w=self.max_drive_power_w,
            max_drive_force_n=self.max_drive_force_n,
            max_regen_force_n=self.max_regen_force_n,
            max_brake_force_n=self.max_brake_force_n,
            aux_power_w=self.aux_power_w,
            solar_power_w=self.solar_power_w,
        )


def plan_intervals(
    distance_m, grade_angle_rad, speed_mps, *, mass_kg, effective_mass_kg, drag_area_m2,
    lift_area_m2, mu1, mu2_s_per_m, density_kg_m3, drive_efficiency, regen_efficiency,
    max_drive_power_w, max_drive_force_n, max_regen_force_n, max_brake_force_n,
    aux_power_w, solar_power_w,
) -> IntervalForces:
    """Per-interval forces, times and energies of a node speed plan (the DP's model).

    Parameters
    ----------
    distance_m : node positions s_0 < ... < s_N [m]
    grade_angle_rad : road angle per node [rad]
    speed_mps : speed per node [m s^-1]
    mass_kg, effective_mass_kg, drag_area_m2, lift_area_m2, mu1, mu2_s_per_m,
    density_kg_m3, drive_efficiency, regen_efficiency, max_drive_power_w,
    max_drive_force_n, max_regen_force_n, max_brake_force_n, aux_power_w, solar_power_w :
        as in :func:`dp_minimum_time`

    Returns
    -------
    IntervalForces with one entry per interval (N entries)
    """
    car = _Car(
        mass_kg, effective_mass_kg, drag_area_m2, lift_area_m2, mu1, mu2_s_per_m,
        density_kg_m3, drive_efficiency, regen_efficiency, max_drive_power_w,
        max_drive_force_n, max_regen_force_n, max_brake_force_n, aux_power_w,
        solar_power_w,
    )
    return _plan_intervals(car, np.diff(np.asarray(distance_m, float)),
                           np.asarray(grade_angle_rad, float), np.asarray(speed_mps, float))


def _plan_intervals(car: _Car, length_m, grade_rad, speed) -> IntervalForces:
    load = car.load(speed, grade_rad)
    return car.interval(speed[:-1], speed[1:], length_m, load[:-1], load[1:])


# --------------------------------------------------------------------------------------
# Speed grids and transition matrices
# --------------------------------------------------------------------------------------
@dataclass
class _Grids:
    """Candidate speeds per node [m s^-1], padded with NaN into one (N+1, n) table.

    With ``periodic`` the first and the last node share one array of candidates and a
    plan must end at the speed it started with.
    """

    speeds: list
    step_mps: np.ndarray       # per node: the step the grid was built with [m s^-1]
    periodic: bool = False

    @property
    def table(self) -> np.ndarray:
        width = max(grid.size for grid in self.speeds)
        table = np.full((len(self.speeds), width), np.nan)
        for k, grid in enumerate(self.speeds):
            table[k, : grid.size] = grid
        return table


class _Transitions:
    """Time and energy matrices of every interval for one set of grids.

    Element [k, i, j] belongs to interval k from speed i at node k to speed j at node
    k+1.  Infeasible transitions (and padding) have time inf and energy 0.  The
    matrices are computed once in chunks of intervals and kept (as float32 when float64
    would exceed ``CACHE_LIMIT_BYTES``), or recomputed per use for very large problems.
    """

    def __init__(self, car: _Car, length_m, grade_rad, grids: _Grids):
        self.car = car
        self.length_m = length_m
        self.table = grids.table
        with np.errstate(invalid="ignore"):
            self.loads = car.load(self.table, grade_rad[:, None])
        intervals, width = len(length_m), self.table.shape[1]
        per_chunk = max(1, CHUNK_ELEMENTS // (width * width))
        self.chunks = [(a, min(a + per_chunk, intervals)) for a in range(0, intervals, per_chunk)]
        elements = intervals * width * width
        self._time = self._energy = None
        for dtype in (np.float64, np.float32):
            if 2 * np.dtype(dtype).itemsize * elements <= CACHE_LIMIT_BYTES:
                self._time = np.empty((intervals, width, width), dtype)
                self._energy = np.empty((intervals, width, width), dtype)
                for a, b in self.chunks:
                    self._time[a:b], self._energy[a:b] = self._compute(a, b)
                break

    def chunk(self, start: int, stop: int):
        """(time [s], energy [J]) of intervals start..stop-1, shape (stop-start, n, n)."""
        if self._time is not None:
            return self._time[start:stop], self._energy[start:stop]
        return self._compute(start, stop)

    def _compute(self, start: int, stop: int):
        with np.errstate(invalid="ignore"):
            forces = self.car.interval(
                self.table[start:stop, :, None], self.table[start + 1 : stop + 1, None, :],
                self.length_m[start:stop, None, None],
                self.loads[start:stop, :, None], self.loads[start + 1 : stop + 1, None, :],
            )
        time = np.where(forces.feasible, forces.time_s, np.inf)
        energy = np.where(forces.feasible, forces.energy_j, 0.0)
        return time, energy


def _chunk_cost(time, energy, multiplier: float):
    """Transition costs dt + multiplier * energy; energy alone for an infinite multiplier."""
    if math.isinf(multiplier):
        return np.where(np.isfinite(time), energy, np.inf)
    if multiplier == 0.0:
        return time
    return time + multiplier * energy


def _separable_offsets(value):
    """Offsets B(c) when value[c, i] = A(i) + B(c) for all c and i, else None.

    Once the batched values of a periodic problem separate like this, every optimal
    path to every end candidate continues alike, and one value vector suffices.
    """
    finite = np.isfinite(value)
    rows = finite.any(axis=1)
    if not rows.any():
        return None
    reference = int(np.argmax(rows))
    pattern = finite[reference]
    if not np.all(finite[rows] == pattern[None, :]):
        return None
    difference = value[rows][:, pattern] - value[reference, pattern][None, :]
    scale = 1.0 + float(np.max(np.abs(value[reference, pattern])))
    if np.max(np.ptp(difference, axis=1)) > SEPARABLE_RELATIVE_TOLERANCE * scale:
        return None
    offsets = np.full(value.shape[0], np.inf)
    offsets[rows] = difference[:, 0]
    return reference, offsets


def _backward_pass(transitions: _Transitions, multiplier: float, periodic: bool):
    """Exact minimum of sum(dt + multiplier * energy) over the grids, by backward recursion.

    ``multiplier = inf`` minimises energy alone.  Returns the cost of starting at each
    first-node speed and the arg-min successor index of every interval (a row per end
    candidate while a periodic problem's values still depend on the end candidate).
    """
    width = transitions.table.shape[1]
    rows = np.arange(width)
    offsets = None
    if periodic:
        candidates = np.count_nonzero(np.isfinite(transitions.table[-1]))
        value = np.full((candidates, width), np.inf)
        value[np.arange(candidates), np.arange(candidates)] = 0.0
    else:
        value = np.zeros(width)
    successors = [None] * len(transitions.length_m)
    for start, stop in reversed(transitions.chunks):
        cost = _chunk_cost(*transitions.chunk(start, stop), multiplier)
        for k in range(stop - 1, start - 1, -1):
            if value.ndim == 2:
                total = cost[k - start][None, :, :] + value[:, None, :]
                best = np.argmin(total, axis=2)
                value = np.take_along_axis(total, best[:, :, None], axis=2)[:, :, 0]
                separated = _separable_offsets(value)
                if separated is not None:
                    reference, offsets = separated
                    value = value[reference]
            else:
                total = cost[k - start] + value[None, :]
                best = np.argmin(total, axis=1)
                value = total[rows, best]
            successors[k] = best
    if periodic:
        if value.ndim == 2:
            start_cost = np.diagonal(value).copy()
        else:
            start_cost = value[: offsets.size] + offsets
    else:
        start_cost = value
    return start_cost, successors


def _trace(start_cost, successors, table):
    """Node indices and speeds of the optimal path, or None when no path is finite."""
    start = int(np.argmin(start_cost))
    if not np.isfinite(start_cost[start]):
        return None
    index = [start]
    for best in successors:
        index.append(int(best[start, index[-1]] if best.ndim == 2 else best[index[-1]]))
    index = np.asarray(index)
    return index, table[np.arange(index.size), index]


# --------------------------------------------------------------------------------------
# Plans and the multiplier search
# --------------------------------------------------------------------------------------
@dataclass
class _Plan:
    multiplier: float
    index: np.ndarray
    speed: np.ndarray
    time_s: float
    energy_j: float


def _make_plan(car, length_m, grade_rad, multiplier, index, speed) -> _Plan:
    forces = _plan_intervals(car, length_m, grade_rad, speed)
    return _Plan(multiplier, index, speed, float(np.sum(forces.time_s)),
                 float(np.sum(forces.energy_j)))


def _make_solver(car: _Car, length_m, grade_rad, grids: _Grids) -> Callable:
    """A function multiplier -> _Plan (or None: no path) on these grids."""
    transitions = _Transitions(car, length_m, grade_rad, grids)
    evaluations: dict = {}

    def solve(multiplier: float):
        if multiplier not in evaluations:
            start_cost, successors = _backward_pass(transitions, multiplier, grids.periodic)
            traced = _trace(start_cost, successors, transitions.table)
            evaluations[multiplier] = (
                None if traced is None
                else _make_plan(car, length_m, grade_rad, multiplier, *traced)
            )
        return evaluations[multiplier]

    return solve


@dataclass
class _Search:
    """Precision of one multiplier search."""

    multiplier_rtol: float      # stop when the bracket is this narrow, relative [-]
    energy_rtol: float          # or when the plan is this close under the budget [-]
    first_growth: float         # first relative step away from the hint [-]


SCOUT_SEARCH = _Search(1e-3, 1e-3, 3e-2)
FIRST_SEARCH = _Search(1e-2, 3e-3, 1e-2)
BAND_SEARCH = _Search(1e-6, 1e-6, 1e-3)


def _search_multiplier(solve, budget_j: float, hint: float | None, energy_tol_j: float,
                       precision: _Search):
    """Smallest multiplier whose plan meets the budget, as (plan, plan just above budget).

    Returns (None, None) when no multiplier was found.  The plan energy is a
    non-increasing step function of the multiplier.  A bracket [lo, hi] with energy(lo)
    > budget >= energy(hi) is found by geometric expansion from the hint, then narrowed by
    regula falsi with the Illinois modification and a bisection safeguard, until it is
    narrow or a plan lies within ``precision.energy_rtol`` under the budget.  The second
    plan (at lo) is None when the budget does not bind or no bracket was needed.
    """
    tolerance = max(energy_tol_j, precision.energy_rtol * abs(budget_j))

    def meets(plan):
        return plan.energy_j <= budget_j + energy_tol_j

    if hint is None or hint <= 0.0:
        plan = solve(0.0)
        if plan is None or meets(plan):
            return plan, None
        low, high = plan, None
        trial, growth = plan.time_s / max(abs(plan.energy_j), 1.0), 3.0
    else:
        plan = solve(hint)
        if plan is None:
            return None, None
        low, high = (None, plan) if meets(plan) else (plan, None)
        trial, growth = hint, precision.first_growth
    # Beyond this the plans are least-energy plans in all but name [s J^-1].
    ceiling = MULTIPLIER_CEILING_FACTOR * max(trial, plan.time_s / max(abs(plan.energy_j), 1.0))

    for _ in range(MAX_MULTIPLIER_EVALUATIONS):
        if high is not None and (low is not None or budget_j - high.energy_j <= tolerance):
            break
        if high is None:   # expand upwards until the budget is met
            trial = (low.multiplier if low.multiplier > 0 else trial) * (1.0 + growth)
            if trial > ceiling:
                return None, None
            plan = solve(trial)
            if meets(plan):
                high = plan
            else:
                low = plan
        else:              # expand downwards until it is not
            trial = high.multiplier * (1.0 - growth) if growth < 0.5 else 0.0
            plan = solve(trial)
            if not meets(plan):
                low = plan
            elif trial == 0.0:
                return plan, None
            else:
                high = plan
        growth *= 4.0
    else:
        return None, None

    if low is None:        # the first plan within the budget is close enough to it
        return high, None
    excess_low = low.energy_j - budget_j
    excess_high = high.energy_j - budget_j
    side = 0
    for _ in range(MAX_MULTIPLIER_EVALUATIONS):
        width = high.multiplier - low.multiplier
        if width <= precision.multiplier_rtol * high.multiplier:
            break
        if budget_j - high.energy_j <= tolerance:
            break
        trial = high.multiplier - excess_high * width / (excess_high - excess_low)
        if not (low.multiplier + 0.05 * width < trial < high.multiplier - 0.05 * width):
            trial = 0.5 * (low.multiplier + high.multiplier)
        plan = solve(trial)
        if meets(plan):
            high, excess_high = plan, plan.energy_j - budget_j
            if side == 1:
                excess_low *= 0.5
            side = 1
        else:
            low, excess_low = plan, plan.energy_j - budget_j
            if side == -1:
                excess_high *= 0.5
            side = -1
    return high, low


def _splice(car, length_m, grade_rad, high: _Plan, low: _Plan | None, budget_j: float,
            periodic: bool) -> _Plan:
    """Take stretches of the faster plan ``low`` into ``high`` while the budget allows.

    Both plans minimise the same Lagrangian (their multipliers bracket one breakpoint),
    so where they differ they do so in separate stretches between shared nodes, and any
    choice of stretches is a valid plan of nearly the same Lagrangian value.  Stretches
    are added greedily, most time saved per joule first, which closes most of the gap
    between the plan's energy and the budget that the Lagrangian leaves; the best
    stretch that no longer fits is blended in part of the way (:func:`_blend`).
    """
    if low is None:
        return high
    differs = low.index != high.index
    if not differs.any():
        return high
    # Label the runs of differing nodes; a periodic plan's first and last runs are one.
    starts = differs & ~np.concatenate(([False], differs[:-1]))
    label = np.where(differs, np.cumsum(starts) - 1, -1)
    if periodic and differs[0]:
        label[label == label[-1]] = label[0]
    interval_label = np.where(label[:-1] >= 0, label[:-1], label[1:])
    fast = _plan_intervals(car, length_m, grade_rad, low.speed)
    slow = _plan_intervals(car, length_m, grade_rad, high.speed)
    blocks = [b for b in np.unique(interval_label) if b >= 0]
    saving = {b: float(np.sum((slow.time_s - fast.time_s)[interval_label == b])) for b in blocks}
    extra = {b: float(np.sum((fast.energy_j - slow.energy_j)[interval_label == b])) for b in blocks}
    slack = budget_j - high.energy_j
    chosen, rest = [], []
    order = sorted((b for b in blocks if saving[b] > 0.0),
                   key=lambda b: -saving[b] / max(extra[b], 1e-300))
    for b in order:
        if extra[b] <= slack:
            chosen.append(b)
            slack -= extra[b]
        else:
            rest.append(b)
    take = np.isin(label, chosen)
    index = np.where(take, low.index, high.index)
    speed = np.where(take, low.speed, high.speed)
    if rest:
        speed = _blend(car, length_m, grade_rad, speed, low.speed, label == rest[0],
                       budget_j)
    if not chosen and np.array_equal(speed, high.speed):
        return high
    return _make_plan(car, length_m, grade_rad, high.multiplier, index, speed)


def _blend(car, length_m, grade_rad, speed, target, nodes, limit_j, steps: int = 40):
    """Move the speeds of ``nodes`` part of the way to ``target`` while within the budget.

    The fraction t in [0, 1] is bisected for the largest t whose plan is feasible and
    consumes at most ``limit_j``; the blend is kept only when it saves time.
    """

    def blended(t):
        return np.where(nodes, speed + t * (target - speed), speed)

    def acceptable(t):
        forces = _plan_intervals(car, length_m, grade_rad, blended(t))
        return bool(np.all(forces.feasible)) and float(np.sum(forces.energy_j)) <= limit_j

    low, high = 0.0, 1.0
    for _ in range(steps):
        middle = 0.5 * (low + high)
        if acceptable(middle):
            low = middle
        else:
            high = middle
    if low == 0.0:
        return speed
    before = float(np.sum(_plan_intervals(car, length_m, grade_rad, speed).time_s))
    after = float(np.sum(_plan_intervals(car, length_m, grade_rad, blended(low)).time_s))
    return blended(low) if after < before else speed


# --------------------------------------------------------------------------------------
# Grids for each pass
# --------------------------------------------------------------------------------------
def _node_grid(step, cap):
    """Full grid 0, step, 2 step, ... below the cap, and the cap itself [m s^-1]."""
    grid = np.arange(0.0, cap + 0.5 * step, step)
    grid = grid[grid < cap - 1e-9 * max(cap, 1.0)]
    return np.append(grid, cap)


def _full_grids(step, caps, initial, final, window=None) -> _Grids:
    """Every grid speed at every node; fixed end speeds alone; shared ends for laps."""
    speeds = [_node_grid(step, cap) for cap in caps]
    if initial is not None:
        speeds[0] = np.array([initial])
    if isinstance(final, float):
        speeds[-1] = np.array([final])
    periodic = final == "initial"
    if periodic:
        shared = _node_grid(step, min(caps[0], caps[-1]))
        if window is not None:
            inside = (shared >= window[0] - 1e-12) & (shared <= window[1] + 1e-12)
            shared = shared[inside] if inside.any() else shared
        speeds[0] = speeds[-1] = shared
    return _Grids(speeds, np.full(len(speeds), float(step)), periodic)


def _band(center, spacing, cap):
    """Speeds ``spacing`` apart within +-BAND_HALF_WIDTH_STEPS * REFINE_RATIO of them."""
    half = BAND_HALF_WIDTH_STEPS * REFINE_RATIO
    return np.unique(np.clip(center + spacing * np.arange(-half, half + 1), 0.0, cap))


def _band_grids(plan: _Plan, previous: _Grids, caps, shrink) -> _Grids:
    """Bands around the plan's speeds; nodes with a single speed keep it.

    Where ``shrink`` (per node, or one flag for all) is set, the new spacing is the
    previous one divided by ``REFINE_RATIO`` and the band spans +-BAND_HALF_WIDTH_STEPS
    previous spacings; elsewhere the previous band is re-centred on the plan.
    """
    spacing = np.where(shrink, previous.step_mps / REFINE_RATIO, previous.step_mps)
    if previous.periodic:
        spacing[0] = spacing[-1] = max(spacing[0], spacing[-1])
    speeds = [grid if grid.size == 1 else _band(center, width, cap)
              for center, grid, width, cap in zip(plan.speed, previous.speeds, spacing, caps)]
    if previous.periodic:
        speeds[-1] = speeds[0] = _band(plan.speed[0], spacing[0], min(caps[0], caps[-1]))
    return _Grids(speeds, spacing, previous.periodic)


def _band_edges(plan: _Plan, grids: _Grids, caps) -> np.ndarray:
    """Per node: the plan sits on an edge of its band that is not the 0 or cap bound."""
    touching = np.zeros(len(grids.speeds), dtype=bool)
    for k, (i, grid, cap) in enumerate(zip(plan.index, grids.speeds, caps)):
        if grid.size > 1:
            touching[k] = (i == 0 and grid[0] > 0.0) or (i == grid.size - 1 and grid[-1] < cap)
    return touching


# --------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------
def _require(condition: bool, message: str):
    if not condition:
        raise InputError(f"{_WHO}: {message}")


def _check_inputs(distance, grade, limit, car: _Car, budget, initial, final, step, vmax):
    _require(distance.ndim == 1 and distance.size >= 2,
             "distance_m needs at least two nodes in a one-dimensional array.")
    _require(grade.shape == distance.shape and limit.shape == distance.shape,
             "grade_angle_rad and speed_limit_mps need one value per node of distance_m.")
    _require(bool(np.all(np.isfinite(distance))), "distance_m contains a value that is not finite.")
    steps = np.diff(distance)
    if not np.all(steps > 0.0):
        bad = int(np.argmin(steps > 0.0)) + 1
        raise InputError(f"{_WHO}: distance_m must be strictly increasing, but node {bad} "
                         f"({distance[bad]} m) is not after node {bad - 1}.")
    _require(bool(np.all(np.abs(grade) < 0.5 * np.pi)),
             "grade_angle_rad must be finite angles between -pi/2 and pi/2.")
    _require(not np.any(np.isnan(limit)) and bool(np.all(limit >= 0.0)),
             "speed_limit_mps must be non-negative (inf for no limit), not NaN.")
    for name in ("mass_kg", "effective_mass_kg", "density_kg_m3", "max_drive_power_w"):
        value = getattr(car, name)
        _require(math.isfinite(value) and value > 0.0, f"{name} must be positive, not {value}.")
    for name in ("drag_area_m2", "mu1", "mu2_s_per_m", "max_drive_force_n", "max_regen_force_n",
                 "max_brake_force_n", "aux_power_w"):
        value = getattr(car, name)
        _require(math.isfinite(value) and value >= 0.0,
                 f"{name} must be a non-negative number, not {value}.")
    _require(math.isfinite(car.lift_area_m2), "lift_area_m2 must be a finite number.")
    _require(math.isfinite(car.solar_power_w), "solar_power_w must be a finite number.")
    _require(0.0 < car.drive_efficiency <= 1.0,
             f"drive_efficiency must lie in (0, 1], not {car.drive_efficiency}.")
    _require(0.0 <= car.regen_efficiency <= 1.0,
             f"regen_efficiency must lie in [0, 1], not {car.regen_efficiency}.")
    _require(math.isfinite(budget), f"energy_budget_j must be a finite number, not {budget}.")
    _require(initial is None or (math.isfinite(initial) and initial >= 0.0),
             f"initial_speed_mps must be None or a non-negative speed, not {initial}.")
    _require(final is None or final == "initial"
             or (isinstance(final, float) and math.isfinite(final) and final >= 0.0),
             f"final_speed must be None, 'initial' or a non-negative speed, not {final!r}.")
    _require(math.isfinite(step) and step > 0.0,
             f"speed_step_mps must be a positive speed, not {step}.")
    _require(math.isfinite(vmax) and vmax > 0.0,
             f"max_speed_mps must be a finite positive speed, not {vmax}.")


def _as_float(value, name):
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InputError(f"{_WHO}: {name} must be a number, not {value!r}.") from None


def _as_final(final_speed):
    if final_speed is None or isinstance(final_speed, str):
        return final_speed
    return _as_float(final_speed, "final_speed")


# --------------------------------------------------------------------------------------
# The public solver
# --------------------------------------------------------------------------------------
def dp_minimum_time(
    distance_m, grade_angle_rad, speed_limit_mps, *, mass_kg, effective_mass_kg,
    drag_area_m2, lift_area_m2, mu1, mu2_s_per_m, density_kg_m3, drive_efficiency,
    regen_efficiency, max_drive_power_w, max_drive_force_n, max_regen_force_n,
    max_brake_force_n, aux_power_w, solar_power_w, energy_budget_j,
    initial_speed_mps: float | None, final_speed, speed_step_mps: float = 0.25,
    max_speed_mps: float = 40.0,
) -> DPResult:
    """Globally minimum-time node speeds under an energy budget, by dynamic programming.

    The model is the trapezoidal transcription described in the module docstring.  The
    energy budget is met by Lagrangian relaxation: ``sum(dt) + lam * sum(consumed)`` is
    minimised exactly over a grid of speeds per node, and ``lam`` is searched until the
    plan's energy meets the budget (``lam = 0`` when it does not bind).  Stretches of the
    plan just above the budget are then spliced in while the budget allows.

    Passes:

    1. scouting, on a grid ``SCOUT_RATIO`` times coarser than ``speed_step_mps``, only to
       bracket ``lam`` (and, for laps, the start speed) cheaply;
    2. the first full pass: every multiple of ``speed_step_mps`` up to each node's limit,
       and the limit itself;
    3. refinement: grids ``REFINE_RATIO`` times finer restricted to
       +-``BAND_HALF_WIDTH_STEPS`` previous steps around the previous plan, repeated until
       the time changes by less than ``1e-5`` relative (a plan that touches its band's
       edge is re-solved on a re-centred band at the same step).

    Laps (``final_speed="initial"`` with a free start): the first and the last node share
    one set of candidate speeds, and the backward recursion carries one value vector per
    candidate end speed until the vectors differ only by constants (the optimal paths to
    all end candidates have merged), after which a single vector continues exactly.  The
    scouting pass tries every scouting-grid speed as the common start/end speed, the
    first full pass the grid speeds within +-``BAND_HALF_WIDTH_STEPS`` scouting steps of
    the scout's choice (25 candidates by default), the refinement passes their bands.
    The extra cost is the number of candidates times the intervals before the merge,
    typically 10 to 20 intervals on a hilly road; on a perfectly uniform road (exact ties)
    the vectors may never merge and a pass then costs up to 25 times a plain one.

    The plan's energy is at most the budget (plus 1e-9 relative for rounding).

    Not enforced: the battery's intermediate bounds (min_soc, max_soc) along the way;
    only the total energy over the stretch is limited.  The sun is constant and the air
    still.

    Parameters
    ----------
    distance_m : node positions s_0 < ... < s_N [m]
    grade_angle_rad : road angle per node, positive uphill [rad]
    speed_limit_mps : speed limit per node, inf for none [m s^-1]
    mass_kg : total mass M [kg]
    effective_mass_kg : M_e, with rotating inertia [kg]
    drag_area_m2 : c_D A_D [m^2]
    lift_area_m2 : c_L A_D, positive up [m^2]
    mu1 : rolling coefficient [-]
    mu2_s_per_m : rolling speed coefficient [s m^-1]
    density_kg_m3 : air density [kg m^-3]
    drive_efficiency : battery to wheel [-]
    regen_efficiency : wheel to battery while regenerating [-]
    max_drive_power_w : limit on drive force times speed [W]
    max_drive_force_n : limit on the drive force [N]
    max_regen_force_n : largest regenerative force [N] (0 for none)
    max_brake_force_n : largest friction braking force [N]
    aux_power_w : constant electrical load [W]
    solar_power_w : constant solar power into the battery [W]
    energy_budget_j : battery energy the stretch may consume,
        (initial_soc - final_soc) * capacity [J]
    initial_speed_mps : speed at the first node [m s^-1], or None for free
    final_speed : speed at the last node [m s^-1], None for free, or "initial" for the
        same speed as the first node
    speed_step_mps : step of the first full speed grid [m s^-1]
    max_speed_mps : cap on every node's speed [m s^-1]

    Returns
    -------
    DPResult
        ``feasible=False`` with ``min_energy_j`` (and the least-energy plan) when the
        budget is below the least energy any grid plan needs; with ``min_energy_j=None``
        and NaN speeds when no plan meets the force, brake and speed limits at all.

    Raises
    ------
    InputError
        When an argument is malformed (one sentence naming the argument).
    """
    names = ("mass_kg", "effective_mass_kg", "drag_area_m2", "lift_area_m2", "mu1",
             "mu2_s_per_m", "density_kg_m3", "drive_efficiency", "regen_efficiency",
             "max_drive_power_w", "max_drive_force_n", "max_regen_force_n",
             "max_brake_force_n", "aux_power_w", "solar_power_w")
    values = (mass_kg, effective_mass_kg, drag_area_m2, lift_area_m2, mu1, mu2_s_per_m,
              density_kg_m3, drive_efficiency, regen_efficiency, max_drive_power_w,
              max_drive_force_n, max_regen_force_n, max_brake_force_n, aux_power_w,
              solar_power_w)
    car = _Car(*(_as_float(v, n) for v, n in zip(values, names)))
    try:
        distance = np.asarray(distance_m, dtype=float)
        grade = np.asarray(grade_angle_rad, dtype=float)
        limit = np.asarray(speed_limit_mps, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{_WHO}: distance_m, grade_angle_rad and speed_limit_mps must be "
                         "arrays of numbers.") from None
    initial = None if initial_speed_mps is None else _as_float(initial_speed_mps,
                                                               "initial_speed_mps")
    final = _as_final(final_speed)
    budget = _as_float(energy_budget_j, "energy_budget_j")
    step = _as_float(speed_step_mps, "speed_step_mps")
    vmax = _as_float(max_speed_mps, "max_speed_mps")
    _check_inputs(distance, grade, limit, car, budget, initial, final, step, vmax)
    if final == "initial" and initial is not None:
        final = initial
    caps = np.minimum(np.minimum(limit, vmax), reachable_speed_mps(car, grade, initial))
    length = np.diff(distance)

    def no_plan(reason):
        return DPResult(False, np.full(distance.size, np.nan), math.inf, math.nan, math.nan,
                        None, reason)

    if initial is not None and initial > caps[0]:
        return no_plan(f"the initial speed {initial} m/s exceeds the first node's limit "
                       f"{caps[0]} m/s.")
    if isinstance(final, float) and final > caps[-1]:
        return no_plan(f"the final speed {final} m/s exceeds the last node's limit "
                       f"{caps[-1]} m/s.")

    def solver(grids):
        return _make_solver(car, length, grade, grids)

    # 1. Scouting: brackets the multiplier (and, for laps, the start speed) cheaply.
    scout_solve = solver(_full_grids(SCOUT_RATIO * step, caps, initial, final))
    scout, _ = _search_multiplier(scout_solve, budget, 0.0, _energy_tolerance(budget),
                                  SCOUT_SEARCH)
    hint = None if scout is None else scout.multiplier
    centre = scout if scout is not None else scout_solve(math.inf)   # least energy
    window = None
    if centre is not None:
        half_width = BAND_HALF_WIDTH_STEPS * SCOUT_RATIO * step
        window = (centre.speed[0] - half_width, centre.speed[0] + half_width)

    # 2. The first full pass.
    grids = _full_grids(step, caps, initial, final, window)
    tolerance = _energy_tolerance(budget, scout)
    plan, above = _search_multiplier(solver(grids), budget, hint, tolerance, FIRST_SEARCH)
    if plan is None:
        least = _least_energy(car, length, grade, caps, grids)
        if least is None:
            return no_plan("no speed plan satisfies the force, brake and speed limits.")
        if least.energy_j > budget + tolerance:
            return DPResult(False, least.speed, least.time_s, least.energy_j, math.inf,
                            least.energy_j,
                            f"the energy budget {budget / 3600.0:.1f} Wh is below the least "
                            f"energy any plan needs, {least.energy_j / 3600.0:.1f} Wh.")
        plan, above = least, None
    periodic = grids.periodic
    plan = _splice(car, length, grade, plan, above, budget, periodic)

    # 3. Refinement on bands around the plan.
    shrink = True
    for _ in range(MAX_REFINEMENT_PASSES):
        grids = _band_grids(plan, grids, caps, shrink)
        hint = plan.multiplier if math.isfinite(plan.multiplier) else None
        refined, above = _search_multiplier(solver(grids), budget, hint, tolerance, BAND_SEARCH)
        if refined is None:
            break
        refined = _splice(car, length, grade, refined, above, budget, periodic)
        change = abs(refined.time_s - plan.time_s) / plan.time_s
        plan = refined
        if change < RELATIVE_TIME_TOLERANCE:
            break
        shrink = ~_band_edges(plan, grids, caps)
    return DPResult(True, plan.speed, plan.time_s, plan.energy_j, plan.multiplier, None)


def reachable_speed_mps(car, grade_angle_rad, initial_speed_mps: float | None) -> float:
    """The highest speed any plan of this car can hold on this road [m s^-1].

    The grids stop here instead of at a speed limit the car can never reach, so a limit
    of 1e6 km/h costs no more memory than the car's own top speed.

    Parameters
    ----------
    car : the DP's car (power, drag area, density, mass)
    grade_angle_rad : road angle per node [rad]
    initial_speed_mps : a fixed start speed [m s^-1], or None

    Returns
    -------
    float: ``TOP_SPEED_MARGIN`` times the top-speed bound on the steepest descent, or
    the fixed start speed where that is higher; ``inf`` without drag
    """
    descent = max(0.0, -float(np.min(np.sin(grade_angle_rad))))
    top = top_speed_bound_mps(car.max_drive_power_w, car.drag_area_m2, car.density_kg_m3, car.mass_kg, descent)
    return max(TOP_SPEED_MARGIN * top, initial_speed_mps or 0.0)


def _energy_tolerance(budget_j: float, plan: _Plan | None = None) -> float:
    """Rounding allowance on the energy budget [J]."""
    scale = max(abs(budget_j), 1.0) if plan is None else max(abs(budget_j), abs(plan.energy_j))
    return 1e-9 * max(scale, 1.0)


def _least_energy(car, length, grade, caps, grids) -> _Plan | None:
    """The least-energy plan over the grid, refined on bands until its energy settles."""
    plan = _make_solver(car, length, grade, grids)(math.inf)
    for _ in range(MAX_REFINEMENT_PASSES if plan is not None else 0):
        grids = _band_grids(plan, grids, caps, True)
        refined = _make_solver(car, length, grade, grids)(math.inf)
        change = abs(refined.energy_j - plan.energy_j)
        plan = refined
        if change <= 1e-7 * max(abs(plan.energy_j), 1.0):
            break
    return plan
