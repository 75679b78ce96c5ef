"""The one builder: every phase of a race and every link between them as one NLP.

Each phase is added by the race's transcription (:mod:`planner.ocp.transcriptions`) on
its own nodes: numbers where both its ends are fixed (the route sampled there, gravity
from each interval's elevation change), symbols ``s0 + tau (s1 - s0)`` where an end is a
day's end, a decision variable (the route then as B-splines of distance).  The links
carry the clock across each event and the battery with the charge the array gives
there; the battery may take less only where it is full, and what it refuses is priced,
so the optimum takes it all whenever there is room.  The objective is the arrival at the
finish, plus prices on driving and braking at once and on spilled sun.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..problem import CREEP_SPEED, OVERLAP_PENALTY
from .guesses import PhaseGuess
from .parameters import RaceParameters
from .phases import DEADLINE, MIN_PHASE_M, RaceContext, link_charge, link_time, phase_boundary, position
from .program import Program, Scales
from .transcriptions import PhaseBounds, PhaseEnds, PhaseRoute, Transcription, phase_numbers

#: Price of spilling solar energy (in a battery row or at a link), per typical road load
#: times the route length (about the race's traction energy), relative to the scaled
#: arrival time [-]: small enough that burning the surplus never pays.
SPILL_PRICE = 1e-4
#: A movable phase's node keeps the lowest speed limit within this share of its longer
#: interval [-] (corpus case 323: a node moved 41 m of its 177 m across a drop from 77 to
#: 50 km/h).
MOVABLE_LIMIT_REACH_SHARE = 0.5
#: Scale of the day-end distance variables [m].
POSITION_SCALE_M = 1.0e4


@dataclass
class NLPLayout:
    """What a built NLP fixed besides its mesh and the race: its scales, each phase's
    clock offset and scale [s], each phase's spill zone, the parameter values it was
    built with (None: the race's own) and the night tables' reach [m].  The same NLP is
    laid again from its layout for other guesses, bounds and parameter values, so that
    one built solver serves them.
    """

    scales: Scales
    offsets: list
    time_scales: np.ndarray
    spill_zones: list
    built: np.ndarray
    night_ranges: list = None


@dataclass
class RaceNLP:
    """A race's NLP for ``casadi.nlpsol``, its bounds, its parameters (``p``, with the
    values it was built with) and the maps back to phases.

    Attributes
    ----------
    objective_scale : the objective is the arrival over this [s], or minus the distance
        over it for a race for distance [m]
    """

    program: Program
    nlp: dict
    bounds: dict
    offsets: list
    nights: list
    deadline: bool = False
    parameters: RaceParameters | None = None
    objective_scale: float = 1.0
    p: np.ndarray | None = None
    layout: NLPLayout | None = None


def ramp_lengths_m(ctx: RaceContext) -> tuple[float, float]:
    """Distances the car needs to reach the least speed from rest at full drive, and to
    stop from it at full braking, on a level road (doubled for grades and margin) [m]."""
    target = ctx.min_speed_mps
    if target <= 0.0:
        return 0.0, 0.0
    model = ctx.model
    speeds = np.linspace(0.0, target, 65)
    middle = 0.5 * (speeds[1:] + speeds[:-1])
    resisting = np.asarray(model.resisting_force(middle, 0.0), dtype=float)
    push = model.full_drive_force(middle) - resisting
    launch = float(np.sum(model.effective_mass * middle * np.diff(speeds) / np.maximum(push, 1e-3)))
    brakes = model.full_braking_force
    stop = model.effective_mass * target**2 / (2.0 * max(brakes, 1.0))
    return 2.0 * launch + 10.0, 2.0 * stop + 10.0


def _speed_bounds(ctx, transcription, index, count, nodes_m, limit, boundary, ramps):
    low = np.minimum(np.full(limit.size, CREEP_SPEED), limit)
    high = limit.copy()
    # the least speed holds everywhere but the ramps out of a start and into a stop
    launch, stop = ramps
    if ctx.min_speed_mps > 0.0:
        away = nodes_m - nodes_m[0] >= launch
        if index < count - 1 or isinstance(boundary.final_speed, float):
            away &= nodes_m[-1] - nodes_m >= stop
        low = np.where(away, np.maximum(low, np.minimum(ctx.min_speed_mps, limit)), low)
    final = boundary.final_speed
    if final == "initial" and boundary.initial_speed_mps is not None:
        final = float(boundary.initial_speed_mps)  # a lap from a fixed start speed
    if boundary.initial_speed_mps is not None:
        low[0] = high[0] = min(boundary.initial_speed_mps, limit[0])
    else:
        low[0] = 0.0
    if isinstance(final, float):
        low[-1] = high[-1] = min(final, limit[-1])
    elif transcription.free_finish_may_stop:
        low[-1] = 0.0
    return low, high


def _phase_route(ctx: RaceContext, phase, nodes, guess_nodes_m, with_heading: bool) -> PhaseRoute:
    n = phase.tau.size
    if phase.movable:
        splines = ctx.splines
        grade = splines.interval_grade_rad(nodes, guess_nodes_m)
        middle = 0.5 * (nodes[:, 1:] + nodes[:, :-1])
        heading = splines.heading_deg(nodes) if with_heading else ca.DM.zeros(1, n)
        mid_heading = splines.heading_deg(middle) if with_heading else ca.DM.zeros(1, n - 1)
        return PhaseRoute(nodes, grade, grade, heading, grade, grade, mid_heading, with_heading)
    stretch = ctx.stretch(guess_nodes_m)
    row = lambda values: ca.DM(np.asarray(values, dtype=float)).T
    heading = stretch.heading_deg if with_heading and stretch.heading_deg is not None else np.zeros(n)
    mid_heading = stretch.midpoint_heading_deg if with_heading and stretch.midpoint_heading_deg is not None else np.zeros(n - 1)
    return PhaseRoute(
        nodes=row(stretch.distance_m),
        grade_a=row(stretch.grade_rad[:-1]),
        grade_b=row(stretch.grade_rad[1:]),
        heading=row(heading),
        interval_grade=row(stretch.mean_grade_rad),
        mid_grade=row(stretch.midpoint_grade_rad),
        mid_heading=row(mid_heading),
        with_heading=with_heading,
    )


def _phase_bounds(
    ctx, transcription, phase, index, count, guess: PhaseGuess, reserve_j: float, ramps, time_scale_s: float, ratio: float, offset=None, zone=None
) -> PhaseBounds:
    clock = ctx.clock
    nodes_m = guess.nodes_m
    n = nodes_m.size
    boundary = phase_boundary(ctx, index, count, 0.0, ctx.initial_energy_j)
    # a movable phase's nodes move with its day's end: each keeps the lowest limit within
    # half its longer interval, so that a move across a limit change stays within the limit
    reach = MOVABLE_LIMIT_REACH_SHARE * np.maximum(np.diff(nodes_m, prepend=nodes_m[0]), np.diff(nodes_m, append=nodes_m[-1]))
    limit = ctx.speed_limits(nodes_m, reach if phase.movable else None)
    speed_low, speed_high = _speed_bounds(ctx, transcription, index, count, nodes_m, limit, boundary, ramps)
    floor = ctx.min_energy_j + reserve_j
    energy_low, energy_high = np.full(n, floor), np.full(n, ctx.max_energy_j)
    if index == 0:
        energy_low[0] = energy_high[0] = ctx.initial_energy_j
    if index == count - 1:
        energy_low[-1] = max(floor, ctx.final_min_energy_j)
    # in units of the capacity the NLP was laid for (ratio: this race's over that one)
    energy_low, energy_high, floor, ceiling = energy_low / ratio, energy_high / ratio, floor / ratio, ctx.max_energy_j / ratio
    # Clock: an offset (the guessed departure) plus a scaled variable, so its raw value is O(1).
    offset = float(guess.values["time"][0]) if offset is None else offset
    opening = clock.departure_s(phase.day) if phase.day == clock.first_day else clock.open_s(phase.day)
    close = ctx.closing_s(phase.day)
    time_low, time_high = np.full(n, opening), np.full(n, close if math.isfinite(close) else np.inf)
    if index == 0:
        time_low[0] = time_high[0] = clock.departure_s(phase.day)
    if phase.start.kind == "night":
        time_low[0] = time_high[0] = clock.open_s(phase.day)
    if phase.end.kind == "night":
        time_low[-1] = close
    elif phase.end.kind == "night_at_stop":
        time_low[-1] = close - ctx.stops[phase.end.stop].duration_s
    elif phase.end.kind == "stop" and math.isfinite(close):
        time_high[-1] = close - ctx.stops[phase.end.stop].duration_s
    return PhaseBounds(
        speed_low, speed_high, limit, energy_low, energy_high, time_low, time_high, floor, ceiling, offset, time_scale_s, zone,
    )


def build_race_nlp(
    ctx: RaceContext, phases, guesses, nights: dict, scales: Scales, transcription: Transcription, reserve_j: float = 0.0,
    layout: NLPLayout | None = None,
) -> RaceNLP:
    """All phases, their links and the arrival-time objective as one NLP.

    Parameters
    ----------
    ctx : the race
    phases : list of :class:`planner.ocp.phases.Phase`
    guesses : one :class:`planner.ocp.guesses.PhaseGuess` per phase
    nights : guessed day-end distances by calendar day [m]
    scales : variable scales
    transcription : the transcription of every phase
    reserve_j : energy held above the battery's floor at every node [J]
    layout : lay the NLP as one built before (its scales, clocks, spill zones and
        parameter values), for the same race with other guesses, bounds or parameter values
    """
    program = Program()
    parameters = RaceParameters.of(ctx.scenario, ctx.model)
    p_values = parameters.built
    if layout is not None:
        scales = layout.scales
        if layout.built is not None:
            parameters.built = layout.built
    ratio = float(parameters.capacity_ratio(p_values))
    efficiency = dict(zip(parameters.keys, parameters.built)).get("car.drive_efficiency")
    numbers = phase_numbers(
        ctx.model, scales, parameters.model_numbers(), parameters.initial_energy_j(), parameters.capacity_ratio(), efficiency
    )
    night_vars = {}
    spans = dict(zip(sorted(k for k in nights if k != DEADLINE), layout.night_ranges)) if layout is not None else {}
    for day in sorted(k for k in nights if k != DEADLINE):
        ctx.charges.night(day, nights[day], spans.get(day))
        low, high = ctx.charges.night_range(day)
        night_vars[day] = program.variable(f"night_{day}", 1, POSITION_SCALE_M, low, high, nights[day])
    if DEADLINE in nights:
        night_vars[DEADLINE] = program.variable("deadline", 1, POSITION_SCALE_M, 0.0, ctx.length_m, nights[DEADLINE])

    def where(event):
        if event.kind in ("night", "deadline"):
            return night_vars[event.day if event.kind == "night" else DEADLINE]
        return position(ctx, event, {})

    with_heading = not ctx.model.calm
    ramps = ramp_lengths_m(ctx)
    ends: list[PhaseEnds] = []
    offsets, ends_at = [], []
    # each phase's clock scaled by its share of the race's expected driving time
    durations = np.array([float(g.values["time"][-1] - g.values["time"][0]) for g in guesses])
    time_scales = np.maximum(scales.time_s * durations / max(float(np.sum(durations)), 1e-9), 60.0)
    if layout is not None:
        time_scales = layout.time_scales
    for index, (phase, guess) in enumerate(zip(phases, guesses)):
        s0, s1 = where(phase.start), where(phase.end)
        nodes = None
        if phase.movable:
            nodes = s0 + ca.DM(phase.tau).T * (s1 - s0)
            program.constrain(s1 - s0, POSITION_SCALE_M, MIN_PHASE_M, np.inf, name=f"span_{index}")
        route = _phase_route(ctx, phase, nodes, guess.nodes_m, with_heading)
        bounds = _phase_bounds(
            ctx, transcription, phase, index, len(phases), guess, reserve_j, ramps, float(time_scales[index]), ratio,
            None if layout is None else layout.offsets[index], None if layout is None else layout.spill_zones[index],
        )
        ends.append(transcription.add_phase(program, ctx.model, scales, index, route, bounds, guess.values, numbers))
        offsets.append(bounds.time_offset_s)
        ends_at.append(s1)
    spilled = sum((end.spilled for end in ends), ca.DM.zeros(1, 1))
    for index, (phase, before, after, s1) in enumerate(zip(phases[:-1], ends[:-1], ends[1:], ends_at[:-1])):
        event = phase.end
        if event.kind != "night":
            program.constrain(after.t0 - link_time(ctx, event, before.t1), 60.0, name=f"link_time_{index}")
        charge = numbers.sun_scale * link_charge(ctx, event, before.t1, s1)
        program.constrain(after.e0 - before.e1 - charge, scales.energy_j, -np.inf, 0.0, name=f"link_energy_{index}")
        spilled = spilled + (before.e1 + charge - after.e0)
    if ctx.final_speed == "initial" and ctx.initial_speed_mps is None:
        # a lap from a free start speed (a fixed one fixes the finish's, capped by its limit)
        program.constrain(ends[-1].v1 - ends[0].v0, scales.speed_mps)
    # Arrival time, plus a price on driving and braking at once (zero on every plan that
    # does not do both, so it leaves the minimum-time optimum alone and removes the
    # freedom to burn energy where energy is plentiful), plus the spill's price.
    length = ctx.length_m
    overlap = sum((end.overlap for end in ends), ca.DM.zeros(1, 1))
    # a race to the finish: its arrival; a race for distance: how far it gets
    goal = (ends[-1].t1 - ends[0].t0) / scales.time_s if ctx.end_s is None else -ends_at[-1] / length
    objective = (
        goal
        + OVERLAP_PENALTY * overlap / (scales.typical_force_n**2 * length)
        + SPILL_PRICE * spilled / (scales.typical_force_n * length)
    )
    nlp, bounds = program.nlp(objective)
    nlp["p"] = parameters.symbol
    ranges = [ctx.charges.night_range(day) for day in sorted(night_vars) if day != DEADLINE]
    laid = NLPLayout(scales, offsets, time_scales, [end.spill_zone for end in ends], parameters.built, ranges)
    return RaceNLP(
        program, nlp, bounds, offsets, sorted(k for k in nights if k != DEADLINE), DEADLINE in nights, parameters,
        scales.time_s if ctx.end_s is None else length, p_values, laid,
    )


def pack_guess(problem: RaceNLP, guesses, nights: dict, p=None) -> np.ndarray:
    """The raw first-guess vector of a race NLP for parameter values ``p`` (those it was built with when None)."""
    ratio = float(problem.parameters.capacity_ratio(problem.p if p is None else p))
    values = {("deadline" if day == DEADLINE else f"night_{day}"): s for day, s in nights.items()}
    for index, (guess, offset) in enumerate(zip(guesses, problem.offsets)):
        for name, array in guess.values.items():
            if name == "time":
                array = array - offset
            elif name == "energy":
                array = array / ratio  # in units of the capacity the NLP was built with
            values[f"{name}_{index}"] = array
    return problem.program.pack(values)


def solved_phases(ctx: RaceContext, problem: RaceNLP, phases, raw, transcription, p=None):
    """Day ends [m], node distances [m] and physical values of each phase from a solution
    for parameter values ``p`` (those the NLP was built with when None)."""
    p = problem.p if p is None else p
    values = problem.program.unpack(raw)
    ratio = float(problem.parameters.capacity_ratio(p))
    for index in range(len(phases)):
        values[f"energy_{index}"] = ratio * values[f"energy_{index}"]
    # the race's first node is the initial energy itself (its variable is a fixed dummy)
    values["energy_0"][0] = float(problem.parameters.initial_energy_j(p))
    nights = {day: float(values[f"night_{day}"][0]) for day in problem.nights}
    if problem.deadline:
        nights[DEADLINE] = float(values["deadline"][0])
    nodes, phase_values = [], []
    for index, (phase, offset) in enumerate(zip(phases, problem.offsets)):
        s0, s1 = position(ctx, phase.start, nights), position(ctx, phase.end, nights)
        nodes.append(s0 + phase.tau * (s1 - s0))
        phase_values.append(transcription.phase_values(values, index, offset))
    return nights, nodes, phase_values
