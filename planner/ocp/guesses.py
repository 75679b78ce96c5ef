"""First guesses of a race: cruises, the dynamic-programming optimum, and phase profiles.

A one-stretch race is first driven at the fastest cruise whose battery meets its budget
(bisection on the cruise speed, each cruise driven through the re-simulator), and, where
it applies (constant sun, calm air), from the dynamic-programming optimum.  A race in
days is first simulated event by event at one cruise speed (:func:`fastest_cruise`),
which gives the order of its events and where each day ends.  Either way a guess is
turned into node values phase by phase (:func:`guess_phases`), chained across the
links.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import physics
from ..dp import dp_minimum_time
from ..errors import InfeasibleError
from ..guess import boundary_ramps, limited_profile, speed_envelope
from ..plan import J_PER_WH
from ..problem import CREEP_SPEED, KPH, Boundary, VehicleModel
from ..resimulate import resimulate
from ..solar import ConstantSolar
from .phases import DEADLINE, MIN_PHASE_M, Event, RaceContext, link_charge, link_time, phase_boundary, phase_holding, position

#: Most days a race may take [-].
MAX_DAYS = 40


@dataclass
class Start:
    """A first guess of the node speeds.

    Attributes
    ----------
    name : what it is ("cruise", "dynamic programming", "previous mesh")
    speed_at : callable node distances [m] -> speeds [m s^-1]
    shaped : True: held under the car's speed envelope and joined to fixed start and
        finish speeds by ramps; False: taken as it is (a previous plan)
    warm : start from the last optimum of the mesh's built solver, primal and dual,
        where there is one (the speeds then serve only to lay the NLP)
    values_at : ``values_at(nodes [m], start time [s], start energy [J])`` gives a phase's
        speed, time and energy at the nodes [m s^-1], [s], [J] and ``controls`` by the
        transcription's names [N] of a previous plan (a re-plan), taken as they are; or None
    duals : that previous plan's multipliers (:class:`planner.ocp.multipliers.RaceMultipliers`,
        on this race's distances), IPOPT's first duals; or None
    """

    name: str
    speed_at: Callable
    shaped: bool = True
    warm: bool = False
    values_at: Callable | None = None
    duals: object = None


class SolvedValues:
    """A solution's own values read on a refined mesh of its phases (a refinement round's
    warm start): states interpolated in distance, an interval's force kept by each of its
    parts (interval-constant controls) or interpolated (Hermite-Simpson's node and
    midpoint forces); a :attr:`Start.values_at`.

    Parameters
    ----------
    nodes : each phase's node distances [m]
    values : each phase's physical values by name (:class:`planner.ocp.drive.Solution`'s)
    """

    STATES = ("speed", "time", "energy")
    FORCES = ("drive", "regen", "brake")

    def __init__(self, nodes, values):
        self.phases = [(np.asarray(n, dtype=float), v) for n, v in zip(nodes, values)]

    def __call__(self, nodes_m, time_s: float, energy_j: float) -> dict:
        nodes = np.asarray(nodes_m, dtype=float)
        old, values = phase_holding(self.phases, nodes)
        out = {name: np.interp(nodes, old, np.asarray(values[name], dtype=float)) for name in self.STATES}
        centres, old_centres = 0.5 * (nodes[1:] + nodes[:-1]), 0.5 * (old[1:] + old[:-1])
        controls = {}
        if "speed_mid" not in values:
            held = np.clip(np.searchsorted(old, centres, side="right") - 1, 0, old.size - 2)
            controls = {name: np.asarray(values[name], dtype=float)[held] for name in self.FORCES}
        else:
            # nodes and midpoints as one curve along the road
            along = np.r_[old, old_centres]
            order = np.argsort(along, kind="stable")
            curve = lambda at_nodes, at_middles: np.r_[np.asarray(at_nodes, dtype=float), np.asarray(at_middles, dtype=float)][order]
            for name in self.FORCES:
                force = curve(values[name], values[name + "_mid"])
                controls[name] = np.interp(nodes, along[order], force)
                controls[name + "_mid"] = np.interp(centres, along[order], force)
            controls["speed_mid"] = np.interp(centres, along[order], curve(values["speed"], values["speed_mid"]))
        out["controls"] = controls
        return out


@dataclass
class PhaseGuess:
    """One phase's first guess: node distances [m] and physical values by name."""

    nodes_m: np.ndarray
    values: dict


def heading_interpolator(distance_m, heading_deg):
    """Heading [deg] between nodes, interpolated on the circle (through north, not south)."""
    radians = np.radians(heading_deg)
    east, north = np.sin(radians), np.cos(radians)

    def heading_at(s):
        return np.degrees(np.arctan2(np.interp(s, distance_m, east), np.interp(s, distance_m, north))) % 360.0

    return heading_at


def drive_stretch(model: VehicleModel, stretch, boundary, speed, substeps: int = 1, ceiling: bool = True):
    """Re-simulate node speeds over a stretch from its start state (guesses and scans).

    With ``ceiling`` a full battery spills the array's surplus, as the car's would;
    without it the battery banks everything (a guess's bookkeeping, not a car)."""
    return resimulate(
        model,
        stretch.distance_m,
        speed,
        grade_rad_at=lambda s: np.interp(s, stretch.distance_m, stretch.grade_rad),
        heading_deg_at=None if stretch.heading_deg is None else heading_interpolator(stretch.distance_m, stretch.heading_deg),
        start_time_s=boundary.start_time_s,
        initial_energy_j=boundary.initial_energy_j,
        max_energy_j=boundary.max_energy_j if ceiling else None,
        substeps=substeps,
    )


def guess_phase(ctx: RaceContext, phase, index: int, count: int, s0: float, s1: float, time_s: float, energy_j: float, start: Start, transcription):
    """One phase driven at the start's speeds: (node distances [m], values)."""
    # (a day's end is kept a shortest phase beyond its start; fixed ends are where they are)
    nodes = s0 + phase.tau * (max(s1 - s0, MIN_PHASE_M) if phase.movable else s1 - s0)
    stretch = ctx.stretch(nodes)
    boundary = phase_boundary(ctx, index, count, time_s, energy_j)
    if start.values_at is not None:
        values = start.values_at(nodes, boundary.start_time_s, energy_j)
        given = values.pop("controls")
        controls = transcription.control_guess(ctx.model, stretch, values["speed"], values["time"])
        # the plan's own controls where they are this transcription's; the others laid from the speeds
        values.update({name: given[name] if name in given and given[name].size == control.size else control for name, control in controls.items()})
        values["energy"] = np.clip(values["energy"], ctx.min_energy_j, ctx.max_energy_j)
        return nodes, values
    wished = np.asarray(start.speed_at(nodes), dtype=float)
    if start.shaped:
        envelope = speed_envelope(ctx.model, stretch, boundary)
        speed = limited_profile(envelope, np.maximum(wished, CREEP_SPEED), boundary, boundary_ramps(ctx.model, stretch, boundary))
    else:
        speed = wished
    # without the ceiling, as the spill zone is chosen from where this battery would
    # overfill (with it, the WSC survey took 252 IPOPT iterations instead of 30)
    run = drive_stretch(ctx.model, stretch, boundary, speed, substeps=1, ceiling=False)
    clock = run.time_s[run.node_index]
    values = {"speed": speed, "time": clock, "energy": np.clip(run.energy_j[run.node_index], ctx.min_energy_j, ctx.max_energy_j)}
    values.update(transcription.control_guess(ctx.model, stretch, speed, clock))
    return nodes, values


def guess_phases(ctx: RaceContext, phases, nights: dict, start: Start, transcription) -> list[PhaseGuess]:
    """Per-phase guesses from a start, chained across the links.

    A day's end is moved (in ``nights``, in place) to where the guess's clock reaches the
    window's end, so the guess meets its clock.
    """
    guesses = []
    time, energy = ctx.clock.departure_s(ctx.clock.first_day), ctx.initial_energy_j
    for index, phase in enumerate(phases):
        s0, s1 = position(ctx, phase.start, nights), position(ctx, phase.end, nights)
        close = ctx.closing_s(phase.day)
        movable_end = phase.end.kind in ("night", "deadline")
        for _ in range(4):
            nodes, values = guess_phase(ctx, phase, index, len(phases), s0, s1, time, energy, start, transcription)
            took = float(values["time"][-1]) - time
            if not movable_end or abs(float(values["time"][-1]) - close) < 1.0 or took <= 0.0:
                break
            low, high = (0.0, ctx.length_m)
            if phase.end.kind == "night":
                low, high = ctx.charges.night_range(phase.end.day, default=(0.0, ctx.length_m))
            s1 = float(np.clip(s0 + (s1 - s0) * (close - time) / took, max(s0 + MIN_PHASE_M, low), high))
            nights[phase.end.day if phase.end.kind == "night" else DEADLINE] = s1
        if math.isfinite(close):
            values["time"] = np.minimum(values["time"], close)
        guesses.append(PhaseGuess(nodes, values))
        arrival = float(values["time"][-1])
        if phase.end.kind == "night_at_stop":
            duration = ctx.stops[phase.end.stop].duration_s
            arrival = min(max(arrival, close - duration), close)
        if phase.end.kind not in ("finish", "deadline"):
            charge = float(link_charge(ctx, phase.end, arrival, s1, guessing=True))
            time = float(link_time(ctx, phase.end, arrival))
            energy = min(float(values["energy"][-1]) + charge, ctx.max_energy_j)
    return guesses


# ---- one stretch ----------------------------------------------------------------------
def check_climbable(model: VehicleModel, stretch, min_speed_mps: float = 0.0) -> None:
    """Raise InfeasibleError when a grade needs more force than the motor has at creeping
    speed (or, with a least speed, at that speed)."""
    for speed, what in ((1.0, "at creeping speed"), (min_speed_mps, f"at race.min_speed_kph = {min_speed_mps * 3.6:g} km/h")):
        if speed <= 0.0:
            continue
        needed = model.resisting_force(np.full(stretch.distance_m.size, speed), stretch.grade_rad, stretch.distance_m)
        available = model.full_drive_force(float(speed), creep_mps=0.0)
        worst = int(np.argmax(needed))
        if needed[worst] > available:
            raise InfeasibleError(
                f"the grade of {np.tan(stretch.grade_rad[worst]) * 100:.1f} % at {stretch.distance_m[worst] / 1000:.2f} km "
                f"needs {needed[worst]:.0f} N at the wheel {what} but the motor gives at most {available:.0f} N "
                f"({needed[worst] - available:.0f} N short)."
            )


#: Irradiance no array on the ground receives, bounding a sun that is not constant [W m^-2]
#: (the solar constant is 1,361 W m^-2; cloud edges raise the ground's for seconds to
#: about 1.4 times the clear sky's).
IRRADIANCE_BOUND_W_M2 = 2000.0


def sun_balance_speed(model: VehicleModel, net_power_w: float, steepest_rad: float) -> float:
    """The speed [m s^-1] above which drag and rolling on any grade up to ``steepest_rad``
    [rad] take more at the wheel than ``net_power_w`` [W] (the sun less the aux load)
    gives through the drive efficiency."""
    wheel = model.drive_efficiency * net_power_w
    if wheel <= 0.0:
        return 0.0
    # rolling is least on the steepest grade (cos), gravity is counted apart
    loss = lambda v: float(model.air_and_rolling_force(np.array([v]), np.array([steepest_rad]))[0]) * v
    low, high = 0.0, 1.0
    while loss(high) < wheel and high < 1e4:
        low, high = high, 2.0 * high
    for _ in range(60):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if loss(middle) < wheel else (low, middle)
    return high


def check_finish_speed_reachable(ctx: RaceContext) -> None:
    """Raise InfeasibleError when no plan can reach a fixed finish speed.

    A necessary condition, from the work-energy balance of eq. 2.18 after the last moment
    ``t*`` the car goes no faster than ``v_sun`` (:func:`sun_balance_speed`, with the
    sun's greatest power): from then on drag and rolling take more than the sun gives, so
    the battery, at most full at ``t*`` and at its finish floor at the end, must supply
    through the drive efficiency at least ``M_e (v_f^2 - v*^2) / 2 + M g (z_f - z*)``,
    with ``v* <= max(v_sun, v_start)`` and ``z*`` at most the highest point after the
    last rest (the last control stop, or the start).  Regeneration returns less than the
    braking takes, so it cannot help.  Only for calm air and the constant efficiencies
    (no ``[motor]``, array temperature or pack limits), where the bound is exact to state.
    """
    model = ctx.model
    final = ctx.initial_speed_mps if ctx.final_speed == "initial" else ctx.final_speed
    if not isinstance(final, float) or ctx.end_s is not None or not model.calm or model.has_losses:
        return
    route = ctx.route
    length = ctx.length_m
    final = min(final, float(ctx.speed_limits(np.array([length]))[0]))
    solar = model.solar_model
    sun = solar.power if isinstance(solar, ConstantSolar) else (
        IRRADIANCE_BOUND_W_M2 * ctx.scenario.solar.array_area_m2 * ctx.scenario.solar.array_efficiency
    )
    sun *= float(model.numbers.get("sun_scale", 1.0))
    points = np.append(route.distance_m[route.distance_m < length], length)
    steepest = float(np.max(np.abs(physics.grade_angle(route.grade_at(points)))))
    v_sun = sun_balance_speed(model, sun - model.aux_power_w, steepest)
    rest_m = max((stop.distance_m for stop in ctx.stops), default=None)
    start_speed = 0.0 if rest_m is not None else (ctx.initial_speed_mps or 0.0)
    reference = max(v_sun, start_speed) if rest_m is None else v_sun
    after = np.append(points[points >= (rest_m or 0.0)], rest_m or 0.0)
    highest = float(np.max(route.elevation_at(after)))
    wheel_need_j = 0.5 * model.effective_mass * (final**2 - reference**2) + (
        ctx.scenario.car.mass_kg * physics.STANDARD_GRAVITY * (float(route.elevation_at(np.array([length]))[0]) - highest)
    )
    battery_j = ctx.max_energy_j - ctx.final_min_energy_j
    missing_j = wheel_need_j / model.drive_efficiency - battery_j
    if missing_j > 0.0:
        where = "the last control stop" if rest_m is not None else "the start"
        raise InfeasibleError(
            f"the finish speed of {final * 3.6:.0f} km/h cannot be reached: above {reference * 3.6:.0f} km/h the car "
            f"loses more to drag and rolling than the sun gives, and from {where} the battery's "
            f"{battery_j / J_PER_WH:.1f} Wh give at most {battery_j * model.drive_efficiency / J_PER_WH:.1f} Wh at the "
            f"wheels against the {wheel_need_j / J_PER_WH:.1f} Wh of speed and height the finish needs, "
            f"{missing_j / J_PER_WH:.1f} Wh missing.",
            shortfall_wh=missing_j / J_PER_WH,
        )


def typical_speed(stretch) -> float:
    """The speed the variables are scaled by [m s^-1]: 60 % of the median limit, 5-30 m/s."""
    return float(np.clip(np.median(np.minimum(stretch.speed_limit_mps, 40.0)) * 0.6, 5.0, 30.0))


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
        max_regen_force_n=model.regen_force_limit,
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


# ---- a race in days: one cruise, event by event ------------------------------------------
@dataclass
class CruiseRun:
    """A constant-speed race simulated event by event.

    Attributes
    ----------
    speed_mps : the cruise speed [m s^-1]
    ordering : the events met, in order
    night_m : where each day ended, by calendar day, and a distance race's end [m]
    lowest_margin_j : least battery energy above the floor anywhere, and the final energy
        above its floor (the smaller) [J]; negative when the battery runs short
    finish_s : arrival at the finish [s], inf when the race took too many days
    """

    speed_mps: float
    ordering: tuple
    night_m: dict
    lowest_margin_j: float
    finish_s: float


#: Cells of the hill-resolving cruise [m], whose order of events is tried when none of
#: the first cruise's has a plan: the climbs and descents cost energy that a mesh step's
#: mean grade hides (corpus case 280: 3,566 m of climb, cells of its 1.9 km step gave a
#: 21.9 km/h cruise whose order IPOPT found infeasible; 200 m cells 7.6 km/h, 50 m 7.3).
#: The first cruise keeps the step's cells: the plan may use the hills a constant speed
#: cannot, and from the slower cruise's order corpus case 44 settled on a day's end
#: 800 s later.
HILL_CELL_M = 200.0


@dataclass
class _CruiseTerrain:
    """The route cut into cells for the cruise simulation, the same for every cruise speed."""

    grid: np.ndarray
    middle: np.ndarray
    ds: np.ndarray
    grade: np.ndarray
    heading: np.ndarray | None
    held_mps: np.ndarray

    @classmethod
    def of(cls, ctx: RaceContext, cell_m: float) -> "_CruiseTerrain":
        route = ctx.route
        cells = max(8, int(math.ceil(ctx.length_m / cell_m)))
        points = [np.linspace(0.0, ctx.length_m, cells + 1), [s.distance_m for s in ctx.stops], route.speed_limit_changes()]
        grid = np.unique(np.concatenate([np.asarray(p, dtype=float) for p in points]))
        middle = 0.5 * (grid[1:] + grid[:-1])
        # what the motor holds on the climbs too, as the phases' guesses will drive it: a
        # cruise faster than that reaches its stops and day ends sooner than any guess
        free = Boundary(None, None, 0.0, ctx.initial_energy_j, ctx.min_energy_j, ctx.max_energy_j, ctx.min_energy_j)
        climbing = speed_envelope(ctx.model, ctx.stretch(grid), free)
        held = np.minimum(np.minimum(climbing[1:], climbing[:-1]), ctx.speed_limits(middle))
        grade = physics.climb_angle(route.mean_grade_between(grid[:-1], grid[1:]))
        heading = route.heading_at(middle) if route.has_coordinates else None
        return cls(grid, middle, np.diff(grid), grade, heading, held)


class _CruiseTrack:
    """One cruise speed on the race's :class:`_CruiseTerrain`, with cumulative time and traction energy."""

    def __init__(self, ctx: RaceContext, cruise_mps: float, cell_m: float | None = None):
        model = ctx.model
        cell_m = ctx.step_m if cell_m is None else min(ctx.step_m, cell_m)
        if ctx.cruise_terrain is None:
            ctx.cruise_terrain = {}
        if cell_m not in ctx.cruise_terrain:
            ctx.cruise_terrain[cell_m] = _CruiseTerrain.of(ctx, cell_m)
        terrain = ctx.cruise_terrain[cell_m]
        grid, middle, ds, grade, heading = terrain.grid, terrain.middle, terrain.ds, terrain.grade, terrain.heading
        speed = np.maximum(np.minimum(cruise_mps, terrain.held_mps), CREEP_SPEED)
        # the wind as the car meets it: its heading, and the cruise's clock without stops
        clock = np.cumsum(ds / speed) - 0.5 * ds / speed
        force = model.resisting_force(speed, grade, middle, clock, heading)
        drive = np.maximum(force, 0.0)
        regen = np.minimum(np.maximum(-force, 0.0), model.regen_force_limit)
        self.grid = grid
        self.speed = speed
        self.time = np.r_[0.0, np.cumsum(ds / speed)]
        self.traction = np.r_[0.0, np.cumsum(np.asarray(model.traction_energy_rate(drive, regen, speed)) * ds)]
        self.launch_j = np.asarray(0.5 * model.effective_mass * speed**2 / model.car.drive_efficiency)

    def time_at(self, s):
        """Cruise time from the start to distance ``s`` [s], without stops."""
        return np.interp(s, self.grid, self.time)

    def position_after(self, s0: float, seconds: float) -> float:
        """Where the cruise is ``seconds`` [s] after leaving ``s0`` [m], without stops [m]."""
        return float(np.interp(self.time_at(s0) + seconds, self.time, self.grid))

    def launch_energy_j(self, s0: float) -> float:
        """Kinetic energy drawn to reach cruise from rest at ``s0`` [J]."""
        index = min(np.searchsorted(self.grid, s0, side="right") - 1, self.speed.size - 1)
        return float(self.launch_j[max(index, 0)])

    def drive(self, ctx: RaceContext, s0, s1, t0, energy):
        """Drive from ``s0`` to ``s1`` leaving at ``t0`` with ``energy``: (arrival [s],
        arrival energy [J], lowest energy on the way [J])."""
        inner = self.grid[(self.grid > s0) & (self.grid < s1)]
        s = np.r_[s0, inner, s1]
        t = t0 + self.time_at(s) - self.time_at(s0)
        traction = np.interp(s, self.grid, self.traction)
        sun = np.asarray(ctx.model.solar_model.power_w(s, t), dtype=float) * np.ones_like(s)
        bus = ctx.model.car.aux_power_w - sun
        steps = -np.diff(traction) - 0.5 * (bus[1:] + bus[:-1]) * np.diff(t)
        level = energy - self.launch_energy_j(s0)
        lowest = level
        for step in steps:
            level = min(level + step, ctx.max_energy_j)
            lowest = min(lowest, level)
        return float(t[-1]), level, lowest


def rest_to_rest_loss_s(model: VehicleModel, speed_mps: float, steps: int = 64) -> float:
    """Time a stretch from rest to rest loses against cruising through it at ``speed_mps``
    on the level: the launch at the motor's force and power, the stop at the brakes' and
    the regeneration's force [s] (inf when the car cannot reach that speed)."""
    mass = model.effective_mass
    speed = np.linspace(0.0, speed_mps, steps + 1)[1:]
    middle = speed - 0.5 * speed_mps / steps
    push = model.full_drive_force(middle, creep_mps=1e-6)
    net = push - np.asarray(model.resisting_force(middle, 0.0), dtype=float) * np.ones_like(middle)
    if np.any(net <= 0.0):
        return math.inf
    dv = speed_mps / steps
    # t = int m dv / F and d = int m v dv / F; the loss is t - d / v
    launch = float(np.sum(mass * dv / net) - np.sum(mass * middle * dv / net) / speed_mps)
    return launch + 0.5 * mass * speed_mps / max(model.full_braking_force, 1e-6)


def simulate_cruise(ctx: RaceContext, cruise_mps: float, cautious: bool = False, cell_m: float | None = None) -> CruiseRun:
    """Race at one cruise speed (under the limits), stopping where the rules say [m s^-1].

    ``cautious``: each stretch between events also pays the time a stop and a launch cost
    (:func:`rest_to_rest_loss_s`), a stop is served within its day only if a day's end
    could still follow it at least :data:`MIN_PHASE_M` on (else the day ends at it, reached
    no sooner than the rules allow), and a day's end keeps ``MIN_PHASE_M`` from its
    neighbours: the order of events a plan that starts and stops can keep, where the plain
    cruise's (which never slows) may leave it seconds too few.  ``cell_m``: the track's
    longest cell [m] (the mesh step when None, never longer).
    """
    track = _CruiseTrack(ctx, cruise_mps, cell_m)
    clock, charges, stops = ctx.clock, ctx.charges, ctx.stops
    pause = rest_to_rest_loss_s(ctx.model, float(np.max(track.speed))) if cautious else 0.0
    if not math.isfinite(pause):
        return CruiseRun(cruise_mps, (), {}, -math.inf, math.inf)
    # after a stop, room to drive on to a day's end: the least phase and its stop and launch
    room = pause + (MIN_PHASE_M / float(np.min(track.speed)) if cautious else 0.0)
    day = clock.first_day
    here, time, energy = 0.0, clock.departure_s(day), ctx.initial_energy_j
    lowest = energy - ctx.min_energy_j
    ordering, nights = [], {}
    next_stop = 0
    while True:
        close = ctx.closing_s(day)
        target = stops[next_stop].distance_m if next_stop < len(stops) else ctx.length_m
        arrival = time + track.time_at(target) - track.time_at(here) + pause
        if ctx.end_s is not None and min(arrival, close) >= ctx.end_s:
            # the deadline comes first: the race ends where the cruise is then
            end = track.position_after(here, ctx.end_s - time)
            _, energy, low = track.drive(ctx, here, end, time, energy)
            lowest = min(lowest, low - ctx.min_energy_j, energy - ctx.final_min_energy_j)
            return CruiseRun(cruise_mps, tuple(ordering), nights | {DEADLINE: end}, lowest, ctx.end_s)
        if arrival <= close:
            time, energy, low = track.drive(ctx, here, target, time, energy)
            time += pause
            lowest = min(lowest, low - ctx.min_energy_j)
            here = target
            if next_stop >= len(stops):
                lowest = min(lowest, energy - ctx.final_min_energy_j)
                ends = nights if ctx.end_s is None else nights | {DEADLINE: ctx.length_m}  # the route ran out first
                return CruiseRun(cruise_mps, tuple(ordering), ends, lowest, time)
            stop = stops[next_stop]
            if time + stop.duration_s + (room if cautious else 0.0) <= close:
                ordering.append(Event("stop", day, next_stop))
                energy = min(energy + charges.energy_j(stop.distance_m, time, time + stop.duration_s), ctx.max_energy_j)
                time += stop.duration_s
            else:
                if cautious:
                    time = max(time, close - stop.duration_s)  # reached no sooner than the day's last minutes
                ordering.append(Event("night_at_stop", day, next_stop))
                energy = min(energy + charges.split_energy_j(next_stop, day, time), ctx.max_energy_j)
                time = clock.open_s(day + 1) + time + stop.duration_s - close
                day += 1
            next_stop += 1
        else:
            end = track.position_after(here, close - time - pause)
            if cautious:
                end = max(min(end, target - MIN_PHASE_M), here + MIN_PHASE_M)
            _, energy, low = track.drive(ctx, here, end, time, energy)
            lowest = min(lowest, low - ctx.min_energy_j)
            ordering.append(Event("night", day))
            nights[day] = end
            energy = min(energy + charges.night_energy_j(day, end), ctx.max_energy_j)
            here, day = end, day + 1
            time = clock.open_s(day)
        if day - clock.first_day >= MAX_DAYS:
            return CruiseRun(cruise_mps, tuple(ordering), nights, -math.inf, math.inf)


def fastest_cruise(ctx: RaceContext, cell_m: float | None = None) -> CruiseRun:
    """The fastest cruise whose battery never runs short.

    Speeds from the race maximum down by steps of 20 % until one is feasible, then a
    bisection between it and the last infeasible one.
    ``cell_m`` is the track's longest cell [m] (:func:`simulate_cruise`).

    Raises
    ------
    InfeasibleError : when no cruise down to a few km/h finishes with the battery above
        its floor within ``MAX_DAYS`` days
    """
    high = float(ctx.scenario.race.max_speed_kph) * KPH
    best = simulate_cruise(ctx, high, cell_m=cell_m)
    if best.lowest_margin_j >= 0.0:
        return best
    low = high
    for _ in range(16):
        low *= 0.8
        best = simulate_cruise(ctx, low, cell_m=cell_m)
        if best.lowest_margin_j >= 0.0:
            break
        high = low
    else:
        finite = math.isfinite(best.lowest_margin_j)
        short = f"runs {-best.lowest_margin_j / J_PER_WH:.0f} Wh short" if finite else f"takes more than {MAX_DAYS} days"
        raise InfeasibleError(
            f"the battery and the sun cannot finish this race within the driving windows: even a cruise at "
            f"{low * 3.6:.0f} km/h {short}.",
            shortfall_wh=-best.lowest_margin_j / J_PER_WH if finite else None,
        )
    while high - low > 0.02:
        middle = 0.5 * (low + high)
        candidate = simulate_cruise(ctx, middle, cell_m=cell_m)
        if candidate.lowest_margin_j >= 0.0:
            low, best = middle, candidate
        else:
            high = middle
    return best
