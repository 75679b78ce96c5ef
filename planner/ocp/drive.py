"""The one driver: first guesses, the order of events, IPOPT from several starts, the
mesh refinement the check asks for, the floor reserve and the fallbacks, for every race.

1. First guesses: a one-stretch race from its cruise and (where it applies) the
   dynamic-programming optimum; a race in days from one cruise simulated event by
   event, which also gives the first order of its events.
2. The order of events (races in days): after each solve, an event that presses
   against a neighbour changes the ordering (a day's end pressed against a stop becomes
   a night at that stop; a night at a stop reached early becomes a stop and a day's end
   further on, one reached at the close a day's end before it; a last day pressed to
   nothing is dropped) and the race is solved again from the previous plan, until the
   ordering is stable, or two orderings press towards each other (the better is kept).
3. Refinement: while the re-simulation (:mod:`planner.ocp.check`) deviates by more than
   half the tolerance, the intervals carrying each failing measure are halved and the
   race solved again from the previous plan (or, failing that, from the first guesses).
   The latest plan within the tolerance is kept if a finer mesh finds a worse one; when
   the refinement is spent and only the floor dip still fails, the last mesh is solved
   once more with its nodes held above the floor; refined solves are bounded in
   iterations and wall time, and a refined solve that fails leaves the last plan standing.
4. A Hermite-Simpson race that fails is solved again by the trapezoidal rule.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..errors import InfeasibleError, SolverFailure
from ..plan import J_PER_WH, Plan
from . import check as checks
from . import compiled
from .guesses import (
    Start,
    check_climbable,
    cruise_guess,
    dp_guess,
    fastest_cruise,
    guess_phases,
    minimum_cruise_energy,
    typical_speed,
)
from .nlp import build_race_nlp, pack_guess, solved_phases
from .phases import DEADLINE, MIN_PHASE_M, Event, RaceContext, describe_ordering, phase_boundary, phases_of, position
from .program import SUCCESS, Scales, describe_status, ipopt_options, run_solver
from .solution import assemble, phase_plans, summaries
from .transcriptions import Trapezoidal, transcription_named


@dataclass
class SolveOptions:
    """How to solve, beyond the scenario's own ``[solver]`` table; every bound the driver
    works within, with the measurements behind its default.

    Attributes
    ----------
    quiet : no IPOPT output
    step_m : collocation step [m]; the scenario's ``route.step_m`` when None
    global_guess : use the dynamic-programming guess where it applies; the scenario's when None
    refine : refine the mesh where the re-simulation disagrees (off for mesh studies)
    max_refinements : rounds of mesh refinement after the first solve [-]
    max_node_growth : refinement stops once the mesh has grown by this factor [-] ...
    min_node_cap : ... and has this many nodes [-] (small problems may grow further:
        their solves are cheap; random cases that stayed 0.1-0.4 % off at 800 nodes
        converge by 2,400)
    accepted_node_cap : once a plan within the tolerance exists, the refinement towards
        half of it stops at this many nodes instead [-] (refining such plans to 2,400
        nodes cost minutes a case)
    shortest_split_m : intervals shorter than this are not split [m] (one case's start
        from rest halved to 4 cm was infeasible for IPOPT; a crawl from rest on a tiny
        battery needs its first intervals near a metre)
    refined_max_iterations : IPOPT iteration limit on a refined mesh [-] (from the
        previous plan refined meshes converged in 30-250 iterations; one ran 3,000)
    refined_wall_time_factor, refined_min_wall_time_s : a refined solve stops at this
        multiple of the first mesh's solve time, and at least this long [-], [s] (a
        crawling case took a second an iteration); the previous plan then stands
    floor_reserve_factor : reserve above the floor, as a multiple of the last re-simulated
        dip below it [-]
    max_orderings : most orderings of events tried [-]
    phase_refine_share : share of a phase's intervals each failing measure may split [-]
    """

    quiet: bool = True
    step_m: float | None = None
    global_guess: bool | None = None
    refine: bool = True
    max_refinements: int = 14
    max_node_growth: float = 4.0
    min_node_cap: int = 2400
    accepted_node_cap: int = 800
    shortest_split_m: float = 1.0
    refined_max_iterations: int = 500
    refined_wall_time_factor: float = 20.0
    refined_min_wall_time_s: float = 30.0
    floor_reserve_factor: float = 1.5
    max_orderings: int = 8
    phase_refine_share: float = 0.2


#: IPOPT's bound_push and bound_frac where a day's end sits on its clock bound [-]: the
#: default push of 1 % of a variable's scale would move those clocks by minutes.
BOUND_PUSH = 1e-6
#: A movable bound counts as pressed when within this of its limit [m] or [s].
PRESSED_M = 1.0
PRESSED_S = 1.0


@dataclass
class Solution:
    """One solve of a race on one mesh.

    Attributes
    ----------
    ordering : the events, in order; phases : the phases; nights : day-end distances [m]
    nodes : node distances of each phase [m]; values : physical values of each phase
    arrival_s : arrival at the finish [s]; iterations : IPOPT iterations [-]
    status : IPOPT's status in words; seconds : wall time of the solve [s]
    start : the name of the first guess it came from
    """

    ordering: tuple
    phases: list
    nights: dict
    nodes: list
    values: list
    arrival_s: float
    iterations: int
    status: str
    seconds: float
    start: str

    @property
    def distance_m(self) -> float:
        """How far the race goes [m]."""
        return float(self.nodes[-1][-1])

    @property
    def score(self) -> float:
        """What the race minimises: the arrival [s], or minus the distance of a race for it [m]."""
        return -self.distance_m if DEADLINE in self.nights else self.arrival_s

    @property
    def node_count(self) -> int:
        return sum(phase.tau.size for phase in self.phases)

    def speed_function(self, floor_share: float = 0.0):
        """The solution's node speeds as a function of distance [m s^-1] (events at rest
        lifted to ``floor_share`` of the median speed, for a guess laid through them)."""
        distance = np.concatenate(self.nodes)
        speed = np.concatenate([v["speed"] for v in self.values])
        keep = np.r_[np.diff(distance) > 0.0, True]
        distance, speed = distance[keep], speed[keep]
        least = floor_share * float(np.median(speed))
        return lambda s: np.maximum(np.interp(s, distance, speed), least)


@dataclass
class FirstGuess:
    """The race's first guesses: the ordering of events, day ends [m], starts, scales,
    and the diagnosis to raise should no start solve (or None)."""

    ordering: tuple
    nights: dict
    starts: list
    scales: Scales
    tentative: InfeasibleError | None
    name: str


@dataclass
class _Run:
    """What a race's solves have done so far."""

    attempts: list = field(default_factory=list)
    iterations: int = 0
    first_solve_s: float = 0.0


def _scales(ctx: RaceContext, nodes_m: np.ndarray, driving_s: float) -> Scales:
    speed = typical_speed(ctx.stretch(nodes_m))
    return Scales(
        speed_mps=speed,
        energy_j=max(ctx.max_energy_j, 1.0),
        time_s=max(driving_s, 1.0),
        force_n=max(ctx.model.car.max_drive_force_n, 1.0),
        typical_force_n=max(float(ctx.model.resisting_force(speed, 0.0)), 1.0),
    )


def first_guess(ctx: RaceContext, options: SolveOptions, transcription, cruise=None) -> FirstGuess:
    """The first guesses of a race (module docstring, step 1); ``cruise`` is the race's
    :func:`fastest_cruise` where the caller has it already."""
    step = min(ctx.step_m, 200.0)
    check_climbable(ctx.model, ctx.stretch(np.linspace(0.0, ctx.length_m, max(3, int(ctx.length_m / step) + 1))), ctx.min_speed_mps)
    if ctx.has_events:
        cruise = cruise or fastest_cruise(ctx)
        start = Start(f"cruise at {cruise.speed_mps * 3.6:.1f} km/h", lambda s, c=cruise.speed_mps: np.full(np.shape(s), c))
        nights = dict(cruise.night_m)
        phases = phases_of(ctx, cruise.ordering, nights)
        guesses = guess_phases(ctx, phases, dict(nights), start, transcription)
        driving = sum(float(g.values["time"][-1] - g.values["time"][0]) for g in guesses)
        scales = _scales(ctx, np.concatenate([g.nodes_m for g in guesses]), driving)
        return FirstGuess(cruise.ordering, nights, [start], scales, None, start.name)
    (phase,) = phases_of(ctx, (), {})
    nodes = phase.tau * ctx.length_m
    stretch = ctx.stretch(nodes)
    boundary = phase_boundary(ctx, 0, 1, 0.0, ctx.initial_energy_j)
    budget = ctx.initial_energy_j - ctx.final_min_energy_j
    speed, run, finishes = cruise_guess(ctx.model, stretch, boundary, budget)
    tentative = None
    if not finishes:
        least = minimum_cruise_energy(ctx.model, stretch, boundary)
        missing = max(least - budget, 0.0) / J_PER_WH
        tentative = InfeasibleError(
            f"the battery and the sun cannot finish this race: even the most economical cruise needs "
            f"{least / J_PER_WH:.0f} Wh against {budget / J_PER_WH:.0f} Wh available, {missing:.0f} Wh missing.",
            shortfall_wh=missing,
        )
    along = lambda values: (lambda s: np.interp(s, nodes, values))
    starts = []
    use_dp = ctx.scenario.solver.global_guess if options.global_guess is None else options.global_guess
    if use_dp and tentative is None:
        dp_speed = dp_guess(ctx.model, stretch, boundary, budget)
        if dp_speed is not None:
            starts.append(Start("dynamic programming", along(dp_speed), shaped=False))
    starts.append(Start("cruise", along(speed), shaped=False))
    return FirstGuess((), {}, starts, _scales(ctx, nodes, run.final_time_s), tentative, starts[0].name)


def solve_mesh(ctx, ordering, phases, nights, starts, transcription, scales, run: _Run, reserve_j=0.0, limits=None):
    """IPOPT on one mesh from each start in turn; the first solution that converges, or None.

    ``limits`` is (iteration limit [-], wall-time limit [s] or None).
    """
    solver_options = ctx.scenario.solver
    limits = limits or (solver_options.max_iterations, None)
    push = BOUND_PUSH if any(p.movable for p in phases) else None
    for start in starts:
        clock = _time.perf_counter()
        guessed_nights = dict(nights)
        guesses = guess_phases(ctx, phases, guessed_nights, start, transcription)
        problem = build_race_nlp(ctx, phases, guesses, guessed_nights, scales, transcription, reserve_j)
        options = ipopt_options(ctx.options.quiet, limits[0], solver_options.tolerance, limits[1], push)
        solver = ca.nlpsol("race", "ipopt", problem.nlp, options)
        result, stats = run_solver(solver, dict(problem.bounds, x0=pack_guess(problem, guesses, guessed_nights)))
        status = stats.get("return_status", "unknown")
        count = int(stats.get("iter_count", 0))
        run.iterations += count
        run.attempts.append(f"{start.name} start, {sum(p.tau.size for p in phases)} nodes: {describe_status(status)}")
        if stats.get("success") or status in SUCCESS:
            solved_nights, nodes, values = solved_phases(ctx, problem, phases, result["x"], transcription)
            arrival = float(values[-1]["time"][-1])
            seconds = _time.perf_counter() - clock
            return Solution(tuple(ordering), phases, solved_nights, nodes, values, arrival, count, describe_status(status), seconds, start.name)
    return None


# ---- the order of events ------------------------------------------------------------------
def next_ordering(ctx: RaceContext, solution: Solution):
    """The ordering the solution presses towards, with the day-end guesses, and why; None when stable."""
    ordering, nights, phases = list(solution.ordering), dict(solution.nights), solution.phases
    for index, phase in enumerate(phases):
        nodes = solution.nodes[index]
        if not (phase.movable and float(nodes[-1] - nodes[0]) <= MIN_PHASE_M + PRESSED_M):
            continue
        a, b = phase.start, phase.end
        if a.kind == "stop" and b.kind == "night":
            at = ordering.index(a)
            ordering[at : at + 2] = [Event("night_at_stop", b.day, a.stop)]
            nights.pop(b.day)
            return tuple(ordering), nights, f"day {b.day} ends at {ctx.stops[a.stop].name}"
        if a.kind == "night" and b.kind == "stop":
            at = ordering.index(a)
            ordering[at : at + 2] = [Event("night_at_stop", a.day, b.stop)]
            nights.pop(a.day)
            return tuple(ordering), nights, f"day {a.day} ends at {ctx.stops[b.stop].name}"
        if a.kind == "night" and b.kind in ("finish", "deadline"):
            ordering.remove(a)
            nights.pop(a.day)
            return tuple(ordering), nights, f"the race finishes on day {a.day}"
    for index, phase in enumerate(phases[:-1]):
        event = phase.end
        if event.kind != "night_at_stop":
            continue
        arrival = float(solution.values[index]["time"][-1])
        close = ctx.clock.close_s(event.day)
        stop = ctx.stops[event.stop]
        at = ordering.index(event)
        if arrival <= close - stop.duration_s + PRESSED_S:
            # The stop fits in the day: serve it, then drive on until the window closes.
            following = position(ctx, phases[index + 1].end, nights)
            nights[event.day] = min(stop.distance_m + 4.0 * MIN_PHASE_M, 0.5 * (stop.distance_m + following))
            ordering[at : at + 1] = [Event("stop", event.day, event.stop), Event("night", event.day)]
            return tuple(ordering), nights, f"{stop.name} fits in day {event.day}"
        if arrival >= close - PRESSED_S:
            previous = position(ctx, phase.start, nights)
            nights[event.day] = max(stop.distance_m - 4.0 * MIN_PHASE_M, 0.5 * (stop.distance_m + previous))
            ordering[at : at + 1] = [Event("night", event.day), Event("stop", event.day + 1, event.stop)]
            return tuple(ordering), nights, f"{stop.name} moves to day {event.day + 1}"
    return None


def stale_mesh(ctx: RaceContext, solution: Solution) -> str | None:
    """Why the nodes of a movable phase no longer fit its solved length or limits, or None."""
    for phase, nodes, values in zip(solution.phases, solution.nodes, solution.values):
        if not phase.movable:
            continue
        if np.max(np.diff(nodes)) > 1.5 * ctx.step_m:
            return "day end moved far: mesh laid anew"
        if np.any(values["speed"][: nodes.size] > ctx.speed_limits(nodes) + 1e-6):
            return "day end moved across a speed-limit change: limits laid anew"
    return None


def search_orderings(ctx: RaceContext, options: SolveOptions, transcription, first: FirstGuess, run: _Run):
    """The best solution over the orderings of events tried, and the history of them."""
    ordering, nights, starts = first.ordering, dict(first.nights), first.starts
    seen, history, solutions, remeshed = {}, [], [], None
    for _ in range(options.max_orderings):
        phases = phases_of(ctx, ordering, nights)
        solution = solve_mesh(ctx, ordering, phases, nights, starts, transcription, first.scales, run)
        if not run.first_solve_s and solution is not None:
            run.first_solve_s = solution.seconds
        history.append(
            {
                "ordering": describe_ordering(ordering, ctx.stops),
                "status": solution.status if solution else run.attempts[-1].split(": ")[-1],
                "arrival_time_s": solution.arrival_s if solution else math.inf,
                "distance_m": solution.distance_m if solution else None,
                "solve_time_s": solution.seconds if solution else None,
            }
        )
        if solution is None:
            break
        seen[ordering] = solution
        solutions.append(solution)
        if not ctx.has_events:
            break
        step = next_ordering(ctx, solution)
        starts = [Start("previous ordering", solution.speed_function(0.5))]
        if step is None:
            stale = stale_mesh(ctx, solution)
            if stale is None or remeshed == ordering:
                break
            # Same ordering, nodes laid anew where the day ends moved.
            history[-1]["next"] = stale
            remeshed, nights = ordering, dict(solution.nights)
            seen.pop(ordering)
            continue
        ordering, nights, history[-1]["next"] = step
        if ordering in seen:
            history[-1]["next"] += " (already solved: the better of the two is kept)"
            break
    best = min(solutions, key=lambda s: s.score) if solutions else None
    stable = bool(solutions) and "next" not in history[len(solutions) - 1] and best.ordering == solutions[-1].ordering
    return best, history, stable


# ---- refinement ---------------------------------------------------------------------------
def refined_phases(ctx: RaceContext, solution: Solution, plans, check, transcription, options: SolveOptions):
    """The phases with the intervals of each failing measure halved, or None when nothing
    is left to split; a phase is refined where it carries at least half an even share."""
    shares = []
    for row, plan in zip(check.phases, plans):
        book = abs(float(np.sum(checks.bookkeeping_gap(plan)))) / check.throughput_j
        dip = max(0.0, ctx.min_energy_j - row["min_resimulated_soc"] * plan.capacity_j) / check.throughput_j
        shares.append(abs(row["time_deviation_s"]) / check.driving_s + abs(row["energy_deviation_wh"]) * J_PER_WH / check.throughput_j + book + dip)
    shares = np.asarray(shares) / max(float(np.sum(shares)), 1e-300)
    phases, grew = [], False
    for phase, plan, run, share in zip(solution.phases, plans, check.runs, shares):
        if share < 0.5 / len(plans):
            phases.append(phase)
            continue
        nodes = checks.refine_nodes(
            plan, run, check, options.phase_refine_share, extra=checks.power_limited_intervals(plan, ctx.model.car),
            bookkeeping=transcription.name == "trapezoidal", floor_j=ctx.min_energy_j, shortest_m=options.shortest_split_m,
        )
        grew |= nodes.size > phase.tau.size
        phases.append(replace(phase, tau=(nodes - nodes[0]) / (nodes[-1] - nodes[0])))
    return phases if grew else None


def _plans(ctx, solution: Solution):
    plans = phase_plans(ctx, solution.phases, solution.nodes, solution.values)
    for plan in plans:
        plan.summary_extra["interleaved_midpoints"] = "speed_mid" in solution.values[0]
    return plans, checks.check_race(ctx.model, plans, ctx.route, ctx.min_energy_j, ctx.max_energy_j)


def refine(ctx: RaceContext, options: SolveOptions, transcription, best: Solution, first: FirstGuess, run: _Run):
    """Refine the best ordering's mesh until the check is met (module docstring, step 3).

    Returns (solution, plans, check, refinement rounds, floor reserve [J], meshes, largest node count).
    """
    solution = best
    plans, check = _plans(ctx, solution)
    bookkeeping = transcription.name == "trapezoidal"
    rounds = options.max_refinements if options.refine else 0
    first_nodes = largest = solution.node_count
    meshes, round_index, reserve_j, accepted = 1, 0, 0.0, None
    refined_limits = lambda: (
        min(ctx.scenario.solver.max_iterations, options.refined_max_iterations),
        max(options.refined_min_wall_time_s, options.refined_wall_time_factor * run.first_solve_s),
    )
    while True:
        if check.within_tolerance:
            accepted = (solution, plans, check, round_index)
        if max(check.errors(bookkeeping)) <= 0.5 * checks.RESIMULATION_TOLERANCE:
            break
        cap = options.min_node_cap if accepted is None else options.accepted_node_cap
        phases = None
        if round_index < rounds and solution.node_count <= max(options.max_node_growth * first_nodes, cap):
            phases = refined_phases(ctx, solution, plans, check, transcription, options)
        previous = Start("previous plan", solution.speed_function(), shaped=False)
        if phases is None:
            agrees = max(check.time_error, check.energy_error) <= checks.RESIMULATION_TOLERANCE
            if rounds and not reserve_j and check.floor_dip > checks.RESIMULATION_TOLERANCE and agrees:
                reserve_j = options.floor_reserve_factor * check.floor_dip * check.throughput_j
                limits = refined_limits() if round_index else None
                candidate = solve_mesh(ctx, solution.ordering, solution.phases, solution.nights, [previous], transcription, first.scales, run, reserve_j, limits)
                if candidate is None:
                    break
                solution = candidate
                plans, check = _plans(ctx, solution)
                continue
            break
        round_index += 1
        meshes += 1
        largest = max(largest, sum(p.tau.size for p in phases))
        args = (ctx, solution.ordering, phases, solution.nights)
        candidate = solve_mesh(*args, [replace(previous, name="previous mesh")], transcription, first.scales, run, reserve_j, refined_limits())
        if candidate is None:
            # a refined mesh may fail from the previous plan (a local optimum whose pulses
            # the finer mesh cannot follow): the first guesses, on the new mesh
            candidate = solve_mesh(*args, first.starts, transcription, first.scales, run, reserve_j, refined_limits())
        if candidate is None:
            break  # the last good plan stands
        solution = candidate
        plans, check = _plans(ctx, solution)
    if accepted is not None and accepted[0] is not solution and not check.within_tolerance:
        solution, plans, check, round_index = accepted
    return solution, plans, check, round_index, reserve_j, meshes, largest


def _solve_with(ctx: RaceContext, options: SolveOptions, transcription, cruise=None) -> Plan:
    clock = _time.perf_counter()
    since = compiled.marker()
    run = _Run()
    first = first_guess(ctx, options, transcription, cruise)
    best, history, stable = search_orderings(ctx, options, transcription, first, run)
    if best is None:
        if first.tentative is not None:
            raise first.tentative
        raise SolverFailure(f"the optimiser found no plan ({'; '.join(run.attempts)}); check the car's limits.")
    solution, plans, check, rounds, reserve_j, meshes, largest = refine(ctx, options, transcription, best, first, run)
    try:
        checks.refuse_broken_limits(ctx.model.car, plans, check, ctx.min_energy_j, accuracy=options.refine)
    except SolverFailure as failure:
        # what was tried, for the team: the solves, the mesh sizes and how the last ended
        raise SolverFailure(
            f"{str(failure).rstrip('.')} (tried: {len(run.attempts)} solves over {meshes} meshes of "
            f"{best.node_count} to {largest} nodes; last attempt, {run.attempts[-1]})."
        ) from None
    plan = assemble(ctx, solution.phases, plans)
    plan.summary_extra.update(
        {
            "solve_time_s": _time.perf_counter() - clock,
            "iterations": run.iterations,
            "transcription": transcription.name,
            "interleaved_midpoints": "speed_mid" in solution.values[0],
            "mesh_refinements": rounds,
            "floor_reserve_wh": reserve_j / J_PER_WH,
            "attempts": run.attempts,
            "first_guess": solution.start if not ctx.has_events else first.name,
            "solver_status": solution.status,
            "resimulation": checks.report(plans, check),
            "objective": ctx.scenario.race.objective,
            "evaluation": compiled.evaluation(since),
        }
    )
    if ctx.end_s is not None:
        plan.summary_extra["loops_driven"] = {}
    if ctx.has_events:
        days, stops = summaries(ctx, solution.phases, plans)
        plan.summary_extra.update(
            {
                "days": days,
                "stops": stops,
                "ordering_iterations": len(history),
                "ordering_stable": stable,
                "orderings": history,
                "min_soc_floor": ctx.scenario.battery.min_soc,
                "elapsed_time_s": solution.arrival_s,
            }
        )
    return plan


def solve_context(ctx: RaceContext, cruise=None) -> Plan:
    """The minimum-time plan of a race (module docstring); a failed Hermite-Simpson race is
    solved again by the trapezoidal rule, and the plan says so.  ``cruise`` is the race's
    :func:`fastest_cruise` where the caller has it already."""
    options = ctx.options
    transcription = transcription_named(ctx.scenario.solver.transcription)
    try:
        return _solve_with(ctx, options, transcription, cruise)
    except SolverFailure as failure:
        if transcription.name != "hermite-simpson" or not options.refine:
            raise
        try:
            plan = _solve_with(ctx, options, Trapezoidal(), cruise)
        except SolverFailure as second:
            raise SolverFailure(f"Hermite-Simpson: {str(failure).rstrip('.')}; the trapezoidal rule, tried next: {second}") from second
        plan.summary_extra["transcription_fallback"] = f"Hermite-Simpson failed ({failure}); solved by the trapezoidal rule"
        return plan
