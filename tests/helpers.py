"""Shared helpers of the solver and command-line tests.

The central piece is the independent check of a plan, :func:`assert_consistent`, built on
:func:`drive_forward`: the plan's own wheel forces are driven forward in time through
eq. 2.18 (``M_e dV/dt = F - D - R - W sin(alpha)``) with scipy's ``solve_ivp`` on the
route's own elevation, each interval from its planned speed, with the battery integrated
alongside by INTERFACE.md's bookkeeping.  It shares nothing with the planner but the
chapter-2 forces of :mod:`planner.physics`; in particular not the transcription's
quadrature, not its time-per-interval formula and not the planner's re-simulation.

What it measures (on the suite's plans, see tests/test_solve.py for each): plans of
refined meshes are within 1e-4 to 8e-4 of their arrival time, battery and wheel work;
fixed 1 km meshes within 1.6e-3, shrinking at second order with the step.  What it
catches (transcription broken on purpose, hilly road at 250 m steps): drag counted twice
(time 2.0e-2, energy 0.36, work 0.14), gravity's sign flipped (work 0.56), ``ds / v_b``
for the interval's time (time 3.3e-3), the loads of the interval's first node only
(work 3.8e-3, energy 1.7e-3); the old re-integration (:func:`reintegrate`, which joins the
node speeds linearly in v^2 as the trapezoidal rule does) saw 1e-11 in time on the plan
with the doubled drag.

:func:`reintegrate` stays for what it is good at: the forces a given speed profile needs
(a constant speed's admissibility, the dynamic-programming profile's energy).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from planner import physics
from planner.scenario import scenario_from_dict

#: Relative slack on the motor's force and power limits [-].
LIMIT_RELATIVE_TOLERANCE = 1e-6
#: Slack on speed limits [m s^-1].
SPEED_TOLERANCE = 1e-6
#: Slack on the state of charge [-].
SOC_TOLERANCE = 1e-6
#: Largest force allowed for the smaller of drive and braking at one node, as a share of
#: the motor's largest drive force [-].
OVERLAP_SHARE = 1e-3
#: Sub-steps per plan interval in the re-integration [-].
SUBSTEPS = 8
#: km/h -> m/s [m s^-1 per km h^-1].
KPH = 1.0 / 3.6
#: J per Wh.
J_PER_WH = 3600.0


# --------------------------------------------------------------------------------------
# Building scenarios for tests
# --------------------------------------------------------------------------------------
#: The keys a scenario must state (INTERFACE.md: a missing one is an input error), with
#: the values the tests' races use where a test does not give its own: the chapter's car
#: (Example 2.6 and the INTERFACE.md example), a 5 kWh battery and 800 W of constant sun.
REQUIRED_CAR = {
    "mass_kg": 338.0,
    "drag_area_m2": 0.11,
    "mu1": 0.004,
    "drive_efficiency": 0.90,
    "max_drive_power_w": 5000.0,
}
REQUIRED_BATTERY = {"capacity_wh": 5000.0}
REQUIRED_CONSTANT_SUN = {"model": "constant", "power_w": 800.0}


def make_scenario(**sections):
    """A validated scenario from keyword sections, e.g. ``car={"mass_kg": 300}``.

    The route section defaults to the built-in flat track, since the tests pass their own
    :class:`planner.route.Route` to :func:`planner.solver.solve`.  The required keys a
    test leaves out are stated from :data:`REQUIRED_CAR`, :data:`REQUIRED_BATTERY` and
    :data:`REQUIRED_CONSTANT_SUN` (a drag coefficient and frontal area stand for the drag
    area; another sun model brings its own keys).

    Parameters
    ----------
    **sections : dict per scenario section, keys as in the TOML file

    Returns
    -------
    :class:`planner.scenario.Scenario`
    """
    data = {"route": {"builtin": "flat_track"}}
    for name, table in sections.items():
        data[name] = dict(table)
    car = data.setdefault("car", {})
    for key, value in REQUIRED_CAR.items():
        if key == "drag_area_m2" and "drag_coefficient" in car:
            continue
        if key == "drive_efficiency" and "motor" in data:
            continue
        car.setdefault(key, value)
    for key, value in REQUIRED_BATTERY.items():
        data.setdefault("battery", {}).setdefault(key, value)
    solar = data.setdefault("solar", {})
    if solar.setdefault("model", "constant") == "constant":
        solar.setdefault("power_w", REQUIRED_CONSTANT_SUN["power_w"])
    return scenario_from_dict(data)


def solar_power_of(scenario) -> float:
    """The constant solar power of a scenario [W]: a constant sun, or a table of one
    constant irradiance (times the array's area and efficiency, at 25 degC cells);
    other sun models are not supported here."""
    solar = scenario.solar
    if solar.model == "table":
        with open(solar.file, encoding="utf-8") as stream:
            rows = [row for row in csv.DictReader(line for line in stream if not line.startswith("#"))]
        irradiance = {float(row["irradiance_w_m2"]) for row in rows}
        assert len(irradiance) == 1, "the test re-integrator knows only a constant irradiance table"
        return irradiance.pop() * solar.array_area_m2 * solar.array_efficiency
    assert solar.model == "constant", "the test re-integrator knows only the constant sun"
    return float(solar.power_w)


# --------------------------------------------------------------------------------------
# The car's losses, written out from the contract (not the planner's code)
# --------------------------------------------------------------------------------------
def has_losses(scenario) -> bool:
    """True when the scenario gives a motor loss model, a pack resistance or an array temperature."""
    return (
        getattr(scenario, "motor", None) is not None
        or scenario.battery.internal_resistance_ohm > 0.0
        or scenario.solar.temperature_coefficient_per_k is not None
    )


def open_circuit_voltage(scenario, soc):
    """V_oc [V] at ``soc``: the number, or scipy's PCHIP (Fritsch-Carlson) through the table."""
    from scipy.interpolate import PchipInterpolator

    table = scenario.battery.open_circuit_voltage_v
    if not isinstance(table, list):
        return np.full_like(np.asarray(soc, dtype=float), float(table))
    x, y = zip(*table)
    return PchipInterpolator(x, y, extrapolate=True)(soc)


def chemical_power(scenario, terminal, soc):
    """The chemistry's power ``V_oc I`` for terminal power ``P`` [W], with ``I`` the smaller
    root of ``R I^2 - V_oc I + P = 0`` in its textbook form; ``P`` without resistance."""
    resistance = scenario.battery.internal_resistance_ohm
    if resistance <= 0.0:
        return terminal
    voltage = open_circuit_voltage(scenario, soc)
    # (held at the limit V_oc^2 / 4R where the integrator's trial steps go beyond it)
    current = (voltage - np.sqrt(np.maximum(voltage**2 - 4.0 * resistance * terminal, 0.0))) / (2.0 * resistance)
    return voltage * current


def traction_power(scenario, speed, drive, regen):
    """Electrical power of the motor [W]: the constant efficiencies, or with [motor]
    ``F_d V + c0 + c1 V + c2 V^2 + k F_d^2 + c_F F_d`` less the regenerated
    ``max(F_r V - k F_r^2 - c_F F_r, 0)`` (c_F only from a fitted map)."""
    car, motor = scenario.car, getattr(scenario, "motor", None)
    if motor is None:
        return drive * speed / car.drive_efficiency - regen * speed * car.regen_efficiency
    k, c_f = motor.force2_loss_w_per_n2, motor.force_loss_w_per_n
    base = motor.constant_loss_w + motor.speed_loss_w_s_per_m * speed + motor.speed2_loss_w_s2_per_m2 * speed**2
    return drive * speed + base + k * drive**2 + c_f * drive - np.maximum(regen * speed - k * regen**2 - c_f * regen, 0.0)


def sun_power(scenario, reference_w, speed):
    """The array's power [W] from its power at 25 degC cells: Faiman's cell temperature
    ``T_air + E / (u0 + u1 v)`` (E = power / (area x efficiency), v the car's speed in
    still air) and ``1 + gamma (T_cell - 298.15 K)``."""
    solar = scenario.solar
    gamma = solar.temperature_coefficient_per_k
    if gamma is None:
        return reference_w + 0.0 * speed
    irradiance = reference_w / (solar.array_area_m2 * solar.array_efficiency)
    air = scenario.environment.air_temperature_k or 298.15
    cell = air + irradiance / (solar.u0_w_per_m2k + solar.u1_w_s_per_m3k * speed)
    return reference_w * (1.0 + gamma * (cell - 298.15))


# --------------------------------------------------------------------------------------
# The independent re-integration
# --------------------------------------------------------------------------------------
@dataclass
class Reintegration:
    """A speed profile driven again.

    Attributes
    ----------
    distance_m : sub-step distances [m]
    speed_mps : speeds at the sub-steps [m s^-1]
    time_s : clock at the sub-steps [s]
    energy_j : battery energy at the sub-steps [J]
    drive_force_n : drive force needed at each sub-step's two ends, shape (k, 2) [N]
    braking_force_n : braking force needed at each sub-step's two ends, shape (k, 2) [N]
    battery_power_w : battery power at each sub-step's two ends, shape (k, 2) [W]
    throughput_j : integral of |battery power| dt [J]
    """

    distance_m: np.ndarray
    speed_mps: np.ndarray
    time_s: np.ndarray
    energy_j: np.ndarray
    drive_force_n: np.ndarray
    braking_force_n: np.ndarray
    battery_power_w: np.ndarray
    throughput_j: float

    @property
    def total_time_s(self) -> float:
        """Elapsed time [s]."""
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def final_energy_j(self) -> float:
        """Battery energy at the finish [J]."""
        return float(self.energy_j[-1])

    @property
    def energy_used_j(self) -> float:
        """Battery energy consumed from start to finish [J]."""
        return float(self.energy_j[0] - self.energy_j[-1])

    @property
    def max_drive_force_n(self) -> float:
        """Largest drive force needed anywhere [N]."""
        return float(np.max(self.drive_force_n))

    @property
    def max_drive_power_w(self) -> float:
        """Largest drive power (force times speed at the same point) [W]."""
        speeds = np.stack([self.speed_mps[:-1], self.speed_mps[1:]], axis=1)
        return float(np.max(self.drive_force_n * speeds))


def _substep_distances(nodes: np.ndarray, substeps: int) -> np.ndarray:
    """Nodes with ``substeps - 1`` equally spaced points inserted in each interval [m]."""
    fractions = np.linspace(0.0, 1.0, substeps + 1)[:-1]
    inner = nodes[:-1, None] + np.diff(nodes)[:, None] * fractions[None, :]
    return np.r_[inner.ravel(), nodes[-1]]


def reintegrate(
    distance_m,
    speed_mps,
    scenario,
    route,
    regen_share=None,
    initial_energy_j=None,
    substeps: int = SUBSTEPS,
    hold_force: bool = True,
) -> Reintegration:
    """Drive a node speed profile again and integrate time and battery energy.

    Parameters
    ----------
    distance_m : node distances [m]
    speed_mps : node speeds [m s^-1]
    scenario : the scenario (car, battery, constant sun, still air)
    route : the :class:`planner.route.Route` whose grade is driven
    regen_share : per interval, the share of the braking force asked of the motor
        (0..1, capped by its force limit) [-]; all of it (up to the limit) when None
    initial_energy_j : battery energy at the start [J]; ``initial_soc`` times the
        capacity when None
    substeps : sub-steps per interval [-]
    hold_force : True: the motor holds one force over each plan interval (the plan's
        controls are interval-constant), the force doing the wheel work the profile needs
        over that interval, and the car's kinetic energy absorbs the change of load inside
        it; False: the wheel force follows the load at every sub-step, so an interval
        whose load changes sign is driven and braked alternately (a stricter, mesh-
        dependent check: its error shrinks only linearly with the step)

    Returns
    -------
    :class:`Reintegration`
    """
    car, battery = scenario.car, scenario.battery
    assert scenario.environment.wind_speed_mps == 0.0 and scenario.environment.wind_file is None, (
        "the test re-integrator assumes still air"
    )
    nodes = np.asarray(distance_m, dtype=float)
    speeds = np.asarray(speed_mps, dtype=float)
    s = _substep_distances(nodes, substeps)
    squared = np.interp(s, nodes, speeds**2)
    v = np.sqrt(np.maximum(squared, 0.0))
    ds = np.diff(s)
    dt = 2.0 * ds / (v[:-1] + v[1:])
    t = np.r_[0.0, np.cumsum(dt)]
    # constant acceleration over each sub-step (the same over one plan interval)
    acceleration = np.diff(squared) / (2.0 * ds)
    drag, rolling, along = physics.road_load(
        v,
        physics.grade_angle(route.grade_at(s)),
        mass=car.mass_kg,
        drag_area=car.drag_area_m2,
        lift_area=car.lift_area_m2,
        mu1=car.mu1,
        mu2=car.mu2_s_per_m,
        density=scenario.environment.density,
    )
    ends = np.stack([np.arange(s.size - 1), np.arange(1, s.size)], axis=1)
    wheel = physics.tractive_force(
        car.effective_mass_kg, acceleration[:, None], drag[ends], rolling[ends], along[ends]
    )
    if hold_force:
        # gravity's work from the route's elevation change over each sub-step (exact)
        weight = car.mass_kg * physics.STANDARD_GRAVITY
        wheel = wheel - along[ends] + (weight * np.diff(route.elevation_at(s)) / ds)[:, None]
        work = 0.5 * (wheel[:, 0] + wheel[:, 1]) * ds
        per_interval = work.reshape(-1, substeps).sum(axis=1) / np.diff(nodes)
        wheel = np.repeat(per_interval, substeps)[:, None] * np.ones((1, 2))
    drive = np.maximum(wheel, 0.0)
    braking = np.maximum(-wheel, 0.0)
    regen_limit = car.max_regen_force_n if car.regen_efficiency > 0.0 else 0.0
    if regen_share is None:
        share = np.ones(s.size - 1)
    else:
        share = np.repeat(np.clip(np.asarray(regen_share, dtype=float), 0.0, 1.0), substeps)
    regen = np.minimum(braking * share[:, None], regen_limit)
    power = physics.battery_power(
        drive,
        regen,
        v[ends],
        drive_efficiency=car.drive_efficiency,
        regen_efficiency=car.regen_efficiency,
        aux_power=car.aux_power_w,
        solar_power=solar_power_of(scenario),
    )
    start_energy = battery.initial_soc * battery.capacity_j if initial_energy_j is None else initial_energy_j
    used = 0.5 * (power[:, 0] + power[:, 1]) * dt
    energy = start_energy - np.r_[0.0, np.cumsum(used)]
    # a full battery takes no more: the array's surplus is curtailed at max_soc
    ceiling = battery.max_soc * battery.capacity_j
    energy = energy - np.maximum.accumulate(np.maximum(energy - ceiling, 0.0))
    throughput = float(np.sum(0.5 * (np.abs(power[:, 0]) + np.abs(power[:, 1])) * dt))
    return Reintegration(s, v, t, energy, drive, braking, power, throughput)


def sun_wholly_taken(soc, max_soc: float = 1.0) -> np.ndarray:
    """Nodes whose ``solar_power_w`` must be the sun's whole power: the battery below its
    ceiling there and at both neighbours (a full battery refuses what it cannot store,
    shown as array power not taken on the intervals next to it: a launch from rest with
    a full battery in strong sun, a cruise with sun to spare)."""
    full = np.asarray(soc, dtype=float) >= max_soc - 1e-6
    near = full.copy()
    near[1:] |= full[:-1]
    near[:-1] |= full[1:]
    return ~near


def plan_regen_share(plan) -> np.ndarray:
    """Per interval, the share of the plan's braking force taken by the motor [-].

    Taken at the interval's first node (which carries the interval's force in the
    trapezoidal transcription); 1 where the plan does not brake.
    """
    regen = np.asarray(plan.regen_force_n, dtype=float)[:-1]
    brake = np.asarray(plan.brake_force_n, dtype=float)[:-1]
    total = regen + brake
    return np.where(total > 1e-9, regen / np.where(total > 1e-9, total, 1.0), 1.0)


def node_speed_caps(route, distance_m, max_speed_kph) -> np.ndarray:
    """Speed bound at the nodes: the lower of the limits on both sides of each node [m s^-1]."""
    s = np.asarray(distance_m, dtype=float)
    ahead = route.speed_limit_at(s)
    behind = route.speed_limit_at(np.maximum(s - 1e-6, 0.0))
    return np.minimum(np.minimum(ahead, behind), max_speed_kph) * KPH


# --------------------------------------------------------------------------------------
# The independent check of a plan: eq. 2.18 integrated in time from the plan's forces
# --------------------------------------------------------------------------------------
#: Relative and absolute tolerances of the time-domain integration (scipy DOP853) [-].
ODE_RTOL = 1e-10
ODE_ATOL = 1e-10
#: Samples of a segment's power where the battery may fill inside it (:func:`drive_forward`) [-].
SPILL_SAMPLES = 257
#: Default tolerances of :func:`assert_consistent` [-]: the arrival time (of the plan's
#: total), the final battery energy (of the energy throughput) and the wheel work the
#: plan's forces fail to do (of the wheel work).  Tests that know what their mesh
#: achieves assert tighter values (see tests/test_solve.py).
CONSISTENCY_TOLERANCE = 1e-3
WORK_TOLERANCE = 1e-3


@dataclass
class ForwardRun:
    """The plan's wheel forces driven forward in time, one plan segment at a time.

    A segment is one interval of the plan's mesh (for Hermite-Simpson, from a node over
    its midpoint to the next node).

    Attributes
    ----------
    start_m, length_m : where each segment starts, and its length [m]
    plan_time_s : the plan's time over each segment [s]
    time_s : the integrated time to the segment's end (to where the car stopped, if it
        stopped short) [s]
    end_speed_sq : the integrated ``v^2`` at the segment's end [m^2 s^-2]; negative when
        the car stopped short of it (the ``v^2`` it would need, extrapolated linearly)
    kinetic_deficit_j : ``M_e (v_plan^2 - v_end^2) / 2``: the wheel work the plan's forces
        fail to do over each segment (negative: they do too much) [J]
    energy_j : battery energy at the plan points: the integrated battery power, plus what
        the kinetic deficit would draw (through the drive efficiency, or the regeneration
        it would forgo), never above ``max_soc`` [J]
    throughput_j : sum of each segment's |battery energy change| [J]
    battery_loss_j : the pack's R I^2 integrated over the segments (0 without losses) [J]
    wheel_work_j : sum over segments of (|F| + D + R + |W_x|) ds at the plan's forces and
        speeds, the scale of the work error [J]
    """

    start_m: np.ndarray
    length_m: np.ndarray
    plan_time_s: np.ndarray
    time_s: np.ndarray
    end_speed_sq: np.ndarray
    kinetic_deficit_j: np.ndarray
    energy_j: np.ndarray
    throughput_j: float
    wheel_work_j: float
    battery_loss_j: float = 0.0

    @property
    def total_time_s(self) -> float:
        return float(np.sum(self.time_s))

    @property
    def final_energy_j(self) -> float:
        return float(self.energy_j[-1])

    @property
    def work_error(self) -> float:
        """Sum of |kinetic deficit| over the wheel work [-]."""
        return float(np.sum(np.abs(self.kinetic_deficit_j)) / max(self.wheel_work_j, 1e-9))

    @property
    def force_residual_n(self) -> np.ndarray:
        """Per segment, the constant force missing from the plan's to reach its end speed [N]."""
        return self.kinetic_deficit_j / self.length_m


def plan_has_interval_controls(plan) -> bool:
    """True when the plan's forces are constant over each interval (trapezoidal).

    Such a plan carries ``node_wheel_force_n`` (the node's mean of its two intervals'
    forces); each node's drive, regeneration and brake force is that of the interval it
    starts.  Otherwise (Hermite-Simpson, midpoints interleaved) the forces are node
    values, linear in distance in between.
    """
    return getattr(plan, "node_wheel_force_n", None) is not None


def drive_forward(plan, scenario, route, rtol: float = ODE_RTOL, initial_energy_j: float | None = None) -> ForwardRun:
    """Integrate eq. 2.18 in time from the plan's forces, each segment from the plan's speed.

    ``M_e dV/dt = F - D(V) - R(V, alpha) - W sin(alpha(s))`` and ``ds/dt = V``, with the
    interval's force ``F`` held (trapezoidal: the interval's controls; Hermite-Simpson: the
    Simpson mean of its node and midpoint controls), with
    ``sin(alpha) = dz/ds`` of the route's own elevation (``route.elevation_at``, linear
    between the route's points, so its slope is exact and piecewise constant), the forces
    from :func:`planner.physics.road_load` (still air), and the battery's traction power
    ``F_d V / eta_d - F_r V eta_r`` integrated alongside; the bus (``aux - solar``, a
    constant sun) adds its power times the integrated time.  Where the battery could fill
    inside a segment, its power is sampled along the segment's motion and the charge
    clipped at the ceiling at every sample, as a full battery refuses it (the chemical
    power with the car's losses).  All segments are integrated
    at once (one ``solve_ivp`` call over a vector state, DOP853) for the longest segment's
    time and more, and each segment's arrival at its end is found on the dense output.

    Why per segment: a force held from the plan does not reproduce the node speeds
    exactly (the transcription's quadrature of drag and rolling resistance differs from
    the integral), so a single forward run over the race drifts away from the profile and
    then measures its own drift.  Started at each segment's planned speed, the run
    measures each segment's local error, which shrinks with the mesh: the time taken, and
    the end speed, expressed as the wheel work missing (``kinetic_deficit_j``).

    A car that stops inside a segment (a braking force held too long, a climb too steep
    for the force) stops there; a car at rest does not roll back.

    Parameters
    ----------
    plan : :class:`planner.plan.Plan` or an object with its node arrays
    scenario : the scenario solved (constant sun, still air)
    route : the :class:`planner.route.Route` solved
    rtol : relative tolerance of the integration [-]
    initial_energy_j : battery energy at the first node [J]; ``initial_soc`` of the
        capacity when None (a phase of a race in days starts where the plan says)

    Returns
    -------
    :class:`ForwardRun`
    """
    from scipy.integrate import solve_ivp

    car, battery = scenario.car, scenario.battery
    assert scenario.environment.wind_speed_mps == 0.0 and scenario.environment.wind_file is None, (
        "the test check assumes still air"
    )
    solar = solar_power_of(scenario)
    s = np.asarray(plan.distance_m, dtype=float)
    v = np.asarray(plan.speed_mps, dtype=float)
    clock = np.asarray(plan.time_s, dtype=float)
    forces = [np.asarray(getattr(plan, name), dtype=float) for name in ("drive_force_n", "regen_force_n", "brake_force_n")]
    if plan_has_interval_controls(plan):
        # each node carries the force of the interval it starts: constant over it
        drive, regen, brake = (f[:-1] for f in forces)
    else:
        # nodes and interval midpoints interleaved: each interval holds the Simpson mean
        # of its node, midpoint and next node forces, the work the collocation counts.
        # (Read as a quadratic in distance, the node and midpoint forces may ring,
        # alternating about that mean where the collocation conditions cannot see it:
        # +-7 N about 37 N at a 60 km/h cruise, which driven as given costs 6e-4 in time.)
        drive, regen, brake = ((f[:-1:2] + 4.0 * f[1::2] + f[2::2]) / 6.0 for f in forces)
        s, v, clock = s[::2], v[::2], clock[::2]
    net_wheel = drive - regen - brake
    regen_efficiency = car.regen_efficiency
    start, length = s[:-1], np.diff(s)
    n = length.size
    plan_dt = np.diff(clock)
    mass_e = car.effective_mass_kg
    weight = car.mass_kg * physics.STANDARD_GRAVITY

    # The route's own elevation (linear between its points).  Its slope jumps at every
    # route point, a discontinuity in dV/dt that would cost the integrator thousands of
    # tiny steps; eq. 2.18 is integrated in the equivalent form of the work-energy
    # theorem instead (eq. 2.18 times V, with W sin(alpha) V = W dz/dt exactly):
    # d/dt (M_e V^2 / 2 + W z(s)) = (F - D - R) V, whose right-hand side is continuous.
    # Rolling resistance's normal force W cos(alpha) takes the route's continuous grade
    # (route.grade_at): its cos(alpha) differs from the exact one by about g dg, some
    # 1e-5 of R.
    def elevation_rise(x, origin=start):
        return route.elevation_at(origin + x) - route.elevation_at(origin)

    def loads(position, speed):
        drag, rolling, _ = physics.road_load(
            speed,
            physics.climb_angle(route.grade_at(position)),
            mass=car.mass_kg,
            drag_area=car.drag_area_m2,
            lift_area=car.lift_area_m2,
            mu1=car.mu1,
            mu2=car.mu2_s_per_m,
            density=scenario.environment.density,
        )
        return drag, rolling

    def speed_of(x, mechanical, origin=start):
        kinetic = mechanical - weight * elevation_rise(x, origin)
        return np.sqrt(np.maximum(2.0 * kinetic / mass_e, 0.0))

    def terminal_of(speed, drive_n, regen_n):
        """The battery's terminal power with the car's losses [W], bus included."""
        return traction_power(scenario, speed, drive_n, regen_n) + car.aux_power_w - sun_power(scenario, solar, speed)

    losses = has_losses(scenario)
    if losses:
        # each segment's open-circuit voltage from the plan's energy at its start
        plan_energy = np.asarray(plan.energy_j, dtype=float)
        if not plan_has_interval_controls(plan):
            plan_energy = plan_energy[::2]
    blocks = 4 if losses else 3

    def rates(_, y):
        x, mechanical = y[:n], y[n : 2 * n]
        speed = speed_of(x, mechanical)
        drag, rolling = loads(start + x, speed)
        if losses:
            # the battery's chemical power, bus included: each segment from the plan's energy
            terminal = terminal_of(speed, drive, regen)
            soc = (plan_energy[:-1] + y[2 * n : 3 * n]) / battery.capacity_j
            chemical = chemical_power(scenario, terminal, soc)
            return np.concatenate([speed, (net_wheel - drag - rolling) * speed, -chemical, chemical - terminal])
        traction = physics.battery_power(
            drive, regen, speed, drive_efficiency=car.drive_efficiency,
            regen_efficiency=regen_efficiency, aux_power=0.0, solar_power=0.0,
        )
        return np.concatenate([speed, (net_wheel - drag - rolling) * speed, -traction])

    def net_force_at_rest(x):
        """F - D - R - W sin(alpha) [N] at rest at x, on the slope of the route's elevation there."""
        drag, rolling = loads(start + x, np.zeros(n))
        ahead, behind = x + 1e-3, np.maximum(x - 1e-3, 0.0)
        rise = (elevation_rise(ahead) - elevation_rise(behind)) / (ahead - behind)
        return net_wheel - drag - rolling - weight * rise

    # A segment that starts at rest (a standing start, a start after a stop) has V = 0
    # and no kinetic energy, where the energy form stands still: it starts at a small
    # time delta with the motion of the net force at rest, x = a delta^2 / 2, V = a delta
    # (its error is of order delta^3), and delta is added to its time.
    at_rest = v[:-1] <= 0.0
    pull = np.where(at_rest, np.maximum(net_force_at_rest(np.zeros(n)) / mass_e, 0.0), 0.0)
    delta = np.where(pull > 0.0, 1e-4, 0.0)
    x0 = 0.5 * pull * delta**2
    v0 = np.where(at_rest, pull * delta, v[:-1])
    y0_mechanical = 0.5 * mass_e * v0**2 + weight * elevation_rise(x0)
    horizon = 2.0 * float(np.max(plan_dt)) + 1.0
    y0 = np.concatenate([x0, y0_mechanical] + [np.zeros(n)] * (blocks - 2))
    scale_energy = np.maximum(0.5 * mass_e * np.max(v) ** 2 + weight * np.ptp(route.elevation_m), 1.0)
    atol = np.concatenate([np.full(n, 1e-7)] + [np.full(n, ODE_ATOL * scale_energy)] * (blocks - 1))
    run = solve_ivp(rates, (0.0, horizon), y0, method="DOP853", rtol=rtol, atol=atol, dense_output=True)
    assert run.status == 0, f"the time-domain integration failed: {run.message}"
    grid = np.linspace(0.0, horizon, 801)
    on_grid = run.sol(grid)
    beyond = on_grid[:n] >= length[:, None]
    arrived = beyond.any(axis=1)

    def own_state(times):
        """Each segment's own (x, mechanical energy, traction energy) at its own time, in
        blocks (the dense output gives every segment's state at every time asked)."""
        out = np.empty((blocks, n))
        for block in range(0, n, 256):
            cols = np.arange(block, min(block + 256, n))
            state = run.sol(times[cols])
            for i in range(blocks):
                out[i, cols] = state[i * n + cols, np.arange(cols.size)]
        return out

    # arrival: the first grid time past the end, then Newton's method on x(t) = length
    first = np.argmax(beyond, axis=1)
    tau = np.where(arrived, grid[np.maximum(first, 1)], horizon)
    for _ in range(6):
        x, mechanical = own_state(tau)[:2]
        step = np.where(arrived, (x - length) / np.maximum(speed_of(x, mechanical), 1e-9), 0.0)
        tau = np.clip(tau - step, 0.0, horizon)
        if np.max(np.abs(step)) <= 1e-12 * horizon:
            break
    x, mechanical, traction_energy = own_state(tau)[:3]
    battery_loss = own_state(tau)[3] if losses else np.zeros(n)
    end_speed_sq = np.where(arrived, speed_of(length, mechanical) ** 2, 0.0)
    for k in np.flatnonzero(~arrived):
        # stopped short (or too slow): when it stopped, and the v^2 it would have needed
        # at the end, extrapolated with the deceleration at the stop
        low, high = 0.0, horizon
        for _ in range(60):
            middle = 0.5 * (low + high)
            y = run.sol(middle)
            moving = speed_of(np.full(n, y[k]), np.full(n, y[n + k]))[k] > 1e-6
            low, high = (middle, high) if moving else (low, middle)
        tau[k] = high
        stop = run.sol(high)
        x[k], traction_energy[k] = stop[k], stop[2 * n + k]
        if losses:
            battery_loss[k] = stop[3 * n + k]
        net = net_force_at_rest(np.full(n, x[k]))[k]
        end_speed_sq[k] = 2.0 * min(float(net), -1e-9) / mass_e * (length[k] - x[k])
    tau = tau + delta
    deficit = 0.5 * mass_e * (v[1:] ** 2 - end_speed_sq)

    # what the deficit would draw from the battery: more (less) drive where the segment
    # drives, less (more) regeneration where it regenerates, nothing where the friction
    # brake takes it or an excess is braked away
    drives = (drive > 0.0) | ((deficit > 0.0) & (regen <= 0.0) & (brake <= 0.0))
    if losses:
        # the deficit's marginal cost through the motor taken as 1 (a small correction)
        correction = np.where(drives, deficit, np.where(regen > 0.0, deficit, 0.0))
        change = traction_energy - correction
    else:
        correction = np.where(drives, deficit / car.drive_efficiency, np.where(regen > 0.0, deficit * regen_efficiency, 0.0))
        bus = (car.aux_power_w - solar) * tau
        change = traction_energy - correction - bus
    energy = np.empty(n + 1)
    energy[0] = battery.initial_soc * battery.capacity_j if initial_energy_j is None else initial_energy_j
    ceiling = battery.max_soc * battery.capacity_j

    def spilled_inside(k, start_energy):
        """What a full battery refuses inside segment k [J]: its power sampled on the
        segment's own motion and the charge clipped at the ceiling at every sample (a
        launch from rest in strong sun charges, then draws; node to node the two cancel)."""
        times = np.linspace(0.0, tau[k] - delta[k], SPILL_SAMPLES)
        state = run.sol(times)
        speed = speed_of(state[k], state[n + k], origin=start[k])
        if losses:
            terminal = terminal_of(speed, drive[k], regen[k])
            rate = lambda j, energy_j: chemical_power(scenario, terminal[j], energy_j / battery.capacity_j)
        else:
            power = physics.battery_power(
                drive[k], regen[k], speed, drive_efficiency=car.drive_efficiency,
                regen_efficiency=regen_efficiency, aux_power=car.aux_power_w, solar_power=solar,
            )
            rate = lambda j, energy_j: power[j]
        free = held = start_energy
        for j, dt in enumerate(np.diff(times)):
            free_step = -0.5 * (rate(j, free) + rate(j + 1, free)) * dt
            held_step = -0.5 * (rate(j, held) + rate(j + 1, held)) * dt
            free += free_step
            held = min(held + held_step, max(ceiling, held))
        return max(free - held, 0.0)

    # most the battery could gain inside a segment: the sun less the aux load, no traction
    # (with losses, the array at rest or at the top speed, where its cells are coolest)
    most_sun = max(float(sun_power(scenario, solar, 0.0)), float(sun_power(scenario, solar, float(np.max(v))))) if losses else solar
    reach = np.maximum(most_sun - car.aux_power_w, 0.0) * tau
    for k in range(n):
        spill = spilled_inside(k, energy[k]) if energy[k] + reach[k] > ceiling else 0.0
        energy[k + 1] = min(energy[k] + change[k] - spill, max(ceiling, energy[k]))

    drag, rolling = loads(start + 0.5 * length, 0.5 * (v[:-1] + v[1:]))
    along = weight * np.diff(route.elevation_at(s)) / length
    force_sum = drive + regen + brake
    wheel_work = float(np.sum((force_sum + np.abs(drag) + rolling + np.abs(along)) * length))
    throughput = float(np.sum(np.abs(change)))
    return ForwardRun(start, length, plan_dt, tau, end_speed_sq, deficit, energy, throughput, wheel_work,
                      float(np.sum(battery_loss)))


def assert_consistent(
    plan,
    scenario,
    route,
    time_tolerance: float = CONSISTENCY_TOLERANCE,
    energy_tolerance: float = CONSISTENCY_TOLERANCE,
    work_tolerance: float = WORK_TOLERANCE,
) -> dict:
    """Assert that a plan is what its own forces give when driven on the route.

    The plan's forces are driven forward in time segment by segment
    (:func:`drive_forward`, eq. 2.18 with scipy on the route's elevation); asserted:

    - time: the segments' integrated times add up to the plan's arrival time within
      ``time_tolerance`` of it.  Catches a wrong time-per-interval formula (e.g. ds / v_a
      instead of 2 ds / (v_a + v_b)), a clock that skips stops, a missing ``M_e``;
    - work: the wheel work the plan's forces fail to do (or do in excess) to reach the
      plan's speeds, summed in absolute value, within ``work_tolerance`` of the wheel
      work.  Catches any error in the force balance of the transcription: a wrong sign
      on gravity, drag counted twice or not at all, a wrong effective mass, a missing
      rolling term, forces read from the wrong interval;
    - energy: the battery at the finish, integrated (plus what the missing work would
      draw), within ``energy_tolerance`` of the energy throughput.  Catches a wrong
      efficiency, a wrong sign on regeneration, solar or aux counted wrongly, a battery
      that overfills above ``max_soc``;

    and on the plan itself: speed limits (+1e-6 m/s), the motor's force and power (1e-6
    relative), the state of charge above ``min_soc`` (-1e-6) at the nodes and
    ``final_soc`` at the finish, the boundary speeds, and no node that both drives and
    brakes (the smaller of the two at most 1e-3 of the largest drive force).

    Returns
    -------
    dict with the measured ``time_error``, ``energy_error`` and ``work_error`` [-], the
    largest ``force_residual_n`` [N], the forward ``run`` and its ``throughput_wh``
    """
    car, battery, race = scenario.car, scenario.battery, scenario.race
    assert not race.driving_window and not race.control_stops, "one stretch only"
    s = np.asarray(plan.distance_m, dtype=float)
    v = np.asarray(plan.speed_mps, dtype=float)
    drive = np.asarray(plan.drive_force_n, dtype=float)
    braking = np.asarray(plan.regen_force_n, dtype=float) + np.asarray(plan.brake_force_n, dtype=float)
    energy = np.asarray(plan.energy_j, dtype=float)
    capacity = battery.capacity_j

    assert s[0] == 0.0 and abs(s[-1] - route.length_m) <= 1e-6 * route.length_m, "the plan covers the route"
    assert np.all(np.diff(s) > 0.0), "node distances strictly increase"
    assert np.all(np.isfinite(v)) and np.all(v >= 0.0), "speeds are finite and non-negative"

    run = drive_forward(plan, scenario, route)
    plan_time = float(plan.time_s[-1] - plan.time_s[0])
    time_error = abs(run.total_time_s - plan_time) / plan_time
    energy_error = abs(run.final_energy_j - energy[-1]) / max(run.throughput_j, 1e-9)
    work_error = run.work_error
    residual = float(np.max(np.abs(run.force_residual_n)))
    measured = (f"time {time_error:.2e}, energy {energy_error:.2e}, work {work_error:.2e}, "
                f"largest force residual {residual:.3f} N")
    print(f"\nforward check: {measured}")
    assert time_error <= time_tolerance, (
        f"driven forward, the plan's forces arrive in {run.total_time_s:.3f} s against its {plan_time:.3f} s ({measured})"
    )
    assert work_error <= work_tolerance, (
        f"driven forward, the plan's forces miss its speeds by {work_error:.3%} of the wheel work ({measured})"
    )
    assert energy_error <= energy_tolerance, (
        f"driven forward, the battery ends at {run.final_energy_j / J_PER_WH:.3f} Wh against the plan's "
        f"{energy[-1] / J_PER_WH:.3f} Wh, {energy_error:.3%} of the {run.throughput_j / J_PER_WH:.1f} Wh throughput ({measured})"
    )
    assert abs(energy[0] - battery.initial_soc * capacity) <= 1e-6 * capacity, "the plan starts at initial_soc"
    floor = battery.min_soc * capacity - energy_tolerance * run.throughput_j
    assert np.min(run.energy_j) >= floor, (
        f"driven forward, the battery reaches {np.min(run.energy_j) / J_PER_WH:.3f} Wh at a node, below min_soc {battery.min_soc}"
    )
    ceiling = battery.max_soc * capacity * (1.0 + SOC_TOLERANCE)
    assert np.max(energy) <= ceiling, f"the plan's battery rises to {np.max(energy) / J_PER_WH:.3f} Wh, above max_soc"

    caps = node_speed_caps(route, s, race.max_speed_kph)
    worst = int(np.argmax(v - caps))
    assert v[worst] <= caps[worst] + SPEED_TOLERANCE, (
        f"speed {v[worst]:.6f} m/s above the limit {caps[worst]:.6f} m/s at {s[worst]:.1f} m"
    )
    force_cap = car.max_drive_force_n * (1.0 + LIMIT_RELATIVE_TOLERANCE)
    assert np.max(drive) <= force_cap, f"drive force {np.max(drive):.4f} N above {car.max_drive_force_n} N"
    power_cap = car.max_drive_power_w * (1.0 + LIMIT_RELATIVE_TOLERANCE)
    assert np.max(drive * v) <= power_cap, (
        f"drive power {np.max(drive * v):.4f} W above {car.max_drive_power_w} W"
    )
    soc = energy / capacity
    assert np.min(soc) >= battery.min_soc - SOC_TOLERANCE, f"SOC {np.min(soc):.8f} below {battery.min_soc}"
    assert soc[-1] >= battery.final_soc - SOC_TOLERANCE, f"final SOC {soc[-1]:.8f} below {battery.final_soc}"

    overlap = np.minimum(drive, braking)
    worst = int(np.argmax(overlap))
    assert overlap[worst] <= OVERLAP_SHARE * car.max_drive_force_n, (
        f"node {worst} at {s[worst]:.1f} m drives with {drive[worst]:.3f} N and brakes with "
        f"{braking[worst]:.3f} N at once"
    )

    if race.initial_speed_kph != "free":
        assert abs(v[0] - min(float(race.initial_speed_kph) * KPH, caps[0])) <= SPEED_TOLERANCE, "initial speed"
    if race.final_speed_kph == "initial":
        assert abs(v[-1] - v[0]) <= 1e-6 * max(v[0], 1.0), "final speed equals the initial one"
    elif race.final_speed_kph != "free":
        assert abs(v[-1] - min(float(race.final_speed_kph) * KPH, caps[-1])) <= SPEED_TOLERANCE, "final speed"
    return {
        "time_error": time_error,
        "energy_error": energy_error,
        "work_error": work_error,
        "force_residual_n": residual,
        "run": run,
        "throughput_wh": run.throughput_j / J_PER_WH,
    }


# --------------------------------------------------------------------------------------
# Reading the command line's output
# --------------------------------------------------------------------------------------
#: The columns INTERFACE.md requires in profile.csv.
PROFILE_COLUMNS = (
    "distance_m",
    "time_s",
    "speed_mps",
    "soc",
    "battery_energy_wh",
    "elevation_m",
    "drive_force_n",
    "battery_power_w",
    "solar_power_w",
)
#: The keys INTERFACE.md requires in summary.json.
SUMMARY_KEYS = (
    "status",
    "total_time_s",
    "driving_time_s",
    "final_soc",
    "final_battery_energy_wh",
    "solve_time_s",
    "iterations",
    "nodes",
)


#: The columns of ``profile.csv`` that are text (the local clock, ISO 8601).
TEXT_COLUMNS = ("clock_local",)


def read_profile(path) -> dict[str, np.ndarray]:
    """The columns of a ``profile.csv`` as float arrays (text columns as strings), by header name."""
    with open(Path(path), newline="") as stream:
        rows = list(csv.reader(stream))
    header, body = rows[0], rows[1:]
    return {name: np.array([row[i] if name in TEXT_COLUMNS else float(row[i]) for row in body])
            for i, name in enumerate(header)}


def plan_from_profile(columns: dict[str, np.ndarray], interval_controls: bool | None = None):
    """A plan-like object from ``profile.csv`` columns, for :func:`assert_consistent`.

    The motor's and the brakes' forces are read from ``motor_drive_force_n``,
    ``regen_force_n`` and ``brake_force_n`` where the file has them (each node carrying the
    force of the interval it starts, for interval controls); otherwise the signed
    ``drive_force_n`` of INTERFACE.md gives the drive (positive part) and the braking
    (negative part, all of it friction).  ``interval_controls`` (trapezoidal) is told, or
    seen where the signed node force (the mean of a node's two intervals) differs from the
    interval forces.
    """
    signed = columns["drive_force_n"]
    if "motor_drive_force_n" in columns:
        drive = columns["motor_drive_force_n"]
        regen = columns.get("regen_force_n", np.zeros_like(signed))
        brake = columns.get("brake_force_n", np.zeros_like(signed))
        if interval_controls is None:
            interval_controls = not np.allclose(drive - regen - brake, signed, rtol=0.0, atol=1e-3)
    else:
        braking = np.maximum(-signed, 0.0)
        drive, regen, brake = np.maximum(signed, 0.0), np.zeros_like(signed), braking
        interval_controls = bool(interval_controls)
    return SimpleNamespace(
        distance_m=columns["distance_m"],
        speed_mps=columns["speed_mps"],
        time_s=columns["time_s"],
        energy_j=columns["battery_energy_wh"] * J_PER_WH,
        drive_force_n=drive,
        regen_force_n=regen,
        brake_force_n=brake,
        node_wheel_force_n=signed if interval_controls else None,
    )
