"""Direct collocation of the minimum-time problem into a nonlinear program (CasADi).

Two transcriptions of the same problem (:mod:`planner.problem`):

``trapezoidal``
    Controls and states at the nodes.  The kinetic energy ``e = v^2/2`` follows the
    trapezoidal rule, so it is linear in ``s`` within an interval; the time over such an
    interval is then exactly ``2 ds / (v_k + v_{k+1})``, which stays finite from a standing
    start.  The battery integrates traction energy per metre by the trapezoidal rule and
    the bus power (aux minus sun) by the trapezoidal rule in time.

``hermite-simpson``
    Separated Hermite-Simpson: a midpoint speed and midpoint controls per interval;
    ``e``, ``t`` and ``E`` obey the Simpson quadrature with Hermite midpoints.  The first
    interval of a standing start, where ``1/v`` is unbounded, falls back to two
    trapezoidal half-intervals for ``t`` and ``E``.

Scaling: every decision variable is ``scale * raw`` with the raw variable O(1)
(:class:`Scales`), and every defect is divided by the size of its terms, written once in
:class:`_Program`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import physics
from .problem import CREEP_SPEED, OVERLAP_PENALTY, Boundary, Stretch, VehicleModel

TRANSCRIPTIONS = ("trapezoidal", "hermite-simpson")
#: The friction brakes' work is priced as if it were that force times the drive force [N]:
#: with energy to spare, braking then goes to the motor first (as it would with energy
#: short, where regeneration pays), and the plan's split is the one a driver would use.
FRICTION_PRICE_N = 1.0
#: Price of spilling solar energy, per typical road load times the route length (about
#: the race's traction energy), relative to the scaled arrival time [-].
SPILL_PRICE = 1e-4
#: Intervals whose first guess comes within this share of the battery's span of full may
#: spill solar energy [-].
SPILL_ZONE = 0.25
#: How the interval functions are mapped over the mesh: CasADi "serial" or "thread".
#: Two threads cut the WSC survey's Hessian evaluations from 2.76 s to 2.31 s (28-30
#: IPOPT iterations, 3,035 nodes) and its solve from 10.1 s to 9.4 s.
MAP_PARALLELIZATION = "thread"
MAP_THREADS = max(1, min(2, os.cpu_count() or 1))


@dataclass
class Scales:
    """Typical sizes that make the raw NLP variables O(1).

    Attributes
    ----------
    speed_mps : typical speed [m s^-1]
    energy_j : battery capacity [J]
    time_s : expected duration of the stretch [s]
    force_n : largest wheel force [N]
    typical_force_n : resisting force at the typical speed [N]
    """

    speed_mps: float
    energy_j: float
    time_s: float
    force_n: float
    typical_force_n: float = 50.0


class _Program:
    """Decision variables and constraints with their scales, collected once."""

    def __init__(self):
        self._raw, self._lbx, self._ubx, self._x0, self._slices = [], [], [], [], {}
        self._g, self._lbg, self._ubg = [], [], []
        self._count = 0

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

    def constrain(self, expression, scale, lower=0.0, upper=0.0):
        """``lower <= expression <= upper``, divided by ``scale`` [unit of the expression]."""
        size = expression.numel()
        scale = np.asarray(ca.DM(scale), dtype=float).ravel() if isinstance(scale, ca.DM) else np.asarray(scale, dtype=float)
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

    def nlp(self, objective):
        return (
            {"x": ca.vertcat(*self._raw), "f": objective, "g": ca.vertcat(*self._g)},
            {
                "lbx": np.concatenate(self._lbx),
                "ubx": np.concatenate(self._ubx),
                "x0": np.concatenate(self._x0),
                "lbg": np.concatenate(self._lbg),
                "ubg": np.concatenate(self._ubg),
            },
        )


@dataclass
class Transcribed:
    """An NLP ready for ``casadi.nlpsol`` plus the maps between raw and physical values."""

    nlp: dict
    bounds: dict
    program: _Program
    method: str

    def pack(self, values: dict) -> np.ndarray:
        return self.program.pack(values)

    def unpack(self, raw_solution) -> dict:
        return self.program.unpack(raw_solution)


def _dm(values):
    return ca.DM(np.asarray(values, dtype=float))


def transcribe(
    model: VehicleModel,
    stretch: Stretch,
    boundary: Boundary,
    scales: Scales,
    method: str = "trapezoidal",
    guess: dict | None = None,
) -> Transcribed:
    """The collocation NLP of one stretch.

    Each interval's defects are one CasADi ``SX`` function of that interval's states,
    controls and route data, mapped over all intervals; the NLP itself is an ``MX`` graph
    of those mapped calls, which CasADi differentiates interval by interval.

    Parameters
    ----------
    model : the vehicle model (forces, bus power)
    stretch : the route at the nodes
    boundary : boundary conditions
    scales : variable scales
    method : "trapezoidal" or "hermite-simpson"
    guess : physical first guess, keys ``speed``, ``energy``, ``time``, ``drive``,
        ``regen``, ``brake`` and for Hermite-Simpson the ``*_mid`` arrays

    Returns
    -------
    :class:`Transcribed`
    """
    if method not in TRANSCRIPTIONS:
        raise ValueError(f"unknown transcription {method!r}; choose one of {TRANSCRIPTIONS}")
    car = model.car
    guess = guess or {}
    n = stretch.distance_m.size
    limit = np.asarray(stretch.speed_limit_mps, dtype=float)
    program = _Program()
    final_speed = boundary.final_speed
    if final_speed == "initial" and boundary.initial_speed_mps is not None:
        final_speed = float(boundary.initial_speed_mps)  # a lap from a fixed start speed

    # ---- decision variables -------------------------------------------------------
    speed_low = np.minimum(np.full(n, CREEP_SPEED), limit)
    speed_high = limit.copy()
    if boundary.initial_speed_mps is not None:
        speed_low[0] = speed_high[0] = min(boundary.initial_speed_mps, limit[0])
    else:
        speed_low[0] = 0.0
    if isinstance(final_speed, float):
        speed_low[-1] = speed_high[-1] = min(final_speed, limit[-1])
    elif method == "trapezoidal":
        speed_low[-1] = 0.0  # a free or lap finish may end at rest (Hermite-Simpson keeps
        # the creep bound there: its Simpson weights divide by the finish speed)
    v = program.variable("speed", n, scales.speed_mps, speed_low, speed_high, guess.get("speed", 0.7 * limit))
    final_floor = max(boundary.min_energy_j, boundary.final_min_energy_j)
    energy = program.variable(
        "energy",
        n,
        scales.energy_j,
        np.r_[boundary.initial_energy_j, np.full(n - 2, boundary.min_energy_j), final_floor],
        np.r_[boundary.initial_energy_j, np.full(n - 1, boundary.max_energy_j)],
        guess.get("energy", boundary.initial_energy_j),
    )
    time = program.variable(
        "time",
        n,
        scales.time_s,
        np.full(n, boundary.start_time_s),
        np.r_[boundary.start_time_s, np.full(n - 1, np.inf)],
        guess.get("time", boundary.start_time_s + np.linspace(0.0, scales.time_s, n)),
    )
    force_bounds = (car.max_drive_force_n, car.max_regen_force_n if car.regen_efficiency > 0 else 0.0, car.max_brake_force_n)
    # Trapezoidal: controls constant over each interval.  With node controls the rule sees
    # only the mean of two neighbours, which leaves an odd-even freedom (drive at one node,
    # brake at the next) that wastes energy unseen.
    control_count = n - 1 if method == "trapezoidal" else n
    drive, regen, brake = (
        program.variable(name, control_count, scales.force_n, 0.0, bound, guess.get(name, 0.0))
        for name, bound in zip(("drive", "regen", "brake"), force_bounds)
    )

    # ---- route data per interval (numbers) ------------------------------------------
    s = np.asarray(stretch.distance_m, dtype=float)
    heading = np.zeros(n) if stretch.heading_deg is None else np.asarray(stretch.heading_deg, dtype=float)
    route_a = np.vstack([s[:-1], stretch.grade_rad[:-1], heading[:-1]])
    route_b = np.vstack([s[1:], stretch.grade_rad[1:], heading[1:]])
    with_heading = stretch.heading_deg is not None
    standing = boundary.initial_speed_mps is not None and boundary.initial_speed_mps <= 0.0
    row = lambda x: ca.reshape(x, 1, x.numel())

    if method == "trapezoidal":
        # The sun and the wind at the nodes, each one vectorised call (their splines are
        # call nodes: evaluated once for all nodes rather than once per interval end).
        s_row = ca.DM(s).T
        bus = row(model.bus_power(s_row, row(time)) + 0.0 * s_row)
        if model.calm:
            wind = ca.DM.zeros(2, n)
        else:
            east, north = model.wind_model.velocity(s_row, row(time))
            wind = ca.vertcat(row(east + 0.0 * s_row), row(north + 0.0 * s_row))
        environment = ca.vertcat(bus, wind)
        interval = _trapezoidal_interval(model, scales, with_heading)
        states_a = ca.vertcat(row(v[:-1]), row(energy[:-1]), row(time[:-1]))
        states_b = ca.vertcat(row(v[1:]), row(energy[1:]), row(time[1:]))
        controls = ca.vertcat(row(drive), row(regen), row(brake))
        mean_grade = ca.DM(_interval_grade(stretch)).T
        defects, power, _ = interval.map(n - 1, MAP_PARALLELIZATION, MAP_THREADS)(
            states_a, states_b, controls, route_a, route_b, environment[:, :-1], environment[:, 1:], mean_grade
        )
        # The same penalty as the interval function's, written on the vectors so that the
        # objective's gradient does not run the whole mapped graph.
        ds_row = ca.DM(np.diff(s)).T
        overlap = ds_row * (row(drive) * (row(brake) + row(regen)) + FRICTION_PRICE_N * row(brake))
    else:
        mid_limit = np.minimum(limit[1:], limit[:-1])
        v_m = program.variable("speed_mid", n - 1, scales.speed_mps, 0.0, mid_limit, guess.get("speed_mid", 0.7 * mid_limit))
        drive_m, regen_m, brake_m = (
            program.variable(name + "_mid", n - 1, scales.force_n, 0.0, bound, guess.get(name + "_mid", 0.0))
            for name, bound in zip(("drive", "regen", "brake"), force_bounds)
        )
        states_a = ca.vertcat(row(v[:-1]), row(energy[:-1]), row(time[:-1]))
        states_b = ca.vertcat(row(v[1:]), row(energy[1:]), row(time[1:]))
        controls_a = ca.vertcat(row(drive[:-1]), row(regen[:-1]), row(brake[:-1]))
        controls_b = ca.vertcat(row(drive[1:]), row(regen[1:]), row(brake[1:]))
        middle = ca.vertcat(row(v_m), row(drive_m), row(regen_m), row(brake_m))
        route_m = np.vstack([0.5 * (s[1:] + s[:-1]), _midpoint_grade(stretch), _midpoint_heading(stretch)])
        mean_grade = _interval_grade(stretch)[None, :]
        arguments = (states_a, states_b, controls_a, controls_b, middle, route_a, route_b, route_m, mean_grade)
        regular = _hermite_simpson_interval(model, scales, with_heading, standing=False)
        stopping = isinstance(final_speed, float) and speed_high[-1] <= 0.0 and (n > 2 or not standing)
        if stopping:
            # 1/v at a finish at rest is unbounded too: the last interval by its halves
            last = _hermite_simpson_interval(model, scales, with_heading, standing=True)
            tail = last(*(a[:, -1] for a in arguments))
            arguments = tuple(a[:, :-1] for a in arguments)
        if standing:
            first = _hermite_simpson_interval(model, scales, with_heading, standing=True)
            head = first(*(a[:, 0] for a in arguments))
            remaining = arguments[0].shape[1] - 1
            rest = regular.map(remaining)(*(a[:, 1:] for a in arguments)) if remaining > 0 else None
            outputs = [ca.horzcat(head[i], rest[i]) if rest is not None else head[i] for i in range(4)]
        else:
            outputs = list(regular.map(arguments[0].shape[1])(*arguments))
        if stopping:
            outputs = [ca.horzcat(outputs[i], tail[i]) for i in range(4)]
        defects, power, overlap, energy_mid = outputs
        # the battery's bounds hold at the midpoints too
        program.constrain(ca.vec(energy_mid), scales.energy_j, boundary.min_energy_j, boundary.max_energy_j)

    # ---- constraints --------------------------------------------------------------
    # The battery row is an inequality: the battery may take less than it is offered, the
    # array's surplus spilled (curtailed) when the battery is full. Spilling is priced so
    # that it happens only where the battery's ceiling forces it.
    # (Trapezoidal only; Hermite-Simpson keeps the equality.)
    battery_row = defects.shape[0] - 1
    if method == "trapezoidal":
        # Spilling is allowed only on intervals where the first guess comes near a full
        # battery (an inequality everywhere costs IPOPT iterations for nothing).
        guess_energy = np.broadcast_to(np.asarray(guess.get("energy", boundary.initial_energy_j), dtype=float), (n,))
        capacity_span = max(boundary.max_energy_j - boundary.min_energy_j, 1.0)
        near_full = np.maximum(guess_energy[1:], guess_energy[:-1]) > boundary.max_energy_j - SPILL_ZONE * capacity_span
        program.constrain(ca.vec(defects[:battery_row, :]), 1.0)
        program.constrain(ca.vec(defects[battery_row, :]), 1.0, np.where(near_full, -np.inf, 0.0), 0.0)
        # The energy spilled on those intervals, the battery row's own terms written on
        # the vectors (zero elsewhere, where the row is an equality), so that the
        # objective's gradient does not run the whole mapped graph.
        zone = np.flatnonzero(near_full)
        if zone.size:
            take = lambda x: x[[int(i) for i in zone]]
            ds_zone = ca.DM(np.diff(s)[zone])
            spilled = -(
                take(energy[1:] - energy[:-1])
                + ds_zone * take(model.traction_energy_rate(drive, regen))
                + take(time[1:] - time[:-1]) * 0.5 * take(ca.vec(bus[:, 1:] + bus[:, :-1]))
            )
        else:
            spilled = ca.DM.zeros(1, 1)
    else:
        program.constrain(ca.vec(defects), 1.0)
        spilled = ca.DM.zeros(1, 1)
    if np.isfinite(car.max_drive_power_w):
        program.constrain(ca.vec(power), car.max_drive_power_w, -np.inf, car.max_drive_power_w)
    if final_speed == "initial":
        program.constrain(v[-1] - v[0], scales.speed_mps)

    # ---- objective ----------------------------------------------------------------
    # Arrival time, plus a price on driving and braking at once (drive force times braking
    # force over distance).  It is zero on every plan that does not do both, so it leaves
    # the minimum-time optimum alone, and removes the freedom to burn energy where energy
    # is plentiful.
    length = float(s[-1] - s[0])
    overlap_scale = scales.typical_force_n**2 * length
    objective = (
        (time[-1] - time[0]) / scales.time_s
        + OVERLAP_PENALTY * ca.sum2(overlap) / overlap_scale
        + SPILL_PRICE * ca.sum1(spilled) / (scales.typical_force_n * length)
    )
    nlp, bounds = program.nlp(objective)
    return Transcribed(nlp=nlp, bounds=bounds, program=program, method=method)


def _interval_symbols(with_heading: bool):
    """SX symbols of one interval's route data: (distance, grade, heading) at both ends."""
    route_a, route_b = ca.SX.sym("route_a", 3), ca.SX.sym("route_b", 3)
    heading_a = route_a[2] if with_heading else None
    heading_b = route_b[2] if with_heading else None
    return route_a, route_b, heading_a, heading_b


def _trapezoidal_interval(model: VehicleModel, scales: Scales, with_heading: bool, exact_gravity: bool = True) -> ca.Function:
    """Scaled defects of one trapezoidal interval with interval-constant controls.

    Kinetic energy: ``(e_b - e_a)/ds = (F_d - F_r - F_b - (DR_a + DR_b)/2 - W sin(alpha_ab)) / M_e``
    with DR drag plus rolling resistance at the nodes and alpha_ab the interval's mean road
    angle from its elevation change (an extra input; with ``exact_gravity=False`` the
    mean of the node values instead).
    Time: ``(t_b - t_a)(v_a + v_b) = 2 ds`` (exact when ``e`` is linear in ``s``).
    Battery: ``E_b - E_a = -ds (F_d/eta_d - F_r eta_r) - (t_b - t_a)(bus_a + bus_b)/2``.
    The node environment (bus power ``P_aux - P_sun`` and the wind's east and north
    velocity) comes in as inputs, computed once for all nodes.
    """
    car = model.car
    a, b, u = ca.SX.sym("states_a", 3), ca.SX.sym("states_b", 3), ca.SX.sym("controls", 3)
    route_a, route_b, heading_a, heading_b = _interval_symbols(with_heading)
    env_a, env_b = ca.SX.sym("environment_a", 3), ca.SX.sym("environment_b", 3)
    (va, ea, ta), (vb, eb, tb) = (a[0], a[1], a[2]), (b[0], b[1], b[2])
    drive, regen, brake = u[0], u[1], u[2]
    ds = route_b[0] - route_a[0]
    air_a = model.air_and_rolling_force(va, route_a[1], route_a[0], ta, heading_a, wind=(env_a[1], env_a[2]))
    air_b = model.air_and_rolling_force(vb, route_b[1], route_b[0], tb, heading_b, wind=(env_b[1], env_b[2]))
    extra_inputs = []
    if exact_gravity:
        # Gravity from the interval's elevation change: the work against it is exact
        # whatever the mesh (node grades would miss what lies between the nodes).
        mean_grade = ca.SX.sym("mean_grade")
        extra_inputs.append(mean_grade)
        gravity = model.weight_along(mean_grade)
    else:
        gravity = 0.5 * (model.weight_along(route_a[1]) + model.weight_along(route_b[1]))
    net = drive - regen - brake - 0.5 * (air_a + air_b) - gravity
    kinetic = (0.5 * vb * vb - 0.5 * va * va) / ds - net / model.effective_mass
    dt = tb - ta
    clock = dt * (va + vb) - 2.0 * ds
    battery = (eb - ea) + ds * model.traction_energy_rate(drive, regen) + dt * 0.5 * (env_a[0] + env_b[0])
    defects = ca.vertcat(
        kinetic / (scales.force_n / model.effective_mass),
        clock / (2.0 * ds),
        battery / (ds * scales.force_n / car.drive_efficiency),
    )
    power = ca.vertcat(drive * va, drive * vb)
    overlap = ds * (drive * (brake + regen) + FRICTION_PRICE_N * brake)
    return ca.Function(
        "trapezoidal_interval", [a, b, u, route_a, route_b, env_a, env_b, *extra_inputs], [defects, power, overlap]
    )


def _hermite_simpson_interval(model: VehicleModel, scales: Scales, with_heading: bool, standing: bool) -> ca.Function:
    """Scaled defects of one separated Hermite-Simpson interval.

    For ``x = (e, t, E)`` with ``x' = f``: the Hermite midpoint
    ``x_m = (x_a + x_b)/2 + ds (f_a - f_b)/8`` and Simpson's rule
    ``x_b - x_a = ds (f_a + 4 f_m + f_b)/6``.  ``e`` has a midpoint variable (the midpoint
    speed); ``t`` and ``E`` use the Hermite midpoint as an expression.  From a standing
    start (``standing``) the ``1/v`` of ``t`` and ``E`` at the first node is unbounded, so
    that interval integrates them over its two halves with the exact constant-acceleration
    time ``2 h / (v + v')`` instead.
    """
    car = model.car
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
    tra_a = model.traction_energy_rate(ua[0], ua[1])
    tra_b = model.traction_energy_rate(ub[0], ub[1])
    tra_m = model.traction_energy_rate(um[0], um[1])
    bus_a = model.bus_power(route_a[0], ta)
    bus_b = model.bus_power(route_b[0], tb)
    if standing:
        first_half = ds / (va + vm)
        second_half = ds / (vm + vb)
        tm = ta + first_half
        dt = first_half + second_half
    else:
        tm = 0.5 * (ta + tb) + ds / 8.0 * (1.0 / va - 1.0 / vb)
        dt = ds / 6.0 * (1.0 / va + 4.0 / vm + 1.0 / vb)
    km = kinetic_rate(vm, um, grade_m, sm, tm, heading_m)
    bus_m = model.bus_power(sm, tm)
    if standing:
        bus_energy = first_half * 0.5 * (bus_a + bus_m) + second_half * 0.5 * (bus_m + bus_b)
    else:
        bus_energy = ds / 6.0 * (bus_a / va + 4.0 * bus_m / vm + bus_b / vb)
    accel_scale = scales.force_n / model.effective_mass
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
        clock / (ds / scales.speed_mps),
        battery / (ds * scales.force_n / car.drive_efficiency),
    )
    power = ca.vertcat(ua[0] * va, um[0] * vm, ub[0] * vb)
    # Driving anywhere in the interval times braking anywhere in it: this also prices
    # driving at the midpoint against braking at the nodes.
    driving = (ua[0] + 4.0 * um[0] + ub[0]) / 6.0
    braking = (ua[1] + ua[2] + 4.0 * (um[1] + um[2]) + ub[1] + ub[2]) / 6.0
    friction = (ua[2] + 4.0 * um[2] + ub[2]) / 6.0
    overlap = ds * (driving * braking + FRICTION_PRICE_N * friction)
    name = "hermite_simpson_standing_start" if standing else "hermite_simpson_interval"
    energy_rate_a = -tra_a - bus_a / va if not standing else None
    if standing:
        energy_mid = ea - 0.25 * ds * (tra_a + tra_m) - first_half * 0.5 * (bus_a + bus_m)
    else:
        energy_mid = 0.5 * (ea + eb) + ds / 8.0 * (energy_rate_a - (-tra_b - bus_b / vb))
    return ca.Function(
        name, [a, b, ua, ub, mid, route_a, route_b, route_m, mean_grade], [defects, power, overlap, energy_mid]
    )


# ---- building blocks for multi-phase problems (planner.multiday) ------------------------
def new_program() -> _Program:
    """An empty NLP under construction: scaled decision variables and scaled constraints.

    Multi-phase transcriptions (one collocation per driving stretch, linked at the events)
    collect all their phases in one program; see :mod:`planner.multiday`.

    Returns
    -------
    an object with ``variable(name, size, scale, lower, upper, guess)`` (physical value
    ``scale * raw`` [unit of scale]), ``constrain(expression, scale, lower, upper)``,
    ``pack``, ``unpack`` and ``nlp(objective)``
    """
    return _Program()


def trapezoidal_interval_function(model: VehicleModel, scales: Scales, with_heading: bool) -> ca.Function:
    """The scaled defects of one trapezoidal interval, as a CasADi function.

    Inputs ``(states_a, states_b, controls, route_a, route_b, environment_a,
    environment_b)``: states ``(v [m s^-1], E [J], t [s])`` at both ends, interval-constant
    controls ``(F_drive, F_regen, F_brake)`` [N], route rows ``(distance [m], grade [rad],
    heading [deg])`` and environment rows ``(P_aux - P_sun [W], wind east [m s^-1], wind
    north [m s^-1])`` at both ends.  The interval length is ``route_b[0] - route_a[0]``, so
    the route rows may be symbolic: a phase whose end distance is a decision variable maps
    this function over node distances that move with it.  Outputs ``(defects, drive power
    at both ends [W], overlap [N^2 m])`` as in :func:`transcribe`.

    Parameters
    ----------
    model : the vehicle model
    scales : variable scales (the defects are divided by them)
    with_heading : True when the heading row is used (wind)
    """
    return _trapezoidal_interval(model, scales, with_heading, exact_gravity=False)


def _interval_grade(stretch: Stretch) -> np.ndarray:
    """Each interval's mean road angle [rad] (from the elevation change where known)."""
    if stretch.mean_grade_rad is not None:
        return np.asarray(stretch.mean_grade_rad, dtype=float)
    return physics.climb_angle(np.diff(stretch.elevation_m) / np.diff(stretch.distance_m))


def _midpoint_grade(stretch: Stretch) -> np.ndarray:
    """Road angle at the interval midpoints [rad]."""
    if stretch.midpoint_grade_rad is not None:
        return np.asarray(stretch.midpoint_grade_rad, dtype=float)
    return 0.5 * (stretch.grade_rad[1:] + stretch.grade_rad[:-1])


def _midpoint_heading(stretch: Stretch) -> np.ndarray:
    """Heading at the interval midpoints [deg] (zeros without coordinates)."""
    if stretch.heading_deg is None:
        return np.zeros(stretch.distance_m.size - 1)
    if stretch.midpoint_heading_deg is not None:
        return np.asarray(stretch.midpoint_heading_deg, dtype=float)
    radians = np.radians(stretch.heading_deg)
    east = 0.5 * (np.sin(radians[1:]) + np.sin(radians[:-1]))
    north = 0.5 * (np.cos(radians[1:]) + np.cos(radians[:-1]))
    return np.degrees(np.arctan2(east, north)) % 360.0
