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
    ("", "", CONSTANT_SUN, '[motor]\nmodel = "map"', r'motor\.model = "map" needs motor\.file'),
    ("", "", CONSTANT_SUN, '[motor]\nmodel = "map"\nfile = "losses.toml"\nconstant_loss_w = 3',
     r'motor\.constant_loss_w = 3 does not apply with model = "map"'),
    ("", "", CONSTANT_SUN, '[motor]\nmodel = "map"\nfile = "absent.csv"', r'motor\.file = "absent\.csv" names .*absent\.csv, which does not exist'),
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


def test_keys_absent_change_nothing(tmp_path):
    # catches: a new key that changes a scenario where it is absent (every default must
    # leave today's car: no motor, no resistance, no temperature, unbounded terminals)
    scenario = load_scenario(write_scenario(tmp_path))
    assert scenario.motor is None
    assert scenario.battery.internal_resistance_ohm == 0.0 and scenario.battery.open_circuit_voltage_v is None
    assert math.isinf(scenario.battery.max_discharge_power_w) and math.isinf(scenario.battery.max_charge_power_w)
    assert scenario.solar.temperature_coefficient_per_k is None
    assert scenario.car.drive_efficiency == 0.9


# --------------------------------------------------------------------------------------
# 2. Flat road, constant sun, energy-limited lap: the constant speed of the energy balance
# --------------------------------------------------------------------------------------
LAP_M = 20_000.0
AUX_W = 30.0
LAP_WH = 300.0
#: The motor of the closed-form tests: controller draw, iron and windage, copper [W, W s/m,
#: W s^2/m^2, W/N^2].
MOTOR_LOSSES = {"model": "losses", "constant_loss_w": 12.0, "speed_loss_w_s_per_m": 0.4,
                "speed2_loss_w_s2_per_m2": 0.01, "force2_loss_w_per_n2": 5e-4}
#: A pack of 120 V behind 0.5 Ohm: about 3 % of a 800 W draw lost as heat.
PACK = {"open_circuit_voltage_v": 120.0, "internal_resistance_ohm": 0.5}
#: A hot array: 1000 W/m^2 on 2.5 m^2 at 20 % (500 W at 25 degC cells), air at 30 degC.
ARRAY = {"array_area_m2": 2.5, "array_efficiency": 0.2}
HOT_AIR_K = 303.15
IRRADIANCE_W_M2 = 1000.0
GAMMA_PER_K = -0.004


def level_load(car, density, speed):
    """D + R [N] on level road in still air, eq. 2.1 and the rolling law written out."""
    weight = car.mass_kg * physics.STANDARD_GRAVITY
    return 0.5 * density * car.drag_area_m2 * speed**2 + (car.mu1 + car.mu2_s_per_m * speed) * weight


def lap_scenario(tmp_path, motor=False, pack=False, array=False, transcription="trapezoidal"):
    sections = {
        "car": {"aux_power_w": AUX_W} if motor else {"aux_power_w": AUX_W, "drive_efficiency": 0.9},
        "battery": {"capacity_wh": LAP_WH, "initial_soc": 1.0, "final_soc": 0.0, **(PACK if pack else {})},
        "race": {"initial_speed_kph": "free", "final_speed_kph": "initial", "max_speed_kph": 130},
        "solver": {"transcription": transcription},
    }
    if motor:
        sections["motor"] = MOTOR_LOSSES
    if array:
        table = tmp_path / "sun.csv"
        table.write_text(f"time_s,irradiance_w_m2\n0,{IRRADIANCE_W_M2}\n86400,{IRRADIANCE_W_M2}\n")
        sections["solar"] = {"model": "table", "file": str(table), **ARRAY,
                             "temperature_coefficient_per_k": GAMMA_PER_K}
        sections["environment"] = {"air_temperature_k": HOT_AIR_K}
    else:
        sections["solar"] = {"model": "constant", "power_w": IRRADIANCE_W_M2 * 2.5 * 0.2}
    return make_scenario(**sections)


def lap_energy_j(scenario, motor, pack, array, speed, drive_efficiency=0.9):
    """Chemical energy of one lap at constant ``speed`` [J], from the contract's formulas
    (without [motor], the car's ``drive_efficiency``)."""
    car = scenario.car
    force = level_load(car, scenario.environment.density, speed)
    if motor:
        c = MOTOR_LOSSES
        traction = (force * speed + c["constant_loss_w"] + c["speed_loss_w_s_per_m"] * speed
                    + c["speed2_loss_w_s2_per_m2"] * speed**2 + c["force2_loss_w_per_n2"] * force**2)
    else:
        traction = force * speed / drive_efficiency
    sun = IRRADIANCE_W_M2 * 2.5 * 0.2
    if array:
        # Faiman with pvlib's default u0 = 25, u1 = 6.84, the car's speed as the air's
        cell = HOT_AIR_K + IRRADIANCE_W_M2 / (25.0 + 6.84 * speed)
        sun *= 1.0 + GAMMA_PER_K * (cell - 298.15)
    terminal = traction + AUX_W - sun
    if pack:
        v_oc, r = PACK["open_circuit_voltage_v"], PACK["internal_resistance_ohm"]
        terminal = v_oc * (v_oc - math.sqrt(v_oc**2 - 4 * r * terminal)) / (2 * r)
    return terminal * LAP_M / speed


#: The closed-form tests' tolerance on the arrival time (the issue's 0.05 %) [-].
CLOSED_FORM_TOLERANCE = 5e-4


@pytest.mark.parametrize(
    "motor, pack, array, transcription",
    [
        (True, False, False, "trapezoidal"),
        (False, True, False, "trapezoidal"),
        (False, False, True, "trapezoidal"),
        (True, True, True, "trapezoidal"),
        (True, True, True, "hermite-simpson"),
    ],
    ids=["motor", "resistance", "array temperature", "all", "all, hermite-simpson"],
)
def test_flat_lap_optimum_is_the_energy_balance_speed_with_losses(tmp_path, motor, pack, array, transcription):
    # catches: a loss missing from the NLP or counted per metre instead of per second
    # (the speed would differ), a chemical power of the wrong branch, the array's
    # temperature at the wrong air speed or sign, the lap's energy not binding
    route = Route.from_arrays(np.array([0.0, LAP_M]), np.full(2, 100.0))
    scenario = lap_scenario(tmp_path, motor, pack, array, transcription)
    budget = LAP_WH * J_PER_WH
    speed = brentq(lambda v: lap_energy_j(scenario, motor, pack, array, v) - budget, 1.0, 35.0, xtol=1e-12, rtol=1e-14)
    # the same car without this loss (an ideal motor in place of the loss model)
    lossless = brentq(lambda v: lap_energy_j(scenario, False, False, False, v, 1.0 if motor else 0.9) - budget,
                      1.0, 35.0, xtol=1e-12)
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=1000.0, global_guess=False))
    checked = assert_consistent(plan, scenario, route, time_tolerance=1e-5, energy_tolerance=1e-5, work_tolerance=1e-5)
    expected = LAP_M / speed
    error = (plan.total_time_s - expected) / expected
    print(f"\nlap: plan {plan.total_time_s:.4f} s, energy balance {expected:.4f} s ({error:+.2e}); "
          f"{speed * 3.6:.3f} km/h with the losses, {lossless * 3.6:.3f} km/h without; "
          f"forward check {checked['time_error']:.1e} / {checked['energy_error']:.1e}")
    # the loss moves the optimum by more than five times the tolerance (0.6 % to 3.7 %
    # here), so a plan that left it out would fail
    assert abs(speed - lossless) / lossless > 5 * CLOSED_FORM_TOLERANCE
    assert abs(error) <= CLOSED_FORM_TOLERANCE
    assert np.max(np.abs(plan.speed_mps - speed)) / speed <= CLOSED_FORM_TOLERANCE
    assert plan.energy_j[-1] <= 1e-4 * budget


# --------------------------------------------------------------------------------------
# 3. Internal resistance: the plan's battery losses are R I^2 of the profile driven again
# --------------------------------------------------------------------------------------
def hills(length_m=12_000.0, spacing_m=50.0):
    s = np.arange(0.0, length_m + 0.5 * spacing_m, spacing_m)
    z = 200.0 + 25.0 * np.sin(2.0 * np.pi * s / 4000.0) + 6.0 * np.sin(2.0 * np.pi * s / 1300.0 + 1.0)
    return Route.from_arrays(s, z)


def test_plan_battery_losses_are_r_i_squared_of_the_driven_profile():
    # catches: battery losses reported that are not the plan's (or not R I^2), a pack whose
    # voltage does not follow the state of charge, the chemical energy integrated at the
    # wrong rate (the forward check's energy would part from the plan's)
    route = hills()
    # a voltage falling with the charge (two rows: the planner's monotone cubic and
    # scipy's PCHIP are the same straight line; with three their end slopes differ and
    # R I^2 by 0.15 %)
    pack = {"capacity_wh": 700.0, "open_circuit_voltage_v": [[0.0, 100.0], [1.0, 134.0]],
            "internal_resistance_ohm": 0.4, "final_soc": 0.1}
    scenario = make_scenario(
        car={"drive_efficiency": 0.92, "regen_efficiency": 0.6, "max_regen_force_n": 300.0, "aux_power_w": 20.0},
        battery=pack,
        solar={"model": "constant", "power_w": 400.0},
        race={"initial_speed_kph": 60.0, "final_speed_kph": "free", "max_speed_kph": 110.0},
    )
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=100.0))
    checked = assert_consistent(plan, scenario, route)
    driven = checked["run"].battery_loss_j
    # the plan's own: each interval's held forces at its two node speeds, the battery at
    # the plan's node energies, R I^2 = V_oc I - P by the trapezoidal rule in time
    from helpers import chemical_power, traction_power

    drive, regen = plan.drive_force_n[:-1], plan.regen_force_n[:-1]
    soc = plan.energy_j / scenario.battery.capacity_j
    ends = []
    for side in (slice(None, -1), slice(1, None)):
        terminal = (traction_power(scenario, plan.speed_mps[side], drive, regen)
                    + scenario.car.aux_power_w - plan.solar_power_w[side])
        ends.append(chemical_power(scenario, terminal, soc[side]) - terminal)
    planned = float(np.sum(0.5 * (ends[0] + ends[1]) * np.diff(plan.time_s)))
    reported = plan.summary()["resimulation"]["battery_loss_wh"] * J_PER_WH
    print(f"\nR I^2: plan {planned / J_PER_WH:.4f} Wh, summary {reported / J_PER_WH:.4f} Wh, "
          f"driven forward {driven / J_PER_WH:.4f} Wh ({(planned - driven) / driven:+.2e}, {(reported - driven) / driven:+.2e})")
    assert driven > 0.01 * checked["throughput_wh"] * J_PER_WH  # the resistance matters (a few %)
    assert abs(planned - driven) <= 1e-3 * driven
    assert abs(reported - driven) <= 1e-3 * driven


# --------------------------------------------------------------------------------------
# 4. A hill climb at full power with copper losses: the force spreads
# --------------------------------------------------------------------------------------
def test_copper_losses_spread_the_force_on_a_climb():
    # catches: copper losses (k F^2) not seen by the optimiser (the plan would keep the
    # lossless car's peak force), or seen but not re-simulated alike (the checks would fail)
    s = np.arange(0.0, 6000.0 + 1.0, 25.0)
    z = 100.0 + np.interp(s, [0, 2500, 3000, 3500, 4000, 6000], [0, 0, 40, 40, 0, 0])  # 8 % up and down
    route = Route.from_arrays(s, z)
    common = {
        "car": {"max_drive_power_w": 4000.0, "max_drive_force_n": 800.0},
        "battery": {"capacity_wh": 80.0, "final_soc": 0.0},
        "solar": {"model": "constant", "power_w": 300.0},
        "race": {"initial_speed_kph": "free", "final_speed_kph": "initial", "max_speed_kph": 130.0},
    }
    plans = {}
    # k = 1e-2 W/N^2: 400 W of copper losses at the climb's 200 N, a tenth of full power
    for name, motor in (("lossless", {"model": "losses"}), ("copper", {"model": "losses", "force2_loss_w_per_n2": 1e-2})):
        scenario = make_scenario(motor=motor, **common)
        plan = solve(scenario, route, SolveOptions(quiet=True, step_m=100.0))
        checked = assert_consistent(plan, scenario, route)
        resim = plan.summary()["resimulation"]
        assert resim["resimulation_time_error"] <= 1e-3 and resim["resimulation_energy_error"] <= 1e-3
        plans[name] = plan
        print(f"\n{name}: {plan.total_time_s:.2f} s, peak force {np.max(plan.drive_force_n):.1f} N, "
              f"peak power {np.max(plan.drive_force_n * plan.speed_mps):.1f} W, forward {checked['time_error']:.1e} / "
              f"{checked['energy_error']:.1e}, re-simulated {resim['resimulation_time_error']:.1e} / "
              f"{resim['resimulation_energy_error']:.1e}")
    lossless, copper = plans["lossless"], plans["copper"]
    # the lossless car climbs at full power (measured: 4000 W, peak 203 N) ...
    assert np.max(lossless.drive_force_n * lossless.speed_mps) >= 0.999 * 4000.0
    # ... the copper-loss car spreads its force (measured: peak 172 N, 15 % lower)
    assert np.max(copper.drive_force_n) < 0.9 * np.max(lossless.drive_force_n)


# --------------------------------------------------------------------------------------
# 5. Terminal power limits and V_oc^2 / 4R bind in the plan
# --------------------------------------------------------------------------------------
def plan_terminal_power(scenario, plan):
    """Each interval end's terminal power [W] from the plan's held forces and node speeds
    (the contract's formulas: constant efficiencies, aux, the array's column)."""
    from helpers import traction_power

    drive, regen = plan.drive_force_n[:-1], plan.regen_force_n[:-1]
    return np.concatenate([
        traction_power(scenario, plan.speed_mps[side], drive, regen) + scenario.car.aux_power_w - plan.solar_power_w[side]
        for side in (slice(None, -1), slice(1, None))
    ])


@pytest.mark.parametrize("battery, limit_w, start_kph", [
    ({"max_discharge_power_w": 1500.0}, 1500.0, 0.0),
    # V_oc^2 / 4R = 120^2 / 8 = 1800 W, of which a plan may ask 98 % (a rolling start: from
    # rest at this limit the plan stalls 0.11 % off in energy, see NOTES.md)
    ({"open_circuit_voltage_v": 120.0, "internal_resistance_ohm": 2.0}, 0.98 * 1800.0, 30.0),
], ids=["discharge limit", "V_oc^2/4R"])
def test_full_acceleration_keeps_the_battery_within_its_terminal_limit(battery, limit_w, start_kph):
    # catches: a terminal limit not imposed (the car would take the motor's 5 kW off the
    # line), a plan that asks the pack for more than any current gives (NaN, or a check
    # that lets it pass)
    route = Route.from_arrays(np.array([0.0, 3000.0]), np.full(2, 100.0))
    scenario = make_scenario(
        battery={"capacity_wh": 5000.0, **battery},
        solar={"model": "constant", "power_w": 0.0},
        race={"initial_speed_kph": start_kph, "final_speed_kph": "free", "max_speed_kph": 130.0},
    )
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=100.0))
    assert_consistent(plan, scenario, route)
    terminal = plan_terminal_power(scenario, plan)
    print(f"\nlargest terminal power {np.max(terminal):.2f} W against {limit_w:.2f} W; "
          f"wheel power {np.max(plan.drive_force_n * plan.speed_mps):.1f} W")
    assert np.max(terminal) <= limit_w * (1.0 + 1e-6)
    # the limit binds: without it the car would draw the motor's 5 kW / 0.9
    assert np.max(terminal) >= 0.999 * limit_w


# --------------------------------------------------------------------------------------
# 6. Without the keys, the NLP's rows are today's
# --------------------------------------------------------------------------------------
def test_without_loss_keys_the_battery_row_is_the_constant_efficiency_one():
    # catches: the loss path leaking into cars without losses (their plans would change):
    # the trapezoidal battery row must be E_b - E_a + ds (F_d / eta_d - F_r eta_r)
    # + dt (bus_a + bus_b) / 2, written out here, at any point
    import casadi as ca

    from planner.ocp.program import Scales
    from planner.ocp.transcriptions import phase_numbers, trapezoidal_interval
    from planner.problem import VehicleModel
    from planner.solar import ConstantSolar

    scenario = make_scenario(car={"drive_efficiency": 0.9, "regen_efficiency": 0.7, "max_regen_force_n": 200.0, "aux_power_w": 30.0})
    model = VehicleModel(scenario, ConstantSolar(800.0))
    assert not model.has_losses
    scales = Scales(speed_mps=20.0, energy_j=1e6, time_s=1000.0, force_n=50.0, typical_force_n=40.0)
    interval = trapezoidal_interval(model, with_heading=False)
    numbers = phase_numbers(model, scales, {}, 1e6, 1.0).interval
    assert interval.n_out() == 2  # defects and wheel power only: no terminal rows
    rng = np.random.default_rng(3)
    for _ in range(5):
        va, vb, ea, eb, ta, tb = rng.uniform([1, 1, 1e6, 1e6, 0, 10], [30, 30, 2e6, 2e6, 5, 60])
        drive, regen, brake = rng.uniform(0, 200, 3)
        sa, sb = 1000.0, 1000.0 + rng.uniform(50, 500)
        sun_a, sun_b = rng.uniform(0, 1000, 2)
        defects, _ = interval([va, ea, ta], [vb, eb, tb], [drive, regen, brake], [sa, 0, 0], [sb, 0, 0],
                              [sun_a, 0, 0], [sun_b, 0, 0], 0.0, numbers)
        ds = sb - sa
        bus_a, bus_b = 30.0 - sun_a, 30.0 - sun_b
        row = (eb - ea) + ds * (drive / 0.9 - regen * 0.7) + (tb - ta) * 0.5 * (bus_a + bus_b)
        assert float(defects[2]) == pytest.approx(row / (ds * scales.force_n / 0.9), rel=1e-12, abs=1e-12)


# --------------------------------------------------------------------------------------
# 6. An efficiency map, made smooth by fitting the loss model to it
# --------------------------------------------------------------------------------------
def write_map(path: Path, loss_of, speeds, forces, noise=0.0, seed=0) -> Path:
    """A map CSV of the efficiency a loss function ``loss_of(V, F) [W]`` gives on a grid,
    written from the definitions (driving F V / (F V + P_loss), regenerating
    1 - P_loss / (|F| V)), with optional Gaussian noise in efficiency points."""
    rng = np.random.default_rng(seed)
    rows = ["# wheel speed, wheel force, efficiency", "speed_mps,force_n,efficiency"]
    for v in speeds:
        for f in forces:
            loss, wheel = loss_of(v, f), abs(f) * v
            eta = wheel / (wheel + loss) if f > 0 else 1.0 - loss / wheel
            eta = eta + noise * rng.standard_normal()
            if 0.2 < eta < 1.0:
                rows.append(f"{v:.6g},{f:.6g},{eta:.9f}")
    path.write_text("\n".join(rows) + "\n")
    return path


def model_loss(v, f, c=MOTOR_LOSSES):
    return (c["constant_loss_w"] + c["speed_loss_w_s_per_m"] * v + c["speed2_loss_w_s2_per_m2"] * v**2
            + c["force2_loss_w_per_n2"] * f**2)


def measured_loss(v, f):
    """A motor outside the fitted family: iron losses as V^1.3 (hysteresis and eddy
    currents mixed, where the family has V and V^2), copper and a power stage's
    conduction loss proportional to the current [W]."""
    return 11.0 + 0.25 * v**1.3 + 0.012 * v**2 + 4.5e-4 * f**2 + 0.03 * abs(f)


MAP_SPEEDS = np.arange(2.0, 36.0, 2.0)
MAP_FORCES = np.r_[-np.arange(20.0, 301.0, 20.0), np.arange(10.0, 601.0, 20.0)]


def test_map_fit_recovers_the_loss_model_it_was_sampled_from(tmp_path):
    # catches: the map's loss power of the wrong form (1 - eta in place of 1/eta - 1
    # driving, or the regenerating rows read as driving), a column mixed up, coefficients
    # returned in another order than the loss model takes them
    from planner.motor_map import read_motor_map

    fit = read_motor_map(write_map(tmp_path / "map.csv", model_loss, MAP_SPEEDS, MAP_FORCES))
    c = MOTOR_LOSSES
    expected = (c["constant_loss_w"], c["speed_loss_w_s_per_m"], c["speed2_loss_w_s2_per_m2"], c["force2_loss_w_per_n2"], 0.0)
    assert fit.coefficients == pytest.approx(expected, rel=1e-6, abs=1e-9)
    assert fit.worst_efficiency_error < 1e-8


def test_map_of_the_loss_model_plans_the_lap_of_its_energy_balance(tmp_path):
    # catches: a map read but not used by the optimiser (the plan would be the car's
    # nominal efficiency's), or fitted coefficients wired to the wrong loss terms
    route = Route.from_arrays(np.array([0.0, LAP_M]), np.full(2, 100.0))
    scenario = lap_scenario(tmp_path, motor=True)
    scenario.motor = load_scenario(write_scenario(
        tmp_path, car="", more=f'[motor]\nmodel = "map"\nfile = "{write_map(tmp_path / "map.csv", model_loss, MAP_SPEEDS, MAP_FORCES)}"'
    )).motor
    assert scenario.motor.model == "map"
    budget = LAP_WH * J_PER_WH
    speed = brentq(lambda v: lap_energy_j(scenario, True, False, False, v) - budget, 1.0, 35.0, xtol=1e-12, rtol=1e-14)
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=1000.0, global_guess=False))
    assert_consistent(plan, scenario, route, time_tolerance=1e-5, energy_tolerance=1e-5, work_tolerance=1e-5)
    expected = LAP_M / speed
    assert abs(plan.total_time_s - expected) / expected <= CLOSED_FORM_TOLERANCE


def test_smoothing_a_measured_map_changes_the_plans_energy_by_under_0_05_percent(tmp_path, capsys):
    # catches: a smoothing of the map that departs from it where the plan drives
    # (measured on this plan: a fit without the conduction term 1.1e-3 off, an unweighted
    # fit 3.2e-4, the weighted fit 2.5e-6); the motor's energy along the plan is
    # recomputed from the measured motor itself, not from the fit
    map_file = write_map(tmp_path / "measured.csv", measured_loss, MAP_SPEEDS, MAP_FORCES, noise=1e-3, seed=7)
    path = write_scenario(tmp_path, car="max_regen_force_n = 300", more=f'[motor]\nmodel = "map"\nfile = "{map_file}"')
    assert main(["check", str(path)]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"motor: map .*measured\.csv \(\d+ points\) fitted by least squares", printed), printed
    scenario = load_scenario(path)
    scenario.battery.capacity_wh, scenario.battery.final_soc = 80.0, 0.0
    scenario.race.initial_speed_kph, scenario.race.final_speed_kph = "free", "initial"
    route = hills()
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=100.0))
    assert_consistent(plan, scenario, route)
    drive, regen = plan.drive_force_n[:-1], plan.regen_force_n[:-1]
    dt = np.diff(plan.time_s)

    def motor_energy(loss_of):
        """Traction energy of the plan's held forces at its node speeds [J] (trapezoid in time)."""
        ends = [plan.speed_mps[:-1], plan.speed_mps[1:]]
        power = [drive * v + loss_of(v, drive) - np.maximum(regen * v - (loss_of(v, regen) - loss_of(v, 0.0)), 0.0)
                 for v in ends]
        return float(np.sum(0.5 * (power[0] + power[1]) * dt))

    c = scenario.motor
    fitted = motor_energy(lambda v, f: c.constant_loss_w + c.speed_loss_w_s_per_m * v + c.speed2_loss_w_s2_per_m2 * v**2
                          + c.force2_loss_w_per_n2 * f**2 + c.force_loss_w_per_n * np.abs(f))
    measured = motor_energy(measured_loss)
    print(f"\nmap fit: traction energy {fitted / J_PER_WH:.3f} Wh by the fit, {measured / J_PER_WH:.3f} Wh by the "
          f"measured motor ({(fitted - measured) / measured:+.2e}); worst efficiency error of the fit "
          f"{c.map_fit.worst_efficiency_error * 100:.2f} points")
    assert np.max(drive) > 50.0 and np.max(regen) > 1.0, "the plan should drive and regenerate"
    assert abs(fitted - measured) / measured <= 5e-4


BAD_MAPS = [
    ("speed_mps,force_n\n10,20\n", r"map\.csv line 1: the header needs the columns efficiency"),
    ("speed_mps,force_n,efficiency\n10,20,93\n", r"map\.csv line 2: efficiency 93 must be in \(0, 1\] \(a fraction"),
    ("speed_mps,force_n,efficiency\n10,0,0.9\n", r"map\.csv line 2: force_n must not be 0"),
    ("speed_mps,force_n,efficiency\n0,20,0.9\n", r"map\.csv line 2: speed_mps must be above 0"),
    ("speed_mps,force_n,efficiency\n10,20,high\n", r"map\.csv line 2: efficiency 'high' is not a number"),
    ("speed_mps,force_n,efficiency\n10,20,0.9\n12,30,0.92\n", r"map\.csv: the map needs at least 5 points, found 2"),
    ("speed_mps,force_n,efficiency\n" + "".join(f"10,{f},0.9\n" for f in (10, 20, 30, 40, 50)),
     r"map\.csv: the map needs at least 2 speeds and 2 forces"),
]


@pytest.mark.parametrize("text, expected", BAD_MAPS)
def test_bad_map_files_are_exit_2_naming_the_line(tmp_path, capsys, text, expected):
    # catches: a map that cannot describe a motor accepted (a fit to nonsense), a
    # traceback, a sentence without the file and line
    (tmp_path / "map.csv").write_text(text)
    path = write_scenario(tmp_path, car="", more='[motor]\nmodel = "map"\nfile = "map.csv"')
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(expected, err), err


# --------------------------------------------------------------------------------------
# 7. Parked charge through the pack: its charge limit and its resistance
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("pack, stored_w", [
    # 500 W capped at 300 W at the terminals; no resistance: 300 W stored
    ({"max_charge_power_w": 300.0}, 300.0),
    # capped at 300 W, then 120 V behind 0.5 Ohm: -V_oc I with 120 I - 0.5 I^2 = -300
    ({"max_charge_power_w": 300.0, "open_circuit_voltage_v": 120.0, "internal_resistance_ohm": 0.5},
     -120.0 * (120.0 - math.sqrt(120.0**2 + 4 * 0.5 * 300.0)) / (2 * 0.5)),
], ids=["charge limit", "charge limit and resistance"])
def test_a_stop_charges_through_the_packs_limit_and_resistance(pack, stored_w):
    # catches: a stop's charge that passes the pack's charge limit, or that stores the
    # terminal power without the pack's R I^2 (the stored power is written out above)
    route = Route.from_arrays(np.array([0.0, 20_000.0]), np.full(2, 100.0))
    scenario = make_scenario(
        # the aux load keeps the driving charge below the limit (the array is not curtailed
        # while driving: the limit is a constraint there); parked, no aux is drawn
        car={"drive_efficiency": 0.9, "aux_power_w": 250.0},
        battery={"capacity_wh": 400.0, "initial_soc": 0.5, "final_soc": 0.0, **pack},
        solar={"model": "constant", "power_w": 500.0},
        race={"initial_speed_kph": 0, "final_speed_kph": "free", "max_speed_kph": 100.0,
              "control_stops": [{"distance_km": 10.0, "minutes": 30, "name": "Check"}]},
    )
    plan = solve(scenario, route, SolveOptions(quiet=True, step_m=500.0))
    summary = plan.summary()
    resim = summary["resimulation"]
    assert resim["resimulation_time_error"] <= 1e-3 and resim["resimulation_energy_error"] <= 1e-3
    stop = summary["stops"][0]
    assert stop["charge_available_wh"] == pytest.approx(stored_w * 1800.0 / J_PER_WH, rel=1e-9)
    # the profile's battery across the stop (two nodes at one place) took all of it
    at_stop = np.flatnonzero(np.diff(plan.distance_m) == 0.0)
    assert at_stop.size == 1
    jump = plan.energy_j[at_stop[0] + 1] - plan.energy_j[at_stop[0]]
    assert jump == pytest.approx(stored_w * 1800.0, rel=1e-6), "the battery has room for it"
