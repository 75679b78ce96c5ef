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

import dataclasses
import hashlib
import math
import time as _time
from collections import OrderedDict
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InfeasibleError, SolverFailure
from ..plan import J_PER_WH, Plan
from . import check as checks
from . import compiled
from .guesses import (
    HILL_CELL_M,
    SolvedValues,
    Start,
    check_climbable,
    check_finish_speed_reachable,
    cruise_guess,
    dp_guess,
    fastest_cruise,
    guess_phases,
    minimum_cruise_energy,
    simulate_cruise,
    typical_speed,
)
from .multipliers import RaceMultipliers
from .nlp import build_race_nlp, pack_guess, solved_phases
from .phases import DEADLINE, MIN_PHASE_M, Event, RaceContext, describe_ordering, phase_boundary, phases_of, position
from .parameters import RaceParameters, scenario_value
from .program import SUCCESS, Scales, build_solver, describe_status, ipopt_options, run_solver
from .sensitivity import exchange_rates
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
    stall_error, stall_reduction : a Hermite-Simpson refinement (whose failure falls back
        to the trapezoidal rule) stops when, after two rounds, the largest re-simulation
        error is still above ``stall_error`` and no less than ``stall_reduction`` times
        what it was two rounds before [-], [-] (a race in days with a battery at its
        ceiling stayed 11-20 % off through eight rounds, 157 s, before its trapezoidal
        fallback planned in 26 s; plans 1-4 % off after two rounds still converge)
    max_orderings : most orderings of events tried [-]
    phase_refine_share : share of a phase's intervals each failing measure may split [-]
    solvers : a :class:`SolverCache` shared by the solves of one race and its variants
        (sweep cases, other parameter values): a mesh solved before is solved again by
        its built solver, and a variant starts on the last accepted mesh from that
        plan, primal and dual; None builds every solver anew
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
    stall_error: float = 5e-2
    stall_reduction: float = 0.7
    max_orderings: int = 8
    phase_refine_share: float = 0.2
    solvers: "SolverCache | None" = None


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
    parameter_keys : the NLP's parameters, dotted scenario keys
    gradient : the derivative of :attr:`score` by each parameter at the optimum, from
        IPOPT's multipliers [s or m per unit of the key] (:mod:`planner.ocp.sensitivity`)
    laid_nights : the day-end distances the movable phases' route data was laid at [m]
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
    parameter_keys: tuple = ()
    gradient: np.ndarray | None = None
    raw: dict | None = field(default=None, repr=False)
    limits: tuple | None = None
    reserve_j: float = 0.0
    multipliers: RaceMultipliers | None = field(default=None, repr=False)
    laid_nights: dict = field(default_factory=dict)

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
    phases: list | None = None
    cruise_mps: float | None = None


#: IPOPT's options for a start from a previous optimum, primal and dual: its point and
#: multipliers kept (pushed off their bounds by almost nothing), the barrier started near
#: where that solve ended.
WARM_START_IPOPT = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_bound_frac": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_frac": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-9,
    "ipopt.mu_init": 1e-6,
}
#: The same from a previous plan's values and multipliers where the car keeps to that
#: plan: its optimum is the plan's, so the point is pushed off its bounds by almost nothing
#: (the rest of the WSC from half-way: 4 iterations, against 12 at a push of 1e-6).
DUAL_WARM_START_IPOPT = dict(
    WARM_START_IPOPT,
    **{name: 1e-8 for name in ("ipopt.warm_start_bound_push", "ipopt.warm_start_bound_frac", "ipopt.warm_start_slack_bound_push", "ipopt.warm_start_slack_bound_frac")},
)


class SolverCache:
    """Built solvers keyed by the race's structure (the scenario without its parameter
    keys, the route), the transcription, the ordering of events, the mesh and IPOPT's
    options; and, by race structure and transcription, the last accepted mesh.

    Every solver of a mesh is built from the first NLP laid on it (its *builder*, whose
    numbers other than the parameters are those of every race of that structure), and
    every later race on the mesh is laid as the builder was (:class:`planner.ocp.nlp.NLPLayout`),
    so that its bounds, guesses and optima are in the builder's raw units.

    Parameters
    ----------
    size : most solvers kept [-] (each holds its derivative functions)
    rebuild : build every race's solver from its own NLP (its numbers laid in as numbers,
        not through the parameters), sharing only the meshes, their layout and the optima:
        slower, and independent of how the parameters enter the NLP (for checks of it)
    """

    def __init__(self, size: int = 16, rebuild: bool = False):
        self.size = int(size)
        self.rebuild = bool(rebuild)
        self._solvers: OrderedDict = OrderedDict()
        self._builders: OrderedDict = OrderedDict()
        self._meshes: dict = {}
        self._optima: dict = {}
        self.hits = 0
        self.builds = 0

    @staticmethod
    def structure(ctx, transcription, keys) -> str:
        """A fingerprint of what the NLP lays in as numbers: the scenario without the
        parameter keys, the route, the sun's reach."""
        data = dataclasses.asdict(ctx.scenario)
        for key in keys:
            section, name = key.split(".")
            data.get(section, {}).pop(name, None)
        route = ctx.route
        digest = hashlib.sha1()
        for array in (route.distance_m, route.elevation_m):
            digest.update(np.ascontiguousarray(np.asarray(array, dtype=float)).tobytes())
        return repr((data, transcription.name, ctx.horizon_s, digest.hexdigest(), type(ctx.model.solar_model).__name__))

    @staticmethod
    def mesh_key(structure, ordering, phases) -> tuple:
        """The key of a mesh of a race: its structure, ordering of events and phases' nodes."""
        taus = tuple(hashlib.sha1(np.ascontiguousarray(p.tau).tobytes()).hexdigest() for p in phases)
        return (structure, tuple(ordering), taus)

    def optimum(self, mesh) -> dict | None:
        """The last optimum found on a mesh (``x``, ``lam_x``, ``lam_g``, ``p``: raw vectors), or None."""
        return self._optima.get(mesh)

    def remember(self, mesh, raw: dict) -> None:
        self._optima[mesh] = raw
        while len(self._optima) > self.size:
            self._optima.pop(next(iter(self._optima)))

    def builder(self, mesh):
        """The first NLP laid on a mesh (:class:`planner.ocp.nlp.RaceNLP`), or None."""
        return self._builders.get(mesh)

    def set_builder(self, mesh, problem) -> None:
        self._builders[mesh] = problem
        for key in [key for key in self._solvers if key[:-1] == mesh]:
            del self._solvers[key]  # built from an NLP laid otherwise
        self._optima.pop(mesh, None)
        while len(self._builders) > self.size:
            old, _ = self._builders.popitem(last=False)
            self._optima.pop(old, None)

    def solver(self, mesh, options: dict):
        """The solver of a mesh's builder with IPOPT's ``options``, built on first use."""
        key = mesh + (repr(sorted(options.items())),)
        solver = self._solvers.get(key)
        if solver is None:
            solver = build_solver(self._builders[mesh].nlp, options)
            self._solvers[key] = solver
            self.builds += 1
            while len(self._solvers) > self.size:
                self._solvers.popitem(last=False)
        else:
            self._solvers.move_to_end(key)
            self.hits += 1
        return solver

    def last_mesh(self, structure):
        """(ordering, phases, nights, solution) of the last plan accepted for this structure, or None."""
        return self._meshes.get(structure)

    def accept(self, structure, solution) -> None:
        self._meshes[structure] = (solution.ordering, solution.phases, dict(solution.nights), solution)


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
    check_finish_speed_reachable(ctx)
    laid = ctx.warm_layout.lay(ctx) if ctx.warm_layout is not None and ctx.warm_speed is not None else None
    if laid is not None:
        # a re-plan: the previous plan's ordering and mesh, from its own values
        ordering, nights, phases = laid
        start = Start("previous plan", ctx.warm_speed, shaped=False, values_at=ctx.warm_layout.values, duals=ctx.warm_layout.multipliers)
        guesses = guess_phases(ctx, phases, dict(nights), start, transcription)
        driving = sum(float(g.values["time"][-1] - g.values["time"][0]) for g in guesses)
        scales = _scales(ctx, np.concatenate([g.nodes_m for g in guesses]), driving)
        return FirstGuess(ordering, nights, [start], scales, None, start.name, phases=phases)
    if ctx.has_events:
        cruise = cruise or fastest_cruise(ctx)
        start = Start(f"cruise at {cruise.speed_mps * 3.6:.1f} km/h", lambda s, c=cruise.speed_mps: np.full(np.shape(s), c))
        nights = dict(cruise.night_m)
        phases = phases_of(ctx, cruise.ordering, nights)
        guesses = guess_phases(ctx, phases, dict(nights), start, transcription)
        driving = sum(float(g.values["time"][-1] - g.values["time"][0]) for g in guesses)
        scales = _scales(ctx, np.concatenate([g.nodes_m for g in guesses]), driving)
        starts = [start] if ctx.warm_speed is None else [Start("previous plan", ctx.warm_speed), start]
        return FirstGuess(cruise.ordering, nights, starts, scales, None, starts[0].name, cruise_mps=cruise.speed_mps)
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
    starts = [] if ctx.warm_speed is None else [Start("previous plan", ctx.warm_speed, shaped=False)]
    use_dp = ctx.scenario.solver.global_guess if options.global_guess is None else options.global_guess
    if use_dp and tentative is None and ctx.warm_speed is None:
        dp_speed = dp_guess(ctx.model, stretch, boundary, budget)
        if dp_speed is not None:
            starts.append(Start("dynamic programming", along(dp_speed), shaped=False))
    starts.append(Start("cruise", along(speed), shaped=False))
    return FirstGuess((), {}, starts, _scales(ctx, nodes, run.final_time_s - boundary.start_time_s), tentative, starts[0].name)


def solve_mesh(ctx, ordering, phases, nights, starts, transcription, scales, run: _Run, reserve_j=0.0, limits=None):
    """IPOPT on one mesh from each start in turn; the first solution that converges, or None.

    ``limits`` is (iteration limit [-], wall-time limit [s] or None).
    """
    solver_options = ctx.scenario.solver
    limits = limits or (solver_options.max_iterations, None)
    push = BOUND_PUSH if any(p.movable for p in phases) else None
    cache = getattr(ctx.options, "solvers", None)
    options = ipopt_options(ctx.options.quiet, limits[0], solver_options.tolerance, limits[1], push)
    laid_options = options
    for start in starts:
        clock = _time.perf_counter()
        # a previous plan's own values (a re-plan): IPOPT starts at them, barrier small
        options = laid_options
        if start.values_at is not None:
            options = dict(laid_options, **(WARM_START_IPOPT if start.duals is None else DUAL_WARM_START_IPOPT))
        guessed_nights = dict(nights)
        guesses = guess_phases(ctx, phases, guessed_nights, start, transcription)
        builder = mesh = optimum = None
        if cache is not None:
            keys = RaceParameters.of(ctx.scenario, ctx.model).keys
            mesh = SolverCache.mesh_key(SolverCache.structure(ctx, transcription, keys), ordering, phases)
            builder = cache.builder(mesh)
        # laid as the mesh's solvers were built
        layout = builder.layout if builder is not None else None
        if layout is not None and cache.rebuild:
            layout = replace(layout, built=None)  # this race's own numbers, laid as the mesh was
        problem = build_race_nlp(ctx, phases, guesses, guessed_nights, scales, transcription, reserve_j, layout)
        if cache is not None and cache.rebuild and builder is not None and _same_program(builder, problem):
            optimum = cache.optimum(mesh) if start.warm else None
            solver = build_solver(problem.nlp, options if optimum is None else dict(options, **WARM_START_IPOPT))
        elif cache is None:
            solver = build_solver(problem.nlp, options)
        else:
            if builder is None or not _same_program(builder, problem):
                if builder is not None:  # laid otherwise after all: this race's own NLP
                    problem = build_race_nlp(ctx, phases, guesses, guessed_nights, scales, transcription, reserve_j)
                cache.set_builder(mesh, problem)
            optimum = cache.optimum(mesh) if start.warm else None
            solver = cache.solver(mesh, options if optimum is None else dict(options, **WARM_START_IPOPT))
        arguments = dict(problem.bounds, x0=pack_guess(problem, guesses, guessed_nights, problem.p), p=problem.p)
        if optimum is not None:
            # the last optimum on this mesh (a neighbouring case or bound): primal and dual
            arguments.update(x0=optimum["x"], lam_x0=optimum["lam_x"], lam_g0=optimum["lam_g"])
        elif start.duals is not None:
            lam_x, lam_g = start.duals.warm(problem.program, [g.nodes_m for g in guesses], problem.objective_scale)
            arguments.update(lam_x0=lam_x, lam_g0=lam_g)
        result, stats = run_solver(solver, arguments)
        status = stats.get("return_status", "unknown")
        count = int(stats.get("iter_count", 0))
        run.iterations += count
        run.attempts.append(f"{start.name} start, {sum(p.tau.size for p in phases)} nodes: {describe_status(status)}")
        if stats.get("success") or status in SUCCESS:
            raw = {name: np.asarray(result[name], dtype=float).ravel() for name in ("x", "lam_x", "lam_g")}
            raw["p"] = problem.p
            if cache is not None:
                cache.remember(mesh, raw)
            solved_nights, nodes, values = solved_phases(ctx, problem, phases, result["x"], transcription, problem.p)
            arrival = float(values[-1]["time"][-1])
            seconds = _time.perf_counter() - clock
            # CasADi's lam_p is minus the optimal objective's derivative by p
            gradient = -np.asarray(result["lam_p"], dtype=float).ravel() * problem.objective_scale
            return Solution(
                tuple(ordering), phases, solved_nights, nodes, values, arrival, count, describe_status(status), seconds,
                start.name, problem.parameters.keys, gradient, raw, limits, reserve_j,
                RaceMultipliers.of(problem.program, raw, nodes, problem.objective_scale), dict(guessed_nights),
            )
    return None


def _same_program(built, laid) -> bool:
    """True when a newly laid NLP has the variables, rows and parameters of a built one."""
    sizes = lambda problem: (
        problem.nlp["x"].numel(), problem.nlp["g"].numel(), problem.parameters.keys, problem.layout.night_ranges
    )
    return sizes(built) == sizes(laid)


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


#: A race whose first mesh finds no plan is tried again on half the step while that step
#: is at least this [m].
FINER_RETRY_MIN_STEP_M = 200.0


#: Cruise speeds, as shares of the fastest cruise's, whose cautious orderings of events
#: are tried when no plan keeps the fastest cruise's (:func:`cautious_orderings`) [-].
CAUTIOUS_CRUISE_SHARES = (1.0, 0.85, 0.7, 0.55, 0.4)


def cautious_orderings(ctx: RaceContext, first: FirstGuess, tried):
    """Orderings of events to try when none tried so far has a plan: those of cautious
    cruises (:func:`planner.ocp.guesses.simulate_cruise`), fastest first, each with its
    day ends and its cruise as the start.

    The fastest cruise never slows, so its order can leave a stop seconds too few to be
    served in its day once the car must brake into it and launch again; a slower
    cruise's serves more stops at a day's end.  Before them, the fastest cruise over cells
    of :data:`HILL_CELL_M` where the mesh step is longer: its energy sees the hills.
    """
    found = []
    if first.cruise_mps and ctx.step_m > HILL_CELL_M:
        # first the cruise that sees the hills its mesh step hides (its order may be the
        # failed one: from a slower start it can still solve)
        try:
            hills = fastest_cruise(ctx, HILL_CELL_M)
        except InfeasibleError:
            hills = None
        if hills is not None:
            start = Start(f"cruise over {HILL_CELL_M:.0f} m cells at {hills.speed_mps * 3.6:.1f} km/h", lambda s, c=hills.speed_mps: np.full(np.shape(s), c))
            if (hills.ordering, start.name) not in tried:
                found.append((hills.ordering, dict(hills.night_m), [start]))
    for share in CAUTIOUS_CRUISE_SHARES if first.cruise_mps else ():
        cruise = simulate_cruise(ctx, share * first.cruise_mps, cautious=True)
        start = Start(f"cautious cruise at {cruise.speed_mps * 3.6:.1f} km/h", lambda s, c=cruise.speed_mps: np.full(np.shape(s), c))
        if not math.isfinite(cruise.finish_s) or (cruise.ordering, start.name) in tried or any(cruise.ordering == o for o, _, _ in found):
            continue
        found.append((cruise.ordering, dict(cruise.night_m), [start]))
    return found


def search_orderings(ctx: RaceContext, options: SolveOptions, transcription, first: FirstGuess, run: _Run):
    """The best solution over the orderings of events tried, and the history of them."""
    ordering, nights, starts = first.ordering, dict(first.nights), first.starts
    seen, history, solutions, remeshed = {}, [], [], None
    failed, fallbacks, solved_entry = set(), None, None
    for _ in range(options.max_orderings):
        phases = first.phases if first.phases is not None and not history else phases_of(ctx, ordering, nights)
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
        ctx.report("ordering" if ctx.has_events else "first mesh", ordering=history[-1]["ordering"], nodes=sum(p.tau.size for p in phases), arrival_s=history[-1]["arrival_time_s"], status=history[-1]["status"])
        if solution is None:
            failed |= {(ordering, start.name) for start in starts}
            if solutions or not ctx.has_events:
                break
            if fallbacks is None:
                fallbacks = cautious_orderings(ctx, first, failed)
            fallbacks = [f for f in fallbacks if (f[0], f[2][0].name) not in failed]
            if not fallbacks:
                break
            ordering, nights, starts = fallbacks.pop(0)
            history[-1]["next"] = f"no plan keeps it: {starts[0].name}'s order"
            continue
        seen[ordering] = solution
        solutions.append(solution)
        solved_entry = history[-1]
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
    stable = bool(solutions) and "next" not in solved_entry and best.ordering == solutions[-1].ordering
    return best, history, stable


# ---- refinement ---------------------------------------------------------------------------
def refined_phases(ctx: RaceContext, solution: Solution, plans, check, transcription, options: SolveOptions, accelerate=False):
    """The phases with the intervals of each failing measure halved, or None when nothing
    is left to split; a phase is refined where it carries at least half an even share.
    ``accelerate``: split only the intervals that hold a force at the power limit."""
    shares = []
    for row, plan in zip(check.phases, plans):
        book = abs(float(np.sum(checks.bookkeeping_gap(plan)))) / check.throughput_j
        dip = max(0.0, ctx.min_energy_j - row["min_resimulated_soc"] * plan.capacity_j) / check.throughput_j
        shares.append(abs(row["time_deviation_s"]) / check.driving_s + abs(row["energy_deviation_wh"]) * J_PER_WH / check.throughput_j + book + dip)
    shares = np.asarray(shares) / max(float(np.sum(shares)), 1e-300)
    phases, grew = [], False
    for phase, plan, run, share in zip(solution.phases, plans, check.runs, shares):
        if accelerate:
            # only the held forces at the power limit lose time: split those
            budget_s = checks.ACCELERATION_LOSS_TOLERANCE * check.driving_s / len(plans)
            nodes = checks.split_power_limited(plan, ctx.model.car, budget_s, options.shortest_split_m)
        elif share < 0.5 / len(plans):
            phases.append(phase)
            continue
        else:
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


#: A solve whose movable day ends moved more than this from where their phases' route data
#: (grades, speed limits) was laid is solved once more, laid at its own day ends [m].
SETTLE_M = 1.0


def settled(ctx: RaceContext, solution: Solution, transcription, scales, run: _Run, reserve_j=0.0, limits=None) -> Solution:
    """The solution, or where its day ends moved more than :data:`SETTLE_M` from where its
    movable phases' route data was laid, that solution solved once more from itself,
    primal and dual, laid at its own day ends (the solution itself should that fail).

    A movable phase's grades and speed limits are exact at the nodes it was laid on and
    first-order off them: a day's end that moved by a segment of the route misplaces its
    grade changes, an energy error that no refinement removes (corpus case 44 stayed
    0.14-0.26 % off through seven rounds; laid again at its own day ends, 0.012 %).  Once:
    three settles in a row moved case 44's nights by 26, 26 and 14 m, not converging.
    """
    moved = [abs(at - solution.laid_nights.get(day, at)) for day, at in solution.nights.items()]
    if max(moved, default=0.0) <= SETTLE_M:
        return solution
    warm = Start("the same mesh laid at its day ends", solution.speed_function(), shaped=False,
                 values_at=SolvedValues(solution.nodes, solution.values), duals=solution.multipliers)
    again = solve_mesh(ctx, solution.ordering, solution.phases, solution.nights, [warm], transcription, scales, run, reserve_j, limits)
    return solution if again is None else again


def refinement_stalls(errors, options: SolveOptions) -> bool:
    """Whether the refinement has stalled: after two rounds the largest re-simulation
    error (``errors``: time, energy or floor dip, one per round, the first mesh's first [-]) is still above
    ``options.stall_error`` and has not fallen below ``options.stall_reduction`` times
    what it was two rounds before."""
    return len(errors) >= 3 and errors[-1] > options.stall_error and errors[-1] >= options.stall_reduction * errors[-3]


def refine(ctx: RaceContext, options: SolveOptions, transcription, best: Solution, first: FirstGuess, run: _Run):
    """Refine the best ordering's mesh until the check is met (module docstring, step 3).

    Returns (solution, plans, check, refinement rounds, floor reserve [J], meshes, largest node count).
    """
    solution = settled(ctx, best, transcription, first.scales, run)
    plans, check = _plans(ctx, solution)
    bookkeeping = transcription.name == "trapezoidal"
    rounds = options.max_refinements if options.refine else 0
    first_nodes = largest = solution.node_count
    meshes, round_index, reserve_j, accepted = 1, 0, 0.0, None
    acceleration = None  # (arrival [s], estimated loss [s]) before the last acceleration round
    errors = []  # the largest error after each round
    refined_limits = lambda: (
        min(ctx.scenario.solver.max_iterations, options.refined_max_iterations),
        max(options.refined_min_wall_time_s, options.refined_wall_time_factor * run.first_solve_s),
    )
    while True:
        if check.within_tolerance:
            accepted = (solution, plans, check, round_index)
        worst = max(check.errors(bookkeeping))
        errors.append(max(check.errors(False)))
        if transcription.name == "hermite-simpson" and refinement_stalls(errors, options):
            # far outside the tolerance and not converging: more nodes will not mend it
            ctx.report("mesh round", round=round_index, nodes=solution.node_count, arrival_s=solution.arrival_s,
                       status=f"refinement stalls at {errors[-1]:.1e}", deviation=errors[-1])
            break
        accelerate = False
        if worst <= 0.5 * checks.RESIMULATION_TOLERANCE or (acceleration is not None and worst <= checks.RESIMULATION_TOLERANCE):
            # held forces at the power limit: refine while the estimate is large and the
            # last such round gained a fair share of what it estimated (in an energy-limited
            # race the power is worth less than the estimate's full-power make-up); after
            # such a round a plan within the tolerance is not refined towards half of it
            estimate_s = sum(float(np.sum(checks.power_limited_time_loss_s(p, ctx.model.car))) for p in plans)
            large = estimate_s > checks.ACCELERATION_LOSS_TOLERANCE * check.driving_s
            paid = acceleration is None or acceleration[0] - solution.arrival_s >= checks.ACCELERATION_GAIN_SHARE * acceleration[1]
            if not (large and paid and options.refine):
                break
            acceleration, accelerate = (solution.arrival_s, estimate_s), True
        cap = options.min_node_cap if accepted is None else options.accepted_node_cap
        phases = None
        if round_index < rounds and solution.node_count <= max(options.max_node_growth * first_nodes, cap):
            phases = refined_phases(ctx, solution, plans, check, transcription, options, accelerate)
        previous = Start("previous plan", solution.speed_function(), shaped=False)
        if phases is None:
            agrees = max(check.time_error, check.energy_error) <= checks.RESIMULATION_TOLERANCE
            if rounds and not reserve_j and check.floor_dip > checks.RESIMULATION_TOLERANCE and agrees:
                reserve_j = options.floor_reserve_factor * check.floor_dip * check.throughput_j
                limits = refined_limits() if round_index else None
                candidate = solve_mesh(ctx, solution.ordering, solution.phases, solution.nights, [previous], transcription, first.scales, run, reserve_j, limits)
                if candidate is None:
                    break
                solution = settled(ctx, candidate, transcription, first.scales, run, reserve_j, limits)
                plans, check = _plans(ctx, solution)
                continue
            break
        round_index += 1
        meshes += 1
        largest = max(largest, sum(p.tau.size for p in phases))
        args = (ctx, solution.ordering, phases, solution.nights)
        # the last round's own values and multipliers, read on the finer mesh: IPOPT
        # starts near the optimum (the ASC route's four rounds: 90 iterations, not 266);
        # should that fail, its speeds alone from a cold start, as before (corpus case 35)
        warm = replace(previous, name="previous mesh", values_at=SolvedValues(solution.nodes, solution.values), duals=solution.multipliers)
        cold = replace(previous, name="previous mesh's speeds")
        candidate = solve_mesh(*args, [warm, cold], transcription, first.scales, run, reserve_j, refined_limits())
        if candidate is None:
            # a refined mesh may fail from the previous plan (a local optimum whose pulses
            # the finer mesh cannot follow): the first guesses, on the new mesh
            candidate = solve_mesh(*args, first.starts, transcription, first.scales, run, reserve_j, refined_limits())
        if candidate is None:
            ctx.report("mesh round", round=round_index, nodes=sum(p.tau.size for p in phases), arrival_s=None, status="failed; the last plan stands")
            break  # the last good plan stands
        solution = settled(ctx, candidate, transcription, first.scales, run, reserve_j, refined_limits())
        plans, check = _plans(ctx, solution)
        ctx.report("mesh round", round=round_index, nodes=solution.node_count, arrival_s=solution.arrival_s, status=solution.status, deviation=max(check.time_error, check.energy_error))
    if accepted is not None and accepted[0] is not solution and not check.within_tolerance:
        solution, plans, check, round_index = accepted
    return solution, plans, check, round_index, reserve_j, meshes, largest


def _from_neighbour(ctx: RaceContext, transcription, cache: SolverCache, structure, run: _Run):
    """A variant of a race solved before (other parameter values), on that plan's mesh and
    ordering by its built solver, from that optimum, primal and dual: (solution, history,
    stable, first guess), or Nones when there is none, it fails, or the ordering moves.
    The first guess is that plan's (its scales, and its speeds as the start to fall back
    on), so that the variant needs no cruise of its own."""
    neighbour = cache.last_mesh(structure)
    if neighbour is None:
        return None, None, None, None
    ordering, phases, nights, previous = neighbour
    start = Start("neighbouring plan", previous.speed_function(0.5 if ctx.has_events else 0.0), shaped=False, warm=True)
    builder = cache.builder(SolverCache.mesh_key(structure, ordering, phases))
    if builder is None:
        return None, None, None, None
    scales = builder.layout.scales
    solution = solve_mesh(ctx, ordering, phases, nights, [start], transcription, scales, run, previous.reserve_j, previous.limits)
    if solution is None or ctx.has_events and (next_ordering(ctx, solution) or stale_mesh(ctx, solution)):
        return None, None, None, None
    first = FirstGuess(ordering, dict(nights), [replace(start, warm=False)], scales, None, start.name)
    run.first_solve_s = solution.seconds
    history = [
        {
            "ordering": describe_ordering(ordering, ctx.stops),
            "status": solution.status,
            "arrival_time_s": solution.arrival_s,
            "distance_m": solution.distance_m,
            "solve_time_s": solution.seconds,
        }
    ]
    return solution, history, True, first


def _solve_with(ctx: RaceContext, options: SolveOptions, transcription, cruise=None) -> Plan:
    clock = _time.perf_counter()
    since = compiled.marker()
    run = _Run()
    cache, structure = options.solvers, None
    best = None
    if cache is not None:
        structure = SolverCache.structure(ctx, transcription, RaceParameters.of(ctx.scenario, ctx.model).keys)
        best, history, stable, first = _from_neighbour(ctx, transcription, cache, structure, run)
    if best is None:
        first = first_guess(ctx, options, transcription, cruise)
        ctx.report("guess", name=first.name, ordering=describe_ordering(first.ordering, ctx.stops) if ctx.has_events else None)
        best, history, stable = search_orderings(ctx, options, transcription, first, run)
    if best is None:
        if first.tentative is not None:
            raise first.tentative
        found_none = f"the optimiser found no plan ({'; '.join(run.attempts)})"
        if options.refine and first.phases is None and ctx.step_m >= 2.0 * FINER_RETRY_MIN_STEP_M:
            # a first mesh too coarse for the terrain (hills two steps long) can leave IPOPT
            # no feasible point it can find: the same race on half the step
            try:
                plan = _solve_with(replace(ctx, step_m=0.5 * ctx.step_m), options, transcription, cruise)
            except SolverFailure as finer:
                raise SolverFailure(f"{found_none}; on half the step {0.5 * ctx.step_m:.0f} m: {finer}") from None
            plan.summary_extra.setdefault("coarser_first_meshes", []).insert(0, {"step_m": ctx.step_m, "attempts": list(run.attempts)})
            return plan
        raise SolverFailure(f"{found_none}; check the car's limits.")
    solution, plans, check, rounds, reserve_j, meshes, largest = refine(ctx, options, transcription, best, first, run)
    try:
        checks.refuse_broken_limits(ctx.model.car, plans, check, ctx.min_energy_j, accuracy=options.refine)
    except SolverFailure as failure:
        # what was tried, for the team: the solves, the mesh sizes and how the last ended
        raise SolverFailure(
            f"{str(failure).rstrip('.')} (tried: {len(run.attempts)} solves over {meshes} meshes of "
            f"{best.node_count} to {largest} nodes; last attempt, {run.attempts[-1]})."
        ) from None
    if cache is not None:
        cache.accept(structure, solution)
    plan = assemble(ctx, solution.phases, plans)
    plan.multipliers = solution.multipliers
    values_of_keys = [scenario_value(ctx.scenario, key) for key in solution.parameter_keys]
    rates, rate_notes = exchange_rates(ctx, solution.parameter_keys, values_of_keys, solution.gradient, solution.values)
    plan.summary_extra["exchange_rates"] = rates
    if rate_notes:
        plan.summary_extra["exchange_rate_notes"] = rate_notes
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
            "mesh_from_previous_plan": first.phases is not None,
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


def solve_context(ctx: RaceContext, cruise=None, reporter=None) -> Plan:
    """The minimum-time plan of a race (module docstring); a failed Hermite-Simpson race is
    solved again by the trapezoidal rule, and the plan says so.  ``cruise`` is the race's
    :func:`fastest_cruise` where the caller has it already; ``reporter`` is told of each
    stage (:meth:`planner.ocp.phases.RaceContext.report`)."""
    if reporter is not None:
        ctx.reporter = reporter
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
