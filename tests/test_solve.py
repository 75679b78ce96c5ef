"""Regression tests of the minimum-time solver against references written independently.

Every plan solved here is also checked independently: its own wheel forces driven forward
in time through eq. 2.18 with scipy on the route's elevation (:func:`helpers.assert_consistent`),
at the tolerance each test's plans measure.  The references:

1. flat road, constant sun, energy-limited, same speed at both ends: one constant speed,
   the root of the energy balance (scipy ``brentq``);
2. standing start under the force and power limits with energy to spare: a time-domain
   ODE (scipy ``solve_ivp``);
3. speed-limit steps with energy to spare: an exact forward-backward pass in ``v^2``;
4. energy-limited hills with regeneration: better than every constant speed that meets
   the same budget, and regenerating on descents; a road of bumps shorter than the step
   against its resolved arrival (a known limit, strict xfail);
5. mesh convergence of both transcriptions;
6. a battery far too small: InfeasibleError with the energy missing;
7. the dynamic-programming global optimum (:mod:`planner.dp`) on the same mesh, the NLP
   started from a cruise;
8. never driving and braking at once where energy is plentiful.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from helpers import (
    J_PER_WH,
    KPH,
    assert_consistent,
    make_scenario,
    node_speed_caps,
    reintegrate,
)
from planner import physics
from planner.errors import InfeasibleError, SolverFailure
from planner.route import Route
from planner.solver import SolveOptions, load_route_for, solve
from planner.scenario import load_scenario

TRANSCRIPTIONS = ("trapezoidal", "hermite-simpson")
ROUTES_DIR = Path(__file__).resolve().parents[1] / "routes"

#: A battery so large that energy never limits [Wh].
UNLIMITED_WH = 1e6


# --------------------------------------------------------------------------------------
# Small helpers of the references
# --------------------------------------------------------------------------------------
def level_load(scenario, speed):
    """D + R on level road [N] at ``speed`` [m s^-1] (planner.physics, still air)."""
    car = scenario.car
    drag, rolling, _ = physics.road_load(
        speed,
        0.0,
        mass=car.mass_kg,
        drag_area=car.drag_area_m2,
        lift_area=car.lift_area_m2,
        mu1=car.mu1,
        mu2=car.mu2_s_per_m,
        density=scenario.environment.density,
    )
    return drag + rolling


def largest_drive_force(scenario, speed):
    """min(F_max, P_max / v) [N] at ``speed`` [m s^-1]."""
    car = scenario.car
    return min(car.max_drive_force_n, car.max_drive_power_w / max(speed, 1e-12))


def flat_route(length_m, speed_limit_kph=None, points=None):
    """A level road at 100 m elevation, optionally with speed-limit steps."""
    distance = np.asarray(points if points is not None else [0.0, length_m], dtype=float)
    return Route.from_arrays(distance, np.full(distance.size, 100.0), speed_limit_kph=speed_limit_kph)


def sine_hills(length_m, spacing_m, components, base_m=200.0):
    """A route of summed sines: ``components`` = [(amplitude m, wavelength m, phase rad)]."""
    s = np.arange(0.0, length_m + 0.5 * spacing_m, spacing_m)
    z = base_m + sum(a * np.sin(2.0 * np.pi * s / w + p) for a, w, p in components)
    return Route.from_arrays(s, z)


# --------------------------------------------------------------------------------------
# 1. Flat road, constant sun, energy-limited: one constant speed
# --------------------------------------------------------------------------------------
def cruise_energy_j(scenario, speed, length_m):
    """Battery energy of driving ``length_m`` on level road at a constant ``speed`` [J]."""
    car = scenario.car
    traction = level_load(scenario, speed) * length_m / car.drive_efficiency
    bus = (car.aux_power_w - scenario.solar.power_w) * length_m / speed
    return traction + bus


def energy_balance_speed(scenario, length_m, budget_j):
    """The constant speed whose energy equals the budget [m s^-1] (brentq)."""
    return brentq(lambda v: cruise_energy_j(scenario, v, length_m) - budget_j, 1.0, 60.0, xtol=1e-12, rtol=1e-14)


@pytest.mark.parametrize("transcription", TRANSCRIPTIONS)
@pytest.mark.parametrize("ends", ["laps", "fixed 60 km/h"])
def test_flat_energy_limited_optimum_is_the_energy_balance_speed(transcription, ends):
    length = 20_000.0
    route = flat_route(length)
    car = {"aux_power_w": 30.0}
    solar = {"model": "constant", "power_w": 500.0}
    if ends == "laps":
        race = {"initial_speed_kph": "free", "final_speed_kph": "initial", "max_speed_kph": 130}
        capacity_wh = 300.0
    else:
        # the budget that a constant 60 km/h spends exactly, so 60 km/h at both ends is
        # the constant speed itself
        race = {"initial_speed_kph": 60.0, "final_speed_kph": 60.0, "max_speed_kph": 130}
        probe = make_scenario(car=car, solar=solar)
        capacity_wh = cruise_energy_j(probe, 60.0 * KPH, length) / J_PER_WH
    scenario = make_scenario(
        car=car,
        solar=solar,
        battery={"capacity_wh": capacity_wh, "initial_soc": 1.0, "final_soc": 0.0},
        race=race,
        solver={"transcription": transcription},
    )
    budget = scenario.battery.capacity_j
    expected_speed = energy_balance_speed(scenario, length, budget)
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=1000.0, global_guess=False))
    # a cruise: both transcriptions are exact up to IPOPT's tolerance (measured at most
    # 8.5e-7 in energy, 6.2e-8 in time, 1.2e-7 in work)
    assert_consistent(plan, scenario, route, time_tolerance=1e-5, energy_tolerance=1e-5, work_tolerance=1e-5)

    expected_time = length / expected_speed
    print(f"\n{transcription}, {ends}: plan {plan.total_time_s:.4f} s, energy balance {expected_time:.4f} s "
          f"({(plan.total_time_s - expected_time) / expected_time:+.2e}); speeds within "
          f"{np.max(np.abs(plan.speed_mps - expected_speed)) / expected_speed:.2e} of {expected_speed * 3.6:.4f} km/h")
    assert abs(plan.total_time_s - expected_time) / expected_time <= 5e-4
    assert np.max(np.abs(plan.speed_mps - expected_speed)) / expected_speed <= 5e-4
    # the budget binds: the battery is empty at the finish
    assert plan.energy_j[-1] <= 1e-4 * budget


# --------------------------------------------------------------------------------------
# 2. Standing start under force and power limits, energy to spare
# --------------------------------------------------------------------------------------
def standing_start_time_s(scenario, length_m, cap_mps):
    """Arrival time [s] of full acceleration from rest, then cruise at ``cap_mps``.

    ``M_e dv/dt = min(F_max, P_max / v) - D - R`` and ``dx/dt = v`` integrated in time
    (scipy ``solve_ivp``) until the car reaches the cap or the finish.
    """
    mass = scenario.car.effective_mass_kg

    def rates(_, state):
        _, v = state
        return [v, (largest_drive_force(scenario, v) - level_load(scenario, v)) / mass]

    def at_cap(_, state):
        return state[1] - cap_mps

    def at_finish(_, state):
        return state[0] - length_m

    at_cap.terminal = at_finish.terminal = True
    at_cap.direction = 1.0
    run = solve_ivp(rates, (0.0, 1e5), [0.0, 0.0], events=[at_cap, at_finish], rtol=1e-10, atol=1e-10, max_step=0.5)
    if run.t_events[1].size:
        return float(run.t_events[1][0])
    t_cap, x_cap = float(run.t_events[0][0]), float(run.y_events[0][0][0])
    return t_cap + (length_m - x_cap) / cap_mps


#: What each transcription achieves on the standing start at 250 m steps (refined), with
#: a margin of about 2x: measured +5.2e-4 (trapezoidal: the power limit's corner inside an
#: interval) and -3e-6 (Hermite-Simpson) [-].
STANDING_START_TOLERANCE = {"trapezoidal": 1e-3, "hermite-simpson": 3e-5}


@pytest.mark.parametrize("transcription", TRANSCRIPTIONS)
def test_standing_start_matches_time_domain_integration(transcription):
    length, cap_kph = 5_000.0, 100.0
    route = flat_route(length)
    scenario = make_scenario(
        battery={"capacity_wh": UNLIMITED_WH},
        solar={"power_w": 0.0},
        race={"initial_speed_kph": 0.0, "final_speed_kph": "free", "max_speed_kph": cap_kph},
        solver={"transcription": transcription},
    )
    expected = standing_start_time_s(scenario, length, cap_kph * KPH)
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=250.0, global_guess=False))
    # forward check: trapezoidal measured 1.4e-6 (time), 1.2e-6 (energy), 7e-7 (work);
    # Hermite-Simpson 4.6e-4, 2.7e-4, 1.6e-4 (its first interval from rest holds the
    # Simpson mean of forces that change fast there), so it keeps the default 1e-3
    tight = {"trapezoidal": 1e-4, "hermite-simpson": 1e-3}[transcription]
    assert_consistent(plan, scenario, route, time_tolerance=tight, energy_tolerance=tight, work_tolerance=tight)
    difference = (plan.total_time_s - expected) / expected
    print(f"\n{transcription}: plan {plan.total_time_s:.4f} s, ODE {expected:.4f} s, {difference:+.4%}")
    assert abs(difference) <= STANDING_START_TOLERANCE[transcription]
    # the car reaches the cap and cruises there to the finish (to the solver's own accuracy:
    # a free final speed at an active bound carries almost no weight in the objective, and
    # IPOPT stops within about 1e-7 of it relative, 3e-6 m/s here)
    assert abs(plan.speed_mps[-1] - cap_kph * KPH) <= 1e-6 * cap_kph


# --------------------------------------------------------------------------------------
# 3. Speed limits stepping up and down, energy to spare
# --------------------------------------------------------------------------------------
def forward_backward_time_s(scenario, route, step_m=0.5):
    """Least time [s] over a level road with speed limits: exact v^2 forward-backward pass.

    Forward, the car accelerates as hard as ``min(F_max, P_max / v)`` allows; backward,
    it brakes with every brake it has; the speed limits cap both (the lower limit at a
    change point).  ``d(v^2)/ds = 2 a`` is stepped by Heun's rule on a ``step_m`` grid and
    the time integrated exactly for constant acceleration per step.
    """
    car = scenario.car
    mass = car.effective_mass_kg
    regen = car.max_regen_force_n if car.regen_efficiency > 0.0 else 0.0
    s = np.linspace(0.0, route.length_m, int(round(route.length_m / step_m)) + 1)
    h = s[1] - s[0]
    cap2 = node_speed_caps(route, s, scenario.race.max_speed_kph) ** 2

    def speed_up(b):
        v = math.sqrt(max(b, 0.0))
        return 2.0 * (largest_drive_force(scenario, v) - level_load(scenario, v)) / mass

    def slow_down(b):
        v = math.sqrt(max(b, 0.0))
        return 2.0 * (car.max_brake_force_n + regen + level_load(scenario, v)) / mass

    b = np.empty_like(s)
    b[0] = 0.0
    for i in range(s.size - 1):
        k1 = speed_up(b[i])
        k2 = speed_up(b[i] + h * k1)
        b[i + 1] = min(b[i] + 0.5 * h * (k1 + k2), cap2[i + 1])
    for i in range(s.size - 2, -1, -1):
        k1 = slow_down(b[i + 1])
        k2 = slow_down(b[i + 1] + h * k1)
        b[i] = min(b[i], b[i + 1] + 0.5 * h * (k1 + k2))
    v = np.sqrt(b)
    return float(np.sum(2.0 * h / (v[1:] + v[:-1])))


#: What each transcription achieves against the forward-backward pass at 250 m steps
#: (refined): measured +8.1e-4 (trapezoidal) and +2.9e-4 (Hermite-Simpson), the corners
#: where full power or full braking meets a limit falling inside intervals [-].
SPEED_LIMIT_TOLERANCE = {"trapezoidal": 1.5e-3, "hermite-simpson": 6e-4}
SPEED_LIMIT_ROUTE = {"points": [0.0, 3_000.0, 5_000.0, 8_000.0, 10_000.0], "limits": [80.0, 50.0, 100.0, 60.0, 60.0]}


@pytest.mark.parametrize(
    "transcription",
    [
        "trapezoidal",
        pytest.param(
            "hermite-simpson",
            marks=pytest.mark.slow,
        ),
    ],
)
def test_speed_limit_steps_match_forward_backward_pass(transcription):
    layout = SPEED_LIMIT_ROUTE
    route = flat_route(layout["points"][-1], layout["limits"], layout["points"])
    scenario = make_scenario(
        battery={"capacity_wh": UNLIMITED_WH},
        solar={"power_w": 0.0},
        race={"initial_speed_kph": 0.0, "final_speed_kph": "free", "max_speed_kph": 130.0},
        solver={"transcription": transcription},
    )
    expected = forward_backward_time_s(scenario, route)
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=250.0, global_guess=False))
    # forward check: measured at most 6.9e-5 (time), 4.8e-5 (energy), 4.4e-5 (work)
    assert_consistent(plan, scenario, route, time_tolerance=3e-4, energy_tolerance=3e-4, work_tolerance=3e-4)
    difference = (plan.total_time_s - expected) / expected
    print(f"\n{transcription}: plan {plan.total_time_s:.4f} s, forward-backward {expected:.4f} s, {difference:+.4%}")
    assert abs(difference) <= SPEED_LIMIT_TOLERANCE[transcription]
    # the car does brake for the 50 km/h and 60 km/h zones
    assert np.max(plan.brake_force_n + plan.regen_force_n) > 0.5 * scenario.car.max_brake_force_n


# --------------------------------------------------------------------------------------
# 4. Energy-limited hills with regeneration
# --------------------------------------------------------------------------------------
HILLS = [(30.0, 8_000.0, 0.0), (15.0, 5_000.0, 0.5)]
REGEN_CAR = {"regen_efficiency": 0.7, "max_regen_force_n": 300.0, "aux_power_w": 20.0}


def hilly_regen_scenario(transcription, race, battery=None):
    """The energy-limited scenario of the hill tests: 250 Wh, 800 W of sun, regeneration."""
    return make_scenario(
        car=REGEN_CAR,
        battery=battery or {"capacity_wh": 250.0, "initial_soc": 0.9, "min_soc": 0.0, "final_soc": 0.0},
        solar={"model": "constant", "power_w": 800.0},
        race=race,
        solver={"transcription": transcription},
    )


def constant_speed_is_admissible(scenario, route, speed):
    """Does driving the whole route at ``speed`` [m s^-1] meet the car's limits and the budget?"""
    car, battery = scenario.car, scenario.battery
    nodes = np.linspace(0.0, route.length_m, int(route.length_m / 50.0) + 1)
    run = reintegrate(nodes, np.full(nodes.size, speed), scenario, route)
    regen = car.max_regen_force_n if car.regen_efficiency > 0.0 else 0.0
    return (
        run.max_drive_force_n <= car.max_drive_force_n
        and run.max_drive_power_w <= car.max_drive_power_w
        and np.max(run.braking_force_n) <= car.max_brake_force_n + regen
        and np.min(run.energy_j) >= battery.min_soc * battery.capacity_j
        and run.final_energy_j >= battery.final_soc * battery.capacity_j
    )


def best_constant_speed(scenario, route, low=1.0, high=None, scan_step=0.05):
    """Highest admissible constant speed [m s^-1]: a scan, then bisection to 1e-6 m/s."""
    high = scenario.race.max_speed_kph * KPH if high is None else high
    speeds = np.arange(low, high + 1e-9, scan_step)
    admissible = [constant_speed_is_admissible(scenario, route, v) for v in speeds]
    assert any(admissible), "some constant speed finishes"
    best = int(np.flatnonzero(admissible)[-1])
    if best == speeds.size - 1:
        return float(speeds[-1])
    good, bad = float(speeds[best]), float(speeds[best + 1])
    while bad - good > 1e-6:
        middle = 0.5 * (good + bad)
        good, bad = (middle, bad) if constant_speed_is_admissible(scenario, route, middle) else (good, middle)
    return good


@pytest.mark.parametrize("transcription", TRANSCRIPTIONS)
def test_hilly_regen_plan_beats_every_constant_speed(transcription):
    route = sine_hills(20_000.0, 50.0, HILLS)
    scenario = hilly_regen_scenario(
        transcription, {"initial_speed_kph": "free", "final_speed_kph": "initial", "max_speed_kph": 100.0}
    )
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=100.0, global_guess=False))
    # forward check: measured at most 5.2e-5 (time), 3.9e-5 (energy), 1.0e-4 (work)
    assert_consistent(plan, scenario, route, time_tolerance=5e-4, energy_tolerance=5e-4, work_tolerance=5e-4)

    cruise = best_constant_speed(scenario, route)
    cruise_time = route.length_m / cruise
    gain = (cruise_time - plan.total_time_s) / cruise_time
    print(f"\n{transcription}: plan {plan.total_time_s:.3f} s, best constant {cruise * 3.6:.4f} km/h "
          f"in {cruise_time:.3f} s: {gain:.3%} faster")
    assert plan.total_time_s < cruise_time
    descending = plan.grade_rad < 0.0
    assert np.any(plan.regen_force_n[descending] > 1.0), "regeneration is used on a descent"


def test_hilly_regen_plan_at_step_250_passes_its_own_check():
    route = sine_hills(30_000.0, 50.0, [(30.0, 6_000.0, 0.0), (8.0, 2_000.0, 0.5)])
    scenario = hilly_regen_scenario(
        "trapezoidal",
        {"initial_speed_kph": "free", "final_speed_kph": "initial", "max_speed_kph": 110.0},
        battery={"capacity_wh": 500.0, "initial_soc": 0.9, "min_soc": 0.0, "final_soc": 0.0},
    )
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=250.0, global_guess=False))
    assert_consistent(plan, scenario, route)


def test_builtin_hilly_road_plan_holds_on_the_route_grade():
    scenario = load_scenario(ROUTES_DIR / "hilly_road.toml")
    route = load_route_for(scenario)
    plan = solve(scenario, route, SolveOptions(quiet=True, global_guess=False))
    assert_consistent(plan, scenario, route)


def bumpy_road_race():
    """20 km of a 30 m hill with 5 m bumps every 300 m (points every 25 m), no regeneration."""
    route = sine_hills(20_000.0, 25.0, [(30.0, 20_000.0, 0.0), (5.0, 300.0, 0.0)])
    scenario = make_scenario(
        car={"regen_efficiency": 0.0, "aux_power_w": 20.0},
        battery={"capacity_wh": 300.0, "initial_soc": 1.0, "final_soc": 0.0},
        solar={"model": "constant", "power_w": 800.0},
        race={"initial_speed_kph": 60.0, "final_speed_kph": "free", "max_speed_kph": 130.0},
    )
    return scenario, route


@pytest.fixture(scope="module")
def bumpy_road_reference_s() -> float:
    """The bumpy road's arrival on a mesh of 12.5 m, every bump resolved [s] (solved once
    per module; a fixture, so that its own check failing is an error, never an expected
    failure of the test below)."""
    scenario, route = bumpy_road_race()
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=12.5, refine=False, global_guess=False))
    assert_consistent(plan, scenario, route)
    return plan.total_time_s


def test_bumpy_road_reference_converges(bumpy_road_reference_s):
    """The reference of the next test is converged: 25 m and 12.5 m agree within 1e-4
    (measured 1.3e-5), and both pass the forward check.  Catches a reference that still
    moves with the mesh, which would make the comparison below meaningless."""
    scenario, route = bumpy_road_race()
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=25.0, refine=False, global_guess=False))
    assert_consistent(plan, scenario, route)
    reference = bumpy_road_reference_s
    assert abs(plan.total_time_s - reference) <= 1e-4 * reference


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "known limit: the check holds one force per interval and lets the kinetic energy absorb "
    "bumps shorter than the interval at no cost, so a 1 km mesh refined to about 800 nodes "
    "passes it 0.19 % early (measured 721.37 s against 722.73 s; the forward check finds "
    "0.15 % of the wheel work missing). NOTES, 'Speed: the ASC 2026 route in one stretch'."))
def test_plan_coarser_than_the_bumps_arrives_as_the_resolved_one(bumpy_road_reference_s):
    """Solved at 1 km steps with refinement, the bumpy road arrives within 0.1 % of the
    resolved reference and passes the forward check."""
    scenario, route = bumpy_road_race()
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=1000.0, global_guess=False))
    reference = bumpy_road_reference_s
    assert abs(plan.total_time_s - reference) <= 1e-3 * reference, (
        f"arrival {plan.total_time_s:.2f} s against the resolved {reference:.2f} s")
    assert_consistent(plan, scenario, route)


# --------------------------------------------------------------------------------------
# 5. Mesh convergence
# --------------------------------------------------------------------------------------
MESH_STEPS = (1000.0, 500.0, 250.0, 125.0)
#: Band of the observed order of the arrival time's convergence, per transcription.
#: Trapezoidal: second order, measured 1.96 and 2.22.  Hermite-Simpson converges faster
#: at first than later (measured 0.73 and 1.84 on differences of 3.2e-3, 1.9e-3 and
#: 5.4e-4 s, some 1e-6 of the race: at that level the power limit's corners and IPOPT's
#: tolerance, not the rule's fourth order, set the error), so its band is wide and its
#: accuracy is asserted as well: at 1 km steps within 1e-5 of its 125 m time (measured
#: 7.8e-6), where the trapezoidal rule is 4.1e-4 away.
ORDER_BAND = {"trapezoidal": (1.7, 2.6), "hermite-simpson": (0.5, 2.5)}
COARSEST_AGREEMENT = {"trapezoidal": 1e-3, "hermite-simpson": 1e-5}
#: Forward-check tolerance of wheel work on these fixed, unrefined meshes: measured at
#: 1 km steps 1.37e-3 (trapezoidal) and 1.56e-3 (Hermite-Simpson), shrinking with the step.
MESH_WORK_TOLERANCE = 3e-3


@pytest.mark.parametrize("transcription", ["trapezoidal", "hermite-simpson"])
def test_mesh_convergence(transcription):
    route = sine_hills(20_000.0, 25.0, [(40.0, 20_000.0, 0.0)])
    scenario = make_scenario(
        car={"aux_power_w": 20.0},
        battery={"capacity_wh": 300.0, "initial_soc": 1.0, "final_soc": 0.0},
        solar={"model": "constant", "power_w": 800.0},
        race={"initial_speed_kph": 70.0, "final_speed_kph": 70.0, "max_speed_kph": 130.0},
        solver={"transcription": transcription},
    )
    times, nodes, work = [], [], []
    for step in MESH_STEPS:
        # a fixed mesh per step: adaptive refinement would hide the order
        plan = solve(scenario, route, SolveOptions(quiet=True, step_m=step, global_guess=False, refine=False))
        checked = assert_consistent(plan, scenario, route, work_tolerance=MESH_WORK_TOLERANCE)
        times.append(plan.total_time_s)
        nodes.append(plan.distance_m.size)
        work.append(checked["work_error"])
    differences = np.abs(np.diff(times))
    orders = np.log2(differences[:-1] / differences[1:])
    print(f"\n{transcription}: steps {MESH_STEPS} m, nodes {nodes}, times {np.round(times, 6).tolist()} s, "
          f"differences {differences.tolist()} s, observed orders {orders.tolist()}, forward-check work errors {work}")
    low, high = ORDER_BAND[transcription]
    assert np.all((orders >= low) & (orders <= high)), f"observed orders {orders} outside [{low}, {high}]"
    assert abs(times[0] - times[-1]) / times[-1] <= COARSEST_AGREEMENT[transcription]
    # the plans' own local errors shrink with the step too
    assert work[-1] < work[0]


# --------------------------------------------------------------------------------------
# 6. Infeasible: a battery far too small
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("pack", [{}, {"open_circuit_voltage_v": 100.0, "internal_resistance_ohm": 0.05}], ids=["lossless", "resistive"])
def test_a_one_watt_hour_battery_launched_in_strong_sun_then_cruises_on_the_sun(pack):
    """Catches a launch from rest with a full battery crediting the sun the battery spills
    before the drive draws more than the sun gives (the battery row's trapezoid nets that
    charge against the draw after it, however fine the mesh: this race failed its check
    through 14 meshes, 0.76 % of its 1.5 Wh throughput off; with a resistive pack, the
    chemical power's, 1.38 %), and a cruise that is not the sun's own: with 1 Wh the car
    must cruise where its traction takes the sun's power less the aux load (brentq on the
    level road's load: at no current the pack loses nothing; the plan's few joules of
    storage move it by 2.5e-4), and the launch must empty the battery: beyond it the pack
    is never more than 1 % full."""
    length = 20_000.0
    route = flat_route(length)
    scenario = make_scenario(battery={"capacity_wh": 1.0, **pack}, solar={"power_w": 600.0})
    plan = solve(scenario, route, SolveOptions(quiet=True))
    checked = assert_consistent(plan, scenario, route)
    solar_speed = energy_balance_speed(scenario, length, 0.0)
    cruise = plan.speed_mps[plan.distance_m >= 0.5 * length]
    assert np.max(np.abs(cruise - solar_speed)) <= 1e-3 * solar_speed
    assert np.max(plan.energy_j[plan.distance_m >= 100.0]) <= 0.01 * scenario.battery.capacity_j
    assert checked["energy_error"] <= 1e-3


def test_battery_far_too_small_is_infeasible_with_the_energy_missing():
    length = 20_000.0
    route = flat_route(length)
    scenario = make_scenario(battery={"capacity_wh": 20.0}, solar={"power_w": 0.0})
    with pytest.raises(InfeasibleError) as caught:
        solve(scenario, route, SolveOptions(quiet=True, global_guess=False))
    message = str(caught.value)
    assert "Wh missing" in message
    assert "\n" not in message
    # the energy missing is at least what the most economical constant speed (no sun, no
    # stops) lacks: rolling resistance alone over the route, at the drive efficiency
    least_wh = scenario.car.mu1 * scenario.car.mass_kg * physics.STANDARD_GRAVITY * length / scenario.car.drive_efficiency / J_PER_WH
    assert caught.value.shortfall_wh >= least_wh - scenario.battery.capacity_wh - 1e-9
    # and at most what accelerating to 5 m/s and cruising there lacks (that plan finishes
    # with that much more energy)
    slow = 5.0
    slow_wh = (cruise_energy_j(scenario, slow, length) + 0.5 * scenario.car.effective_mass_kg * slow**2 / scenario.car.drive_efficiency) / J_PER_WH
    assert caught.value.shortfall_wh <= slow_wh - scenario.battery.capacity_wh


# --------------------------------------------------------------------------------------
# 7. The dynamic-programming global reference
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_nlp_matches_the_dynamic_programming_optimum():
    dp = pytest.importorskip("planner.dp", reason="planner.dp is not importable yet")
    if not hasattr(dp, "dp_minimum_time"):
        pytest.skip("planner.dp has no dp_minimum_time yet")
    route = sine_hills(20_000.0, 50.0, HILLS)
    scenario = hilly_regen_scenario(
        "trapezoidal",
        {"initial_speed_kph": 0.0, "final_speed_kph": "free", "max_speed_kph": 100.0},
        battery={"capacity_wh": 250.0, "initial_soc": 0.9, "min_soc": 0.0, "final_soc": 0.3},
    )
    # from a cruise, not from the dynamic-programming guess it is compared with
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=100.0, global_guess=False))
    assert_consistent(plan, scenario, route)
    assert not any("dynamic programming" in attempt for attempt in plan.summary()["attempts"])

    car, battery = scenario.car, scenario.battery
    budget = (battery.initial_soc - battery.final_soc) * battery.capacity_j
    reference = dp.dp_minimum_time(
        plan.distance_m,
        plan.grade_rad,
        plan.speed_limit_mps,
        mass_kg=car.mass_kg,
        effective_mass_kg=car.effective_mass_kg,
        drag_area_m2=car.drag_area_m2,
        lift_area_m2=car.lift_area_m2,
        mu1=car.mu1,
        mu2_s_per_m=car.mu2_s_per_m,
        density_kg_m3=scenario.environment.density,
        drive_efficiency=car.drive_efficiency,
        regen_efficiency=car.regen_efficiency,
        max_drive_power_w=car.max_drive_power_w,
        max_drive_force_n=car.max_drive_force_n,
        max_regen_force_n=car.max_regen_force_n,
        max_brake_force_n=car.max_brake_force_n,
        aux_power_w=car.aux_power_w,
        solar_power_w=scenario.solar.power_w,
        energy_budget_j=budget,
        initial_speed_mps=0.0,
        final_speed=None,
        speed_step_mps=0.1,
        max_speed_mps=scenario.race.max_speed_kph * KPH,
    )
    assert reference.feasible
    assert reference.energy_used_j <= budget * (1.0 + 1e-6)
    # the DP does not bound the battery along the way; here it never needs to
    driven = reintegrate(plan.distance_m, reference.speed_mps, scenario, route)
    assert np.min(driven.energy_j) > battery.min_soc * battery.capacity_j
    difference = (plan.total_time_s - reference.time_s) / reference.time_s
    print(f"\nNLP {plan.total_time_s:.4f} s ({plan.summary().get('first_guess')} start), "
          f"DP {reference.time_s:.4f} s: {difference:+.4%}")
    assert abs(difference) <= 1e-3


# --------------------------------------------------------------------------------------
# 8. Never drive and brake at once where energy is plentiful
# --------------------------------------------------------------------------------------
def descent_in_a_town():
    """12 km: level at 80 km/h, a 4 % descent through a 50 km/h town, level at 100 km/h."""
    s = np.arange(0.0, 12_000.0 + 1.0, 50.0)
    z = np.interp(s, [0.0, 4_000.0, 7_000.0, 12_000.0], [300.0, 300.0, 180.0, 180.0])
    limits = np.where(s < 4_000.0, 80.0, np.where(s < 7_000.0, 50.0, 100.0))
    return Route.from_arrays(s, z, speed_limit_kph=limits)


@pytest.mark.parametrize(
    "transcription, regen_efficiency",
    [
        ("trapezoidal", 0.0),
        ("trapezoidal", 0.7),
        pytest.param(
            "hermite-simpson",
            0.0,
            marks=pytest.mark.slow,
        ),
        ("hermite-simpson", 0.7),
    ],
)
def test_never_drives_and_brakes_at_once_with_plentiful_energy(transcription, regen_efficiency):
    route = descent_in_a_town()
    scenario = make_scenario(
        car={"regen_efficiency": regen_efficiency, "max_regen_force_n": 300.0},
        battery={"capacity_wh": UNLIMITED_WH},
        solar={"power_w": 0.0},
        race={"initial_speed_kph": 0.0, "final_speed_kph": "free", "max_speed_kph": 130.0},
        solver={"transcription": transcription},
    )
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=250.0, global_guess=False))
    # forward check (measured at most 4.5e-5 in time, 3.5e-5 in energy, 1.7e-5 in work);
    # it includes the drive-and-brake check per node
    assert_consistent(plan, scenario, route, time_tolerance=3e-4, energy_tolerance=3e-4, work_tolerance=3e-4)
    braking = plan.regen_force_n + plan.brake_force_n
    descending = plan.grade_rad < 0.0
    assert np.count_nonzero(braking[descending] > 1.0) >= 5, "the descent in the town needs braking"
    overlap = np.minimum(plan.drive_force_n, braking)
    print(f"\n{transcription}, regen {regen_efficiency}: {np.count_nonzero(braking > 1.0)} braking nodes, "
          f"largest min(drive, braking) {np.max(overlap):.2e} N")
    assert np.max(overlap) <= 1e-3 * scenario.car.max_drive_force_n
