"""Direct collocation of one driving phase: the trapezoidal rule and Hermite-Simpson.

Both transcriptions add one phase's variables and rows to a :class:`Program`, with the
same interface, so every race (one stretch or many days) is built by one builder
(:mod:`planner.ocp.nlp`).

:class:`Trapezoidal`
    States at the nodes, controls constant over each interval.  The kinetic energy
    ``e = v^2/2`` is linear in ``s`` within an interval, so the time over it is exactly
    ``2 ds / (v_k + v_{k+1})``, finite from a standing start.  The battery integrates
    traction energy per metre exactly for the held force, and the bus power (aux minus
    sun) by the trapezoidal rule in time; with the car's losses, the battery's chemical
    power at the two nodes (the held force at the node speeds) by the trapezoidal rule in
    time, the terminal power bounded at both ends.  Node controls would let the rule see only the
    mean of two neighbours, an odd-even freedom (drive at one node, brake at the next)
    that wastes energy unseen.
:class:`HermiteSimpson`
    Separated Hermite-Simpson: a midpoint speed and midpoint controls per interval;
    ``e``, ``t`` and ``E`` obey Simpson's quadrature with Hermite midpoints.  An interval
    that starts or ends at rest, where ``1/v`` is unbounded, integrates ``t`` and ``E``
    over its two halves with the exact constant-acceleration time instead.

Gravity's work over an interval is the weight times its elevation change in both.
Each interval's defects are one CasADi ``SX`` function of that interval's states,
controls and route data and of the race's numbers (the car's, the battery's, the sun's
and the scales, :data:`INTERVAL_NUMBERS`), mapped over the phase's intervals: the
numbers are an input, so the functions' structure does not depend on them, and the
NLP's parameters enter there.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..guess import interval_controls, node_controls
from ..problem import MODEL_NUMBERS, VehicleModel
from .compiled import compiled, is_compiled
from .program import Program, Scales

#: The friction brakes' work is priced as if it were that force times the drive force [N]:
#: with energy to spare, braking then goes to the motor first (as it would with energy
#: short, where regeneration pays), and the plan's split is the one a driver would use.
FRICTION_PRICE_N = 1.0
#: Intervals whose first guess comes within this share of the battery's span of full may
#: spill solar energy (trapezoidal) [-].
SPILL_ZONE = 0.25
#: How interpreted interval functions are mapped over the mesh: CasADi "serial" or "thread"
#: (two threads cut the WSC survey's interpreted Hessian from 2.76 s to 2.31 s; compiled ones run serially).
MAP_PARALLELIZATION = "thread"
MAP_THREADS = max(1, min(2, os.cpu_count() or 1))
#: The scales the interval functions read from their ``numbers`` input after
#: :data:`planner.problem.MODEL_NUMBERS`: the wheel force [N], the speed [m s^-1] and the
#: battery row's force [N] (the wheel force over the drive efficiency).
SCALE_NUMBERS = ("force_scale_n", "speed_scale_mps", "battery_row_scale_n")
#: The interval functions' ``numbers`` input, in order.
INTERVAL_NUMBERS = MODEL_NUMBERS + SCALE_NUMBERS


@dataclass
class PhaseNumbers:
    """The race's numbers as the NLP sees them (CasADi expressions of its parameters).

    Attributes
    ----------
    interval : the interval functions' ``numbers`` input, a column of :data:`INTERVAL_NUMBERS`
    model : the car with its numbers as these expressions, for rows outside the interval functions
    capacity_ratio : the battery's capacity over the one the bounds were laid for [-]
    initial_energy_j : the battery at the race's start [J]
    sun_scale : the sun model's power multiplier [-]
    """

    interval: object
    model: VehicleModel
    capacity_ratio: object
    initial_energy_j: object
    sun_scale: object


def phase_numbers(
    model: VehicleModel, scales: Scales, values: dict, initial_energy_j, capacity_ratio, drive_efficiency=None
) -> PhaseNumbers:
    """The numbers of :class:`PhaseNumbers` from model numbers ``values`` (any of
    :data:`MODEL_NUMBERS`, numbers or CasADi expressions; the rest the model's own);
    the battery rows are scaled by the wheel force over ``drive_efficiency`` [-] (the
    car's when None)."""
    numbers = dict(model.numbers, **values)
    efficiency = model.car.drive_efficiency if drive_efficiency is None else drive_efficiency
    scale_numbers = {
        "force_scale_n": scales.force_n,
        "speed_scale_mps": scales.speed_mps,
        "battery_row_scale_n": scales.force_n / efficiency,
    }
    column = ca.vertcat(*(numbers[name] for name in MODEL_NUMBERS), *(scale_numbers[name] for name in SCALE_NUMBERS))
    return PhaseNumbers(column, model.with_numbers(values), capacity_ratio, initial_energy_j, numbers["sun_scale"])


@dataclass
class PhaseRoute:
    """One phase's route data as rows over its nodes or intervals (numbers or symbols).

    Attributes
    ----------
    nodes : node distances, 1 x n [m]
    grade_a, grade_b : road angle at each interval's two ends, 1 x (n-1) [rad]
    heading : heading at the nodes, 1 x n [deg] (zeros without wind)
    interval_grade : each interval's mean road angle from its elevation change, 1 x (n-1) [rad]
    mid_grade, mid_heading : at the interval midpoints, 1 x (n-1) [rad], [deg]
    with_heading : the heading is used (wind)
    """

    nodes: object
    grade_a: object
    grade_b: object
    heading: object
    interval_grade: object
    mid_grade: object
    mid_heading: object
    with_heading: bool


@dataclass
class PhaseBounds:
    """Bounds of one phase's node states (physical units).

    Attributes
    ----------
    speed_low, speed_high : [m s^-1]
    speed_limit : the route's and the race's limit at the nodes [m s^-1]
    energy_low, energy_high : [J of the capacity the NLP was laid for]
    time_low, time_high : [s]
    energy_floor, energy_ceiling : the battery's bounds inside intervals [J, as above]
    time_offset_s, time_scale_s : the clock is ``offset + scale * raw`` [s]
    spill_zone : the intervals whose battery row may spill (trapezoidal), or None to
        choose them from the first guess
    """

    speed_low: np.ndarray
    speed_high: np.ndarray
    speed_limit: np.ndarray
    energy_low: np.ndarray
    energy_high: np.ndarray
    time_low: np.ndarray
    time_high: np.ndarray
    energy_floor: float
    energy_ceiling: float
    time_offset_s: float
    time_scale_s: float
    spill_zone: np.ndarray | None = None


@dataclass
class PhaseEnds:
    """A phase's states at its two ends and its objective terms (CasADi expressions).

    Attributes
    ----------
    v0, v1 : speed [m s^-1]; e0, e1 : battery [J]; t0, t1 : clock [s]
    overlap : drive times braking force over distance, summed [N^2 m]
    spilled : solar energy the battery refused on the spill zone, summed [J]
    spill_zone : the intervals whose battery row may spill (booleans), or None
    """

    v0: object
    v1: object
    e0: object
    e1: object
    t0: object
    t1: object
    overlap: object
    spilled: object
    spill_zone: np.ndarray | None = None


def _row(x):
    return ca.reshape(x, 1, x.numel())


class Transcription:
    """The interface every transcription keeps (see the module docstring)."""

    name = ""
    #: a free (or lap) finish may end at rest
    free_finish_may_stop = True

    def control_guess(self, model: VehicleModel, stretch, speed, time) -> dict:
        """First-guess controls (and midpoints) for node speeds [m s^-1] and clock [s]."""
        raise NotImplementedError

    def add_phase(
        self, program: Program, model, scales: Scales, index: int, route: PhaseRoute, bounds: PhaseBounds, guess: dict, numbers: PhaseNumbers
    ) -> PhaseEnds:
        """Add one phase's variables and rows to ``program``; its ends and objective terms."""
        raise NotImplementedError

    def phase_values(self, values: dict, index: int, offset_s: float) -> dict:
        """A phase's physical values from the program's, by their plain names."""
        names = ("speed", "energy", "time", "drive", "regen", "brake") + self.midpoint_names
        out = {name: values[f"{name}_{index}"] for name in names}
        out["time"] = out["time"] + offset_s
        return out

    midpoint_names: tuple = ()

    def _states(self, program, scales, index, bounds, guess, n, numbers: PhaseNumbers):
        offset = bounds.time_offset_s
        v = program.variable(f"speed_{index}", n, scales.speed_mps, bounds.speed_low, bounds.speed_high, guess["speed"])
        # The battery in units of the capacity the bounds were laid for, so that the
        # capacity (a parameter) scales every node with its bounds; the race's first
        # node is the initial energy itself (a parameter; its variable is fixed there).
        energy = numbers.capacity_ratio * program.variable(
            f"energy_{index}", n, scales.energy_j, bounds.energy_low, bounds.energy_high, guess["energy"]
        )
        if index == 0:
            energy = ca.vertcat(numbers.initial_energy_j, energy[1:])
        clock = offset + program.variable(
            f"time_{index}", n, bounds.time_scale_s, bounds.time_low - offset, bounds.time_high - offset, guess["time"] - offset
        )
        return v, energy, clock

    @staticmethod
    def _force_bounds(model):
        return model.car.max_drive_force_n, model.regen_force_limit, model.car.max_brake_force_n


#: Smoothing of the positive parts in the launch's ceiling row [W].
LAUNCH_POWER_SMOOTHING_W = 1.0


def _launch_ceiling_row(program, scales, numbers, bounds, energy, clock, at_rest, launched, index):
    """The ceiling inside the first interval of a phase that starts at rest (trapezoidal),
    from the battery power at rest and at the interval's end [W] (chemical with the car's
    losses).

    At rest the battery takes the sun less the aux load (``P_a < 0``); launching, the
    traction power rises past it.  A full battery spills what it is offered until the
    crossing, which the battery row's trapezoid credits against the draw after it: the
    charging triangle ``dt P_a^2 / (2 (P_b - P_a))``, the same however short the interval
    (its time and its power span shrink together).  With the power linear in time over the
    interval, the battery ends at most ``ceiling - dt P_b+^2 / (2 (P_b+ + P_a-))`` below
    its ceiling (``x+``, ``x-``: the positive parts of ``x`` and ``-x``), exact where the
    battery is full at the crossing and implied by the battery row elsewhere.
    """
    ceiling = numbers.capacity_ratio * bounds.energy_ceiling
    row = energy[1] - launch_ceiling_j(ceiling, clock[1] - clock[0], at_rest, launched)
    program.constrain(row, scales.energy_j, -np.inf, 0.0, name=f"launch_{index}")


def launch_ceiling_j(ceiling_j, dt_s, rest_w, launched_w):
    """Most energy the battery can hold at the end of a launch from rest [J] (numbers or
    CasADi): ``ceiling - dt P_b+^2 / (2 (P_b+ + P_a-))`` with the battery power at rest
    ``rest_w`` (``P_a``) and at the launch's end ``launched_w`` (``P_b``) [W], over ``dt_s``
    [s] (:func:`_launch_ceiling_row`)."""
    positive = lambda x: 0.5 * (x + (x * x + LAUNCH_POWER_SMOOTHING_W**2) ** 0.5)
    drawn, gained = positive(launched_w), positive(-rest_w)
    return ceiling_j - dt_s * drawn * drawn / (2.0 * (drawn + gained))


class Trapezoidal(Transcription):
    """The trapezoidal rule with interval-constant controls (see the module docstring)."""

    name = "trapezoidal"

    def control_guess(self, model, stretch, speed, time) -> dict:
        return interval_controls(model, stretch, speed, time)

    def add_phase(self, program, model, scales, index, route, bounds, guess, numbers):
        car = model.car
        n = bounds.speed_low.size
        v, energy, clock = self._states(program, scales, index, bounds, guess, n, numbers)
        drive, regen, brake = (
            program.variable(f"{name}_{index}", n - 1, scales.force_n, 0.0, bound, guess[name])
            for name, bound in zip(("drive", "regen", "brake"), self._force_bounds(model))
        )
        nodes = route.nodes
        # The sun and the wind at the nodes, one vectorised call each (their splines are
        # call nodes: evaluated once for all nodes rather than once per interval end).
        # The sun model's own power (at 25 degC cells): the interval scales it, adds the
        # aux load, and corrects it at the node speeds where the array's temperature counts.
        sun = _row(model.solar_model.power_w(nodes, _row(clock)) + 0.0 * _row(clock))
        if model.calm:
            wind = ca.DM.zeros(2, n)
        else:
            east, north = model.wind_model.velocity(nodes, _row(clock))
            wind = ca.vertcat(_row(east + 0.0 * _row(clock)), _row(north + 0.0 * _row(clock)))
        environment = ca.vertcat(sun, wind)
        route_a = ca.vertcat(nodes[:, :-1], route.grade_a, route.heading[:, :-1])
        route_b = ca.vertcat(nodes[:, 1:], route.grade_b, route.heading[:, 1:])
        states_a = ca.vertcat(_row(v[:-1]), _row(energy[:-1]), _row(clock[:-1]))
        states_b = ca.vertcat(_row(v[1:]), _row(energy[1:]), _row(clock[1:]))
        controls = ca.vertcat(_row(drive), _row(regen), _row(brake))
        interval = compiled(trapezoidal_interval(model, route.with_heading), uses=n - 1)
        outputs = _mapped(interval, n - 1)(
            states_a, states_b, controls, route_a, route_b, environment[:, :-1], environment[:, 1:], route.interval_grade, numbers.interval
        )
        defects, power = outputs[0], outputs[1]
        ds = nodes[:, 1:] - nodes[:, :-1]
        # the penalty on the vectors, so that the objective's gradient does not run the
        # whole mapped graph
        overlap = ds * (_row(drive) * (_row(brake) + _row(regen)) + FRICTION_PRICE_N * _row(brake))
        # The battery row is an inequality where the first guess nears a full battery:
        # the battery may take less than it is offered there, the array's surplus spilled.
        # Spilling is priced, so it happens only where the ceiling forces it; an
        # inequality everywhere costs IPOPT iterations for nothing.
        if bounds.spill_zone is None:
            span = max(bounds.energy_ceiling - bounds.energy_floor, 1.0)
            guess_energy = np.asarray(guess["energy"], dtype=float)
            near_full = np.maximum(guess_energy[1:], guess_energy[:-1]) > bounds.energy_ceiling - SPILL_ZONE * span
        else:
            near_full = np.asarray(bounds.spill_zone, dtype=bool)
        program.constrain(ca.vec(defects[:2, :]), 1.0, name=f"motion_{index}")
        program.constrain(ca.vec(defects[2, :]), 1.0, np.where(near_full, -np.inf, 0.0), 0.0, name=f"battery_{index}")
        zone = [int(i) for i in np.flatnonzero(near_full)]
        spilled = ca.DM.zeros(1, 1)
        bus = numbers.model.aux_power_w - numbers.sun_scale * sun
        if zone and model.has_losses:
            # the row's own drawn energy, dt (P_chem,a + P_chem,b) / 2
            take = lambda x: _row(x)[:, zone]
            spilled = -ca.sum2(take(energy[1:] - energy[:-1]) + take(outputs[3]))
        elif zone:
            take = lambda x: _row(x)[:, zone]
            steps = take(energy[1:] - energy[:-1]) + take(ds) * take(numbers.model.traction_energy_rate(drive, regen))
            spilled = -ca.sum2(steps + take(clock[1:] - clock[:-1]) * 0.5 * take(bus[:, 1:] + bus[:, :-1]))
        if zone and zone[0] == 0 and bounds.speed_high[0] == 0.0:
            if model.has_losses:
                # the chemical powers at the launch interval's ends, as its battery row has them
                at_rest, launched = (numbers.model.chemical_power(outputs[2][0, side], energy[side], guarded=True) for side in (0, 1))
            else:
                at_rest = bus[0, 0]
                launched = numbers.model.traction_energy_rate(drive[0], regen[0]) * v[1] + bus[0, 1]
            _launch_ceiling_row(program, scales, numbers, bounds, energy, clock, at_rest, launched, index)
        if np.isfinite(car.max_drive_power_w):
            program.constrain(ca.vec(power), car.max_drive_power_w, -np.inf, car.max_drive_power_w, name=f"power_{index}")
        if model.has_losses:
            _terminal_rows(program, model, outputs[2], index)
        return PhaseEnds(v[0], v[-1], energy[0], energy[-1], clock[0], clock[-1], ca.sum2(overlap), spilled, near_full)


class HermiteSimpson(Transcription):
    """Separated Hermite-Simpson with midpoint speeds and controls (see the module docstring)."""

    name = "hermite-simpson"
    # its Simpson weights divide by the finish speed: a free finish keeps the creep bound
    free_finish_may_stop = False
    midpoint_names = ("speed_mid", "drive_mid", "regen_mid", "brake_mid")

    def control_guess(self, model, stretch, speed, time) -> dict:
        controls = node_controls(model, stretch, speed, time)
        middle = lambda values: 0.5 * (values[1:] + values[:-1])
        controls.update({name + "_mid": middle(controls[name]) for name in ("drive", "regen", "brake")})
        controls["speed_mid"] = middle(speed)
        return controls

    def add_phase(self, program, model, scales, index, route, bounds, guess, numbers):
        car = model.car
        n = bounds.speed_low.size
        v, energy, clock = self._states(program, scales, index, bounds, guess, n, numbers)
        force_bounds = self._force_bounds(model)
        drive, regen, brake = (
            program.variable(f"{name}_{index}", n, scales.force_n, 0.0, bound, guess[name])
            for name, bound in zip(("drive", "regen", "brake"), force_bounds)
        )
        mid_limit = np.minimum(bounds.speed_limit[1:], bounds.speed_limit[:-1])
        v_m = program.variable(f"speed_mid_{index}", n - 1, scales.speed_mps, 0.0, mid_limit, guess["speed_mid"])
        drive_m, regen_m, brake_m = (
            program.variable(f"{name}_mid_{index}", n - 1, scales.force_n, 0.0, bound, guess[name + "_mid"])
            for name, bound in zip(("drive", "regen", "brake"), force_bounds)
        )
        nodes = route.nodes
        states_a = ca.vertcat(_row(v[:-1]), _row(energy[:-1]), _row(clock[:-1]))
        states_b = ca.vertcat(_row(v[1:]), _row(energy[1:]), _row(clock[1:]))
        controls_a = ca.vertcat(_row(drive[:-1]), _row(regen[:-1]), _row(brake[:-1]))
        controls_b = ca.vertcat(_row(drive[1:]), _row(regen[1:]), _row(brake[1:]))
        middle = ca.vertcat(_row(v_m), _row(drive_m), _row(regen_m), _row(brake_m))
        route_a = ca.vertcat(nodes[:, :-1], route.grade_a, route.heading[:, :-1])
        route_b = ca.vertcat(nodes[:, 1:], route.grade_b, route.heading[:, 1:])
        route_m = ca.vertcat(0.5 * (nodes[:, 1:] + nodes[:, :-1]), route.mid_grade, route.mid_heading)
        arguments = [states_a, states_b, controls_a, controls_b, middle, route_a, route_b, route_m, route.interval_grade]
        # the numbers are the same for every interval (a column, repeated by the map)
        with_numbers = lambda function, args: function(*args, numbers.interval)
        standing = bounds.speed_high[0] <= 0.0
        stopping = bounds.speed_high[-1] <= 0.0 and (n > 2 or not standing)
        pieces = []
        if standing:
            first = compiled(hermite_simpson_interval(model, route.with_heading, at_rest=True), uses=1)
            pieces.append(with_numbers(first, [a[:, 0] for a in arguments]))
            arguments = [a[:, 1:] for a in arguments]
        tail = None
        if stopping:
            last = compiled(hermite_simpson_interval(model, route.with_heading, at_rest=True), uses=1)
            tail = with_numbers(last, [a[:, -1] for a in arguments])
            arguments = [a[:, :-1] for a in arguments]
        count = arguments[0].shape[1]
        if count > 0:
            regular = compiled(hermite_simpson_interval(model, route.with_heading, at_rest=False), uses=count)
            pieces.append(with_numbers(_mapped(regular, count), arguments))
        if tail is not None:
            pieces.append(tail)
        outputs = len(pieces[0])
        defects, power, overlap, energy_mid, *terminal = (ca.horzcat(*(p[i] for p in pieces)) for i in range(outputs))
        program.constrain(ca.vec(defects), 1.0, name=f"defects_{index}")
        if terminal:
            _terminal_rows(program, model, terminal[0], index)
        # the battery's bounds hold at the midpoints too (in units of the laid capacity)
        program.constrain(
            ca.vec(energy_mid) / numbers.capacity_ratio, scales.energy_j, bounds.energy_floor, bounds.energy_ceiling, name=f"energy_mid_{index}"
        )
        if np.isfinite(car.max_drive_power_w):
            program.constrain(ca.vec(power), car.max_drive_power_w, -np.inf, car.max_drive_power_w, name=f"power_{index}")
        return PhaseEnds(v[0], v[-1], energy[0], energy[-1], clock[0], clock[-1], ca.sum2(overlap), ca.DM.zeros(1, 1))


TRANSCRIPTIONS = {"trapezoidal": Trapezoidal, "hermite-simpson": HermiteSimpson}


def _mapped(interval: ca.Function, count: int) -> ca.Function:
    """The interval function over ``count`` intervals: on two threads where the interpreter
    evaluates it, one after the other where it is compiled (measured on the WSC: compiled,
    the threads cost more in building and calling than they save; interpreted, they halve
    the Hessian's time)."""
    if is_compiled(interval):
        return interval.map(count)
    return interval.map(count, MAP_PARALLELIZATION, MAP_THREADS)


def transcription_named(name: str) -> Transcription:
    """The transcription of a scenario's ``solver.transcription``."""
    return TRANSCRIPTIONS[name]()


def _terminal_rows(program: Program, model: VehicleModel, terminal, index: int) -> None:
    """The battery's terminal power limits at each interval end: rows 0 (power [W]) and,
    with internal resistance, 1 (power less the largest the pack can give there [W])."""
    scale = max(model.car.max_drive_power_w if np.isfinite(model.car.max_drive_power_w) else 1e3, 1.0)
    low = -model.max_charge_power_w
    high = model.max_discharge_power_w
    if np.isfinite(low) or np.isfinite(high):
        program.constrain(ca.vec(terminal[0, :]), scale, low, high, name=f"terminal_{index}")
    if model.has_resistance:
        # beyond V_oc^2 / 4R no current gives the power: no plan may ask for it
        program.constrain(ca.vec(terminal[1, :]), scale, -np.inf, 0.0, name=f"resistance_{index}")


def _node_powers(model: VehicleModel, speed, drive, regen, energy, sun_reference, air_speed):
    """Terminal and chemical power [W] at one point of an interval (losses only), from the
    sun model's power at 25 degC cells [W]."""
    bus = model.aux_power_w - model.temperature_corrected_sun(sun_reference, air_speed)
    terminal = model.traction_power(speed, drive, regen) + bus
    return terminal, model.chemical_power(terminal, energy, guarded=True)


def _terminal_output(model: VehicleModel, terminals, energies):
    """Rows of :func:`_terminal_rows` over the points of one interval."""
    rows = [ca.horzcat(*terminals)]
    if model.has_resistance:
        rows.append(ca.horzcat(*(p - model.terminal_power_limit(e) for p, e in zip(terminals, energies))))
    else:
        rows.append(0.0 * rows[0])
    return ca.vertcat(*rows)


# ---- interval functions -------------------------------------------------------------
def _interval_symbols(with_heading: bool):
    """SX symbols of one interval's route data: (distance, grade, heading) at both ends."""
    route_a, route_b = ca.SX.sym("route_a", 3), ca.SX.sym("route_b", 3)
    heading_a = route_a[2] if with_heading else None
    heading_b = route_b[2] if with_heading else None
    return route_a, route_b, heading_a, heading_b


def _interval_numbers(model: VehicleModel):
    """The ``numbers`` input of an interval function (SX), the car with those numbers,
    and the scales by name (:data:`INTERVAL_NUMBERS`)."""
    numbers = ca.SX.sym("numbers", len(INTERVAL_NUMBERS))
    named = {name: numbers[i] for i, name in enumerate(INTERVAL_NUMBERS)}
    symbolic = model.with_numbers({name: named[name] for name in MODEL_NUMBERS})
    return numbers, symbolic, {name: named[name] for name in SCALE_NUMBERS}


def trapezoidal_interval(model: VehicleModel, with_heading: bool) -> ca.Function:
    """Scaled defects of one trapezoidal interval with interval-constant controls.

    Kinetic energy: ``(e_b - e_a)/ds = (F_d - F_r - F_b - (DR_a + DR_b)/2 - W sin(alpha_ab)) / M_e``
    with DR drag plus rolling resistance at the nodes and alpha_ab the interval's mean road
    angle from its elevation change.  Time: ``(t_b - t_a)(v_a + v_b) = 2 ds`` (exact when
    ``e`` is linear in ``s``).  Battery: ``E_b - E_a = -ds (F_d/eta_d - F_r eta_r) -
    (t_b - t_a)(bus_a + bus_b)/2`` with ``bus = P_aux - sun_scale P_sun``.  Inputs: states
    ``(v [m s^-1], E [J], t [s])`` at both ends, controls ``(F_drive, F_regen, F_brake)``
    [N], route rows ``(distance [m], grade [rad], heading [deg])`` at both ends,
    environment rows ``(P_sun [W] of the sun model, wind east, north [m s^-1])`` at both
    ends, the mean grade [rad], the numbers (:data:`INTERVAL_NUMBERS`).  Outputs: the
    scaled defects and the drive power at both ends [W].

    With the car's losses (:attr:`VehicleModel.has_losses`) the battery row is
    ``E_b - E_a = -dt (P_chem,a + P_chem,b) / 2``, the chemical power at each node from
    the terminal power (traction at the held force and the node speed, aux, the sun at
    25 degC cells in the environment row scaled and corrected at the node's air speed), and two
    outputs follow: the terminal power and its headroom to ``V_oc^2 / 4R`` at both ends
    (2 x 2) [W], and the energy the row draws [J].
    """
    numbers, model, scales = _interval_numbers(model)
    a, b, u = ca.SX.sym("states_a", 3), ca.SX.sym("states_b", 3), ca.SX.sym("controls", 3)
    route_a, route_b, heading_a, heading_b = _interval_symbols(with_heading)
    env_a, env_b = ca.SX.sym("environment_a", 3), ca.SX.sym("environment_b", 3)
    mean_grade = ca.SX.sym("mean_grade")
    (va, ea, ta), (vb, eb, tb) = (a[0], a[1], a[2]), (b[0], b[1], b[2])
    drive, regen, brake = u[0], u[1], u[2]
    ds = route_b[0] - route_a[0]
    air_a = model.air_and_rolling_force(va, route_a[1], route_a[0], ta, heading_a, wind=(env_a[1], env_a[2]))
    air_b = model.air_and_rolling_force(vb, route_b[1], route_b[0], tb, heading_b, wind=(env_b[1], env_b[2]))
    net = drive - regen - brake - 0.5 * (air_a + air_b) - model.weight_along(mean_grade)
    kinetic = (0.5 * vb * vb - 0.5 * va * va) / ds - net / model.effective_mass
    dt = tb - ta
    clock = dt * (va + vb) - 2.0 * ds
    outputs = []
    if model.has_losses:
        # Power at the two nodes from the held force and the node speeds, integrated by
        # the trapezoidal rule in time; without losses dt (v_a + v_b) / 2 = ds makes this
        # the row below.  The motor's losses are power, so they count over the time the
        # interval takes, also from a standing start.
        air = lambda speed, route, clock_, heading, env: (
            model.air_speed(speed, route[0], clock_, heading, wind=(env[1], env[2]))
            if model.has_array_temperature else speed
        )
        terminal_a, chemical_a = _node_powers(model, va, drive, regen, ea, env_a[0], air(va, route_a, ta, heading_a, env_a))
        terminal_b, chemical_b = _node_powers(model, vb, drive, regen, eb, env_b[0], air(vb, route_b, tb, heading_b, env_b))
        drawn = dt * 0.5 * (chemical_a + chemical_b)
        battery = (eb - ea) + drawn
        outputs = [_terminal_output(model, (terminal_a, terminal_b), (ea, eb)), drawn]
    else:
        bus_a, bus_b = (model.aux_power_w - model.temperature_corrected_sun(env[0], None) for env in (env_a, env_b))
        battery = (eb - ea) + ds * model.traction_energy_rate(drive, regen) + dt * 0.5 * (bus_a + bus_b)
    defects = ca.vertcat(
        kinetic / (scales["force_scale_n"] / model.effective_mass),
        clock / (2.0 * ds),
        battery / (ds * scales["battery_row_scale_n"]),
    )
    power = ca.vertcat(drive * va, drive * vb)
    return ca.Function(
        "trapezoidal_interval", [a, b, u, route_a, route_b, env_a, env_b, mean_grade, numbers], [defects, power] + outputs
    )


def hermite_simpson_interval(model: VehicleModel, with_heading: bool, at_rest: bool) -> ca.Function:
    """Scaled defects of one separated Hermite-Simpson interval.

    For ``x = (e, t, E)`` with ``x' = f``: the Hermite midpoint
    ``x_m = (x_a + x_b)/2 + ds (f_a - f_b)/8`` and Simpson's rule
    ``x_b - x_a = ds (f_a + 4 f_m + f_b)/6``.  ``e`` has a midpoint variable (the midpoint
    speed); ``t`` and ``E`` use the Hermite midpoint as an expression.  An interval that
    starts or ends at rest (``at_rest``) integrates ``t`` and ``E`` over its two halves
    with the exact constant-acceleration time ``2 h / (v + v')``.
    Outputs: the scaled defects, the drive power at its three points [W], the overlap
    [N^2 m] and the battery energy at the midpoint [J]; with the car's losses the battery
    integrates the chemical power with Simpson's weights (``ds/6 (P_a/v_a + 4 P_m/v_m +
    P_b/v_b)``, over the two halves in time at rest) and a fifth output gives the
    terminal power and its headroom to ``V_oc^2 / 4R`` at the three points (2 x 3) [W].
    The last input is the numbers (:data:`INTERVAL_NUMBERS`).
    """
    numbers, model, scales = _interval_numbers(model)
    a, b = ca.SX.sym("states_a", 3), ca.SX.sym("states_b", 3)
    ua, ub, mid = ca.SX.sym("controls_a", 3), ca.SX.sym("controls_b", 3), ca.SX.sym("middle", 4)
    route_a, route_b, heading_a, heading_b = _interval_symbols(with_heading)
    route_m = ca.SX.sym("route_m", 3)
    mean_grade = ca.SX.sym("mean_grade")
    (va, ea, ta), (vb, eb, tb) = (a[0], a[1], a[2]), (b[0], b[1], b[2])
    vm, um = mid[0], mid[1:4]
    ds = route_b[0] - route_a[0]
    sm, grade_m = route_m[0], route_m[1]
    heading_m = route_m[2] if with_heading else None

    def kinetic_rate(speed, u, grade, dist, clock, head):
        return model.kinetic_energy_rate(speed, u[0], u[1], u[2], grade, dist, clock, head)

    ka = kinetic_rate(va, ua, route_a[1], route_a[0], ta, heading_a)
    kb = kinetic_rate(vb, ub, route_b[1], route_b[0], tb, heading_b)
    if not model.has_losses:
        tra_a, tra_b, tra_m = (model.traction_energy_rate(u[0], u[1]) for u in (ua, ub, um))
    bus_a, bus_b = model.bus_power(route_a[0], ta), model.bus_power(route_b[0], tb)
    if at_rest:
        first_half, second_half = ds / (va + vm), ds / (vm + vb)
        tm = ta + first_half
        dt = first_half + second_half
    else:
        tm = 0.5 * (ta + tb) + ds / 8.0 * (1.0 / va - 1.0 / vb)
        dt = ds / 6.0 * (1.0 / va + 4.0 / vm + 1.0 / vb)
    km = kinetic_rate(vm, um, grade_m, sm, tm, heading_m)
    bus_m = model.bus_power(sm, tm)
    if model.has_losses:
        # chemical power at the three points, Simpson's weights in distance over 1/v
        # (over the two halves in time at rest); the midpoint's open-circuit voltage at
        # the mean of the two node energies
        def chemical(speed, u, dist, clock_, head, energy_):
            terminal = model.terminal_power(speed, u[0], u[1], dist, clock_, head)
            return terminal, model.chemical_power(terminal, energy_, guarded=True)

        em_guess = 0.5 * (ea + eb)
        (pt_a, pc_a), (pt_m, pc_m), (pt_b, pc_b) = (
            chemical(va, ua, route_a[0], ta, heading_a, ea),
            chemical(vm, um, sm, tm, heading_m, em_guess),
            chemical(vb, ub, route_b[0], tb, heading_b, eb),
        )
        if at_rest:
            drawn = first_half * 0.5 * (pc_a + pc_m) + second_half * 0.5 * (pc_m + pc_b)
        else:
            drawn = ds / 6.0 * (pc_a / va + 4.0 * pc_m / vm + pc_b / vb)
        tra_a = tra_b = tra_m = 0.0
        bus_energy = drawn
    elif at_rest:
        bus_energy = first_half * 0.5 * (bus_a + bus_m) + second_half * 0.5 * (bus_m + bus_b)
    else:
        bus_energy = ds / 6.0 * (bus_a / va + 4.0 * bus_m / vm + bus_b / vb)
    accel_scale = scales["force_scale_n"] / model.effective_mass
    midpoint = 0.5 * vm * vm - 0.25 * (va * va + vb * vb) - ds / 8.0 * (ka - kb)
    # Simpson's rule for drag, rolling and the controls; gravity from the interval's
    # elevation change, so the work against it is exact (as in the trapezoidal rule).
    gravity = lambda grade: model.weight_along(grade) / model.effective_mass
    simpson = ((ka + gravity(route_a[1])) + 4.0 * (km + gravity(grade_m)) + (kb + gravity(route_b[1]))) / 6.0
    kinetic = (0.5 * vb * vb - 0.5 * va * va) / ds - (simpson - gravity(mean_grade))
    clock = (tb - ta) - dt
    battery = (eb - ea) + ds / 6.0 * (tra_a + 4.0 * tra_m + tra_b) + bus_energy
    defects = ca.vertcat(
        midpoint / (accel_scale * ds),
        kinetic / accel_scale,
        clock / (ds / scales["speed_scale_mps"]),
        battery / (ds * scales["battery_row_scale_n"]),
    )
    power = ca.vertcat(ua[0] * va, um[0] * vm, ub[0] * vb)
    # Driving anywhere in the interval times braking anywhere in it: this also prices
    # driving at the midpoint against braking at the nodes.
    driving = (ua[0] + 4.0 * um[0] + ub[0]) / 6.0
    braking = (ua[1] + ua[2] + 4.0 * (um[1] + um[2]) + ub[1] + ub[2]) / 6.0
    friction = (ua[2] + 4.0 * um[2] + ub[2]) / 6.0
    overlap = ds * (driving * braking + FRICTION_PRICE_N * friction)
    outputs = []
    if model.has_losses:
        if at_rest:
            energy_mid = ea - first_half * 0.5 * (pc_a + pc_m)
        else:
            energy_mid = 0.5 * (ea + eb) + ds / 8.0 * ((-pc_a / va) - (-pc_b / vb))
        outputs = [_terminal_output(model, (pt_a, pt_m, pt_b), (ea, em_guess, eb))]
    elif at_rest:
        energy_mid = ea - 0.25 * ds * (tra_a + tra_m) - first_half * 0.5 * (bus_a + bus_m)
    else:
        energy_mid = 0.5 * (ea + eb) + ds / 8.0 * ((-tra_a - bus_a / va) - (-tra_b - bus_b / vb))
    name = "hermite_simpson_at_rest" if at_rest else "hermite_simpson_interval"
    return ca.Function(
        name, [a, b, ua, ub, mid, route_a, route_b, route_m, mean_grade, numbers], [defects, power, overlap, energy_mid] + outputs
    )
