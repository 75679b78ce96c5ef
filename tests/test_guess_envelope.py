"""The speed envelope of the first guesses (:func:`planner.guess.speed_envelope`).

Where the road load outgrows the motor (a limit above the car's top speed, a climb the
motor cannot take at the limit), the car slows towards the speed at which full drive
force and power meet the load, and never below it.  The reference speed is the root of
eq. (2.18) at zero acceleration, ``P / v = D(v) + R + W_x`` (or the force limit below
the power's base speed), found here with scipy's brentq from the chapter's formulas, not
from the planner's own tables.  Catches an envelope that collapses to the creep speed over
a long interval (the explicit step in ``v^2`` overshooting the equilibrium: a guess that
crawls where the car could cruise, and a cruise's order of events that its guess cannot
keep), and one that lets the car go faster on a climb than its motor can hold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from helpers import make_scenario
from planner.guess import speed_envelope, sustainable_speeds
from planner.physics import STANDARD_GRAVITY
from planner.problem import Boundary, Stretch, VehicleModel
from planner.solar import ConstantSolar

CAR = {"mass_kg": 300.0, "drag_area_m2": 0.15, "mu1": 0.005, "mu2_s_per_m": 0.0, "drive_efficiency": 0.95,
       "max_drive_power_w": 3000.0, "max_drive_force_n": 600.0}
DENSITY = 1.2


def held_speed_mps(grade_rad: float) -> float:
    """Speed at which the motor's force (``min(F_max, P / v)``) meets drag, rolling and gravity [m s^-1]."""
    mass_g = CAR["mass_kg"] * STANDARD_GRAVITY

    def net(v):
        push = min(CAR["max_drive_force_n"], CAR["max_drive_power_w"] / v)
        load = 0.5 * DENSITY * CAR["drag_area_m2"] * v**2 + CAR["mu1"] * mass_g * math.cos(grade_rad) + mass_g * math.sin(grade_rad)
        return push - load

    return brentq(net, 0.5, 200.0, xtol=1e-10)


def model_and_stretch(distance_m, grade_rad: float, limit_mps: float):
    scenario = make_scenario(car=CAR, environment={"air_density_kg_m3": DENSITY})
    model = VehicleModel(scenario, ConstantSolar(0.0))
    s = np.asarray(distance_m, dtype=float)
    stretch = Stretch(
        distance_m=s, grade_rad=np.full(s.size, grade_rad), speed_limit_mps=np.full(s.size, limit_mps),
        heading_deg=None, elevation_m=s * math.tan(grade_rad),
    )
    return model, stretch


FREE = Boundary(None, None, 0.0, 1e7, 0.0, 1e7, 0.0)


@pytest.mark.parametrize("grade_rad", [0.0, 0.06])
def test_the_held_speed_is_the_balance_of_the_motor_and_the_load(grade_rad):
    model, stretch = model_and_stretch([0.0, 1000.0], grade_rad, 60.0)
    expected = held_speed_mps(grade_rad)
    # the crossing interpolated between 64 speeds up to 60 m/s, on a smooth force balance
    assert sustainable_speeds(model, stretch, 60.0) == pytest.approx(np.full(2, expected), rel=2e-3)


@pytest.mark.parametrize("grade_rad", [0.0, 0.06])
def test_a_long_interval_above_the_held_speed_slows_to_it_not_to_a_crawl(grade_rad):
    expected = held_speed_mps(grade_rad)
    model, stretch = model_and_stretch([0.0, 20_000.0, 40_000.0], grade_rad, 60.0)
    envelope = speed_envelope(model, stretch, FREE)
    assert envelope[1:] == pytest.approx(np.full(2, expected), rel=2e-3)
    # the same road on 100 m nodes: the car there is within a few per cent of the held
    # speed long before 20 km, so the two meshes agree
    fine_model, fine = model_and_stretch(np.arange(0.0, 40_001.0, 100.0), grade_rad, 60.0)
    fine_envelope = speed_envelope(fine_model, fine, FREE)
    assert fine_envelope[200] == pytest.approx(envelope[1], rel=1e-2)
    assert np.all(fine_envelope >= 0.99 * expected)


def test_a_limit_the_car_can_hold_is_kept():
    model, stretch = model_and_stretch([0.0, 20_000.0, 40_000.0], 0.0, 15.0)
    assert speed_envelope(model, stretch, FREE) == pytest.approx([15.0, 15.0, 15.0])
