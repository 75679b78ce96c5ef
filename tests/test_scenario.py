"""The scenario loader: every key, every validation rule, overrides, paths, and fuzzing."""

from __future__ import annotations

import atexit
import datetime as dt
import math
import re
import shutil
import tempfile
import textwrap
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from required_keys import with_required_keys

from planner.errors import InputError
from planner.physics import air_density
from planner.scenario import (
    Battery,
    Car,
    ControlStop,
    Environment,
    Race,
    RouteConfig,
    Scenario,
    Solar,
    SolverOptions,
    describe_scenario,
    load_scenario,
    scenario_from_dict,
)

NINE_THIRTY = dt.timezone(dt.timedelta(hours=9, minutes=30))

#: Every key of every section, INTERFACE.md's and the extensions (for the fuzzer).
SCHEMA_KEYS = {
    "route": ["file", "builtin", "step_m", "smoothing_m"],
    "car": [
        "mass_kg", "effective_mass_ratio", "drag_area_m2", "drag_coefficient", "frontal_area_m2",
        "lift_area_m2", "lift_coefficient", "mu1", "mu2_s_per_m", "drive_efficiency",
        "regen_efficiency", "max_drive_power_w", "max_drive_force_n", "max_regen_force_n",
        "max_brake_force_n", "aux_power_w", "yaw_drag_table",
    ],
    "battery": ["capacity_wh", "initial_soc", "min_soc", "max_soc", "final_soc"],
    "solar": ["model", "power_w", "array_area_m2", "array_efficiency", "array_tilt_deg", "file"],
    "environment": [
        "air_density_kg_m3", "air_pressure_pa", "air_temperature_k", "wind_speed_mps",
        "wind_from_deg", "wind_file",
    ],
    "race": [
        "start", "initial_speed_kph", "final_speed_kph", "max_speed_kph", "min_speed_kph",
        "driving_window", "control_stops", "charge_while_stopped", "stationary_tilt_deg",
    ],
    "solver": ["transcription", "max_iterations", "tolerance", "global_guess"],
}


# --------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------
def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """A scenario folder holding a route, an irradiance table and a wind table."""
    write(tmp_path, "route.csv", "distance_m,elevation_m\n0,0\n1000,1\n")
    write(tmp_path, "irradiance.csv", "time_s,ghi_w_m2\n0,800\n")
    write(tmp_path, "wind.csv", "time_s,distance_m,wind_speed_mps,wind_from_deg\n0,0,2,90\n")
    return tmp_path


def sections(**changes: dict) -> dict:
    """A minimal valid scenario dict (a built-in route and the required keys), with
    sections merged in."""
    data: dict = {"route": {"builtin": "flat_track"}}
    for name, table in changes.items():
        data.setdefault(name, {}).update(table)
    return with_required_keys(data)


#: A clear-sky sun with the keys it needs.
CLEAR_SKY = {"model": "clear-sky", "array_area_m2": 4.0, "array_efficiency": 0.24}
#: The required keys as TOML lines (car, battery; a constant sun).
REQUIRED_TOML = """\
[car]
mass_kg = 338
drag_area_m2 = 0.11
mu1 = 0.004
drive_efficiency = 0.9
max_drive_power_w = 5000
[battery]
capacity_wh = 5000
[solar]
model = "constant"
power_w = 800
"""


def error_of(data: dict, source: Path) -> str:
    with pytest.raises(InputError) as caught:
        scenario_from_dict(data, source=source)
    return str(caught.value)


def assert_one_sentence(message: str, label: str) -> None:
    assert message.startswith(f"{label}")
    assert "\n" not in message
    assert message.endswith((".", "?"))


FULL_TOML = """\
[route]
file = "route.csv"
step_m = 250
smoothing_m = 120.5

[car]
mass_kg = 300
effective_mass_ratio = 1.04
drag_coefficient = 0.12
frontal_area_m2 = 0.9
lift_coefficient = -0.05
mu1 = 0.005
mu2_s_per_m = 0.0002
drive_efficiency = 0.95
regen_efficiency = 0.7
max_drive_power_w = 4500
max_drive_force_n = 900
max_regen_force_n = 450
max_brake_force_n = 2500
aux_power_w = 35
yaw_drag_table = [[0, 1.0], [10, 0.95], [20, 0.85]]

[battery]
capacity_wh = 4800
initial_soc = 0.95
min_soc = 0.1
max_soc = 0.98
final_soc = 0.2

[solar]
model = "table"
array_area_m2 = 3.9
array_efficiency = 0.23
file = "irradiance.csv"

[environment]
air_pressure_pa = 98000
air_temperature_k = 305
wind_file = "wind.csv"

[race]
start = 2023-10-22T08:30:00+09:30
initial_speed_kph = "free"
final_speed_kph = "initial"
max_speed_kph = 110
min_speed_kph = 30
driving_window = ["08:00", "17:00"]
control_stops = [
    {distance_km = 1493, minutes = 30, name = "Alice Springs"},
    {distance_km = 322, name = "Katherine"},
]
charge_while_stopped = false

[solver]
transcription = "hermite-simpson"
max_iterations = 500
tolerance = 1e-7
global_guess = false
"""


# --------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------
def test_full_file_round_trip(folder: Path):
    path = write(folder, "scenario.toml", FULL_TOML)
    scenario = load_scenario(path)
    assert scenario.source == path.resolve()
    assert scenario.route == RouteConfig(file=(folder / "route.csv").resolve(), step_m=250.0, smoothing_m=120.5)
    car = scenario.car
    assert car.mass_kg == 300.0 and car.effective_mass_ratio == 1.04
    assert car.drag_area_m2 == pytest.approx(0.12 * 0.9, rel=1e-15)
    assert car.lift_area_m2 == pytest.approx(-0.05 * 0.9, rel=1e-15)
    assert (car.mu1, car.mu2_s_per_m) == (0.005, 0.0002)
    assert (car.drive_efficiency, car.regen_efficiency) == (0.95, 0.7)
    assert (car.max_drive_power_w, car.max_drive_force_n) == (4500.0, 900.0)
    assert (car.max_regen_force_n, car.max_brake_force_n, car.aux_power_w) == (450.0, 2500.0, 35.0)
    assert car.yaw_table_deg == [0.0, 10.0, 20.0]
    assert car.yaw_table_factor == [1.0, 0.95, 0.85]
    assert scenario.battery == Battery(capacity_wh=4800.0, initial_soc=0.95, min_soc=0.1, max_soc=0.98, final_soc=0.2)
    assert scenario.solar == Solar(
        model="table", array_area_m2=3.9, array_efficiency=0.23, file=(folder / "irradiance.csv").resolve(),
    )
    env = scenario.environment
    assert (env.air_pressure_pa, env.air_temperature_k) == (98000.0, 305.0)
    assert env.air_density_kg_m3 == pytest.approx(air_density(98000.0, 305.0), rel=1e-15)
    assert env.density == pytest.approx(98000.0 / (287.0 * 305.0), rel=1e-12)
    assert (env.wind_speed_mps, env.wind_from_deg, env.wind_file) == (0.0, 0.0, (folder / "wind.csv").resolve())
    race = scenario.race
    assert race.start == dt.datetime(2023, 10, 22, 8, 30, tzinfo=NINE_THIRTY)
    assert race.start.utcoffset() == dt.timedelta(hours=9, minutes=30)
    assert (race.initial_speed_kph, race.final_speed_kph) == ("free", "initial")
    assert (race.max_speed_kph, race.min_speed_kph) == (110.0, 30.0)
    assert race.driving_window == ("08:00", "17:00")
    # sorted by distance, default minutes filled in
    assert race.control_stops == [
        ControlStop(distance_km=322.0, minutes=30.0, name="Katherine"),
        ControlStop(distance_km=1493.0, minutes=30.0, name="Alice Springs"),
    ]
    assert race.charge_while_stopped is False and race.stationary_tilt_deg == 0.0
    assert scenario.solver == SolverOptions(transcription="hermite-simpson", max_iterations=500, tolerance=1e-7, global_guess=False)


def test_interface_example_loads_with_its_values(folder: Path):
    """The scenario block of INTERFACE.md, verbatim apart from the route file."""
    text = """\
    [route]
    file = "route.csv"      # CSV or GPX; or `builtin = "NAME"` for a route shipped in routes/
    step_m = 500               # target collocation interval length (optional)

    [car]
    mass_kg = 338.0            # total mass with driver, M
    effective_mass_ratio = 1.05  # M_e / M (rotating inertia)
    drag_area_m2 = 0.11        # c_D * A_D   (or drag_coefficient and frontal_area_m2)
    lift_area_m2 = 0.0         # c_L * A_D, positive up (optional)
    mu1 = 0.004                # rolling resistance, mu = mu1 + mu2 * V
    mu2_s_per_m = 0.0001
    drive_efficiency = 0.90    # battery -> wheel, while driving
    regen_efficiency = 0.0     # wheel -> battery, while braking with the motor; 0 = no regen
    max_drive_power_w = 5000   # at the wheel
    max_drive_force_n = 1000   # at the wheel (torque / wheel radius)
    max_regen_force_n = 0
    max_brake_force_n = 3000   # friction brakes, dissipative
    aux_power_w = 0            # constant electrical load while the battery is connected

    [battery]
    capacity_wh = 5000
    initial_soc = 1.0
    min_soc = 0.0              # never below, anywhere on the route
    final_soc = 0.0            # at least this at the finish

    [solar]
    model = "constant"         # "constant" | "clear-sky" | "table"
    power_w = 800              # constant: electrical power into the battery bus, day and night

    [environment]
    air_density_kg_m3 = 1.184  # or air_pressure_pa and air_temperature_k (ideal gas, R = 287 J/kg/K)
    wind_speed_mps = 0.0
    wind_from_deg = 0.0        # meteorological: direction the wind blows FROM, clockwise from north

    [race]
    start = "2023-10-22T08:30:00+09:30"   # needed by clear-sky sun and driving windows
    initial_speed_kph = 0      # a number, or "free"
    final_speed_kph = "free"   # a number, "free", or "initial" (same as the start: laps)
    max_speed_kph = 130        # everywhere; the route's own limits apply on top

    [solver]
    transcription = "trapezoidal"   # or "hermite-simpson"
    """
    scenario = load_scenario(write(folder, "scenario.toml", text))
    # The example's optional values are the dataclass defaults: the two must agree.
    assert scenario.car == Car(mass_kg=338.0, drag_area_m2=0.11, mu1=0.004, drive_efficiency=0.9, max_drive_power_w=5000.0)
    assert scenario.battery == Battery(capacity_wh=5000.0)
    assert scenario.solar == Solar(model="constant", power_w=800.0)
    assert scenario.environment == Environment()
    assert scenario.solver == SolverOptions()
    assert scenario.race == Race(start=dt.datetime(2023, 10, 22, 8, 30, tzinfo=NINE_THIRTY))
    lines = describe_scenario(scenario)
    assert "car.mass_kg = 338 kg (M_e = 354.9 kg)" in lines
    assert "solar: constant 800 W" in lines
    assert any(line.startswith("race: start 2023-10-22 08:30 +09:30, initial speed 0 km/h, final speed free, max 130 km/h")
               for line in lines)


def test_describe_mentions_every_section_with_units(folder: Path):
    lines = describe_scenario(load_scenario(write(folder, "scenario.toml", FULL_TOML)))
    text = "\n".join(lines)
    assert "car.drag_area_m2 = 0.108 m^2 (drag_coefficient x frontal_area_m2)" in lines
    assert "car.yaw_drag_table = 0 deg: 1, 10 deg: 0.95, 20 deg: 0.85" in lines
    assert "battery.capacity_wh = 4800 Wh (17.28 MJ)" in lines
    assert "battery.min_soc = 0.1 (480 Wh)" in lines
    assert f"solar: table {(folder / 'irradiance.csv').resolve()}" in text
    assert "air density 1.11955 kg/m^3 (from 98000 Pa and 305 K)" in text  # 98000 / (287 * 305) = 1.119552
    assert "race.driving_window: driving from 08:00 to 17:00 each day" in lines
    assert "race.control_stops: km 322 Katherine, 30 min" in lines
    assert lines.index("race.control_stops: km 322 Katherine, 30 min") < lines.index(
        "race.control_stops: km 1493 Alice Springs, 30 min")
    assert "race.charge_while_stopped = false, race.stationary_tilt_deg = 0 deg (default)" in lines
    assert "solver: hermite-simpson, max 500 iterations, tolerance 1e-07, global guess off" in lines
    assert "final speed equal to the initial speed" in text and "min 30 km/h" in text


def test_regen_zero_ignores_regen_force_in_description(tmp_path: Path):
    scenario = scenario_from_dict(sections(car={"regen_efficiency": 0, "max_regen_force_n": 400}))
    assert "car.max_regen_force_n = 400 N (ignored: no regeneration)" in describe_scenario(scenario)
    # regen efficiency > 0 with no regen force allowed is fine too
    scenario = scenario_from_dict(sections(car={"regen_efficiency": 0.8, "max_regen_force_n": 0}))
    assert (scenario.car.regen_efficiency, scenario.car.max_regen_force_n) == (0.8, 0.0)


def test_ints_are_fine_for_floats_and_stored_as_float():
    scenario = scenario_from_dict(sections(car={"mass_kg": 300, "drive_efficiency": 1}, battery={"capacity_wh": 4000}))
    assert scenario.car.mass_kg == 300.0 and isinstance(scenario.car.mass_kg, float)
    assert scenario.car.drive_efficiency == 1.0 and isinstance(scenario.battery.capacity_wh, float)


def test_input_dict_is_left_unchanged():
    data = sections(car={"drag_coefficient": 0.2, "frontal_area_m2": 1.0}, race={"control_stops": [{"distance_km": 9}, {"distance_km": 1}]})
    before = repr(data)
    scenario_from_dict(data)
    assert repr(data) == before


def test_dict_without_source_names_scenario_and_has_no_source():
    assert scenario_from_dict(sections()).source is None
    with pytest.raises(InputError, match=r"^scenario: car\.mass_kg = 0 is outside \(0, 100000\] kg\.$"):
        scenario_from_dict(sections(car={"mass_kg": 0}))


# --------------------------------------------------------------------------------------
# One rule, one message
# --------------------------------------------------------------------------------------
RANGE_CASES = [
    # (section, key, value, the message after "<file>: ")
    ("car", "drive_efficiency", 1.3, "car.drive_efficiency = 1.3 is outside (0, 1]."),
    ("car", "drive_efficiency", 0, "car.drive_efficiency = 0 is outside (0, 1]."),
    ("car", "regen_efficiency", -0.1, "car.regen_efficiency = -0.1 is outside [0, 1]."),
    ("car", "regen_efficiency", 1.01, "car.regen_efficiency = 1.01 is outside [0, 1]."),
    ("solar", "array_efficiency", 0.0, "solar.array_efficiency = 0.0 is outside (0, 1]."),
    ("car", "mass_kg", 0, "car.mass_kg = 0 is outside (0, 100000] kg."),
    ("car", "mass_kg", -338.0, "car.mass_kg = -338.0 is outside (0, 100000] kg."),
    ("car", "mass_kg", 1e300, "car.mass_kg = 1e+300 is outside (0, 100000] kg."),
    ("battery", "capacity_wh", 0, "battery.capacity_wh = 0 is outside [1, 100000000] Wh."),
    ("battery", "capacity_wh", -1, "battery.capacity_wh = -1 is outside [1, 100000000] Wh."),
    ("battery", "capacity_wh", 1e-9, "battery.capacity_wh = 1e-09 is outside [1, 100000000] Wh."),
    ("route", "step_m", 0, "route.step_m = 0 is outside (0, inf) m."),
    ("route", "step_m", -5, "route.step_m = -5 is outside (0, inf) m."),
    ("route", "smoothing_m", -1, "route.smoothing_m = -1 is outside [0, inf) m."),
    ("car", "effective_mass_ratio", 0.99, "car.effective_mass_ratio = 0.99 is outside [1, 10]."),
    ("car", "drag_area_m2", 0, "car.drag_area_m2 = 0 is outside (0, 100] m^2."),
    ("car", "lift_area_m2", -101, "car.lift_area_m2 = -101 is outside [-100, 100] m^2."),
    ("car", "mu1", -0.001, "car.mu1 = -0.001 is outside [0, 1]."),
    ("car", "mu2_s_per_m", -1e-5, "car.mu2_s_per_m = -1e-05 is outside [0, inf) s/m."),
    ("car", "max_drive_power_w", -1, "car.max_drive_power_w = -1 is outside [0, 100000000] W."),
    ("car", "max_drive_force_n", -1, "car.max_drive_force_n = -1 is outside [0, 10000000] N."),
    ("car", "max_regen_force_n", -1, "car.max_regen_force_n = -1 is outside [0, 10000000] N."),
    ("car", "max_brake_force_n", -0.5, "car.max_brake_force_n = -0.5 is outside [0, 10000000] N."),
    ("car", "aux_power_w", -20, "car.aux_power_w = -20 is outside [0, 100000000] W."),
    ("solar", "power_w", -800, "solar.power_w = -800 is outside [0, 100000000] W."),
    ("solar", "power_w", 1e300, "solar.power_w = 1e+300 is outside [0, 100000000] W."),
    ("solar", "array_area_m2", -4, "solar.array_area_m2 = -4 is outside (0, 1000] m^2."),
    ("solar", "array_tilt_deg", 91, "solar.array_tilt_deg = 91 is outside [0, 90] deg."),
    ("battery", "initial_soc", 1.1, "battery.initial_soc = 1.1 is outside [0, 1]."),
    ("battery", "min_soc", -0.1, "battery.min_soc = -0.1 is outside [0, 1]."),
    ("battery", "max_soc", 1.5, "battery.max_soc = 1.5 is outside [0, 1]."),
    ("battery", "final_soc", -0.01, "battery.final_soc = -0.01 is outside [0, 1]."),
    ("environment", "air_density_kg_m3", 0, "environment.air_density_kg_m3 = 0 is outside (0, inf) kg/m^3."),
    ("environment", "wind_speed_mps", -2, "environment.wind_speed_mps = -2 is outside [0, 100] m/s."),
    ("environment", "wind_from_deg", 361, "environment.wind_from_deg = 361 is outside [0, 360] deg."),
    ("race", "max_speed_kph", 0, "race.max_speed_kph = 0 is outside (0, inf) km/h."),
    ("race", "max_speed_kph", -10, "race.max_speed_kph = -10 is outside (0, inf) km/h."),
    ("race", "min_speed_kph", -1, "race.min_speed_kph = -1 is outside [0, inf) km/h."),
    ("race", "initial_speed_kph", -5, "race.initial_speed_kph = -5 is outside [0, 1000] km/h."),
    ("race", "final_speed_kph", 1e300, "race.final_speed_kph = 1e+300 is outside [0, 1000] km/h."),
    ("race", "stationary_tilt_deg", -1, "race.stationary_tilt_deg = -1 is outside [0, 90] deg."),
    ("solver", "max_iterations", 0, "solver.max_iterations = 0 is outside [1, 20000]."),
    ("solver", "max_iterations", 10**9, "solver.max_iterations = 1000000000 is outside [1, 20000]."),
    ("solver", "tolerance", 0, "solver.tolerance = 0 is outside [1e-12, 0.0001]."),
    ("solver", "tolerance", 1e10, "solver.tolerance = 10000000000.0 is outside [1e-12, 0.0001]."),
]


@pytest.mark.parametrize("section, key, value, expected", RANGE_CASES)
def test_out_of_range_names_file_key_value_and_range(tmp_path: Path, section, key, value, expected):
    source = tmp_path / "scenario.toml"
    message = error_of(sections(**{section: {key: value}}), source)
    assert message == f"{source}: {expected}"


TYPE_CASES = [
    ("car", "mass_kg", True, "car.mass_kg = true is not a number"),
    ("car", "mass_kg", "338", 'car.mass_kg = "338" is not a number'),
    ("car", "mass_kg", [338], "car.mass_kg = [338] is not a number"),
    ("car", "mass_kg", math.nan, "car.mass_kg = nan is not a finite number"),
    ("battery", "capacity_wh", math.inf, "battery.capacity_wh = inf is not a finite number"),
    ("car", "mass_kg", 10**400, "is not a finite number"),
    ("solver", "max_iterations", 3000.0, "solver.max_iterations = 3000.0 is not a whole number"),
    ("solver", "max_iterations", False, "solver.max_iterations = false is not a whole number"),
    ("solver", "global_guess", 1, "solver.global_guess = 1 is not true or false"),
    ("race", "charge_while_stopped", "yes", 'race.charge_while_stopped = "yes" is not true or false'),
    ("route", "builtin", 7, "route.builtin = 7 is not a string"),
    ("route", "builtin", "  ", 'route.builtin = "  " is empty'),
    ("race", "initial_speed_kph", "initial", 'race.initial_speed_kph = "initial" is neither a number of km/h nor "free"'),
    ("race", "initial_speed_kph", "fast", 'race.initial_speed_kph = "fast" is neither a number of km/h nor "free"'),
    ("race", "final_speed_kph", "same", 'race.final_speed_kph = "same" is neither a number of km/h nor "free" or "initial"'),
    ("race", "final_speed_kph", False, "race.final_speed_kph = false is not a number"),
    ("solar", "model", "sunny", 'solar.model = "sunny" is not one of "constant" or "clear-sky" or "table"'),
    ("solver", "transcription", "euler", 'solver.transcription = "euler" is not one of "trapezoidal" or "hermite-simpson"'),
    ("race", "start", "tomorrow", 'race.start = "tomorrow" is not an ISO date-time with a UTC offset'),
    ("race", "start", "2023-10-22", 'race.start = "2023-10-22" is not an ISO date-time'),
    ("race", "start", dt.date(2023, 10, 22), "race.start = 2023-10-22 is not an ISO date-time"),
    ("race", "start", "2023-13-22T08:30:00+09:30", "is not an ISO date-time"),
    ("route", "file", 3, "route.file = 3 is not a file name"),
]


@pytest.mark.parametrize("section, key, value, expected", TYPE_CASES)
def test_wrong_type_names_key_and_value(tmp_path: Path, section, key, value, expected):
    source = tmp_path / "scenario.toml"
    message = error_of(sections(**{section: {key: value}}), source)
    assert message.startswith(f"{source}: ")
    assert expected in message
    assert_one_sentence(message, str(source))


def test_unknown_key_suggests_the_closest(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    assert error_of(sections(car={"mas_kg": 3}), source) == f"{source}: unknown key car.mas_kg; did you mean car.mass_kg?"
    # a key that belongs to another section points there
    assert "did you mean car.mass_kg?" in error_of(sections(battery={"mass_kg": 3}), source)
    message = error_of(sections(race={"zzzz": 1}), source)
    assert "unknown key race.zzzz" in message and "known keys of [race] are start" in message


def test_unknown_section_suggests_the_closest(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    assert error_of(sections(cars={"mass_kg": 3}), source) == f"{source}: unknown section [cars]; did you mean [car]?"
    assert "did you mean car.mass_kg" in error_of({**sections(), "mass_kg": 300}, source)
    assert "car = 5 is not a table" in error_of({**sections(), "car": 5}, source)


def test_soc_ordering_rules(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    message = error_of(sections(battery={"initial_soc": 0.3, "min_soc": 0.4, "final_soc": 0.5}), source)
    assert "battery.min_soc = 0.4 is above battery.initial_soc = 0.3" in message
    message = error_of(sections(battery={"min_soc": 0.2, "final_soc": 0.1}), source)
    assert "battery.final_soc = 0.1 is below battery.min_soc = 0.2" in message
    message = error_of(sections(battery={"max_soc": 0.9, "initial_soc": 0.9, "final_soc": 0.95}), source)
    assert "battery.final_soc = 0.95 is above battery.max_soc = 0.9" in message
    message = error_of(sections(battery={"max_soc": 0.9}), source)
    assert "battery.initial_soc = 1.0 (the default) is above battery.max_soc = 0.9" in message
    ok = scenario_from_dict(sections(battery={"initial_soc": 0.5, "min_soc": 0.5, "final_soc": 0.5, "max_soc": 0.5}))
    assert ok.battery.final_soc == 0.5


def test_speed_rules(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    message = error_of(sections(race={"max_speed_kph": 20, "min_speed_kph": 30}), source)
    assert message == f"{source}: race.max_speed_kph = 20 is below race.min_speed_kph = 30; it must lie in [30, inf)."
    message = error_of(sections(race={"max_speed_kph": 100, "initial_speed_kph": 120}), source)
    assert "race.initial_speed_kph = 120 is outside [0, 100] km/h" in message
    message = error_of(sections(race={"final_speed_kph": 131}), source)
    assert "race.final_speed_kph = 131 is outside [0, 130] km/h" in message
    race = scenario_from_dict(sections(race={"initial_speed_kph": 130, "final_speed_kph": 60.5})).race
    assert (race.initial_speed_kph, race.final_speed_kph) == (130.0, 60.5)


def test_solar_table_needs_file(tmp_path: Path):
    message = error_of(sections(solar={"model": "table", "array_area_m2": 4, "array_efficiency": 0.2}), tmp_path / "s.toml")
    assert message == (f'{tmp_path / "s.toml"}: solar.file (solar.model = "table" needs it) is required and not given; '
                       "give the irradiance table, a CSV file.")


def test_route_needs_exactly_one_of_file_or_builtin(folder: Path):
    source = folder / "scenario.toml"
    assert "[route] has neither route.file nor route.builtin" in error_of({"car": {}}, source)
    assert "[route] has neither route.file nor route.builtin" in error_of({"route": {"step_m": 100}}, source)
    both = {"route": {"file": "route.csv", "builtin": "x"}}
    assert "[route] has both route.file and route.builtin" in error_of(both, source)
    assert scenario_from_dict(with_required_keys({"route": {"builtin": "hilly_road"}})).route.builtin == "hilly_road"


def test_drag_and_lift_alternative_forms(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    car = scenario_from_dict(sections(car={"drag_coefficient": 0.1, "frontal_area_m2": 1.2})).car
    assert car.drag_area_m2 == pytest.approx(0.12, rel=1e-15) and car.lift_area_m2 == 0.0
    car = scenario_from_dict(sections(car={"drag_area_m2": 0.1, "lift_coefficient": 0.2, "frontal_area_m2": 1.5})).car
    assert (car.drag_area_m2, car.lift_area_m2) == (0.1, pytest.approx(0.3, rel=1e-15))
    message = error_of(sections(car={"drag_area_m2": 0.1, "drag_coefficient": 0.1, "frontal_area_m2": 1.0}), source)
    assert "car.drag_area_m2 = 0.1 and car.drag_coefficient = 0.1 are both given" in message
    message = error_of(sections(car={"lift_area_m2": 0.0, "lift_coefficient": 0.1, "frontal_area_m2": 1.0}), source)
    assert "car.lift_area_m2 = 0.0 and car.lift_coefficient = 0.1 are both given" in message
    assert "car.drag_coefficient = 0.1 needs car.frontal_area_m2" in error_of(sections(car={"drag_coefficient": 0.1}), source)
    assert "car.lift_coefficient = 0.1 needs car.frontal_area_m2" in error_of(sections(car={"lift_coefficient": 0.1}), source)
    assert "car.frontal_area_m2 = 0 is outside (0, 100] m^2" in error_of(
        sections(car={"drag_coefficient": 0.1, "frontal_area_m2": 0}), source)


def test_yaw_drag_table_rules(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    car = scenario_from_dict(sections(car={"yaw_drag_table": []})).car
    assert car.yaw_table_deg == [] and car.yaw_table_factor == []
    assert "car.yaw_drag_table[1] = [10] is not a [yaw_deg, factor] pair" in error_of(
        sections(car={"yaw_drag_table": [[0, 1], [10]]}), source)
    assert "car.yaw_drag_table[1][0] = 0 is not above the previous yaw angle 10" in error_of(
        sections(car={"yaw_drag_table": [[10, 1], [0, 1]]}), source)
    assert "car.yaw_drag_table[0][1] = 0 is outside (0, inf)" in error_of(sections(car={"yaw_drag_table": [[0, 0]]}), source)
    assert "car.yaw_drag_table[0][0] = -5 is outside [0, 180] deg" in error_of(
        sections(car={"yaw_drag_table": [[-5, 1]]}), source)
    assert "car.yaw_drag_table = 1.0 is not a list" in error_of(sections(car={"yaw_drag_table": 1.0}), source)


def test_air_from_pressure_and_temperature(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    env = scenario_from_dict(sections(environment={"air_pressure_pa": 101325, "air_temperature_k": 288.15})).environment
    assert env.air_density_kg_m3 == pytest.approx(101325 / (287.0 * 288.15), rel=1e-12)
    message = error_of(sections(environment={"air_density_kg_m3": 1.2, "air_pressure_pa": 101325,
                                             "air_temperature_k": 288.15}), source)
    assert "environment.air_density_kg_m3 = 1.2 and environment.air_pressure_pa are both given" in message
    message = error_of(sections(environment={"air_pressure_pa": 101325}), source)
    assert "environment.air_pressure_pa = 101325 needs environment.air_temperature_k" in message
    message = error_of(sections(environment={"air_temperature_k": 300}), source)
    assert "environment.air_temperature_k = 300 needs environment.air_pressure_pa" in message
    assert "environment.air_temperature_k = -1 is outside (0, inf) K" in error_of(
        sections(environment={"air_pressure_pa": 1e5, "air_temperature_k": -1}), source)


def test_start_forms_and_when_an_offset_is_needed(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    aware = dt.datetime(2023, 10, 22, 8, 30, tzinfo=NINE_THIRTY)
    assert scenario_from_dict(sections(race={"start": "2023-10-22T08:30:00+09:30"})).race.start == aware
    assert scenario_from_dict(sections(race={"start": "2023-10-21T23:00:00Z"})).race.start == aware
    # naive: kept as given while nothing needs the clock
    naive = scenario_from_dict(sections(race={"start": "2023-10-22T08:30:00"})).race.start
    assert naive == dt.datetime(2023, 10, 22, 8, 30) and naive.tzinfo is None
    naive_toml = dt.datetime(2023, 10, 22, 8, 30)
    assert scenario_from_dict(sections(race={"start": naive_toml})).race.start == naive_toml
    message = error_of(sections(race={"start": naive_toml}, solar=CLEAR_SKY), source)
    assert 'race.start = 2023-10-22T08:30:00 has no UTC offset, which solar.model = "clear-sky" needs' in message
    message = error_of(sections(race={"start": "2023-10-22T08:30:00", "driving_window": ["08:00", "17:00"]}), source)
    assert 'race.start = "2023-10-22T08:30:00" has no UTC offset, which race.driving_window needs' in message
    message = error_of(sections(race={"driving_window": ["08:00", "17:00"]}), source)
    assert "race.start is not given, and race.driving_window needs it" in message
    assert "race.start is not given" in error_of(sections(solar=CLEAR_SKY), source)
    solar = scenario_from_dict(sections(solar=CLEAR_SKY, race={"start": aware})).solar
    assert solar.model == "clear-sky"


def test_driving_window_rules(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    start = {"start": "2023-10-22T08:30:00+09:30"}
    race = scenario_from_dict(sections(race={**start, "driving_window": ["8:00", dt.time(17, 0)]})).race
    assert race.driving_window == ("08:00", "17:00")
    assert 'race.driving_window[0] = "8am" is not a clock time HH:MM' in error_of(
        sections(race={**start, "driving_window": ["8am", "17:00"]}), source)
    assert 'race.driving_window[1] = "24:00" is not a clock time HH:MM' in error_of(
        sections(race={**start, "driving_window": ["08:00", "24:00"]}), source)
    assert 'race.driving_window = ["17:00", "08:00"] does not open before it closes' in error_of(
        sections(race={**start, "driving_window": ["17:00", "08:00"]}), source)
    assert "does not open before it closes" in error_of(sections(race={**start, "driving_window": ["08:00", "08:00"]}), source)
    assert 'race.driving_window = ["08:00"] is not a pair of clock times' in error_of(
        sections(race={**start, "driving_window": ["08:00"]}), source)


def test_control_stop_rules(tmp_path: Path):
    source = tmp_path / "scenario.toml"

    def stops(*entries):
        return sections(race={"control_stops": list(entries)})

    assert "race.control_stops[0].minutes = 0 is outside (0, inf) min" in error_of(
        stops({"distance_km": 322, "minutes": 0}), source)
    assert "race.control_stops[0].minutes = -30 is outside (0, inf) min" in error_of(
        stops({"distance_km": 322, "minutes": -30}), source)
    assert "race.control_stops has two stops at distance_km = 322" in error_of(
        stops({"distance_km": 322}, {"distance_km": 1000}, {"distance_km": 322.0}), source)
    assert "race.control_stops[0] = {minutes = 30} has no distance_km" in error_of(stops({"minutes": 30}), source)
    assert "unknown key race.control_stops[0].minute; did you mean minutes?" in error_of(
        stops({"distance_km": 322, "minute": 30}), source)
    assert "race.control_stops[0].distance_km = -1 is outside (0, inf) km" in error_of(stops({"distance_km": -1}), source)
    assert "race.control_stops[0].name = 5 is not a string" in error_of(stops({"distance_km": 1, "name": 5}), source)
    assert "race.control_stops[0] = 322 is not a table" in error_of(stops(322), source)
    race = scenario_from_dict(stops({"distance_km": 900, "minutes": 15}, {"distance_km": 100.5})).race
    assert race.control_stops == [ControlStop(100.5, 30.0, ""), ControlStop(900.0, 15.0, "")]


# --------------------------------------------------------------------------------------
# Files and paths
# --------------------------------------------------------------------------------------
def test_toml_syntax_error_gives_file_and_line(tmp_path: Path):
    path = write(tmp_path, "scenario.toml", '[route]\nbuiltin = "x"\n\n[car]\nmass_kg = = 3\n')
    with pytest.raises(InputError) as caught:
        load_scenario(path)
    message = str(caught.value)
    assert message.startswith(f"{path} line 5: not valid TOML (")
    assert re.search(r"column \d+\)\.$", message)
    duplicated = write(tmp_path, "twice.toml", '[route]\nbuiltin = "x"\nbuiltin = "y"\n')
    with pytest.raises(InputError, match=r"twice\.toml line 3: not valid TOML"):
        load_scenario(duplicated)


def test_not_utf8_is_an_input_error(tmp_path: Path):
    path = tmp_path / "scenario.toml"
    path.write_bytes(b'[route]\nbuiltin = "\xff"\n')
    with pytest.raises(InputError, match=r"scenario\.toml line 2: not valid TOML \(the file is not UTF-8 text\)\.$"):
        load_scenario(path)


def test_missing_scenario_file(tmp_path: Path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(InputError, match=re.escape(f"{path}: no such scenario file.")):
        load_scenario(path)
    with pytest.raises(InputError, match="is a folder, not a scenario file"):
        load_scenario(tmp_path)


def test_paths_are_relative_to_the_scenario_file(folder: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    nested = folder / "scenarios" / "wsc"
    write(nested, "data/route.csv", "distance_m,elevation_m\n0,0\n1,0\n")
    write(nested, "sun.csv", "time_s,ghi_w_m2\n0,1\n")
    path = write(nested, "scenario.toml", """\
        [route]
        file = "data/route.csv"
        [car]
        mass_kg = 338
        drag_area_m2 = 0.11
        mu1 = 0.004
        drive_efficiency = 0.9
        max_drive_power_w = 5000
        [battery]
        capacity_wh = 5000
        [solar]
        model = "table"
        file = "sun.csv"
        array_area_m2 = 4
        array_efficiency = 0.24
        [environment]
        wind_file = "../../wind.csv"
        """)
    monkeypatch.chdir(folder)  # a route.csv exists here too: it must not be the one taken
    scenario = load_scenario(Path("scenarios/wsc/scenario.toml"))
    assert scenario.route.file == (nested / "data" / "route.csv").resolve()
    assert scenario.solar.file == (nested / "sun.csv").resolve()
    assert scenario.environment.wind_file == (folder / "wind.csv").resolve()
    assert scenario.source == path.resolve()


@pytest.mark.parametrize("section, key", [("route", "file"), ("solar", "file"), ("environment", "wind_file")])
def test_missing_path_names_key_and_resolved_path(folder: Path, section, key):
    source = folder / "scenario.toml"
    data = sections(**{section: {key: "missing.csv"}})
    data["route"] = {"file": "missing.csv"} if section == "route" else {"builtin": "flat_track"}
    message = error_of(data, source)
    resolved = (folder / "missing.csv").resolve()
    assert message == f'{source}: {section}.{key} = "missing.csv" names {resolved}, which does not exist.'
    data["route"] = {"file": "."} if section == "route" else {"builtin": "flat_track"}
    if section != "route":
        data[section][key] = "."
    assert "which is not a file" in error_of(data, source)


def test_dict_paths_without_source_use_the_working_folder(folder: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(folder)
    assert scenario_from_dict(with_required_keys({"route": {"file": "route.csv"}})).route.file == (folder / "route.csv").resolve()


# --------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------
@pytest.fixture
def small_file(folder: Path) -> Path:
    return write(folder, "scenario.toml", """\
        [route]
        file = "route.csv"
        [car]
        mass_kg = 338
        drag_area_m2 = 0.11
        mu1 = 0.004
        drive_efficiency = 0.9
        max_drive_power_w = 5000
        [battery]
        capacity_wh = 5000
        [solar]
        model = "constant"
        power_w = 800
        [race]
        max_speed_kph = 130
        """)


def test_overrides_are_parsed_as_toml_values(small_file: Path):
    scenario = load_scenario(small_file, [
        "car.mass_kg=300",
        "solar.power_w = 900.5",
        "race.initial_speed_kph=free",
        "race.final_speed_kph=initial",
        "race.start=2023-10-22T08:30:00+09:30",
        'race.driving_window=["08:00", "17:00"]',
        "race.control_stops=[{distance_km=322, minutes=30, name='Katherine'}]",
        "race.charge_while_stopped=false",
        "solver.max_iterations=100",
        "solver.transcription=hermite-simpson",
        "car.yaw_drag_table=[[0, 1], [15, 0.9]]",
    ])
    assert scenario.car.mass_kg == 300.0
    assert scenario.solar.power_w == 900.5
    assert (scenario.race.initial_speed_kph, scenario.race.final_speed_kph) == ("free", "initial")
    assert scenario.race.start == dt.datetime(2023, 10, 22, 8, 30, tzinfo=NINE_THIRTY)
    assert scenario.race.driving_window == ("08:00", "17:00")
    assert scenario.race.control_stops == [ControlStop(322.0, 30.0, "Katherine")]
    assert scenario.race.charge_while_stopped is False
    assert scenario.solver.max_iterations == 100 and scenario.solver.transcription == "hermite-simpson"
    assert scenario.car.yaw_table_deg == [0.0, 15.0]


def test_overrides_apply_before_validation(folder: Path):
    path = write(folder, "scenario.toml", '[route]\nbuiltin = "flat_track"\n' + REQUIRED_TOML.replace("drive_efficiency = 0.9", "drive_efficiency = 1.3"))
    with pytest.raises(InputError, match=r"car\.drive_efficiency = 1\.3 is outside \(0, 1\]"):
        load_scenario(path)
    assert load_scenario(path, ["car.drive_efficiency=0.93"]).car.drive_efficiency == 0.93
    with pytest.raises(InputError, match=r"car\.mass_kg = -3 \(from --set\) is outside \(0, 100000\] kg\.$"):
        load_scenario(path, ["car.drive_efficiency=0.9", "car.mass_kg=-3"])
    with pytest.raises(InputError, match=r'car\.mass_kg = "heavy" \(from --set\) is not a number'):
        load_scenario(path, ["car.drive_efficiency=0.9", "car.mass_kg=heavy"])


def test_override_of_unknown_key_names_it(small_file: Path):
    with pytest.raises(InputError) as caught:
        load_scenario(small_file, ["car.mas_kg=300"])
    assert str(caught.value) == f"{small_file}: --set car.mas_kg=300 names unknown key car.mas_kg; did you mean car.mass_kg?"
    with pytest.raises(InputError, match=r"--set cars\.mass_kg=300 names unknown section \[cars\]; did you mean \[car\]\?"):
        load_scenario(small_file, ["cars.mass_kg=300"])
    with pytest.raises(InputError, match=r'--set "mass_kg" is not of the form section\.key=VALUE'):
        load_scenario(small_file, ["mass_kg"])
    with pytest.raises(InputError, match=r"--set mass_kg=3 does not name a key as section\.key"):
        load_scenario(small_file, ["mass_kg=3"])
    with pytest.raises(InputError, match=r"override car\.mas_kg names unknown key car\.mas_kg"):
        load_scenario(small_file, {"car.mas_kg": 300})


def test_dict_overrides(small_file: Path):
    scenario = load_scenario(small_file, {"car.mass_kg": 250, "battery": {"capacity_wh": 3000}})
    assert scenario.car.mass_kg == 250.0 and scenario.battery.capacity_wh == 3000.0
    with pytest.raises(InputError, match=r"car\.mass_kg = \"250\" \(from overrides\) is not a number"):
        load_scenario(small_file, {"car.mass_kg": "250"})  # dict values are used as they are


def test_override_of_one_form_replaces_the_other(small_file: Path):
    scenario = load_scenario(small_file, ["route.builtin=hilly_road"])
    assert scenario.route.builtin == "hilly_road" and scenario.route.file is None
    car = load_scenario(small_file, ["car.drag_coefficient=0.1", "car.frontal_area_m2=1.0"]).car
    assert car.drag_area_m2 == pytest.approx(0.1, rel=1e-15)
    env = load_scenario(small_file, ["environment.air_pressure_pa=90000", "environment.air_temperature_k=300"]).environment
    assert env.air_density_kg_m3 == pytest.approx(90000 / (287.0 * 300), rel=1e-12)
    # two overrides of both forms are still both given
    with pytest.raises(InputError, match="are both given"):
        load_scenario(small_file, ["car.drag_coefficient=0.1", "car.frontal_area_m2=1.0", "car.drag_area_m2=0.2"])


# --------------------------------------------------------------------------------------
# Property-based: never anything but a Scenario or an InputError
# --------------------------------------------------------------------------------------
FUZZ_DIR = Path(tempfile.mkdtemp(prefix="scenario-fuzz-"))
for _name in ("route.csv", "irradiance.csv", "wind.csv"):
    (FUZZ_DIR / _name).write_text("distance_m,elevation_m\n0,0\n1,0\n", encoding="utf-8")
atexit.register(shutil.rmtree, FUZZ_DIR, ignore_errors=True)
FUZZ_SOURCE = FUZZ_DIR / "scenario.toml"

WORDS = ["free", "initial", "constant", "clear-sky", "table", "trapezoidal", "hermite-simpson",
         "08:00", "17:00", "25:61", "2023-10-22T08:30:00+09:30", "2023-10-22T08:30:00", "2023-10-22",
         "route.csv", "missing.csv", ".", "", "\x00"]
OFFSETS = st.integers(-14 * 60, 14 * 60).map(lambda minutes: dt.timezone(dt.timedelta(minutes=minutes)))
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-10, 5000),
    st.integers(),
    st.floats(-10, 2000),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(WORDS),
    st.text(max_size=8),
    st.datetimes(timezones=st.none() | OFFSETS),
    st.dates(),
    st.times(),
)
STOP_KEYS = st.sampled_from(["distance_km", "minutes", "name", "minute"])
VALUES = st.recursive(
    SCALARS,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(STOP_KEYS | st.text(max_size=4), children, max_size=3),
    max_leaves=8,
)


#: Values that are often right for a key, so that the fuzzer also gets past the first key.
LIKELY = {
    "model": st.sampled_from(["constant", "clear-sky", "table", "sunny"]),
    "transcription": st.sampled_from(["trapezoidal", "hermite-simpson", "euler"]),
    "start": st.sampled_from(["2023-10-22T08:30:00+09:30", "2023-10-22T08:30:00", "noon"])
    | st.datetimes(timezones=st.none() | OFFSETS),
    "initial_speed_kph": st.sampled_from(["free", "initial", 0, 50.5]),
    "final_speed_kph": st.sampled_from(["free", "initial", 0, 200]),
    "driving_window": st.lists(st.sampled_from(["08:00", "17:00", "8:00", "25:00"]) | st.times(), max_size=3),
    "control_stops": st.lists(st.fixed_dictionaries({"distance_km": st.integers(-1, 5)},
                                                    optional={"minutes": st.integers(-1, 40), "name": st.text(max_size=3)}),
                              max_size=3),
    "yaw_drag_table": st.lists(st.lists(st.integers(-1, 30) | st.floats(0, 2), min_size=1, max_size=3), max_size=4),
    "file": st.sampled_from(["route.csv", "missing.csv", ".", "\x00"]),
    "wind_file": st.sampled_from(["route.csv", "missing.csv"]),
    "builtin": st.sampled_from(["flat_track", "wsc", ""]),
    "charge_while_stopped": st.booleans(),
    "global_guess": st.booleans(),
    "max_iterations": st.integers(-1, 5000),
}
NUMBERS = st.floats(-0.1, 1.0) | st.integers(0, 3) | st.floats(0, 1000)


@st.composite
def section_strategy(draw, keys: list[str]):
    chosen = draw(st.lists(st.sampled_from(keys), unique=True, max_size=len(keys)))
    table = {key: draw(value_strategy(draw, key)) for key in chosen}
    if draw(one_in(40)):
        table[draw(st.text(max_size=6))] = draw(SCALARS)
    return table


def one_in(n: int):
    """True about once in ``n`` draws (a middle value: hypothesis favours the ends)."""
    return st.integers(0, n - 1).map(lambda i: i == n // 2)


def value_strategy(draw, key: str):
    return VALUES if draw(one_in(8)) else st.one_of(LIKELY.get(key, NUMBERS), NUMBERS)


FRESH_DICTS = st.fixed_dictionaries(
    {"route": st.fixed_dictionaries({"builtin": st.just("flat_track")}) | section_strategy(SCHEMA_KEYS["route"])},
    optional={name: section_strategy(keys) for name, keys in SCHEMA_KEYS.items() if name != "route"},
)


@st.composite
def mutated_full_scenario(draw):
    """The valid FULL_TOML scenario with one to three keys replaced or removed."""
    data = {name: dict(table) for name, table in tomllib.loads(FULL_TOML).items()}
    for _ in range(draw(st.integers(1, 3))):
        section = draw(st.sampled_from(sorted(SCHEMA_KEYS)))
        key = draw(st.sampled_from(SCHEMA_KEYS[section]))
        if draw(one_in(4)):
            data[section].pop(key, None)
        else:
            data[section][key] = draw(value_strategy(draw, key))
    return data


SCENARIO_DICTS = FRESH_DICTS | mutated_full_scenario()


def outcome_of(call) -> str:
    try:
        result = call()
    except InputError as error:
        assert_one_sentence(str(error), "")
        return "error"
    assert isinstance(result, Scenario)
    describe_scenario(result)  # describing any valid scenario works
    return "scenario"


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(SCENARIO_DICTS)
def test_random_dicts_give_a_scenario_or_an_input_error(data):
    outcome_of(lambda: scenario_from_dict(data, source=FUZZ_SOURCE))


TOML_LINES = [
    "[route]", 'builtin = "wsc"', 'builtin = "flat_track"', 'file = "route.csv"', "[car]", "mass_kg = 338", "mass_kg = -1", "[battery]",
    "min_soc = 0.5", "final_soc = 0.1", "[race]", "start = 2023-10-22T08:30:00", "start = 2023-10-22T08:30:00+09:30",
    'driving_window = ["08:00", "17:00"]', "control_stops = [{distance_km = 1}, {distance_km = 1}]", "[solar]",
    'model = "clear-sky"', "x = nan", "[[car]]", "a.b.c = 1", "[solver]", "max_iterations = 1.5", "= 3", '"',
]


@FUZZ
@given(st.one_of(
    st.binary(max_size=300),
    st.text(max_size=300).map(lambda text: text.encode("utf-8", "surrogatepass")),
    st.lists(st.sampled_from(TOML_LINES) | st.text(max_size=12), max_size=14).map(lambda lines: "\n".join(lines).encode("utf-8", "surrogatepass")),
))
def test_random_files_give_a_scenario_or_an_input_error(content: bytes):
    FUZZ_SOURCE.write_bytes(content)
    outcome_of(lambda: load_scenario(FUZZ_SOURCE))


@FUZZ
@given(st.lists(st.text(max_size=30) | st.sampled_from(["car.mass_kg=", "race.start=2023-10-22T08:30", "car.mass_kg=[1",
                                                        "route.file=missing.csv", "solar.model=table", "x.y=1"]), max_size=4))
def test_random_overrides_give_a_scenario_or_an_input_error(overrides):
    FUZZ_SOURCE.write_text('[route]\nbuiltin = "flat_track"\n' + REQUIRED_TOML, encoding="utf-8")
    outcome_of(lambda: load_scenario(FUZZ_SOURCE, overrides))


# --------------------------------------------------------------------------------------
# No silent defaults: required keys, keys that do not apply, defaults marked
# --------------------------------------------------------------------------------------
#: A complete scenario dict of the required keys only (constant sun).
REQUIRED_ONLY = {
    "route": {"builtin": "flat_track"},
    "car": {"mass_kg": 300, "drag_area_m2": 0.1, "mu1": 0.004, "drive_efficiency": 0.95, "max_drive_power_w": 4000},
    "battery": {"capacity_wh": 3000},
    "solar": {"model": "constant", "power_w": 700},
}


def without(section: str, key: str) -> dict:
    data = {name: dict(table) for name, table in REQUIRED_ONLY.items()}
    del data[section][key]
    return data


@pytest.mark.parametrize("dotted", [
    "car.mass_kg", "car.drag_area_m2", "car.mu1", "car.drive_efficiency", "car.max_drive_power_w",
    "battery.capacity_wh", "solar.model", "solar.power_w",
])
def test_each_required_key_is_an_error_when_missing(tmp_path: Path, dotted):
    source = tmp_path / "scenario.toml"
    section, key = dotted.split(".")
    message = error_of(without(section, key), source)
    assert message.startswith(f"{source}: {dotted}")
    assert "is required and not given; give " in message
    assert_one_sentence(message, str(source))


def test_required_keys_alone_make_a_scenario_with_the_documented_defaults():
    scenario = scenario_from_dict(REQUIRED_ONLY)
    assert scenario.car == Car(mass_kg=300.0, drag_area_m2=0.1, mu1=0.004, drive_efficiency=0.95, max_drive_power_w=4000.0)
    assert (scenario.car.mu2_s_per_m, scenario.car.effective_mass_ratio, scenario.car.max_drive_force_n) == (0.0001, 1.05, 1000.0)
    assert scenario.battery == Battery(capacity_wh=3000.0, initial_soc=1.0, min_soc=0.0, max_soc=1.0, final_soc=0.0)
    assert scenario.race.max_speed_kph == 130.0 and scenario.environment.air_density_kg_m3 == 1.184


def test_a_file_with_only_a_route_lists_every_missing_key(tmp_path: Path):
    path = write(tmp_path, "scenario.toml", '[route]\nbuiltin = "flat_track"\n')
    with pytest.raises(InputError) as caught:
        load_scenario(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: 7 required keys are not given (car.mass_kg: the total mass with driver, in kg; ")
    for key in ("car.drag_area_m2", "car.mu1", "car.drive_efficiency", "car.max_drive_power_w",
                "battery.capacity_wh", "solar.model"):
        assert key in message
    assert_one_sentence(message, str(path))


def test_drag_as_coefficient_and_area_counts_as_given():
    data = without("car", "drag_area_m2")
    data["car"].update(drag_coefficient=0.1, frontal_area_m2=1.0)
    assert scenario_from_dict(data).car.drag_area_m2 == pytest.approx(0.1)


@pytest.mark.parametrize("solar, missing", [
    ({"model": "clear-sky", "array_area_m2": 4}, "solar.array_efficiency"),
    ({"model": "clear-sky", "array_efficiency": 0.2}, "solar.array_area_m2"),
    ({"model": "table", "file": "irradiance.csv", "array_area_m2": 4}, "solar.array_efficiency"),
])
def test_each_sun_model_needs_its_keys(folder: Path, solar, missing):
    data = {**REQUIRED_ONLY, "solar": solar, "race": {"start": "2023-10-22T08:30:00+09:30"}}
    message = error_of(data, folder / "scenario.toml")
    assert f'{missing} (solar.model = "{solar["model"]}" needs it) is required and not given' in message


@pytest.mark.parametrize("solar, key", [
    ({**CLEAR_SKY, "power_w": 800}, "solar.power_w = 800"),
    ({**CLEAR_SKY, "file": "irradiance.csv"}, 'solar.file = "irradiance.csv"'),
    ({"model": "constant", "power_w": 800, "array_area_m2": 4}, "solar.array_area_m2 = 4"),
    ({"model": "constant", "power_w": 800, "array_efficiency": 0.2}, "solar.array_efficiency = 0.2"),
    ({"model": "constant", "power_w": 800, "array_tilt_deg": 5}, "solar.array_tilt_deg = 5"),
    ({"model": "table", "file": "irradiance.csv", "array_area_m2": 4, "array_efficiency": 0.2, "power_w": 1},
     "solar.power_w = 1"),
])
def test_a_solar_key_the_model_does_not_use_is_an_error(folder: Path, solar, key):
    source = folder / "scenario.toml"
    data = {**REQUIRED_ONLY, "solar": solar, "race": {"start": "2023-10-22T08:30:00+09:30"}}
    message = error_of(data, source)
    assert message.startswith(f'{source}: {key} does not apply to solar.model = "{solar["model"]}", which takes ')
    assert message.endswith("; remove it.")


def test_race_and_wind_keys_that_do_not_apply_are_errors(folder: Path):
    source = folder / "scenario.toml"
    message = error_of({**REQUIRED_ONLY, "race": {"stationary_tilt_deg": 30}}, source)
    assert "race.stationary_tilt_deg = 30 applies only to races with stops" in message
    message = error_of({**REQUIRED_ONLY, "race": {"charge_while_stopped": False}}, source)
    assert "race.charge_while_stopped = false applies only to races with stops" in message
    window = {"start": "2023-10-22T08:30:00+09:30", "driving_window": ["08:00", "17:00"]}
    message = error_of({**REQUIRED_ONLY, "race": {**window, "stationary_tilt_deg": 30}}, source)
    assert 'race.stationary_tilt_deg = 30 applies only to solar.model = "clear-sky"' in message
    assert scenario_from_dict({**REQUIRED_ONLY, "solar": CLEAR_SKY, "race": {**window, "stationary_tilt_deg": 30}})
    message = error_of({**REQUIRED_ONLY, "environment": {"wind_file": "wind.csv", "wind_speed_mps": 2}}, source)
    assert "environment.wind_speed_mps = 2 and environment.wind_file are both given" in message


def test_an_override_of_the_sun_model_drops_the_keys_of_the_file_s_model(folder: Path):
    path = write(folder, "scenario.toml", '[route]\nbuiltin = "flat_track"\n[race]\nstart = "2023-10-22T08:30:00+09:30"\n'
                 + REQUIRED_TOML)
    scenario = load_scenario(path, ["solar.model=clear-sky", "solar.array_area_m2=4", "solar.array_efficiency=0.2"])
    assert scenario.solar == Solar(model="clear-sky", array_area_m2=4.0, array_efficiency=0.2)
    with pytest.raises(InputError, match=r"solar\.array_area_m2 \(solar\.model = \"clear-sky\" needs it\)"):
        load_scenario(path, ["solar.model=clear-sky", "solar.array_efficiency=0.2"])


def test_check_marks_the_values_that_are_defaults():
    lines = describe_scenario(scenario_from_dict(REQUIRED_ONLY))
    assert "car.mass_kg = 300 kg (M_e = 315 kg)" in lines
    assert "car.mu2_s_per_m = 0.0001 s/m (default)" in lines
    assert "car.mu1 = 0.004" in lines
    assert "battery.capacity_wh = 3000 Wh (10.8 MJ)" in lines
    assert "battery.initial_soc = 1 (3000 Wh) (default)" in lines
    assert "car.regen_efficiency = 0 (default; no regeneration)" in lines
    assert any(line.startswith("race: start not given, initial speed 0 km/h (default)") for line in lines)
    assert any("max 130 km/h (default)" in line for line in lines)
    stated = describe_scenario(scenario_from_dict({**REQUIRED_ONLY, "race": {"max_speed_kph": 130}}))
    assert any("max 130 km/h, min" in line for line in stated)


# --------------------------------------------------------------------------------------
# Physics bounds, files and names
# --------------------------------------------------------------------------------------
def test_lift_that_carries_the_car_within_its_speeds_is_refused(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    message = error_of(sections(car={"lift_area_m2": 10}), source)
    # 10 m^2 * 1.184 / 2 * (130 / 3.6)^2 = 7,720 N against 338 kg * g = 3,315 N
    assert message == (f"{source}: car.lift_area_m2 = 10 lifts 7,720 N at 130 km/h (race.max_speed_kph), at least the "
                       "car's weight of 3,315 N, so the tyres would leave the road; car.lift_area_m2 must stay below 4.29 m^2.")
    assert "car.lift_coefficient = 5 lifts" in error_of(sections(car={"lift_coefficient": 5, "frontal_area_m2": 2}), source)
    # a speed range capped by what the car can reach: 5 kW against 0.11 m^2 of drag, ~153 km/h
    message = error_of(sections(car={"lift_area_m2": 4}, race={"max_speed_kph": 1e6}), source)
    assert "km/h (the car's top speed on the level)" in message
    assert scenario_from_dict(sections(car={"lift_area_m2": 0.5})).car.lift_area_m2 == 0.5
    assert scenario_from_dict(sections(car={"lift_area_m2": -2.0})).car.lift_area_m2 == -2.0  # downforce


def test_a_byte_order_mark_is_read(tmp_path: Path):
    path = tmp_path / "scenario.toml"
    path.write_bytes(b"\xef\xbb\xbf" + ('[route]\nbuiltin = "flat_track"\n' + REQUIRED_TOML).encode())
    assert load_scenario(path).car.mass_kg == 338.0


def test_an_unknown_builtin_route_names_the_file_and_the_routes(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    message = error_of(sections(route={"builtin": "wsc2023"}), source)
    assert message.startswith(f'{source}: route.builtin = "wsc2023" is not a built-in route; the built-in routes are ')
    assert "flat_track" in message and "hilly_road" in message
    assert scenario_from_dict(sections(route={"builtin": "flat_track.csv"})).route.builtin == "flat_track.csv"


def test_a_control_stop_as_long_as_the_window_is_refused_naming_the_file(tmp_path: Path):
    source = tmp_path / "scenario.toml"
    race = {"start": "2023-10-22T08:30:00+09:30", "driving_window": ["08:00", "09:00"],
            "control_stops": [{"distance_km": 5, "minutes": 60, "name": "Katherine"}]}
    message = error_of(sections(race=race), source)
    assert message == (f"{source}: race.control_stops[0] (Katherine) lasts 60 minutes, not less than the 60 minutes "
                       "of race.driving_window; a stop is served within one day.")


def test_huge_numbers_are_shown_short():
    message = error_of(sections(car={"mass_kg": 10**300}), Path("s.toml"))
    assert len(message) < 120 and "1e300..." in message


def test_a_power_table_needs_no_array_and_refuses_one(folder: Path):
    source = folder / "scenario.toml"
    write(folder, "power.csv", "# the array's own power\ntime_s,power_w\n0,800\n3600,900\n")
    solar = {"model": "table", "file": "power.csv"}
    assert scenario_from_dict({**REQUIRED_ONLY, "solar": solar}, source=source).solar.file == (folder / "power.csv").resolve()
    message = error_of({**REQUIRED_ONLY, "solar": {**solar, "array_area_m2": 4}}, source)
    assert 'solar.array_area_m2 = 4 does not apply to solar.model = "table" with a power_w table, which takes file' in message
    write(folder, "irradiance_table.csv", "time_s,irradiance_w_m2\n0,800\n")
    message = error_of({**REQUIRED_ONLY, "solar": {"model": "table", "file": "irradiance_table.csv"}}, source)
    assert "2 required keys are not given (solar.array_area_m2" in message


def test_check_describes_a_power_table_without_an_array(folder: Path):
    write(folder, "power.csv", "time_s,power_w\n0,800\n3600,900\n")
    scenario = scenario_from_dict({**REQUIRED_ONLY, "solar": {"model": "table", "file": "power.csv"}}, source=folder / "s.toml")
    assert f"solar: table {(folder / 'power.csv').resolve()} of the array's power" in describe_scenario(scenario)
