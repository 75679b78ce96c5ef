"""The dynamic-programming reference (planner.dp) against exact answers of its own model.

Each test builds a case whose optimum is known independently: a closed form (flat road,
constant speed), an exact forward-backward pass (unlimited energy), or a family of plans
the optimum must beat (hilly road, cruise speeds).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from planner.dp import (
    DPResult,
    dp_minimum_time,
    interval_forces,
    plan_intervals,
)
from planner.errors import InputError
from planner.physics import road_load

#: A light solar car (the scenario defaults of INTERFACE.md), with regeneration.
CAR = dict(
    mass_kg=338.0,
    effective_mass_kg=1.05 * 338.0,
    drag_area_m2=0.11,
    lift_area_m2=0.0,
    mu1=0.004,
    mu2_s_per_m=1e-4,
    density_kg_m3=1.184,
    drive_efficiency=0.90,
    regen_efficiency=0.60,
    max_drive_power_w=5000.0,
    max_drive_force_n=1000.0,
    max_regen_force_n=400.0,
    max_brake_force_n=3000.0,
    aux_power_w=100.0,
    solar_power_w=800.0,
)


def car_with(**changes):
    return {**CAR, **changes}


def load_of(car, speed, grade):
    """Road load [N] straight from planner.physics (not through planner.dp)."""
    drag, rolling, weight = road_load(
        speed, grade, mass=car["mass_kg"], drag_area=car["drag_area_m2"],
        lift_area=car["lift_area_m2"], mu1=car["mu1"], mu2=car["mu2_s_per_m"],
        density=car["density_kg_m3"],
    )
    return drag + rolling + weight


def plan_totals(distance, grade, speed, car):
    forces = plan_intervals(distance, grade, speed, **car)
    return float(np.sum(forces.time_s)), float(np.sum(forces.energy_j)), forces


def hilly_route(length_m=40e3, intervals=160, peak_grade=0.06):
    """A few sinusoidal hills whose steepest grade is ``peak_grade``."""
    s = np.linspace(0.0, length_m, intervals + 1)
    wavelengths = np.array([8e3, 5e3])
    amplitudes = 0.5 * peak_grade * wavelengths / (2.0 * np.pi)   # each hill half the grade
    slope = sum(a * 2 * np.pi / w * np.cos(2 * np.pi * s / w + p)
                for a, w, p in zip(amplitudes, wavelengths, (0.0, 1.3)))
    return s, np.arctan(slope)


# --------------------------------------------------------------------------------------
# The interval model itself
# --------------------------------------------------------------------------------------
def test_interval_forces_by_hand():
    car = car_with(max_drive_power_w=3000.0, max_regen_force_n=200.0, max_brake_force_n=150.0)
    kwargs = {k: car[k] for k in ("effective_mass_kg", "drive_efficiency", "regen_efficiency",
                                  "max_drive_power_w", "max_drive_force_n", "max_regen_force_n",
                                  "max_brake_force_n", "aux_power_w", "solar_power_w")}
    me = car["effective_mass_kg"]
    # Accelerating 10 -> 12 m/s over 100 m against loads of 40 and 50 N.
    f = interval_forces(10.0, 12.0, 100.0, 40.0, 50.0, **kwargs)
    u = me * (144.0 - 100.0) / 200.0 + 45.0
    assert f.net_force_n == pytest.approx(u)
    assert f.time_s == pytest.approx(200.0 / 22.0)
    assert f.energy_j == pytest.approx(100.0 * u / 0.9 + (100.0 - 800.0) * 200.0 / 22.0)
    assert bool(f.feasible) == (u * 12.0 <= 3000.0)          # 122 N at 12 m/s: 1.47 kW
    # Braking 20 -> 10 m/s over 100 m: regen takes 200 N, friction the rest.
    f = interval_forces(20.0, 10.0, 100.0, 40.0, 30.0, **kwargs)
    braking = -(me * (100.0 - 400.0) / 200.0 + 35.0)
    assert f.regen_force_n == pytest.approx(200.0)
    assert f.brake_force_n == pytest.approx(braking - 200.0)
    assert f.energy_j == pytest.approx(-0.6 * 200.0 * 100.0 + (100.0 - 800.0) * 200.0 / 30.0)
    assert bool(f.feasible) == (braking - 200.0 <= 150.0)
    # Both speeds zero: no finite time, infeasible.
    f = interval_forces(0.0, 0.0, 100.0, 40.0, 40.0, **kwargs)
    assert np.isinf(f.time_s) and not bool(f.feasible)


# --------------------------------------------------------------------------------------
# 1. Flat road, constant sun, energy-limited: one constant speed (closed form)
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("ends", ["fixed", "initial"])
def test_flat_road_matches_constant_speed_closed_form(ends):
    car = car_with(regen_efficiency=0.0, max_regen_force_n=0.0)
    length, budget = 50e3, 0.9e6
    distance = np.linspace(0.0, length, 101)
    grade = np.zeros_like(distance)

    def shortfall(v):   # (D + R) L / eta + (P_aux - P_sun) L / v - budget
        return (load_of(car, v, 0.0) * length / car["drive_efficiency"]
                + (car["aux_power_w"] - car["solar_power_w"]) * length / v - budget)

    cruise = brentq(shortfall, 1.0, 40.0, xtol=1e-12)
    exact_time = length / cruise
    initial, final = (cruise, cruise) if ends == "fixed" else (None, "initial")
    result = dp_minimum_time(distance, grade, np.full_like(distance, np.inf), **car,
                             energy_budget_j=budget, initial_speed_mps=initial,
                             final_speed=final)
    assert result.feasible
    error = (result.time_s - exact_time) / exact_time
    print(f"\nflat {ends}: cruise {cruise:.4f} m/s, exact {exact_time:.3f} s, "
          f"dp {result.time_s:.3f} s, rel {error:.2e}, "
          f"speeds {result.speed_mps.min():.4f}..{result.speed_mps.max():.4f}")
    assert abs(error) < 5e-4
    # Constant speed is optimal in this model too (load convex, no regeneration), so the
    # DP cannot beat it; and it spends the whole budget.
    assert error > -1e-9
    assert result.energy_used_j <= budget * (1 + 1e-9)
    assert result.energy_used_j >= budget * (1 - 1e-3)
    np.testing.assert_allclose(result.speed_mps, cruise, atol=0.05)
    assert result.speed_mps[0] == pytest.approx(result.speed_mps[-1], abs=1e-12)


# --------------------------------------------------------------------------------------
# 2. Unlimited energy, stepped speed limits: exact forward-backward pass
# --------------------------------------------------------------------------------------
def forward_backward(distance, grade, caps, car):
    """Fastest profile of the trapezoidal model: max drive forward, max braking backward.

    Each step solves the interval's own equation for the unknown speed (the load at the
    unknown end depends on it), in v^2 over distance.
    """
    ds = np.diff(distance)
    me = car["effective_mass_kg"]
    drive = car["max_drive_force_n"]
    braking = car["max_regen_force_n"] + car["max_brake_force_n"]

    def net(k, v_from, v_to):
        return (me * (v_to**2 - v_from**2) / (2 * ds[k])
                + 0.5 * (load_of(car, v_from, grade[k]) + load_of(car, v_to, grade[k + 1])))

    v = np.empty_like(distance)
    v[0] = 0.0
    for k in range(len(ds)):
        if net(k, v[k], caps[k + 1]) <= drive:
            v[k + 1] = caps[k + 1]
        else:
            v[k + 1] = brentq(lambda x: net(k, v[k], x) - drive, v[k], caps[k + 1], xtol=1e-13)
    v[-1] = 0.0
    for k in range(len(ds) - 1, 0, -1):
        if net(k, v[k], v[k + 1]) < -braking:
            v[k] = brentq(lambda x: net(k, x, v[k + 1]) + braking, v[k + 1], v[k], xtol=1e-13)
    return v


def test_unlimited_energy_matches_forward_backward_pass():
    car = car_with(max_drive_power_w=1e9, max_drive_force_n=500.0, max_regen_force_n=200.0,
                   max_brake_force_n=1000.0)
    distance = np.linspace(0.0, 20e3, 201)
    grade = np.arctan(0.02 * np.sin(2 * np.pi * distance / 7e3))
    limit = np.select([distance < 5e3, distance < 9e3, distance < 12e3],
                      [15.0, 27.0, 10.0], 22.0)
    exact = forward_backward(distance, grade, limit, car)
    exact_time = float(np.sum(2 * np.diff(distance) / (exact[:-1] + exact[1:])))
    result = dp_minimum_time(distance, grade, limit, **car, energy_budget_j=1e12,
                             initial_speed_mps=0.0, final_speed=0.0, max_speed_mps=30.0)
    assert result.feasible and result.multiplier_s_per_j == 0.0
    error = (result.time_s - exact_time) / exact_time
    print(f"\nforward-backward {exact_time:.4f} s, dp {result.time_s:.4f} s, rel {error:.2e},"
          f" max |dv| {np.max(np.abs(result.speed_mps - exact)):.2e} m/s")
    # Every feasible plan lies below the fastest profile node by node.
    assert np.all(result.speed_mps <= exact + 1e-9)
    assert 0.0 <= error < 1e-4
    assert np.max(np.abs(result.speed_mps - exact)) < 0.05
    _, _, forces = plan_totals(distance, grade, result.speed_mps, car)
    assert np.all(forces.feasible)


# --------------------------------------------------------------------------------------
# 3. Hilly road, regeneration, tight budget: beats every cruise plan, converges
# --------------------------------------------------------------------------------------
def best_cruise(distance, grade, budget, car):
    """Fastest single constant speed meeting the budget, in the same discrete model."""

    def excess(v):
        return plan_totals(distance, grade, np.full_like(distance, v), car)[1] - budget

    cruise = brentq(excess, 5.0, 30.0, xtol=1e-12)
    time, energy, forces = plan_totals(distance, grade, np.full_like(distance, cruise), car)
    assert np.all(forces.feasible)
    return cruise, time


def test_hilly_road_beats_cruise_and_converges():
    distance, grade = hilly_route()
    assert 0.05 < np.max(np.abs(np.tan(grade))) <= 0.06
    budget = 0.3 * 3.6e6
    cruise, cruise_time = best_cruise(distance, grade, budget, CAR)
    times = {}
    for step in (1.0, 0.5, 0.25):
        result = dp_minimum_time(distance, grade, np.full_like(distance, np.inf), **CAR,
                                 energy_budget_j=budget, initial_speed_mps=None,
                                 final_speed="initial", speed_step_mps=step)
        assert result.feasible
        time, energy, forces = plan_totals(distance, grade, result.speed_mps, CAR)
        assert np.all(forces.feasible)
        assert time == pytest.approx(result.time_s, rel=1e-12)
        assert energy == pytest.approx(result.energy_used_j, rel=1e-12)
        assert budget * (1 - 1e-3) <= energy <= budget * (1 + 1e-9)
        assert result.speed_mps[0] == result.speed_mps[-1]
        times[step] = result.time_s
    finest = times[0.25]
    print(f"\nhilly: cruise {cruise:.3f} m/s {cruise_time:.2f} s; dp by step "
          + ", ".join(f"{h}: {t:.3f} s ({(t - finest) / finest:+.1e})" for h, t in times.items())
          + f"; gain over cruise {(cruise_time - finest) / cruise_time:.2%}")
    assert all(t < cruise_time for t in times.values())
    assert max(times.values()) - min(times.values()) < 1e-4 * finest
    assert abs(times[0.5] - finest) <= abs(times[1.0] - finest)


# --------------------------------------------------------------------------------------
# 4. Infeasible problems are reported, not solved
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("initial, final", [(0.0, None), (None, "initial")])
def test_budget_below_least_energy_is_reported(initial, final):
    distance, grade = hilly_route(20e3, 80)
    car = car_with(solar_power_w=0.0, aux_power_w=200.0)
    limits = np.full_like(distance, np.inf)
    common = dict(initial_speed_mps=initial, final_speed=final)
    result = dp_minimum_time(distance, grade, limits, **car, energy_budget_j=50e3, **common)
    assert isinstance(result, DPResult) and not result.feasible
    assert result.min_energy_j is not None and result.min_energy_j > 50e3
    assert "Wh" in result.reason
    # The least energy reported is achievable: a budget just above it is feasible.
    enough = dp_minimum_time(distance, grade, limits, **car,
                             energy_budget_j=result.min_energy_j * 1.001, **common)
    print(f"\nleast energy {result.min_energy_j / 3600:.3f} Wh in {result.time_s:.1f} s; "
          f"budget +0.1 %: {enough.time_s:.1f} s, {enough.energy_used_j / 3600:.3f} Wh")
    assert enough.feasible
    assert enough.energy_used_j <= result.min_energy_j * 1.001 * (1 + 1e-9)
    # ... and that budget is spent on speed, not left unused on the least-energy plan.
    assert enough.energy_used_j >= result.min_energy_j * 1.001 * (1 - 1e-4)
    assert enough.time_s < result.time_s


def test_no_plan_within_the_limits():
    distance = np.linspace(0.0, 2e3, 21)
    limits = np.full_like(distance, 20.0)
    limits[8:10] = 0.0            # two standing nodes in a row: no finite time between them
    result = dp_minimum_time(distance, np.zeros_like(distance), limits, **CAR,
                             energy_budget_j=1e9, initial_speed_mps=0.0, final_speed=None)
    assert not result.feasible and result.min_energy_j is None
    assert "limits" in result.reason
    too_fast = dp_minimum_time(distance, np.zeros_like(distance), np.full_like(distance, 20.0),
                               **CAR, energy_budget_j=1e9, initial_speed_mps=25.0,
                               final_speed=None)
    assert not too_fast.feasible and "initial speed" in too_fast.reason


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(distance_m=[0.0, 10.0, 10.0]), "strictly increasing"),
        (dict(grade_angle_rad=[0.0, 0.0]), "one value per node"),
        (dict(final_speed="last"), "final_speed"),
        (dict(drive_efficiency=0.0), "drive_efficiency"),
        (dict(speed_step_mps=-1.0), "speed_step_mps"),
    ],
)
def test_bad_input_raises_input_error(change, words):
    arguments = dict(distance_m=[0.0, 10.0, 20.0], grade_angle_rad=[0.0, 0.0, 0.0],
                     speed_limit_mps=[np.inf] * 3, **CAR, energy_budget_j=1e6,
                     initial_speed_mps=0.0, final_speed=None)
    arguments.update(change)
    with pytest.raises(InputError, match=words):
        dp_minimum_time(**arguments)
