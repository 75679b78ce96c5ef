"""What a car can reach bounds the dynamic-programming grids (:mod:`planner.limits`).

A speed limit of 1e6 km/h once made the first guess allocate a 144 GiB grid; the grids
now end at the speed the car's power cannot push past its drag, so the limit costs
nothing.
"""

from __future__ import annotations

import math
import time
import tracemalloc

import numpy as np
import pytest

from planner import dp
from planner.dp import dp_minimum_time, reachable_speed_mps
from planner.limits import top_speed_bound_mps
from planner.physics import STANDARD_GRAVITY

#: The reference car of the tests (5 kW at the wheel, c_D A = 0.11 m^2).
CAR = dict(
    mass_kg=338.0, effective_mass_kg=1.05 * 338.0, drag_area_m2=0.11, lift_area_m2=0.0, mu1=0.004,
    mu2_s_per_m=1e-4, density_kg_m3=1.184, drive_efficiency=0.90, regen_efficiency=0.0,
    max_drive_power_w=5000.0, max_drive_force_n=1000.0, max_regen_force_n=0.0, max_brake_force_n=3000.0,
    aux_power_w=0.0, solar_power_w=600.0,
)


def test_the_top_speed_bound_balances_power_and_gravity_against_drag():
    level = top_speed_bound_mps(5000.0, 0.11, 1.184, 338.0)
    assert 0.5 * 1.184 * 0.11 * level**3 == pytest.approx(5000.0, rel=1e-8)
    downhill = top_speed_bound_mps(5000.0, 0.11, 1.184, 338.0, descent_sin=0.05)
    pull = 338.0 * STANDARD_GRAVITY * 0.05
    assert 0.5 * 1.184 * 0.11 * downhill**3 == pytest.approx(5000.0 + pull * downhill, rel=1e-8)
    assert downhill > level
    assert top_speed_bound_mps(5000.0, 0.0, 1.184, 338.0) == math.inf
    assert math.isfinite(top_speed_bound_mps(1e8, 0.01, 1.184, 1e5, 0.9))  # finite for any car with drag


def test_a_fixed_start_faster_than_the_car_stays_reachable():
    car = dp._Car(*(CAR[name] for name in ("mass_kg", "effective_mass_kg", "drag_area_m2", "lift_area_m2", "mu1",
                                            "mu2_s_per_m", "density_kg_m3", "drive_efficiency", "regen_efficiency",
                                            "max_drive_power_w", "max_drive_force_n", "max_regen_force_n",
                                            "max_brake_force_n", "aux_power_w", "solar_power_w")))
    grade = np.zeros(5)
    assert reachable_speed_mps(car, grade, None) == pytest.approx(dp.TOP_SPEED_MARGIN * top_speed_bound_mps(5000.0, 0.11, 1.184, 338.0))
    assert reachable_speed_mps(car, grade, 80.0) == 80.0


def run_dp(max_speed_mps: float):
    distance = np.linspace(0.0, 20_000.0, 81)
    return dp_minimum_time(
        distance, np.zeros_like(distance), np.full_like(distance, np.inf), **CAR,
        energy_budget_j=400.0 * 3600.0, initial_speed_mps=0.0, final_speed=None, speed_step_mps=0.5,
        max_speed_mps=max_speed_mps,
    )


def test_an_absurd_speed_limit_costs_nothing_and_changes_nothing():
    sane = run_dp(130.0 / 3.6)
    tracemalloc.start()
    clock = time.perf_counter()
    absurd = run_dp(1e6 / 3.6)
    seconds = time.perf_counter() - clock
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert absurd.feasible and sane.feasible
    assert absurd.time_s == pytest.approx(sane.time_s, rel=1e-9)
    assert np.allclose(absurd.speed_mps, sane.speed_mps)
    assert peak < 300e6, f"{peak / 1e6:.0f} MB"
    assert seconds < 20.0
