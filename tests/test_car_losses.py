"""The car's losses inside the optimisation: battery resistance, motor losses, array heat.

References written here, independently of the planner's code (scipy ``brentq`` on the
energy balance of a constant speed, the battery's quadratic ``V_oc I - R I^2 = P`` solved
in its textbook form, Faiman's formula written out), and every plan checked by the
tests' own forward integration (:func:`helpers.assert_consistent`, which computes the
chemical power from the formula, not from the planner).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from helpers import J_PER_WH, KPH, assert_consistent, make_scenario
from planner import physics
from planner.cli import main
from planner.errors import InputError
from planner.route import Route
from planner.scenario import load_scenario
from planner.solver import SolveOptions, load_route_for, solve

ROUTES_DIR = Path(__file__).resolve().parents[1] / "routes"


# --------------------------------------------------------------------------------------
# 1. The scenario keys: bad values are exit 2 with one sentence naming file and key
# --------------------------------------------------------------------------------------
BASE = """
[route]
builtin = "flat_track"
[car]
mass_kg = 338.0
drag_area_m2 = 0.11
mu1 = 0.004
max_drive_power_w = 5000
{car}
[battery]
capacity_wh = 400
{battery}
[solar]
{solar}
{more}
"""
CONSTANT_SUN = 'model = "constant"\npower_w = 600'
CLEAR_SKY = 'model = "clear-sky"\narray_area_m2 = 4.0\narray_efficiency = 0.24'
MOTOR = '[motor]\nmodel = "losses"\nconstant_loss_w = 10.0'


def write_scenario(folder: Path, car="drive_efficiency = 0.9", battery="", solar=CONSTANT_SUN, more="") -> Path:
    path = folder / "losses.toml"
    path.write_text(BASE.format(car=car, battery=battery, solar=solar, more=more))
    return path


BAD_INPUTS = [
    # (car, battery, solar, more, what the sentence must say)
    ("drive_efficiency = 0.9", "open_circuit_voltage_v = -5\ninternal_resistance_ohm = 0.1", CONSTANT_SUN, "",
     r"battery\.open_circuit_voltage_v = -5 is outside \(0, 100000\] V"),
    ("drive_efficiency = 0.9", "open_circuit_voltage_v = [[0.0, 100.0]]\ninternal_resistance_ohm = 0.1", CONSTANT_SUN, "",
     r"battery\.open_circuit_voltage_v = \[\[0\.0, 100\.0\]\] has fewer than two"),
    ("drive_efficiency = 0.9", "open_circuit_voltage_v = [[0.5, 100.0], [0.2, 110.0]]\ninternal_resistance_ohm = 0.1",
     CONSTANT_SUN, "", r"battery\.open_circuit_voltage_v\[1\]\[0\] = 0\.2 is not above the previous state of charge"),
    ("drive_efficiency = 0.9", 'open_circuit_voltage_v = "high"\ninternal_resistance_ohm = 0.1', CONSTANT_SUN, "",
     r'battery\.open_circuit_voltage_v = "high" is not a number'),
    ("drive_efficiency = 0.9", "open_circuit_voltage_v = 120\ninternal_resistance_ohm = -0.1", CONSTANT_SUN, "",
     r"battery\.internal_resistance_ohm = -0\.1 is outside \[0, 100\] Ohm"),
    ("drive_efficiency = 0.9", "internal_resistance_ohm = 0.1", CONSTANT_SUN, "",
     r"battery\.internal_resistance_ohm = 0\.1 needs battery\.open_circuit_voltage_v"),
    ("drive_efficiency = 0.9", "open_circuit_voltage_v = 120", CONSTANT_SUN, "",
     r"battery\.open_circuit_voltage_v = 120 needs battery\.internal_resistance_ohm"),
    ("drive_efficiency = 0.9", "max_discharge_power_w = 0", CONSTANT_SUN, "",
     r"battery\.max_discharge_power_w = 0 is outside \(0, 100000000\] W"),
    ("drive_efficiency = 0.9", "max_charge_power_w = -1", CONSTANT_SUN, "",
     r"battery\.max_charge_power_w = -1 is outside"),
    ("", "", CONSTANT_SUN, '[motor]\nmodel = "map"', r'motor\.model = "map" is not supported yet'),
    ("", "", CONSTANT_SUN, '[motor]\nmodel = "efficient"', r'motor\.model = "efficient" is not one of "losses" or "map"'),
    ("", "", CONSTANT_SUN, "[motor]\nconstant_loss_w = 10.0", r"\[motor\] is given without motor\.model"),
    ("", "", CONSTANT_SUN, '[motor]\nmodel = "losses"\nforce2_loss_w_per_n2 = -1e-4',
     r"motor\.force2_loss_w_per_n2 = -0\.0001 is outside \[0, 1\] W/N\^2"),
    ("", "", CONSTANT_SUN, '[motor]\nmodel = "losses"\nspeed_loss_w_s_per_m = -1',
     r"motor\.speed_loss_w_s_per_m = -1 is outside"),
    ("drive_efficiency = 0.9", "", CONSTANT_SUN, MOTOR, r"car\.drive_efficiency = 0\.9 does not apply with \[motor\]"),
    ("regen_efficiency = 0.6", "", CONSTANT_SUN, MOTOR, r"car\.regen_efficiency = 0\.6 does not apply with \[motor\]"),
    ("drive_efficiency = 0.9", "", CONSTANT_SUN + "\ntemperature_coefficient_per_k = -0.003", "",
     r'solar\.temperature_coefficient_per_k = -0\.003 does not apply to solar\.model = "constant"'),
    ("drive_efficiency = 0.9", "", CLEAR_SKY + "\ntemperature_coefficient_per_k = -0.3", '[race]\nstart = "2023-10-22T08:30:00+09:30"',
     r"solar\.temperature_coefficient_per_k = -0\.3 is outside \[-0\.05, 0\.05\] 1/K"),
    ("drive_efficiency = 0.9", "", CLEAR_SKY + '\ntemperature_coefficient_per_k = -0.003\ncell_temperature_model = "sapm"',
     '[race]\nstart = "2023-10-22T08:30:00+09:30"', r'solar\.cell_temperature_model = "sapm" is not one of "faiman"'),
    ("drive_efficiency = 0.9", "", CLEAR_SKY + "\ntemperature_coefficient_per_k = -0.003\nu0_w_per_m2k = 0",
     '[race]\nstart = "2023-10-22T08:30:00+09:30"', r"solar\.u0_w_per_m2k = 0 is outside \(0, 1000\]"),
    ("drive_efficiency = 0.9", "", CLEAR_SKY + "\nu1_w_s_per_m3k = 5", '[race]\nstart = "2023-10-22T08:30:00+09:30"',
     r"solar\.u1_w_s_per_m3k = 5 applies only with solar\.temperature_coefficient_per_k"),
    ("drive_efficiency = 0.9", "", CLEAR_SKY, '[race]\nstart = "2023-10-22T08:30:00+09:30"\n[environment]\nair_temperature_k = 300',
     r"environment\.air_temperature_k = 300 needs environment\.air_pressure_pa"),
]


@pytest.mark.parametrize("car, battery, solar, more, expected", BAD_INPUTS)
def test_bad_loss_keys_are_exit_2_with_one_sentence(tmp_path, capsys, car, battery, solar, more, expected):
    # catches: a bad value accepted (a plan from nonsense), a traceback instead of a
    # sentence, a sentence that does not name the file and the key
    path = write_scenario(tmp_path, car, battery, solar, more)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"planner: {path}: "), err
    assert err.endswith("."), err


    assert re.search(expected, err), err


def test_motor_makes_drive_efficiency_optional_and_check_prints_the_loss_model(tmp_path, capsys):
    # catches: car.drive_efficiency still required with [motor]; check not printing the
    # loss model, or printing numbers that are not the loss model's (references by hand:
    # P_loss = c0 + c1 V + k F^2, eta = F V / (F V + P_loss); R I^2 from the quadratic)
    motor = ('[motor]\nmodel = "losses"\nconstant_loss_w = 12.0\nspeed_loss_w_s_per_m = 0.4\n'
             "force2_loss_w_per_n2 = 0.0005")
    path = write_scenario(tmp_path, car="", battery="open_circuit_voltage_v = 120\ninternal_resistance_ohm = 0.1",
                          more=motor)
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    for kph, force in ((60.0, 20.0), (80.0, 60.0)):
        v = kph * KPH
        loss = 12.0 + 0.4 * v + 0.0005 * force**2
        assert f"{100 * force * v / (force * v + loss):.2f} % at {kph:g} km/h and {force:g} N" in out, out
    for power in (1000.0, 3000.0):
        current = (120.0 - math.sqrt(120.0**2 - 4 * 0.1 * power)) / (2 * 0.1)
        assert f"{0.1 * current**2:.4g} W at {power / 1000:g} kW" in out, out


def test_map_is_refused_and_keys_absent_change_nothing(tmp_path):
    # catches: a new key that changes a scenario where it is absent (every default must
    # leave today's car: no motor, no resistance, no temperature, unbounded terminals)
    scenario = load_scenario(write_scenario(tmp_path))
    assert scenario.motor is None
    assert scenario.battery.internal_resistance_ohm == 0.0 and scenario.battery.open_circuit_voltage_v is None
    assert math.isinf(scenario.battery.max_discharge_power_w) and math.isinf(scenario.battery.max_charge_power_w)
    assert scenario.solar.temperature_coefficient_per_k is None
    assert scenario.car.drive_efficiency == 0.9
