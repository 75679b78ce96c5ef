"""Solve the minimum-time problem: mesh, first guess, IPOPT, retries, checks, the plan.

IPOPT options (and why):

``mu_strategy = adaptive``
    the barrier parameter follows the progress; from a near-optimal first guess it
    needs markedly fewer iterations than the monotone default.
``tol = 1e-8`` and ``acceptable_tol = 1e-6``
    the arrival time is the objective, scaled to ~1: 1e-8 is far below the mesh error.
``nlp_scaling_method = none``
    the transcription scales every variable and defect itself (:mod:`planner.transcription`).
``linear_solver = mumps``
    ships with CasADi's IPOPT; the KKT systems are banded, which it factorises in time
    linear in the nodes.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from . import mesh as mesh_module
from . import physics
from .errors import InfeasibleError, SolverFailure
from .guess import boundary_ramps, interval_controls, limited_profile, node_controls, speed_envelope
from .plan import J_PER_WH, Plan
from .problem import VehicleModel, boundary_from_scenario, sample_stretch
from .resimulate import resimulate
from .scenario import Scenario
from .transcription import Scales, transcribe

#: Largest accepted re-simulation deviation, time of the total and energy of the
#: energy throughput [-].
RESIMULATION_TOLERANCE = 1e-3


@dataclass
class SolveOptions:
    """How to solve, beyond the scenario's own ``[solver]`` table.

    Attributes
    ----------
    quiet : no IPOPT output
    step_m : collocation step [m]; the scenario's ``route.step_m`` when None
    global_guess : use the dynamic-programming guess where it applies; scenario's when None
    refine : refine the mesh where the re-simulation disagrees (off for mesh studies)
    """

    quiet: bool = True
    step_m: float | None = None
    global_guess: bool | None = None
    refine: bool = True


def load_route_for(scenario: Scenario):
    """The scenario's route (file or built-in), cleaned as the importer does."""
    from .route import load_builtin_route, load_route

    config = scenario.route
    if config.builtin:
        return load_builtin_route(config.builtin, smoothing_m=config.smoothing_m)
    return load_route(config.file, smoothing_m=config.smoothing_m)


def models_for(scenario: Scenario, route, horizon_s: float):
    """The solar and wind models of a scenario on a route."""
    from .solar import make_solar_model
    from .wind import make_wind_model

    solar = make_solar_model(
        scenario.solar, route, scenario.race.start, horizon_s, stationary_tilt_deg=scenario.race.stationary_tilt_deg
    )
    return solar, make_wind_model(scenario.environment)


def solve(scenario: Scenario, route=None, options: SolveOptions | None = None, solar_model=None, wind_model=None) -> Plan:
    """The minimum-time plan of a scenario.

    Parameters
    ----------
    scenario : the scenario
    route : a :class:`planner.route.Route`; loaded from the scenario when None
    options : :class:`SolveOptions`
    solar_model, wind_model : override the scenario's sun and wind models

    Returns
    -------
    :class:`planner.plan.Plan`, re-simulated and within tolerance

    Raises
    ------
    InfeasibleError
        when the race cannot be finished (with the energy missing where it is known)
    SolverFailure
        when IPOPT fails from every start tried
    """
    options = options or SolveOptions()
    if route is None:
        route = load_route_for(scenario)
    if (scenario.environment.wind_speed_mps or scenario.environment.wind_file) and not route.has_coordinates:
        from .errors import InputError

        raise InputError(
            f"{scenario.source or 'scenario'}: wind needs the car's heading, but route "
            f"{route.name or route.source} has no latitude_deg/longitude_deg."
        )
    if scenario.race.driving_window or scenario.race.control_stops:
        from .multiday import solve_multiday

        return solve_multiday(scenario, route, options, solar_model=solar_model)
    step = options.step_m or scenario.route.step_m
    boundary = boundary_from_scenario(scenario)
    use_dp = scenario.solver.global_guess if options.global_guess is None else options.global_guess
    # The sun's tables cover the race at HORIZON_SPEED_MPS first; a slower plan (or a
    # failure) with them is solved again with tables long enough for SLOWEST_SPEED_MPS.
    horizons = [route.length_m / speed + 3600.0 for speed in (HORIZON_SPEED_MPS, SLOWEST_SPEED_MPS)]
    if solar_model is not None or scenario.solar.model != "clear-sky":
        horizons = horizons[-1:]  # only the clear-sky tables depend on the horizon
    stretch = sample_stretch(route, stretch_mesh(route, step, boundary.initial_speed_mps), scenario.race.max_speed_kph)
    for horizon_s in horizons:
        last = horizon_s == horizons[-1]
        own_solar, own_wind = models_for(scenario, route, horizon_s) if not (solar_model and wind_model) else (None, None)
        model = VehicleModel(scenario, solar_model or own_solar, wind_model or own_wind)
        check_climbable(model, stretch)
        try:
            plan = solve_stretch_with_fallback(
                model, stretch, boundary, scenario, route, quiet=options.quiet, use_dp=use_dp,
                refinements=MAX_REFINEMENTS if options.refine else 0,
            )
        except (InfeasibleError, SolverFailure):
            if last:
                raise
            continue
        if last or plan.time_s[-1] <= horizon_s - 3600.0:
            break
    return plan


#: Speed whose arrival time the sun's tables cover first [m s^-1] (36 km/h).
HORIZON_SPEED_MPS = 10.0
#: Speed whose arrival time the sun's tables cover at the most [m s^-1] (18 km/h).
SLOWEST_SPEED_MPS = 5.0


def stretch_mesh(route, step_m: float, initial_speed_mps, start_m: float = 0.0, end_m: float | None = None):
    """Mesh nodes for a stretch: limit changes as nodes, graded refinement at the start and the changes."""
    end_m = route.length_m if end_m is None else end_m
    changes = [c for c in route.speed_limit_changes() if start_m < c < end_m]
    refine = list(changes) + [0.0]
    nodes = mesh_module.build_mesh(end_m - start_m, step_m, [c - start_m for c in changes], [r - start_m if r else 0.0 for r in refine])
    return nodes + start_m


def check_climbable(model: VehicleModel, stretch) -> None:
    """Raise InfeasibleError when a grade needs more force than the motor has at creeping speed."""
    car = model.car
    creep = 1.0
    needed = model.resisting_force(np.full(stretch.distance_m.size, creep), stretch.grade_rad, stretch.distance_m)
    available = min(car.max_drive_force_n, car.max_drive_power_w / creep)
    worst = int(np.argmax(needed))
    if needed[worst] > available:
        raise InfeasibleError(
            f"the grade of {np.tan(stretch.grade_rad[worst]) * 100:.1f} % at {stretch.distance_m[worst] / 1000:.2f} km "
            f"needs {needed[worst]:.0f} N at the wheel but the motor gives at most {available:.0f} N "
            f"({needed[worst] - available:.0f} N short)."
        )


def _typical_speed(stretch, boundary) -> float:
    return float(np.clip(np.median(np.minimum(stretch.speed_limit_mps, 40.0)) * 0.6, 5.0, 30.0))


def drive_stretch(model: VehicleModel, stretch, boundary, speed, substeps: int = 1, ceiling: bool = True):
    """Re-simulate node speeds over a stretch from its start state (guesses and scans).

    With ``ceiling`` a full battery spills the array's surplus, as the car's would;
    without it the battery banks everything (a guess's bookkeeping, not a car)."""
    return resimulate(
        model,
        stretch.distance_m,
        speed,
        grade_rad_at=lambda s: np.interp(s, stretch.distance_m, stretch.grade_rad),
        heading_deg_at=None if stretch.heading_deg is None else circular_interpolator(stretch.distance_m, stretch.heading_deg),
        start_time_s=boundary.start_time_s,
        initial_energy_j=boundary.initial_energy_j,
        max_energy_j=boundary.max_energy_j if ceiling else None,
        substeps=substeps,
    )


def cruise_guess(model: VehicleModel, stretch, boundary, energy_budget_j: float):
    """A cruise-speed first guess whose battery energy just meets the budget.

    The guess is the fastest cruise that would finish were the battery as large as it
    needs to be (a full battery's surplus banked); whether the race can be finished is
    judged with the battery's ceiling and floor, by any cruise.

    Returns
    -------
    node speeds [m s^-1], the re-simulation of that profile (battery with its ceiling),
    and whether that cruise finishes within the battery's limits
    """
    limit = float(np.max(stretch.speed_limit_mps))
    envelope = speed_envelope(model, stretch, boundary)
    ramps = boundary_ramps(model, stretch, boundary)

    def drive(cruise, ceiling):
        speed = limited_profile(envelope, cruise, boundary, ramps)
        return speed, drive_stretch(model, stretch, boundary, speed, substeps=2, ceiling=ceiling)

    def finishes(run):
        return boundary.initial_energy_j - run.final_energy_j <= energy_budget_j and np.min(run.energy_j) >= boundary.min_energy_j

    def fastest(ceiling):
        low, high = 1.0, limit
        speed, run = drive(high, ceiling)
        if finishes(run):
            return speed, run, True
        best = drive(low, ceiling)
        found = finishes(best[1])
        for _ in range(40):
            middle = 0.5 * (low + high)
            candidate = drive(middle, ceiling)
            if finishes(candidate[1]):
                low, best, found = middle, candidate, True
            else:
                high = middle
            if high - low < 1e-2:
                break
        return best[0], best[1], found

    # The guess: the cruise that meets the budget with the battery banking all it is
    # offered (where the ceiling binds, the capped bisection settles on a slower cruise,
    # and a clear-sky day on a small battery finds none at all).  The verdict: whether
    # any cruise finishes with the ceiling.
    speed, _, _ = fastest(ceiling=False)
    run = drive_stretch(model, stretch, boundary, speed, substeps=2)
    found = finishes(run) or fastest(ceiling=True)[2]
    return speed, run, found


def minimum_cruise_energy(model: VehicleModel, stretch, boundary) -> float:
    """Least energy [J] any cruise speed needs to finish (scan over cruise speeds)."""
    limit = float(np.max(stretch.speed_limit_mps))
    envelope = speed_envelope(model, stretch, boundary)
    ramps = boundary_ramps(model, stretch, boundary)
    needs = []
    for cruise in np.linspace(1.0, limit, 40):
        speed = limited_profile(envelope, cruise, boundary, ramps)
        run = drive_stretch(model, stretch, boundary, speed, substeps=1)
        needs.append(boundary.initial_energy_j - run.final_energy_j)
    return float(np.min(needs))


def dp_guess(model: VehicleModel, stretch, boundary, energy_budget_j: float):
    """Node speeds [m s^-1] of the dynamic-programming optimum, or None where it does not apply."""
    from .dp import dp_minimum_time
    from .solar import ConstantSolar

    if not isinstance(model.solar_model, ConstantSolar) or not model.calm:
        return None
    car = model.car
    result = dp_minimum_time(
        stretch.distance_m,
        stretch.grade_rad,
        stretch.speed_limit_mps,
        mass_kg=car.mass_kg,
        effective_mass_kg=model.effective_mass,
        drag_area_m2=car.drag_area_m2,
        lift_area_m2=car.lift_area_m2,
        mu1=car.mu1,
        mu2_s_per_m=car.mu2_s_per_m,
        density_kg_m3=model.density,
        drive_efficiency=car.drive_efficiency,
        regen_efficiency=car.regen_efficiency,
        max_drive_power_w=car.max_drive_power_w,
        max_drive_force_n=car.max_drive_force_n,
        max_regen_force_n=car.max_regen_force_n if car.regen_efficiency > 0 else 0.0,
        max_brake_force_n=car.max_brake_force_n,
        aux_power_w=car.aux_power_w,
        solar_power_w=float(model.solar_model.power_w(0.0, 0.0)),
        energy_budget_j=energy_budget_j,
        initial_speed_mps=boundary.initial_speed_mps,
        final_speed=boundary.final_speed,
        speed_step_mps=0.5,
        max_speed_mps=float(np.max(stretch.speed_limit_mps)),
    )
    return result.speed_mps if result.feasible else None


def _ipopt_options(quiet: bool, max_iterations: int, tolerance: float, max_wall_time_s: float | None = None) -> dict:
    """IPOPT's options; ``max_wall_time_s`` [s] bounds one solve's wall time (none by default)."""
    limits = {} if max_wall_time_s is None else {"ipopt.max_wall_time": float(max_wall_time_s)}
    return limits | {
        "ipopt.mu_strategy": "adaptive",
        "ipopt.tol": tolerance,
        "ipopt.acceptable_tol": 1e-6,
        # complementarity to the same tolerance: active speed limits are then met to ~1e-7
        "ipopt.compl_inf_tol": tolerance * 10.0,
        "ipopt.acceptable_iter": 10,
        "ipopt.max_iter": max_iterations,
        "ipopt.nlp_scaling_method": "none",
        "ipopt.linear_solver": "mumps",
        "ipopt.print_level": 0 if quiet else 5,
        "ipopt.print_frequency_iter": 1 if quiet else 5,
        "ipopt.sb": "yes",
        "print_time": False,
    }


def _guess_from_speed(model, stretch, boundary, speed, scales, method):
    # without the ceiling, as the spill zone is chosen from where this battery would
    # overfill (with it, the WSC survey took 252 IPOPT iterations instead of 30)
    run = drive_stretch(model, stretch, boundary, speed, substeps=1, ceiling=False)
    time = run.time_s[run.node_index]
    energy = np.clip(run.energy_j[run.node_index], boundary.min_energy_j, boundary.max_energy_j)
    guess = {"speed": speed, "time": time, "energy": energy}
    controls = interval_controls if method == "trapezoidal" else node_controls
    guess.update(controls(model, stretch, speed, time))
    if method == "hermite-simpson":
        mid = lambda values: 0.5 * (values[1:] + values[:-1])
        guess.update({name + "_mid": mid(guess[name]) for name in ("speed", "drive", "regen", "brake")})
    return guess


#: Rounds of mesh refinement after the first solve [-].
MAX_REFINEMENTS = 14
#: Refinement stops once the mesh has grown by this factor [-] ...
MAX_NODE_GROWTH = 4.0
#: ... and has this many nodes [-] (small problems may grow further: their solves are cheap).
MIN_NODE_CAP = 2400
#: Once a plan within the tolerance exists, the refinement towards half the tolerance stops
#: at this many nodes instead [-]: the larger cap is for plans still outside it (random
#: cases that stayed 0.1-0.4 % off at 800 nodes converge by 2,400), and refining a plan
#: already within the tolerance that far cost minutes a case.
ACCEPTED_NODE_CAP = 800
#: Intervals shorter than this are not split [m]: one random case's start from rest was
#: halved to 4 cm, and IPOPT then called the refined problem infeasible (it solves with
#: 1 or 2 m here, not with 0.5 m); a crawl from rest on a tiny battery needs its first
#: intervals near a metre for the profile's own bookkeeping (2 m is too coarse there).
SHORTEST_SPLIT_M = 1.0
#: IPOPT iteration limit on a refined mesh [-] (the scenario's own limit if lower): from
#: the previous plan a refined mesh converged in 30-250 iterations on the random cases
#: looked at; one Hermite-Simpson case ran a refined mesh to the default 3,000 (150 s)
#: from each of three starts and failed.
REFINED_MAX_ITERATIONS = 500
#: Wall time of one solve on a refined mesh, as a multiple of the first mesh's solve, and
#: at least REFINED_MIN_WALL_TIME_S [s]: a crawling random case's refined start was 1e4
#: infeasible, and IPOPT, regularising hard, took about a second an iteration, with up to
#: 500 iterations from each of three starts (first mesh 1 s, the rounds before 4-19 s).  A refined solve is an
#: improvement only (the previous plan stands when it fails), so a bound on its wall time
#: costs no plan; it does make the rare case at that bound depend on the machine's speed.
REFINED_WALL_TIME_FACTOR = 20.0
REFINED_MIN_WALL_TIME_S = 30.0
#: Reserve above the battery floor, as a multiple of the last re-simulated dip below it [-].
FLOOR_RESERVE_FACTOR = 1.5


def solve_stretch(
    model: VehicleModel, stretch, boundary, scenario: Scenario, route, quiet=True, use_dp=True, refinements=None
) -> Plan:
    """Solve one driving stretch: first guesses, IPOPT with retries, mesh refinement.

    After each solve the plan is re-simulated; while its time or energy deviates by more
    than half the accepted tolerance, the intervals carrying the largest share of the
    deviation are halved and the problem is solved again from the previous plan.
    """
    method = scenario.solver.transcription
    budget = boundary.initial_energy_j - boundary.final_min_energy_j
    clock = _time.perf_counter()
    first_speed, first_run, cruise_finishes = cruise_guess(model, stretch, boundary, budget)
    tentative = None
    if not cruise_finishes:
        least = minimum_cruise_energy(model, stretch, boundary)
        missing = max(least - budget, 0.0) / J_PER_WH
        tentative = InfeasibleError(
            f"the battery and the sun cannot finish this race: even the most economical cruise needs "
            f"{least / J_PER_WH:.0f} Wh against {budget / J_PER_WH:.0f} Wh available, {missing:.0f} Wh missing.",
            shortfall_wh=missing,
        )
    starts = []
    if use_dp and tentative is None:
        dp_speed = dp_guess(model, stretch, boundary, budget)
        if dp_speed is not None:
            starts.append(("dynamic programming", dp_speed))
    starts.append(("cruise", first_speed))
    scales = Scales(
        speed_mps=_typical_speed(stretch, boundary),
        energy_j=max(boundary.max_energy_j, 1.0),
        time_s=max(first_run.final_time_s - boundary.start_time_s, 1.0),
        force_n=max(model.car.max_drive_force_n, 1.0),
        typical_force_n=max(float(model.resisting_force(_typical_speed(stretch, boundary), 0.0)), 1.0),
    )
    attempts, iterations = [], 0
    plan = None
    refinements = MAX_REFINEMENTS if refinements is None else refinements
    first_nodes = largest_nodes = stretch.distance_m.size
    meshes = 1  # meshes solved on [-]
    first_mesh, first_starts = stretch.distance_m, list(starts)
    previous = previous_run = run = None
    # Energy held back above the floor [J]: when the refinement is spent and the
    # re-simulated battery still dips below the floor between nodes (by more than the
    # tolerance) while time and energy agree, the last mesh is solved once more with its
    # nodes kept that far above the floor.
    reserve_j = 0.0
    round_index = 0
    first_solve_s = 0.0  # wall time of the first mesh's solve [s]
    # The latest plan within the check's tolerance: on rough roads a finer mesh may find
    # another local optimum whose errors are larger (their sign alternates between rounds).
    accepted = None
    while True:
        nlp_boundary = replace(boundary, min_energy_j=boundary.min_energy_j + reserve_j)
        refined_mesh = round_index > 0
        limits = (scenario.solver.max_iterations, None) if not refined_mesh else (
            min(scenario.solver.max_iterations, REFINED_MAX_ITERATIONS),
            max(REFINED_MIN_WALL_TIME_S, REFINED_WALL_TIME_FACTOR * first_solve_s),
        )
        solve_clock = _time.perf_counter()
        plan, stats = _solve_on_mesh(model, stretch, nlp_boundary, scenario, scales, starts, quiet, attempts, *limits)
        if not refined_mesh:
            first_solve_s = _time.perf_counter() - solve_clock
        if plan is None and round_index > 0:
            # a refined mesh may fail from the previous plan (a local optimum whose
            # pulses the finer mesh cannot follow): the first guesses, on the new mesh
            fresh = [(name, np.interp(stretch.distance_m, first_mesh, speed)) for name, speed in first_starts]
            plan, stats = _solve_on_mesh(model, stretch, nlp_boundary, scenario, scales, fresh, quiet, attempts, *limits)
        if plan is None:
            # a refined mesh that fails to solve leaves the last good plan standing
            plan, run = previous, previous_run
            break
        iterations += int(stats.get("iter_count", 0))
        run = resimulate_plan(model, plan, route, max_energy_j=boundary.max_energy_j)
        previous, previous_run = plan, run
        time_error, energy_error, bookkeeping = _deviation(plan, run)
        # The node-to-node bookkeeping of the profile is refined on for the trapezoidal
        # rule, whose interval-constant forces it sees only at the nodes.
        errors = (time_error, energy_error, _floor_dip(plan, run, boundary))
        if max(errors) <= RESIMULATION_TOLERANCE:
            accepted = (plan, run, round_index)
        if method == "trapezoidal":
            errors += (bookkeeping,)
        coarse_power = power_limited_intervals(plan, model.car)
        # Power-limited intervals are split along with any other refinement (they cost
        # accuracy against the continuous optimum, never the plan's consistency), but do
        # not by themselves start a round: a re-solve costs as much as the first solve.
        converged = max(errors) <= 0.5 * RESIMULATION_TOLERANCE
        if converged:
            break
        nodes = stretch.distance_m.size
        cap = MIN_NODE_CAP if accepted is None else ACCEPTED_NODE_CAP
        spent = round_index >= refinements or nodes > max(MAX_NODE_GROWTH * first_nodes, cap)
        if not spent:
            refined = refine_nodes(
                plan, run, extra=coarse_power, bookkeeping=method == "trapezoidal", floor_j=boundary.min_energy_j
            )
            # (nothing left to split: every flagged interval is already at the shortest)
            spent = refined.size == stretch.distance_m.size
        if spent:
            dip = _floor_dip(plan, run, boundary)
            agrees = max(time_error, energy_error) <= RESIMULATION_TOLERANCE
            if refinements and not reserve_j and dip > RESIMULATION_TOLERANCE and agrees:
                reserve_j = FLOOR_RESERVE_FACTOR * dip * run.throughput_j
                # (a Hermite-Simpson plan lists its midpoints too: its node speeds only)
                starts = [("previous plan", np.interp(stretch.distance_m, plan.distance_m, plan.speed_mps))]
                continue
            break
        round_index += 1
        stretch = sample_stretch(route, refined, scenario.race.max_speed_kph)
        largest_nodes, meshes = max(largest_nodes, stretch.distance_m.size), meshes + 1
        starts = [("previous mesh", np.interp(refined, plan.distance_m, plan.speed_mps))]
    if plan is not None and accepted is not None and accepted[0] is not plan:
        final_errors = _deviation(plan, run)[:2] + (_floor_dip(plan, run, boundary),)
        if max(final_errors) > RESIMULATION_TOLERANCE:
            plan, run, round_index = accepted
    if plan is None:
        if tentative is not None:
            raise tentative
        raise SolverFailure(
            f"the optimiser found no plan ({'; '.join(attempts)}); try a larger route.step_m or check the car's limits."
        )
    plan.summary_extra.update(
        {
            "solve_time_s": _time.perf_counter() - clock,
            "iterations": iterations,
            "transcription": method,
            "mesh_refinements": round_index,
            "floor_reserve_wh": reserve_j / J_PER_WH,
            "attempts": attempts,
        }
    )
    try:
        verify_plan(model, plan, boundary, scenario, route, accuracy=refinements > 0, run=run)
    except SolverFailure as failure:
        # what was tried, for the team: the rounds, the mesh sizes and how the last ended
        raise SolverFailure(
            f"{str(failure).rstrip('.')} (tried: {len(attempts)} solves over {meshes} meshes of "
            f"{first_nodes} to {largest_nodes} nodes; last attempt, {attempts[-1]})."
        ) from None
    return plan


def solve_stretch_with_fallback(model: VehicleModel, stretch, boundary, scenario: Scenario, route, **options) -> Plan:
    """:func:`solve_stretch`; where a Hermite-Simpson solve fails (IPOPT or the check), the
    trapezoidal rule is tried on the same mesh, and the plan says so.

    Hermite-Simpson's midpoint speeds and controls give it more freedom between nodes
    than the re-simulation's force held over each half-interval can follow near hard
    stops and on tiny batteries; the trapezoidal rule's interval-constant forces are what
    the re-simulation drives.  A plan from the fallback carries
    ``transcription_fallback`` (why) in its summary.
    """
    try:
        return solve_stretch(model, stretch, boundary, scenario, route, **options)
    except SolverFailure as failure:
        if scenario.solver.transcription != "hermite-simpson" or not options.get("refinements", 1):
            raise
        trapezoidal = replace(scenario, solver=replace(scenario.solver, transcription="trapezoidal"))
        try:
            plan = solve_stretch(model, stretch, boundary, trapezoidal, route, **options)
        except SolverFailure as second:
            raise SolverFailure(f"Hermite-Simpson: {str(failure).rstrip('.')}; the trapezoidal rule, tried next: {second}") from second
        plan.summary_extra["transcription_fallback"] = f"Hermite-Simpson failed ({failure}); solved by the trapezoidal rule"
        return plan


def _floor_dip(plan: Plan, run, boundary) -> float:
    """How far the re-simulated battery falls below its floor, of the energy throughput [-]
    (the measure :func:`verify_plan` accepts up to the tolerance)."""
    return max(0.0, boundary.min_energy_j - float(np.min(run.energy_j))) / max(run.throughput_j, 1e-9)


def _deviation(plan: Plan, run) -> tuple[float, float, float]:
    """Relative deviations [-]: re-simulated time, re-simulated energy (of the throughput),
    and the profile's own bookkeeping (battery power integrated node to node by the
    trapezoidal rule against the energy column, of the throughput)."""
    time_error = abs(run.final_time_s - plan.time_s[-1]) / max(plan.total_time_s, 1e-9)
    energy_error = abs(run.final_energy_j - plan.energy_j[-1]) / max(run.throughput_j, 1e-9)
    bookkeeping = abs(float(np.sum(_bookkeeping_gap(plan)))) / max(run.throughput_j, 1e-9)
    return time_error, energy_error, bookkeeping


def _bookkeeping_gap(plan: Plan) -> np.ndarray:
    """Per interval, battery power integrated by the trapezoidal rule minus the energy drawn [J]."""
    integrated = 0.5 * (plan.battery_power_w[1:] + plan.battery_power_w[:-1]) * np.diff(plan.time_s)
    return integrated + np.diff(plan.energy_j)


#: Largest relative speed change over an interval where the motor's power limit binds [-]:
#: there a constant force over the interval under-uses the power (F <= P / max(v)).
POWER_LIMITED_SPEED_CHANGE = 0.02


def power_limited_intervals(plan: Plan, car) -> np.ndarray:
    """Intervals accelerating at the power limit with a speed change above the threshold."""
    speed = plan.speed_mps
    top = np.maximum(speed[1:], speed[:-1])
    at_limit = plan.drive_force_n[:-1] * top > 0.99 * car.max_drive_power_w
    change = np.abs(np.diff(speed)) / np.maximum(top, 1e-6)
    return np.flatnonzero(at_limit & (change > POWER_LIMITED_SPEED_CHANGE))


def refine_nodes(
    plan: Plan, run, share: float = 0.2, extra=(), bookkeeping: bool = True, floor_j: float | None = None
) -> np.ndarray:
    """Halve the intervals that carry each failing deviation (and those in ``extra``).

    Each measure of :func:`_deviation` (and the floor dip of :func:`_floor_dip` when
    ``floor_j`` is given) that exceeds half the tolerance picks its own intervals: those
    whose signed contribution adds to it, largest first, up to ``share`` of the intervals
    (for the profile's bookkeeping, the largest of either sign).
    Intervals whose error has the opposite sign reduce the measure; splitting them first
    (ranking by absolute gap) can stall the refinement on a plan whose error is spread
    thinly over many intervals of one sign, such as long coasts on gentle hills.

    Parameters
    ----------
    plan : the plan on the current mesh
    run : its re-simulation
    share : fraction of intervals each failing measure may split [-]
    extra : indices of further intervals to split
    bookkeeping : refine on the profile's node-to-node bookkeeping too
    floor_j : the battery floor [J]; a re-simulation dipping below it refines the
        intervals before the dip that drew more than planned

    Returns
    -------
    the refined node distances [m]
    """
    throughput = max(run.throughput_j, 1e-9)
    energy_gap = (np.diff(run.energy_j[run.node_index]) - np.diff(plan.energy_j)) / throughput
    time_gap = (np.diff(run.time_s[run.node_index]) - np.diff(plan.time_s)) / max(plan.total_time_s, 1e-9)
    # (measure, per-interval contribution to it)
    contributions = [(abs(np.sum(gap)), gap * np.sign(np.sum(gap))) for gap in (time_gap, energy_gap)]
    if bookkeeping:
        # the profile's bookkeeping errors sit at force changes, of either sign: each is
        # the profile's own error there, so the largest are split whatever their sign
        book_gap = _bookkeeping_gap(plan) / throughput
        contributions.append((abs(np.sum(book_gap)), np.abs(book_gap)))
    if floor_j is not None and float(np.min(run.energy_j)) < floor_j:
        # the intervals up to the lowest re-simulated point that drew more than planned
        lowest = int(np.argmin(run.energy_j))
        last = min(int(np.searchsorted(run.node_index, lowest, side="right")), energy_gap.size)
        dip = np.zeros_like(energy_gap)
        dip[:last] = -energy_gap[:last]
        contributions.append(((floor_j - float(np.min(run.energy_j))) / throughput, dip))
    count = max(1, int(share * energy_gap.size))
    worst = []
    for measure, contribution in contributions:
        if measure <= 0.5 * RESIMULATION_TOLERANCE:
            continue
        order = np.argsort(contribution)[::-1][:count]
        worst.extend(order[contribution[order] > 0.0])
    worst = np.union1d(np.asarray(worst, dtype=int), np.asarray(extra, dtype=int))
    if plan.summary_extra.get("interleaved_midpoints"):
        # Hermite-Simpson plans list the interval midpoints too: split the mesh interval
        # that holds each flagged half-interval, at its midpoint (a plan point already).
        nodes = plan.distance_m[0::2]
        split = np.unique(worst // 2)
        split = split[np.diff(nodes)[split] >= SHORTEST_SPLIT_M]
        return np.unique(np.concatenate([nodes, plan.distance_m[2 * split + 1]]))
    worst = worst[np.diff(plan.distance_m)[worst] >= SHORTEST_SPLIT_M]
    midpoints = 0.5 * (plan.distance_m[worst] + plan.distance_m[worst + 1])
    return np.unique(np.concatenate([plan.distance_m, midpoints]))


def _solve_on_mesh(model, stretch, boundary, scenario, scales, starts, quiet, attempts, max_iterations, max_wall_time_s=None):
    """IPOPT from each first guess in turn, each stopped at ``max_iterations`` [-] or
    ``max_wall_time_s`` [s]; the first plan that converges, with its stats."""
    method = scenario.solver.transcription
    for name, speed in starts:
        guess = _guess_from_speed(model, stretch, boundary, speed, scales, method)
        problem = transcribe(model, stretch, boundary, scales, method, guess)
        solver = ca.nlpsol(
            "planner", "ipopt", problem.nlp, _ipopt_options(quiet, max_iterations, scenario.solver.tolerance, max_wall_time_s)
        )
        bounds = dict(problem.bounds)
        bounds["x0"] = problem.pack(guess)
        result = solver(**bounds)
        stats = solver.stats()
        status = stats.get("return_status", "unknown")
        attempts.append(f"{name} start, {stretch.distance_m.size} nodes: {_describe_status(status)}")
        if stats.get("success") or status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            values = problem.unpack(result["x"])
            plan = build_plan(model, stretch, values, boundary.max_energy_j, scenario)
            plan.summary_extra["interleaved_midpoints"] = "speed_mid" in values
            plan.summary_extra["first_guess"] = name
            plan.summary_extra["solver_status"] = status
            return plan, stats
    return None, {}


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


def _describe_status(status: str) -> str:
    """IPOPT's return status in words."""
    return _STATUS_WORDS.get(status, status.replace("_", " ").lower())


def with_midpoints(model: VehicleModel, stretch, values: dict):
    """Hermite-Simpson values at nodes and interval midpoints, interleaved.

    The midpoint speed and controls are decision variables; the midpoint clock and battery
    energy follow from the Hermite interpolation the transcription imposes.
    """
    s, v, t, energy = stretch.distance_m, values["speed"], values["time"], values["energy"]
    ds = np.diff(s)
    s_m = 0.5 * (s[1:] + s[:-1])
    v_m = values["speed_mid"]
    with np.errstate(divide="ignore"):
        inverse = np.where(v > 0.0, 1.0 / np.maximum(v, 1e-300), 0.0)
    t_m = 0.5 * (t[1:] + t[:-1]) + ds / 8.0 * (inverse[:-1] - inverse[1:])
    traction = model.traction_energy_rate(values["drive"], values["regen"])
    bus = np.asarray(model.bus_power(s, t), dtype=float) * np.ones_like(s)
    energy_rate = -traction - bus * inverse
    e_m = 0.5 * (energy[1:] + energy[:-1]) + ds / 8.0 * (energy_rate[:-1] - energy_rate[1:])
    if v[0] <= 0.0:
        # standing start: the first interval's halves at constant acceleration
        first_half = ds[0] / (v[0] + v_m[0])
        t_m[0] = t[0] + first_half
        traction_m = model.traction_energy_rate(values["drive_mid"][0], values["regen_mid"][0])
        bus_m = float(np.asarray(model.bus_power(s_m[0], t_m[0]), dtype=float))
        e_m[0] = energy[0] - 0.25 * ds[0] * (traction[0] + traction_m) - first_half * 0.5 * (bus[0] + bus_m)

    if v.size > 2 and v[-1] <= 0.0:
        # finish at rest: the last interval's halves, as the transcription takes them
        first_half = ds[-1] / (v[-2] + v_m[-1])
        t_m[-1] = t[-2] + first_half
        traction_m = model.traction_energy_rate(values["drive_mid"][-1], values["regen_mid"][-1])
        bus_m = float(np.asarray(model.bus_power(s_m[-1], t_m[-1]), dtype=float))
        e_m[-1] = energy[-2] - 0.25 * ds[-1] * (traction[-2] + traction_m) - first_half * 0.5 * (bus[-2] + bus_m)

    def interleave(nodes, mids):
        out = np.empty(nodes.size + mids.size)
        out[0::2], out[1::2] = nodes, mids
        return out

    limit = np.asarray(stretch.speed_limit_mps, dtype=float)
    heading = None
    if stretch.heading_deg is not None:
        from .transcription import _midpoint_heading

        heading = interleave(np.asarray(stretch.heading_deg, dtype=float), _midpoint_heading(stretch))
    from .problem import Stretch
    from .transcription import _midpoint_grade

    fine = Stretch(
        distance_m=interleave(s, s_m),
        grade_rad=interleave(stretch.grade_rad, _midpoint_grade(stretch)),
        speed_limit_mps=interleave(limit, np.minimum(limit[1:], limit[:-1])),
        heading_deg=heading,
        elevation_m=interleave(stretch.elevation_m, 0.5 * (stretch.elevation_m[1:] + stretch.elevation_m[:-1])),
    )
    fine_values = {"speed": interleave(v, v_m), "time": interleave(t, t_m), "energy": interleave(energy, e_m)}
    for name in ("drive", "regen", "brake"):
        fine_values[name] = interleave(values[name], values[name + "_mid"])
    return fine, fine_values


def build_plan(model: VehicleModel, stretch, values: dict, capacity_j: float, scenario: Scenario) -> Plan:
    """A :class:`Plan` from the NLP's physical values (nodes, and midpoints for Hermite-Simpson)."""
    if "speed_mid" in values:
        stretch, values = with_midpoints(model, stretch, values)
    speed, clock = values["speed"], values["time"]
    s = stretch.distance_m
    values = dict(values)
    node_mean, per_interval = {}, {}
    interval_controls = values["drive"].size == s.size - 1
    for name in ("drive", "regen", "brake"):
        if values[name].size == s.size - 1:
            per_interval[name] = values[name]
            # Interval controls: each node carries the force of the interval it starts
            # ("from this node on"); the node's instantaneous force is taken as the mean
            # of its two intervals', so that battery power integrated node to node by
            # the trapezoidal rule keeps to the plan's energy to second order.
            interval = values[name]
            values[name] = np.r_[interval, interval[-1]]
            node_mean[name] = np.r_[interval[0], 0.5 * (interval[1:] + interval[:-1]), interval[-1]]
        else:
            node_mean[name] = values[name]
    car = model.car
    drag, rolling, along = model.road_load(speed, stretch.grade_rad, s, clock, stretch.heading_deg)
    solar = np.broadcast_to(np.asarray(model.solar_model.power_w(s, clock), dtype=float), s.shape).copy()
    battery = model.battery_power(speed, node_mean["drive"], node_mean["regen"], s, clock)
    node_wheel = node_mean["drive"] - node_mean["regen"] - node_mean["brake"]
    if interval_controls:
        # Solar energy spilled where the battery was full (the battery row is an
        # inequality): shown as array power not taken, so the columns still balance.
        dt = np.diff(clock)
        bus = car.aux_power_w - solar
        offered = -np.diff(s) * model.traction_energy_rate(per_interval["drive"], per_interval["regen"]) - dt * 0.5 * (
            bus[1:] + bus[:-1]
        )
        # The battery is accumulated again by the NLP's own interval rule, spilling only
        # what would overfill it.  IPOPT's solution also leaves interior-point slack in
        # the inequality rows away from the ceiling (about mu / price per interval, some
        # 1e-5 of the throughput per interval at tol 1e-8): energy the car would not
        # actually lose, which would otherwise grow with the number of intervals.
        # Each step is the NLP's own with its spill given back (so the result never falls
        # below the NLP's battery, which keeps to the floor).
        energy = np.empty_like(values["energy"])
        energy[0] = values["energy"][0]
        for k, step in enumerate(np.maximum(offered, np.diff(values["energy"]))):
            energy[k + 1] = min(energy[k] + step, max(capacity_j, energy[k]))
        spill = np.maximum(energy[:-1] + offered - energy[1:], 0.0)
        values["energy"] = energy
        curtailed = spill / np.maximum(dt, 1e-9)
        node_curtailed = np.r_[curtailed[0], 0.5 * (curtailed[1:] + curtailed[:-1]), curtailed[-1]]
        node_curtailed = np.minimum(node_curtailed, np.maximum(solar, 0.0))
        solar = solar - node_curtailed
        battery = battery + node_curtailed
    return Plan(
        distance_m=s.copy(),
        speed_mps=np.maximum(speed, 0.0),
        time_s=clock,
        energy_j=values["energy"],
        drive_force_n=np.maximum(values["drive"], 0.0),
        regen_force_n=np.maximum(values["regen"], 0.0),
        brake_force_n=np.maximum(values["brake"], 0.0),
        elevation_m=stretch.elevation_m,
        grade_rad=stretch.grade_rad,
        speed_limit_mps=stretch.speed_limit_mps,
        solar_power_w=solar,
        battery_power_w=np.asarray(battery, dtype=float),
        drag_n=np.asarray(drag, dtype=float),
        rolling_n=np.asarray(rolling, dtype=float),
        grade_force_n=np.asarray(along, dtype=float) * np.ones_like(s),
        capacity_j=scenario.battery.capacity_j,
        heading_deg=None if stretch.heading_deg is None else np.asarray(stretch.heading_deg, dtype=float),
        node_wheel_force_n=node_wheel if interval_controls else None,
    )


def circular_interpolator(distance_m, heading_deg):
    """Heading [deg] between nodes, interpolated on the circle (through north, not south)."""
    radians = np.radians(heading_deg)
    east, north = np.sin(radians), np.cos(radians)

    def heading_at(s):
        return np.degrees(np.arctan2(np.interp(s, distance_m, east), np.interp(s, distance_m, north))) % 360.0

    return heading_at


def resimulate_plan(model: VehicleModel, plan: Plan, route=None, substeps: int = 8, max_energy_j=None):
    """Re-simulate a plan's speed profile (see :mod:`planner.resimulate`).

    With ``route`` the grade and heading come from the route itself at every sub-step;
    without it, from the plan's nodes.
    """
    braking = plan.regen_force_n + plan.brake_force_n
    share = np.where(braking > 1e-6, plan.regen_force_n / np.maximum(braking, 1e-12), 1.0)
    if plan.node_wheel_force_n is not None:
        # interval controls: each node lists the forces of the interval it starts
        share = share[:-1]
    if route is not None:
        grade_at = lambda s: physics.grade_angle(route.grade_at(s))
        elevation_at = route.elevation_at
        heading = route.heading_at if route.has_coordinates else None
    else:
        grade_at = lambda s: np.interp(s, plan.distance_m, plan.grade_rad)
        elevation_at = lambda s: np.interp(s, plan.distance_m, plan.elevation_m)
        heading = None if plan.heading_deg is None else circular_interpolator(plan.distance_m, plan.heading_deg)
    return resimulate(
        model,
        plan.distance_m,
        plan.speed_mps,
        grade_rad_at=grade_at,
        elevation_m_at=elevation_at,
        heading_deg_at=heading,
        regen_share=share,
        start_time_s=float(plan.time_s[0]),
        initial_energy_j=float(plan.energy_j[0]),
        max_energy_j=max_energy_j,
        substeps=substeps,
    )


def verify_plan(
    model: VehicleModel, plan: Plan, boundary, scenario: Scenario, route=None, accuracy=True, run=None
) -> dict:
    """Re-simulate, record the deviations in the summary, and refuse a plan that breaks the car's limits.

    With ``accuracy`` a re-simulation deviation beyond the tolerance is refused too; a
    fixed-mesh study (no refinement) only records it.  ``run`` is the plan's re-simulation
    where the caller has it already.
    """
    if run is None:
        run = resimulate_plan(model, plan, route, max_energy_j=boundary.max_energy_j)
    time_error = abs(run.final_time_s - plan.time_s[-1]) / max(plan.total_time_s, 1e-9)
    energy_error = abs(run.final_energy_j - plan.energy_j[-1]) / max(run.throughput_j, 1e-9)
    car = model.car
    tol_force = 1e-6 * max(car.max_drive_force_n, 1.0) + 1e-3
    report = {
        "resimulated_time_s": run.final_time_s,
        "resimulated_final_energy_wh": run.final_energy_j / J_PER_WH,
        "resimulation_time_error": time_error,
        "resimulation_energy_error": energy_error,
        "energy_throughput_wh": run.throughput_j / J_PER_WH,
        "profile_bookkeeping_error": _deviation(plan, run)[2],
        "max_drive_force_n": float(np.max(plan.drive_force_n)),
        "max_drive_power_w": float(np.max(plan.drive_force_n * plan.speed_mps)),
        "min_resimulated_soc": float(np.min(run.energy_j) / plan.capacity_j),
    }
    plan.summary_extra["resimulation"] = report
    problems = []
    if accuracy and (time_error > RESIMULATION_TOLERANCE or energy_error > RESIMULATION_TOLERANCE):
        problems.append(f"re-simulation differs by {time_error:.2%} in time and {energy_error:.2%} in energy")
    if np.any(plan.speed_mps > plan.speed_limit_mps + 1e-4):
        problems.append("the plan exceeds a speed limit")
    if np.any(plan.drive_force_n > car.max_drive_force_n + tol_force):
        problems.append("the plan exceeds the motor's force")
    if np.any(plan.drive_force_n * plan.speed_mps > car.max_drive_power_w * (1 + 1e-6) + 1e-3):
        problems.append("the plan exceeds the motor's power")
    if np.min(plan.energy_j) < boundary.min_energy_j - 1e-6 * plan.capacity_j:
        problems.append("the plan runs the battery below its floor")
    if accuracy and np.min(run.energy_j) < boundary.min_energy_j - RESIMULATION_TOLERANCE * run.throughput_j:
        problems.append("driven again, the plan runs the battery below its floor between nodes")
    if problems:
        raise SolverFailure("the optimiser's plan failed its independent check: " + "; ".join(problems) + ".")
    return report
