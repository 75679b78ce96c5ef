"""The scenario: car, battery, sun, air, race rules and solver choices, as read from TOML.

The dataclasses hold SI-suffixed fields named exactly as the TOML keys of INTERFACE.md,
so a key in a file, an attribute in code and a column in a report are one name.

:func:`load_scenario` reads a file, applies ``--set`` overrides and validates everything
before anything is computed; :func:`scenario_from_dict` does the same for a dict (notebooks,
tests); :func:`describe_scenario` lists what was understood, with units (``planner check``).
Every mistake is an :class:`~planner.errors.InputError` with one sentence naming the file,
the key, the value and what is accepted, e.g.
``scenario.toml: car.drive_efficiency = 1.3 is outside (0, 1].``

Besides the keys of INTERFACE.md, these are understood (all optional)::

    [route]
    smoothing_m = 200          # elevation smoothing length; absent = the importer's default
                               # (route needs exactly one of `file` or `builtin`)

    [car]
    drag_coefficient = 0.10    # c_D, with frontal_area_m2: drag_area_m2 = c_D * A_D
    frontal_area_m2 = 1.1      # A_D; give either drag_area_m2 or drag_coefficient, not both
    lift_coefficient = 0.0     # c_L, with frontal_area_m2: lift_area_m2 = c_L * A_D
    yaw_drag_table = [[0, 1.0], [10, 0.95], [20, 0.85]]   # [yaw deg, c_D(yaw)/c_D(0)],
                               # yaw in [0, 180] strictly increasing, factors > 0

    [battery]
    max_soc = 1.0              # never above (a charge limit); min_soc <= initial_soc <= max_soc

    [solar]
    array_area_m2 = 4.0        # clear-sky and table: array area
    array_efficiency = 0.24    # irradiance -> battery bus, (0, 1]
    array_tilt_deg = 0.0       # from horizontal while driving, [0, 90]
    file = "irradiance.csv"    # table: the forecast

    [environment]
    air_pressure_pa = 101325   # with air_temperature_k instead of air_density_kg_m3
    air_temperature_k = 298.15 #   (ideal gas; air_density_kg_m3 is then computed)
    wind_file = "wind.csv"     # wind against time and distance

    [race]
    min_speed_kph = 0          # everywhere while driving; max_speed_kph >= min_speed_kph
    driving_window = ["08:00", "17:00"]   # local clock of race.start, HH:MM, start < end
    control_stops = [{distance_km = 322, minutes = 30, name = "Katherine"}]
                               # minutes > 0 (default 30), distinct distances > 0; stored sorted
    charge_while_stopped = true   # the array charges during stops and nights
    stationary_tilt_deg = 0.0  # array tilt while stopped, [0, 90]

    [solver]
    transcription = "trapezoidal"   # or "hermite-simpson"
    max_iterations = 3000      # IPOPT iteration limit, >= 1
    tolerance = 1e-8           # IPOPT tolerance, > 0
    global_guess = true        # dynamic-programming first guess

Rules worth knowing:

* Required (an error naming every missing key): ``route.file`` or ``route.builtin``;
  ``car.mass_kg``, ``car.drag_area_m2`` (or ``drag_coefficient`` with
  ``frontal_area_m2``), ``car.mu1``, ``car.drive_efficiency``, ``car.max_drive_power_w``;
  ``battery.capacity_wh``; ``solar.model`` and its keys (``power_w``; ``array_area_m2`` and
  ``array_efficiency``; ``file``, with the array keys for a table of irradiance).  Every
  other key has a documented default; :attr:`Scenario.given` says which were stated.
* A key the chosen model does not use is an error (``solar.power_w`` with clear-sky, a
  parked tilt without stops, a constant wind beside a wind file), and so is lift that
  would carry the car's weight within its speeds.
* Paths (``route.file``, ``solar.file``, ``environment.wind_file``) are relative to the
  scenario file's folder (to the working folder for a dict without ``source``) and must
  exist.
* ``race.start`` is an ISO date-time with a UTC offset, as a TOML offset date-time or a
  string.  A time without offset is kept as given, and is an error only when something needs
  the clock: ``solar.model = "clear-sky"`` or a ``driving_window``.
* Integers are fine where a number is expected; ``true``/``false`` are not numbers; ``nan``
  and ``inf`` are refused.
* ``regen_efficiency = 0`` means no regeneration; ``max_regen_force_n`` is then ignored
  (``planner check`` says so).
* ``air_density_kg_m3`` and ``air_pressure_pa``/``air_temperature_k`` are alternatives; giving
  both forms is an error, as it is for ``drag_area_m2``/``drag_coefficient`` and
  ``lift_area_m2``/``lift_coefficient``.
* Overrides (``--set section.key=VALUE``) are applied before validation; ``VALUE`` is read as
  a TOML value (``300``, ``true``, ``2023-10-22T08:30:00+09:30``, ``["08:00", "17:00"]``)
  and otherwise taken as a bare string (``free``).  An override of one form of an
  alternative drops the other form given in the file, so ``--set route.builtin=NAME``
  replaces the file's ``route.file``.
"""

from __future__ import annotations

import csv
import datetime as _dt
import difflib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from .errors import InputError
from .limits import top_speed_bound_mps
from .motor_map import MAP_FIT_WARNING, MotorMapFit, read_motor_map
from .physics import STANDARD_GRAVITY, air_density
from .route import builtin_route_names, find_builtin_route
from .text import readable
from .losses import motor_efficiency
from .weather import read_weather
from . import losses


@dataclass
class RouteConfig:
    file: Path | None = None          # CSV or GPX, resolved against the scenario's folder
    builtin: str | None = None        # name of a route shipped in routes/
    step_m: float = 500.0             # target collocation interval [m]
    smoothing_m: float | None = None  # elevation smoothing length [m]; None = importer default
    loop: bool = False                # the route is a circuit, one lap, that repeats


@dataclass
class Car:
    """The car; the first five fields are required in a scenario file, the rest optional."""

    mass_kg: float                    # total mass with driver, M [kg]
    drag_area_m2: float               # c_D A_D [m^2]
    mu1: float                        # rolling coefficient [-]
    drive_efficiency: float           # battery -> wheel while driving [-]
    max_drive_power_w: float          # at the wheel [W]
    effective_mass_ratio: float = 1.05
    lift_area_m2: float = 0.0
    mu2_s_per_m: float = 0.0001
    regen_efficiency: float = 0.0
    max_drive_force_n: float = 1000.0
    max_regen_force_n: float = 0.0
    max_brake_force_n: float = 3000.0
    aux_power_w: float = 0.0
    # with [motor]: the motor's efficiencies at 60 km/h and 40 N, for first guesses only
    # (the plan itself uses the loss model)
    # c_D(beta)/c_D(0) table: yaw angles [deg] and factors [-]; empty = no yaw effect
    yaw_table_deg: list[float] = field(default_factory=list)
    yaw_table_factor: list[float] = field(default_factory=list)

    @property
    def effective_mass_kg(self) -> float:
        """M_e = ratio * M [kg]."""
        return self.effective_mass_ratio * self.mass_kg


@dataclass
class Battery:
    """The battery; ``capacity_wh`` is required in a scenario file."""

    capacity_wh: float                # usable capacity [Wh]
    initial_soc: float = 1.0
    min_soc: float = 0.0
    max_soc: float = 1.0
    final_soc: float = 0.0
    # losses (optional): open-circuit voltage [V] (a number or [[soc, V], ...]) and the
    # pack's internal resistance [Ohm]; terminal power limits [W]
    open_circuit_voltage_v: float | list | None = None
    internal_resistance_ohm: float = 0.0
    max_discharge_power_w: float = math.inf
    max_charge_power_w: float = math.inf

    @property
    def has_resistance(self) -> bool:
        """True when the pack has an internal resistance (chemical and terminal power differ)."""
        return self.internal_resistance_ohm > 0.0

    @property
    def capacity_j(self) -> float:
        """Usable capacity [J]."""
        return self.capacity_wh * 3600.0


@dataclass
class Solar:
    """The sun model.

    A scenario file or dict must state ``model`` and the keys that model needs (the
    loader refuses it otherwise, and refuses keys the model does not use); the values
    below only serve code that builds a ``Solar`` directly, such as the sun models' own
    tests.
    """

    model: str                        # "constant" | "clear-sky" | "table" | "weather"
    power_w: float = 800.0            # constant: power into the battery bus [W]
    array_area_m2: float = 4.0        # clear-sky / irradiance table [m^2]
    array_efficiency: float = 0.24    # array and MPPT, irradiance -> bus [-]
    array_tilt_deg: float = 0.0       # tilt of the array from horizontal while driving [deg]
    file: Path | None = None          # table: forecast CSV; weather: weather file
    member: str | None = None         # weather: the ensemble member (None: the members' mean)
    # array temperature (optional): relative change of array_efficiency per K above 25 degC
    temperature_coefficient_per_k: float | None = None
    cell_temperature_model: str = "faiman"
    u0_w_per_m2k: float = 25.0        # Faiman's constant heat-loss coefficient [W m^-2 K^-1]
    u1_w_s_per_m3k: float = 6.84      # Faiman's wind coefficient [W m^-2 K^-1 per m s^-1]


@dataclass
class Motor:
    """Motor and controller losses at the wheel, ``P_loss = c0 + c1 V + c2 V^2 + k F^2``."""

    model: str = "losses"
    constant_loss_w: float = 0.0          # c0 [W], while the car moves
    speed_loss_w_s_per_m: float = 0.0     # c1 [W per m s^-1]
    speed2_loss_w_s2_per_m2: float = 0.0  # c2 [W per (m s^-1)^2]
    force2_loss_w_per_n2: float = 0.0     # k [W N^-2]
    force_loss_w_per_n: float = 0.0       # c_F [W N^-1], conduction losses: only a map's fit gives it
    file: Path | None = None              # model = "map": the efficiency map
    map_fit: MotorMapFit | None = None    # model = "map": the fit that gave c0..k


#: Air temperature for the cells when environment.air_temperature_k is not given [K].
DEFAULT_AIR_TEMPERATURE_K = 298.15


@dataclass
class Environment:
    air_density_kg_m3: float = 1.184
    air_pressure_pa: float | None = None
    air_temperature_k: float | None = None
    wind_speed_mps: float = 0.0
    wind_from_deg: float = 0.0
    wind_file: Path | None = None     # table of wind against time and distance
    weather_file: Path | None = None  # wind and air temperature from a weather file

    @property
    def density(self) -> float:
        """Air density [kg m^-3], from pressure and temperature when both are given."""
        if self.air_pressure_pa is not None and self.air_temperature_k is not None:

            return air_density(self.air_pressure_pa, self.air_temperature_k)
        return self.air_density_kg_m3


@dataclass
class ControlStop:
    distance_km: float
    minutes: float = 30.0
    name: str = ""


@dataclass
class OptionalLoop:
    """A loop that may be driven, up to ``max`` times, where it leaves the base route."""

    at_km: float                  # where on the base route it leaves and rejoins it [km]
    file: Path                    # its route (CSV or GPX), driven from its first point
    max: int = 1                  # at most this many times [-]
    name: str = ""


@dataclass
class Race:
    start: _dt.datetime | None = None
    initial_speed_kph: float | str = 0.0      # number or "free"
    final_speed_kph: float | str = "free"     # number, "free" or "initial"
    max_speed_kph: float = 130.0
    min_speed_kph: float = 0.0
    driving_window: tuple[str, str] | None = None
    control_stops: list[ControlStop] = field(default_factory=list)
    charge_while_stopped: bool = True
    stationary_tilt_deg: float = 0.0
    objective: str = "time"                   # "time" (to the finish) or "distance" (by race.end)
    end: _dt.datetime | None = None           # the deadline of a distance race
    whole_laps: bool = False                  # circuits: count only whole laps
    loops: list[OptionalLoop] = field(default_factory=list)  # optional loops of a stage
    clock: str = "event"                      # "event": race.start's offset; "local": each place's
    # local clock only: UTC offsets of the start's place and of the place of each day's close [s]
    place_offsets_s: tuple[float, ...] = ()


@dataclass
class SolverOptions:
    transcription: str = "trapezoidal"        # or "hermite-simpson"
    max_iterations: int = 3000
    tolerance: float = 1e-8
    global_guess: bool = True                 # dynamic-programming first guess


@dataclass
class Scenario:
    """A whole, validated scenario.

    ``given`` holds the dotted keys the file (or an override) stated; every other value
    is its documented default (``planner check`` marks those).
    """

    route: RouteConfig
    car: Car
    battery: Battery
    solar: Solar
    environment: Environment = field(default_factory=Environment)
    race: Race = field(default_factory=Race)
    solver: SolverOptions = field(default_factory=SolverOptions)
    motor: Motor | None = None                # motor losses; None = car's efficiencies
    source: Path | None = None                # the TOML file this came from
    given: frozenset[str] = frozenset()       # dotted keys stated in the file or overrides


# ======================================================================================
# Loading and validation
# ======================================================================================
@dataclass(frozen=True)
class _Interval:
    """A closed, open or half-open range of accepted numbers."""

    low: float = -math.inf
    high: float = math.inf
    low_closed: bool = False
    high_closed: bool = False

    def contains(self, x: float) -> bool:
        above = x >= self.low if self.low_closed else x > self.low
        below = x <= self.high if self.high_closed else x < self.high
        return above and below

    def text(self) -> str:
        left = "[" if self.low_closed and math.isfinite(self.low) else "("
        right = "]" if self.high_closed and math.isfinite(self.high) else ")"
        return f"{left}{_number_text(self.low)}, {_number_text(self.high)}{right}"


_ANY = _Interval()
_POSITIVE = _Interval(low=0.0)
_NON_NEGATIVE = _Interval(low=0.0, low_closed=True)
_FRACTION = _Interval(0.0, 1.0, True, True)
_EFFICIENCY = _Interval(0.0, 1.0, False, True)
_AT_LEAST_ONE = _Interval(low=1.0, low_closed=True)
_TILT = _Interval(0.0, 90.0, True, True)
_DIRECTION = _Interval(0.0, 360.0, True, True)
_YAW = _Interval(0.0, 180.0, True, True)
#: A car's numbers beyond these are mistakes (a typo, a unit), not cars; the bounds keep
#: every later computation and message within sensible magnitudes.
_MASS = _Interval(0.0, 1e5, False, True)                 # kg
_AREA = _Interval(0.0, 100.0, False, True)               # m^2
_COEFFICIENT = _Interval(0.0, 10.0, False, True)         # c_D
_LIFT_AREA = _Interval(-100.0, 100.0, True, True)        # m^2
_LIFT_COEFFICIENT = _Interval(-10.0, 10.0, True, True)   # c_L
_POWER = _Interval(0.0, 1e8, True, True)                 # W
_FORCE = _Interval(0.0, 1e7, True, True)                 # N
#: Below 1 Wh the battery's bounds and the re-simulation's rounding are of one size.
_CAPACITY = _Interval(1.0, 1e8, True, True)              # Wh
#: A fixed start or finish speed beyond this is a typo (a limit of 1e6 km/h is fine: the
#: car's own top speed bounds the plan, but a start speed is where it begins).
_START_SPEED = _Interval(0.0, 1000.0, True, True)        # km/h
#: IPOPT's tolerance: looser than 1e-4 the plan is not an optimum worth the name (and
#: the re-simulation refuses it round after round); tighter than 1e-12 is below rounding.
_SOLVER_TOLERANCE = _Interval(1e-12, 1e-4, True, True)
#: IPOPT's iteration limit: the default 3000 is reached only by problems that fail anyway.
_ITERATIONS = _Interval(1.0, 20000.0, True, True)


@dataclass(frozen=True)
class _Key:
    """What one scenario key accepts."""

    kind: str                      # number | integer | bool | string | path | choice | ...
    interval: _Interval = _ANY     # number, integer
    choices: tuple[str, ...] = ()  # choice; the words a speed may be instead of a number
    unit: str = ""                 # for describe_scenario


_SOLAR_MODELS = ("constant", "clear-sky", "table", "weather")
_TRANSCRIPTIONS = ("trapezoidal", "hermite-simpson")

#: Every section and key a scenario may hold.
_SCHEMA: dict[str, dict[str, _Key]] = {
    "route": {
        "file": _Key("path"),
        "builtin": _Key("string"),
        "step_m": _Key("number", _POSITIVE, unit="m"),
        "smoothing_m": _Key("number", _NON_NEGATIVE, unit="m"),
        "loop": _Key("bool"),
    },
    "car": {
        "mass_kg": _Key("number", _MASS, unit="kg"),
        "effective_mass_ratio": _Key("number", _Interval(1.0, 10.0, True, True)),
        "drag_area_m2": _Key("number", _AREA, unit="m^2"),
        "drag_coefficient": _Key("number", _COEFFICIENT),
        "frontal_area_m2": _Key("number", _AREA, unit="m^2"),
        "lift_area_m2": _Key("number", _LIFT_AREA, unit="m^2"),
        "lift_coefficient": _Key("number", _LIFT_COEFFICIENT),
        "mu1": _Key("number", _FRACTION),
        "mu2_s_per_m": _Key("number", _NON_NEGATIVE, unit="s/m"),
        "drive_efficiency": _Key("number", _EFFICIENCY),
        "regen_efficiency": _Key("number", _FRACTION),
        "max_drive_power_w": _Key("number", _POWER, unit="W"),
        "max_drive_force_n": _Key("number", _FORCE, unit="N"),
        "max_regen_force_n": _Key("number", _FORCE, unit="N"),
        "max_brake_force_n": _Key("number", _FORCE, unit="N"),
        "aux_power_w": _Key("number", _POWER, unit="W"),
        "yaw_drag_table": _Key("yaw_table"),
    },
    "battery": {
        "capacity_wh": _Key("number", _CAPACITY, unit="Wh"),
        "initial_soc": _Key("number", _FRACTION),
        "min_soc": _Key("number", _FRACTION),
        "max_soc": _Key("number", _FRACTION),
        "final_soc": _Key("number", _FRACTION),
        "open_circuit_voltage_v": _Key("voltage", _Interval(0.0, 1e5, False, True), unit="V"),
        "internal_resistance_ohm": _Key("number", _Interval(0.0, 100.0, True, True), unit="Ohm"),
        "max_discharge_power_w": _Key("number", _Interval(0.0, 1e8, False, True), unit="W"),
        "max_charge_power_w": _Key("number", _Interval(0.0, 1e8, False, True), unit="W"),
    },
    "motor": {
        "model": _Key("choice", choices=("losses", "map")),
        "file": _Key("path"),
        "constant_loss_w": _Key("number", _Interval(0.0, 1e5, True, True), unit="W"),
        "speed_loss_w_s_per_m": _Key("number", _Interval(0.0, 1e4, True, True), unit="W s/m"),
        "speed2_loss_w_s2_per_m2": _Key("number", _Interval(0.0, 1e3, True, True), unit="W s^2/m^2"),
        "force2_loss_w_per_n2": _Key("number", _Interval(0.0, 1.0, True, True), unit="W/N^2"),
    },
    "solar": {
        "model": _Key("choice", choices=_SOLAR_MODELS),
        "power_w": _Key("number", _POWER, unit="W"),
        "array_area_m2": _Key("number", _Interval(0.0, 1000.0, False, True), unit="m^2"),
        "array_efficiency": _Key("number", _EFFICIENCY),
        "array_tilt_deg": _Key("number", _TILT, unit="deg"),
        "file": _Key("path"),
        "member": _Key("string"),
        "temperature_coefficient_per_k": _Key("number", _Interval(-0.05, 0.05, True, True), unit="1/K"),
        "cell_temperature_model": _Key("choice", choices=("faiman",)),
        "u0_w_per_m2k": _Key("number", _Interval(0.0, 1000.0, False, True), unit="W/m^2/K"),
        "u1_w_s_per_m3k": _Key("number", _Interval(0.0, 1000.0, True, True), unit="W s/m^3/K"),
    },
    "environment": {
        "air_density_kg_m3": _Key("number", _POSITIVE, unit="kg/m^3"),
        "air_pressure_pa": _Key("number", _POSITIVE, unit="Pa"),
        "air_temperature_k": _Key("number", _POSITIVE, unit="K"),
        "wind_speed_mps": _Key("number", _Interval(0.0, 100.0, True, True), unit="m/s"),
        "wind_from_deg": _Key("number", _DIRECTION, unit="deg"),
        "wind_file": _Key("path"),
        "weather_file": _Key("path"),
    },
    "race": {
        "start": _Key("start"),
        "initial_speed_kph": _Key("speed", _START_SPEED, choices=("free",), unit="km/h"),
        "final_speed_kph": _Key("speed", _START_SPEED, choices=("free", "initial"), unit="km/h"),
        "max_speed_kph": _Key("number", _POSITIVE, unit="km/h"),
        "min_speed_kph": _Key("number", _NON_NEGATIVE, unit="km/h"),
        "driving_window": _Key("window"),
        "control_stops": _Key("stops"),
        "charge_while_stopped": _Key("bool"),
        "stationary_tilt_deg": _Key("number", _TILT, unit="deg"),
        "objective": _Key("choice", choices=("time", "distance")),
        "end": _Key("start"),
        "whole_laps": _Key("bool"),
        "loops": _Key("loops"),
        "clock": _Key("choice", choices=("event", "local")),
    },
    "solver": {
        "transcription": _Key("choice", choices=_TRANSCRIPTIONS),
        "max_iterations": _Key("integer", _ITERATIONS),
        "tolerance": _Key("number", _SOLVER_TOLERANCE),
        "global_guess": _Key("bool"),
    },
}

#: Keys of one control stop and what they accept.
_STOP_KEYS: dict[str, _Key] = {
    "distance_km": _Key("number", _POSITIVE, unit="km"),
    "minutes": _Key("number", _POSITIVE, unit="min"),
    "name": _Key("string"),
}
_LOOP_KEYS: dict[str, _Key] = {
    "at_km": _Key("number", _Interval(0.0, 1e5, True, True), unit="km"),
    "file": _Key("path"),
    "max": _Key("integer", _Interval(1.0, 100.0, True, True)),
    "name": _Key("string"),
}

#: Keys every scenario must state, with what to give (INTERFACE.md).  ``car.drag_area_m2``
#: may be given as ``car.drag_coefficient`` with ``car.frontal_area_m2``.
_REQUIRED: dict[str, str] = {
    "car.mass_kg": "the total mass with driver, in kg",
    "car.drag_area_m2": "c_D A_D in m^2, or car.drag_coefficient with car.frontal_area_m2",
    "car.mu1": "the rolling-resistance coefficient",
    "car.drive_efficiency": "battery to wheel while driving, in (0, 1]",
    "car.max_drive_power_w": "the motor's largest power at the wheel, in W",
    "battery.capacity_wh": "the usable capacity, in Wh",
    "solar.model": '"constant", "clear-sky", "table" or "weather"',
}

#: The [solar] keys each sun model needs, and those it takes optionally.
_SOLAR_NEEDS: dict[str, tuple[str, ...]] = {
    "constant": ("power_w",),
    "clear-sky": ("array_area_m2", "array_efficiency"),
    "table": ("file", "array_area_m2", "array_efficiency"),
    "weather": ("file", "array_area_m2", "array_efficiency"),
}
#: The array-temperature keys: they need the irradiance, which a constant power lacks.
_TEMPERATURE_KEYS = ("temperature_coefficient_per_k", "cell_temperature_model", "u0_w_per_m2k", "u1_w_s_per_m3k")
_SOLAR_TAKES: dict[str, tuple[str, ...]] = {
    "constant": (),
    "clear-sky": ("array_tilt_deg",) + _TEMPERATURE_KEYS,
    "table": _TEMPERATURE_KEYS,
    "weather": ("array_tilt_deg", "member") + _TEMPERATURE_KEYS,
}
_SOLAR_KEY_MEANING: dict[str, str] = {
    "power_w": "the array's power into the battery bus, in W",
    "array_area_m2": "the array's area, in m^2",
    "array_efficiency": "irradiance to battery bus, in (0, 1]",
    "file": "the irradiance table, a CSV file",
}

#: Overriding the key on the left drops these keys when they come from the file: the
#: override replaces one form of an alternative by the other.
_REPLACES: dict[str, tuple[str, ...]] = {
    "route.file": ("route.builtin",),
    "route.builtin": ("route.file",),
    "car.drag_area_m2": ("car.drag_coefficient",),
    "car.drag_coefficient": ("car.drag_area_m2",),
    "car.lift_area_m2": ("car.lift_coefficient",),
    "car.lift_coefficient": ("car.lift_area_m2",),
    "environment.air_density_kg_m3": (
        "environment.air_pressure_pa",
        "environment.air_temperature_k",
    ),
    "environment.air_pressure_pa": ("environment.air_density_kg_m3",),
    "environment.air_temperature_k": ("environment.air_density_kg_m3",),
}

_ISO_DATE_TIME = re.compile(r"^\d{4}-\d{2}-\d{2}[Tt ]\d{2}:\d{2}")
_CLOCK = re.compile(r"^(\d{1,2}):(\d{2})$")
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]{1,40}$")
_SHOW_LIMIT = 60


# --------------------------------------------------------------------------------------
# Text helpers
# --------------------------------------------------------------------------------------
def _number_text(x: float | int) -> str:
    """A number the way a person writes it: 338, 354.9, 1e-08, inf."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    if not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return f"{x:.6g}"


def _show(value: Any, depth: int = 0) -> str:
    """A value as it would be written in TOML, shortened for a message."""
    text = _show_full(value, depth)
    return text if len(text) <= _SHOW_LIMIT else text[: _SHOW_LIMIT - 3] + "..."


def _show_full(value: Any, depth: int) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        if abs(value) < 10**40:
            return str(value)
        return f"{'-' if value < 0 else ''}1e{len(str(abs(value))) - 1}..."
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, Path):
        return json.dumps(str(value), ensure_ascii=False)
    if isinstance(value, (_dt.datetime, _dt.date, _dt.time)):
        return value.isoformat()
    if depth >= 3:
        return "..."
    if isinstance(value, (list, tuple)):
        shown = [_show_full(v, depth + 1) for v in list(value)[:8]]
        return "[" + ", ".join(shown) + ("" if len(value) <= 8 else ", ...") + "]"
    if isinstance(value, dict):
        items = list(value.items())[:8]
        return "{" + ", ".join(f"{_key_text(k)} = {_show_full(v, depth + 1)}" for k, v in items) + "}"
    return repr(value)


def _key_text(name: Any) -> str:
    """A key or section name for a message: bare when it is a plain TOML key, else quoted."""
    if isinstance(name, str) and _BARE_KEY.match(name):
        return name
    return _show(str(name))


def _plain(text: str) -> str:
    """Text as typed when it is short and printable, else quoted and shortened."""
    return text if text.isprintable() and len(text) <= _SHOW_LIMIT else _show(text)


def _closest(word: str, candidates: list[str]) -> str | None:
    """The candidate most like ``word``, when one is close enough."""
    matches = difflib.get_close_matches(word, candidates, n=1, cutoff=0.6)
    return matches[0] if matches else None


def _all_keys() -> list[str]:
    return [f"{section}.{key}" for section, keys in _SCHEMA.items() for key in keys]


def _unknown_key_hint(section: str, key: str) -> str:
    """'; did you mean car.mass_kg?' or '' for a key not known in ``section``."""
    same_name = [f"{s}.{key}" for s in _SCHEMA if key in _SCHEMA[s]]
    if same_name:
        return f"; did you mean {same_name[0]}?"
    guess = _closest(key, list(_SCHEMA[section]))
    if guess is not None:
        return f"; did you mean {section}.{guess}?"
    guess = _closest(key, [name for keys in _SCHEMA.values() for name in keys])
    if guess is not None:
        return f"; did you mean {next(k for k in _all_keys() if k.endswith('.' + guess))}?"
    return f"; known keys of [{section}] are {', '.join(_SCHEMA[section])}"


def _unknown_section_hint(name: str) -> str:
    """'; did you mean [car]?' or '' for a section that is not known."""
    same_name = [f"{s}.{name}" for s in _SCHEMA if name in _SCHEMA[s]]
    if same_name:
        return f"; did you mean {same_name[0]} (under [{same_name[0].split('.')[0]}])?"
    guess = _closest(name, list(_SCHEMA))
    if guess is not None:
        return f"; did you mean [{guess}]?"
    return f"; known sections are {', '.join(f'[{s}]' for s in _SCHEMA)}"


# --------------------------------------------------------------------------------------
# The reader: where messages come from
# --------------------------------------------------------------------------------------
class _Reader:
    """Validation context: the file's label, its folder and which keys came from --set."""

    def __init__(self, label: str, base: Path, origins: dict[str, str] | None = None):
        self.label = label
        self.base = base
        self.origins = origins or {}

    def fail(self, sentence: str) -> NoReturn:
        """Raise the InputError ``"<file>: <sentence>."``."""
        end = "" if sentence.endswith(("?", ".")) else "."
        raise InputError(f"{self.label}: {sentence}{end}")

    def name(self, key: str, value: Any) -> str:
        """``'car.mass_kg = -3'``, with ``' (from --set)'`` when an override set it."""
        return f"{key} = {_show(value)}{self.origins.get(key, '')}"


# --------------------------------------------------------------------------------------
# One value of each kind
# --------------------------------------------------------------------------------------
def _read_number(
    reader: _Reader, key: str, value: Any, interval: _Interval, unit: str = ""
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        reader.fail(f"{reader.name(key, value)} is not a number; give a number in {interval.text()}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        reader.fail(
            f"{reader.name(key, value)} is not a finite number; give a number in {interval.text()}"
        )
    if not interval.contains(number):
        unit_text = f" {unit}" if unit else ""
        reader.fail(f"{reader.name(key, value)} is outside {interval.text()}{unit_text}")
    return number


def _read_integer(reader: _Reader, key: str, value: Any, interval: _Interval) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        reader.fail(
            f"{reader.name(key, value)} is not a whole number; give an integer in {interval.text()}"
        )
    if not interval.contains(value):
        reader.fail(f"{reader.name(key, value)} is outside {interval.text()}")
    return int(value)


def _read_bool(reader: _Reader, key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        reader.fail(f"{reader.name(key, value)} is not true or false")
    return value


def _read_string(reader: _Reader, key: str, value: Any, allow_empty: bool = False) -> str:
    if not isinstance(value, str):
        reader.fail(f"{reader.name(key, value)} is not a string; give a name in quotes")
    if not allow_empty and not value.strip():
        reader.fail(f"{reader.name(key, value)} is empty; give a name")
    return value


def _read_choice(reader: _Reader, key: str, value: Any, choices: tuple[str, ...]) -> str:
    accepted = " or ".join(json.dumps(c) for c in choices)
    if not isinstance(value, str) or value not in choices:
        reader.fail(f"{reader.name(key, value)} is not one of {accepted}")
    return value


def _read_path(reader: _Reader, key: str, value: Any) -> Path:
    if not isinstance(value, (str, Path)) or not str(value).strip():
        reader.fail(
            f"{reader.name(key, value)} is not a file name; "
            "give a path in quotes, relative to the scenario file"
        )
    try:
        resolved = (reader.base / Path(value)).resolve()
        is_file = resolved.is_file()
        exists = is_file or resolved.exists()
    except (OSError, ValueError):
        reader.fail(f"{reader.name(key, value)} is not a usable file name")
    if not exists:
        reader.fail(f"{reader.name(key, value)} names {resolved}, which does not exist")
    if not is_file:
        reader.fail(f"{reader.name(key, value)} names {resolved}, which is not a file")
    return resolved


def _read_speed(reader: _Reader, key: str, value: Any, spec: _Key) -> float | str:
    if isinstance(value, str):
        if value in spec.choices:
            return value
        words = " or ".join(json.dumps(c) for c in spec.choices)
        reader.fail(f"{reader.name(key, value)} is neither a number of km/h nor {words}")
    return _read_number(reader, key, value, spec.interval, spec.unit)


def _read_start(reader: _Reader, key: str, value: Any) -> _dt.datetime:
    example = "2023-10-22T08:30:00+09:30"
    if isinstance(value, _dt.datetime):
        return value
    if isinstance(value, str) and _ISO_DATE_TIME.match(value.strip()):
        try:
            return _dt.datetime.fromisoformat(value.strip())
        except ValueError:
            pass
    reader.fail(
        f"{reader.name(key, value)} is not an ISO date-time with a UTC offset such as {example}"
    )


def _read_clock(reader: _Reader, key: str, value: Any) -> str:
    """'HH:MM' from a string or a TOML local time."""
    if isinstance(value, _dt.time) and value.second == 0 and value.microsecond == 0:
        return f"{value.hour:02d}:{value.minute:02d}"
    match = _CLOCK.match(value.strip()) if isinstance(value, str) else None
    if match and int(match.group(1)) <= 23 and int(match.group(2)) <= 59:
        return f"{int(match.group(1)):02d}:{match.group(2)}"
    reader.fail(f"{reader.name(key, value)} is not a clock time HH:MM between 00:00 and 23:59")


def _read_window(reader: _Reader, key: str, value: Any) -> tuple[str, str]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        reader.fail(
            f'{reader.name(key, value)} is not a pair of clock times such as ["08:00", "17:00"]'
        )
    opening = _read_clock(reader, f"{key}[0]", value[0])
    closing = _read_clock(reader, f"{key}[1]", value[1])
    if not opening < closing:
        reader.fail(
            f"{reader.name(key, value)} does not open before it closes; "
            "the start must be earlier than the end"
        )
    return opening, closing


def _check_item(reader: _Reader, key: str, value: Any, keys: dict[str, _Key], example: str, what: str) -> None:
    """One table of a list key (a stop, a loop): a table, of known keys only."""
    if not isinstance(value, dict):
        reader.fail(f"{reader.name(key, value)} is not a table such as {example}")
    for name in value:
        if name not in keys:
            guess = _closest(str(name), list(keys))
            hint = f"; did you mean {guess}?" if guess else f"; a {what} has {', '.join(keys)}"
            reader.fail(f"unknown key {key}.{_key_text(name)}{hint}")


def _read_stop(reader: _Reader, key: str, value: Any) -> ControlStop:
    _check_item(reader, key, value, _STOP_KEYS, '{distance_km = 322, minutes = 30, name = "Katherine"}', "stop")
    if "distance_km" not in value:
        reader.fail(
            f"{reader.name(key, value)} has no distance_km; "
            "give the stop's distance from the start in km"
        )
    spec = _STOP_KEYS["distance_km"]
    distance = _read_number(
        reader, f"{key}.distance_km", value["distance_km"], spec.interval, spec.unit
    )
    minutes = ControlStop(distance).minutes
    if "minutes" in value:
        spec = _STOP_KEYS["minutes"]
        minutes = _read_number(reader, f"{key}.minutes", value["minutes"], spec.interval, spec.unit)
    name = ""
    if "name" in value:
        name = _read_string(reader, f"{key}.name", value["name"], allow_empty=True)
    return ControlStop(distance_km=distance, minutes=minutes, name=name)


def _read_loop(reader: _Reader, key: str, value: Any) -> OptionalLoop:
    _check_item(reader, key, value, _LOOP_KEYS, '{at_km = 412.0, file = "loop_a.csv", max = 3, name = "Loop A"}', "loop")
    for needed, why in (("at_km", "where on the base route the loop leaves and rejoins it, in km"),
                        ("file", "the loop's route file (CSV or GPX)")):
        if needed not in value:
            reader.fail(f"{reader.name(key, value)} has no {needed}; give {why}")
    at = _read_number(reader, f"{key}.at_km", value["at_km"], _LOOP_KEYS["at_km"].interval, "km")
    path = _read_path(reader, f"{key}.file", value["file"])
    most = _read_integer(reader, f"{key}.max", value["max"], _LOOP_KEYS["max"].interval) if "max" in value else 1
    name = _read_string(reader, f"{key}.name", value["name"]) if "name" in value else path.stem
    return OptionalLoop(at_km=at, file=path, max=most, name=name)


def _read_loops(reader: _Reader, key: str, value: Any) -> list[OptionalLoop]:
    if not isinstance(value, (list, tuple)):
        reader.fail(f"{reader.name(key, value)} is not a list of loops such as "
                    '[{at_km = 412.0, file = "loop_a.csv", max = 3}]')
    loops = [_read_loop(reader, f"{key}[{i}]", item) for i, item in enumerate(value)]
    names = [loop.name for loop in loops]
    for index, name in enumerate(names):
        if name in names[:index]:
            reader.fail(f"{key}[{index}] is named {name!r} like an earlier loop; each loop needs its own name")
    return loops


def _read_stops(reader: _Reader, key: str, value: Any) -> list[ControlStop]:
    if not isinstance(value, (list, tuple)):
        reader.fail(
            f"{reader.name(key, value)} is not a list of stops such as "
            "[{distance_km = 322, minutes = 30}]"
        )
    stops = [_read_stop(reader, f"{key}[{i}]", item) for i, item in enumerate(value)]
    stops.sort(key=lambda stop: stop.distance_km)
    for before, after in zip(stops, stops[1:]):
        if before.distance_km == after.distance_km:
            reader.fail(
                f"{key} has two stops at distance_km = {_number_text(after.distance_km)}; "
                "each stop needs its own distance"
            )
    return stops


def _read_yaw_table(reader: _Reader, key: str, value: Any) -> tuple[list[float], list[float]]:
    if not isinstance(value, (list, tuple)):
        reader.fail(
            f"{reader.name(key, value)} is not a list of [yaw_deg, factor] pairs "
            "such as [[0, 1.0], [10, 0.95]]"
        )
    angles: list[float] = []
    factors: list[float] = []
    for i, pair in enumerate(value):
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            reader.fail(f"{reader.name(f'{key}[{i}]', pair)} is not a [yaw_deg, factor] pair")
        angle = _read_number(reader, f"{key}[{i}][0]", pair[0], _YAW, "deg")
        factor = _read_number(reader, f"{key}[{i}][1]", pair[1], _POSITIVE)
        if angles and angle <= angles[-1]:
            reader.fail(
                f"{reader.name(f'{key}[{i}][0]', pair[0])} is not above the previous yaw angle "
                f"{_number_text(angles[-1])}; yaw angles must increase"
            )
        angles.append(angle)
        factors.append(factor)
    return angles, factors


def _read_voltage(reader: _Reader, key: str, value: Any, spec: _Key) -> float | list:
    """An open-circuit voltage: a number [V], or a table ``[[soc, volts], ...]``."""
    if not isinstance(value, (list, tuple)):
        return _read_number(reader, key, value, spec.interval, spec.unit)
    if len(value) < 2:
        reader.fail(f"{reader.name(key, value)} has fewer than two [soc, volts] rows; give at least two, or one number")
    rows = []
    for i, pair in enumerate(value):
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            reader.fail(f"{reader.name(f'{key}[{i}]', pair)} is not a [soc, volts] pair")
        soc = _read_number(reader, f"{key}[{i}][0]", pair[0], _FRACTION)
        volts = _read_number(reader, f"{key}[{i}][1]", pair[1], spec.interval, spec.unit)
        if rows and soc <= rows[-1][0]:
            reader.fail(
                f"{reader.name(f'{key}[{i}][0]', pair[0])} is not above the previous state of charge "
                f"{_number_text(rows[-1][0])}; the states of charge must increase"
            )
        rows.append([soc, volts])
    return rows


def _read_value(reader: _Reader, key: str, value: Any, spec: _Key) -> Any:
    """Check one raw value against its key's spec and return it converted."""
    kind = spec.kind
    if kind == "number":
        return _read_number(reader, key, value, spec.interval, spec.unit)
    if kind == "integer":
        return _read_integer(reader, key, value, spec.interval)
    if kind == "bool":
        return _read_bool(reader, key, value)
    if kind == "string":
        return _read_string(reader, key, value)
    if kind == "choice":
        return _read_choice(reader, key, value, spec.choices)
    if kind == "path":
        return _read_path(reader, key, value)
    if kind == "speed":
        return _read_speed(reader, key, value, spec)
    if kind == "start":
        return _read_start(reader, key, value)
    if kind == "window":
        return _read_window(reader, key, value)
    if kind == "stops":
        return _read_stops(reader, key, value)
    if kind == "loops":
        return _read_loops(reader, key, value)
    if kind == "yaw_table":
        return _read_yaw_table(reader, key, value)
    if kind == "voltage":
        return _read_voltage(reader, key, value, spec)
    raise AssertionError(f"no reader for kind {kind!r}")  # a schema bug, not bad input


# --------------------------------------------------------------------------------------
# Structure: sections and keys
# --------------------------------------------------------------------------------------
def _check_sections(reader: _Reader, data: Any) -> dict[str, dict]:
    """The top level must be known sections, each a table; returns shallow copies."""
    if not isinstance(data, dict):
        reader.fail(
            f"the scenario is {type(data).__name__}, not a table of sections such as [car] and [race]"
        )
    sections: dict[str, dict] = {}
    for name, table in data.items():
        if not isinstance(name, str) or name not in _SCHEMA:
            reader.fail(f"unknown section [{_key_text(name)}]{_unknown_section_hint(str(name))}")
        if not isinstance(table, dict):
            reader.fail(
                f"{reader.name(name, table)} is not a table; write [{name}] followed by its keys"
            )
        sections[name] = dict(table)
    return sections


def _check_keys(reader: _Reader, sections: dict[str, dict]) -> None:
    """Every key must be known in its section."""
    for section, table in sections.items():
        for key in table:
            if not isinstance(key, str) or key not in _SCHEMA[section]:
                hint = _unknown_key_hint(section, str(key))
                reader.fail(f"unknown key {section}.{_key_text(key)}{hint}")


# --------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------
def _parse_override_value(text: str) -> Any:
    """A --set VALUE as a TOML value, or the bare string when it is not one."""
    try:
        parsed = tomllib.loads(f"value = {text}")
    except tomllib.TOMLDecodeError:
        return text.strip()
    if set(parsed) != {"value"}:
        return text.strip()
    return parsed["value"]


def _override_items(reader: _Reader, overrides: list[str] | dict) -> list[tuple[str, Any, str]]:
    """(dotted key, value, how it was written) for each override."""
    items: list[tuple[str, Any, str]] = []
    if isinstance(overrides, dict):
        for key, value in overrides.items():
            if isinstance(key, str) and "." not in key and isinstance(value, dict):
                for sub, sub_value in value.items():
                    dotted = f"{key}.{sub}"
                    items.append((dotted, sub_value, f"override {_plain(dotted)}"))
            else:
                items.append((str(key), value, f"override {_plain(str(key))}"))
        return items
    if isinstance(overrides, str):
        overrides = [overrides]
    for text in overrides:
        if not isinstance(text, str) or "=" not in text:
            reader.fail(
                f"--set {_show(text)} is not of the form section.key=VALUE, e.g. car.mass_kg=300"
            )
        key, value = text.split("=", 1)
        items.append((key.strip(), _parse_override_value(value), f"--set {_plain(text)}"))
    return items


def _apply_overrides(
    reader: _Reader, sections: dict[str, dict], overrides: list[str] | dict
) -> dict[str, str]:
    """Write the overrides into ``sections``; returns {dotted key: ' (from --set)'}."""
    origins: dict[str, str] = {}
    for key, value, written in _override_items(reader, overrides):
        section, dot, name = key.partition(".")
        if not dot or not section or not name or "." in name:
            reader.fail(f"{written} does not name a key as section.key, e.g. car.mass_kg")
        if section not in _SCHEMA:
            hint = _unknown_section_hint(section)
            reader.fail(f"{written} names unknown section [{_key_text(section)}]{hint}")
        if name not in _SCHEMA[section]:
            hint = _unknown_key_hint(section, name)
            reader.fail(f"{written} names unknown key {section}.{_key_text(name)}{hint}")
        for replaced in _REPLACES.get(key, ()):
            other_section, _, other_name = replaced.partition(".")
            if replaced not in origins:
                sections.get(other_section, {}).pop(other_name, None)
        sections.setdefault(section, {})[name] = value
        origins[key] = " (from --set)" if written.startswith("--set") else " (from overrides)"
    model = sections.get("solar", {}).get("model")
    if "solar.model" in origins and model in _SOLAR_NEEDS:
        # another sun model: the file's keys of the previous one no longer apply
        kept = set(_SOLAR_NEEDS[model]) | set(_SOLAR_TAKES[model]) | {"model"}
        for name in list(sections["solar"]):
            if name not in kept and f"solar.{name}" not in origins:
                del sections["solar"][name]
    return origins


# --------------------------------------------------------------------------------------
# Sections into dataclasses, with the rules that involve several keys
# --------------------------------------------------------------------------------------
def _read_section(reader: _Reader, sections: dict[str, dict], section: str) -> dict[str, Any]:
    """All keys of one section, checked and converted (absent keys are absent)."""
    table = sections.get(section, {})
    return {
        key: _read_value(reader, f"{section}.{key}", raw, _SCHEMA[section][key])
        for key, raw in table.items()
    }


def _build_route(reader: _Reader, values: dict[str, Any]) -> RouteConfig:
    given = [key for key in ("file", "builtin") if key in values]
    if len(given) != 1:
        what = "both route.file and route.builtin" if given else "neither route.file nor route.builtin"
        reader.fail(
            f"[route] has {what}; give exactly one, a CSV/GPX file or the name of a built-in route"
        )
    if "builtin" in values:

        if find_builtin_route(values["builtin"]) is None:
            available = ", ".join(builtin_route_names()) or "none"
            reader.fail(
                f"{reader.name('route.builtin', values['builtin'])} is not a built-in route; "
                f"the built-in routes are {available}"
            )
    return RouteConfig(**values)


def _build_car(reader: _Reader, raw: dict[str, Any], values: dict[str, Any]) -> Car:
    values = dict(values)
    area = values.pop("frontal_area_m2", None)
    alternatives = (("drag_coefficient", "drag_area_m2"), ("lift_coefficient", "lift_area_m2"))
    for coefficient, product in alternatives:
        if coefficient not in values:
            continue
        if product in values:
            reader.fail(
                f"car.{product} = {_show(raw[product])} and "
                f"car.{coefficient} = {_show(raw[coefficient])} are both given; "
                f"give either {product} or {coefficient} with frontal_area_m2"
            )
        if area is None:
            reader.fail(
                f"{reader.name(f'car.{coefficient}', raw[coefficient])} needs car.frontal_area_m2 "
                "(in m^2), which is not given"
            )
        values[product] = values.pop(coefficient) * area
    table = values.pop("yaw_drag_table", None)
    if table is not None:
        values["yaw_table_deg"], values["yaw_table_factor"] = table
    return Car(**values)


def _build_battery(reader: _Reader, raw: dict[str, Any], values: dict[str, Any]) -> Battery:
    battery = Battery(**values)

    def say(key: str) -> str:
        value = raw.get(key, getattr(battery, key))
        given = "" if key in raw else " (the default)"
        return f"{reader.name(f'battery.{key}', value)}{given}"

    if battery.min_soc > battery.initial_soc:
        reader.fail(
            f"{say('min_soc')} is above {say('initial_soc')}; "
            "the start must satisfy min_soc <= initial_soc"
        )
    if battery.initial_soc > battery.max_soc:
        reader.fail(
            f"{say('initial_soc')} is above {say('max_soc')}; "
            "initial_soc must lie in [min_soc, max_soc]"
        )
    if battery.final_soc < battery.min_soc:
        reader.fail(
            f"{say('final_soc')} is below {say('min_soc')}; final_soc must lie in [min_soc, max_soc]"
        )
    if battery.final_soc > battery.max_soc:
        reader.fail(
            f"{say('final_soc')} is above {say('max_soc')}; final_soc must lie in [min_soc, max_soc]"
        )
    return battery


def _build_solar(reader: _Reader, values: dict[str, Any]) -> Solar:
    return Solar(**values)


def _build_motor(reader: _Reader, raw: dict[str, dict], values: dict[str, Any], present: bool) -> Motor | None:
    """The motor's loss model, or None without [motor]; with it the car's efficiencies do not apply."""
    if not present:
        return None
    if "model" not in values:
        reader.fail('[motor] is given without motor.model; give model = "losses" (with its loss coefficients)')
    if values["model"] == "map":
        given = [key for key in raw["motor"] if key not in ("model", "file")]
        if given:
            reader.fail(
                f"{reader.name(f'motor.{given[0]}', raw['motor'][given[0]])} does not apply with "
                'model = "map", whose file gives the losses; remove it'
            )
        if "file" not in values:
            reader.fail('motor.model = "map" needs motor.file, a CSV of speed_mps, force_n and efficiency')
    elif "file" in values:
        reader.fail(f'{reader.name("motor.file", raw["motor"]["file"])} applies only to model = "map"; remove it')
    for key in ("drive_efficiency", "regen_efficiency"):
        if key in raw["car"]:
            reader.fail(
                f"{reader.name(f'car.{key}', raw['car'][key])} does not apply with [motor], "
                "whose loss model gives the motor's efficiency; remove it"
            )
    if values["model"] == "map":
        fit = read_motor_map(values["file"])
        c0, c1, c2, k, c_f = fit.coefficients
        return Motor(model="map", constant_loss_w=c0, speed_loss_w_s_per_m=c1, speed2_loss_w_s2_per_m2=c2,
                     force2_loss_w_per_n2=k, force_loss_w_per_n=c_f, file=values["file"], map_fit=fit)
    return Motor(**values)


def _nominal_efficiencies(car_values: dict[str, Any], motor: Motor) -> None:
    """The loss model's efficiencies at 60 km/h and 40 N, as the car's, for first guesses only."""
    coefficients = (motor.constant_loss_w, motor.speed_loss_w_s_per_m, motor.speed2_loss_w_s2_per_m2,
                    motor.force2_loss_w_per_n2, motor.force_loss_w_per_n)
    speed, force = 60.0 / 3.6, 40.0
    car_values["drive_efficiency"] = max(float(motor_efficiency(speed, force, *coefficients)), 0.05)
    regen_on = car_values.get("max_regen_force_n", 0.0) > 0.0
    car_values["regen_efficiency"] = max(float(motor_efficiency(speed, -force, *coefficients)), 0.05) if regen_on else 0.0


def _check_losses(reader: _Reader, raw: dict[str, dict], battery: Battery, solar: Solar) -> None:
    """Loss keys that need one another."""
    given = raw["battery"]
    for key, other in (("internal_resistance_ohm", "open_circuit_voltage_v"), ("open_circuit_voltage_v", "internal_resistance_ohm")):
        if key in given and other not in given:
            reader.fail(
                f"{reader.name(f'battery.{key}', given[key])} needs battery.{other} as well, which is not given; "
                "the pack's losses are R I^2 with I from V_oc"
            )
    if solar.temperature_coefficient_per_k is None:
        for key in ("cell_temperature_model", "u0_w_per_m2k", "u1_w_s_per_m3k"):
            if key in raw["solar"]:
                reader.fail(
                    f"{reader.name(f'solar.{key}', raw['solar'][key])} applies only with "
                    "solar.temperature_coefficient_per_k, which is not given; give it or remove this key"
                )


def _build_environment(reader: _Reader, raw: dict[str, Any], values: dict[str, Any], cells: bool = False) -> Environment:
    if "weather_file" in values:
        return _weather_environment(reader, raw, values)
    gas = [key for key in ("air_pressure_pa", "air_temperature_k") if key in values]
    if cells and gas == ["air_temperature_k"]:
        # the air's temperature for the array's cells alone; the density stays as given
        return Environment(**values)
    if gas and "air_density_kg_m3" in values:
        reader.fail(
            f"{reader.name('environment.air_density_kg_m3', raw['air_density_kg_m3'])} and "
            f"environment.{gas[0]} are both given; "
            "give either air_density_kg_m3 or air_pressure_pa with air_temperature_k"
        )
    if len(gas) == 1:
        missing = "air_temperature_k" if gas[0] == "air_pressure_pa" else "air_pressure_pa"
        reader.fail(
            f"{reader.name(f'environment.{gas[0]}', raw[gas[0]])} needs "
            f"environment.{missing} as well, which is not given"
        )
    environment = Environment(**values)
    if gas:

        density = air_density(environment.air_pressure_pa, environment.air_temperature_k)
        environment.air_density_kg_m3 = float(density)
    return environment


#: Sea-level standard pressure, for a weather file's air without a pressure [Pa].
STANDARD_PRESSURE_PA = 101_325.0


def _weather_environment(reader: _Reader, raw: dict[str, Any], values: dict[str, Any]) -> Environment:
    """The environment of ``weather_file``: its wind (read by the wind model) and air.

    The car model takes one air density: that of the file's mean ``air_temp`` over all its
    rows, at ``air_pressure_pa`` (or the file's mean ``surface_pressure``, or 101,325 Pa),
    ideal gas; the same mean temperature is the cells' air.
    """
    for key in ("wind_speed_mps", "wind_from_deg", "wind_file"):
        if key in values:
            reader.fail(
                f"{reader.name(f'environment.{key}', raw[key])} and environment.weather_file are both given; "
                "the weather file gives the wind"
            )
    weather = read_weather(values["weather_file"])
    has_wind = weather.has("wind_speed_10m") and weather.has("wind_direction_10m")
    if not has_wind and not weather.has("air_temp"):
        reader.fail(
            f"environment.weather_file {weather.source} has neither wind_speed_10m with wind_direction_10m "
            "nor air_temp; give a file with the wind or the air temperature"
        )
    environment = Environment(**values)
    if weather.has("air_temp"):
        for key in ("air_temperature_k", "air_density_kg_m3"):
            if key in values:
                reader.fail(
                    f"{reader.name(f'environment.{key}', raw[key])} and environment.weather_file (with air_temp) "
                    "are both given; the file gives the air's temperature"
                )
        pressure = values.get("air_pressure_pa")
        if pressure is None:
            pressure = 100.0 * float(weather.columns["surface_pressure"].mean()) if weather.has("surface_pressure") else STANDARD_PRESSURE_PA
        environment.air_temperature_k = float(weather.columns["air_temp"].mean()) + 273.15
        environment.air_pressure_pa = float(pressure)
        environment.air_density_kg_m3 = float(air_density(environment.air_pressure_pa, environment.air_temperature_k))
    return environment


def _build_race(reader: _Reader, raw: dict[str, Any], values: dict[str, Any]) -> Race:
    race = Race(**values)
    if race.loops and race.objective != "distance":
        reader.fail('race.loops applies to a race for distance (race.objective = "distance" with race.end): '
                    "a race to the finish soonest never drives an optional loop")
    if race.objective == "distance" and race.end is None:
        reader.fail('race.objective = "distance" needs race.end, the deadline, such as 2024-07-20T18:00:00-05:00')
    if race.objective != "distance":
        for key in ("end", "whole_laps"):
            if key in values:
                reader.fail(f'race.{key} applies only to race.objective = "distance"; remove it or set the objective')
    if race.max_speed_kph < race.min_speed_kph:
        least = _number_text(race.min_speed_kph)
        reader.fail(
            f"{reader.name('race.max_speed_kph', raw.get('max_speed_kph', race.max_speed_kph))} "
            f"is below race.min_speed_kph = {least}; it must lie in [{least}, inf)"
        )
    if race.clock == "local" and race.driving_window is None:
        reader.fail('race.clock = "local" sets the driving window on each place\'s clock: it needs race.driving_window')
    if race.driving_window is not None:
        opening, closing = (int(h) * 60 + int(m) for h, m in (c.split(":") for c in race.driving_window))
        for index, stop in enumerate(race.control_stops):
            if stop.minutes >= closing - opening:
                name = f" ({stop.name})" if stop.name else ""
                reader.fail(
                    f"race.control_stops[{index}]{name} lasts {_number_text(stop.minutes)} minutes, "
                    f"not less than the {closing - opening} minutes of race.driving_window; "
                    "a stop is served within one day"
                )
    for key in ("initial_speed_kph", "final_speed_kph"):
        speed = getattr(race, key)
        if not isinstance(speed, str) and speed > race.max_speed_kph:
            most = _number_text(race.max_speed_kph)
            reader.fail(
                f"{reader.name(f'race.{key}', raw[key])} is outside [0, {most}] km/h, "
                f"race.max_speed_kph being {most}"
            )
    return race


def _require_clock(reader: _Reader, race: Race, raw_start: Any, needed_by: str) -> None:
    """race.start must be an offset date-time when ``needed_by`` uses the clock."""
    example = "2023-10-22T08:30:00+09:30"
    if race.start is None:
        reader.fail(
            f"race.start is not given, and {needed_by} needs it; "
            f"give an ISO date-time with a UTC offset such as {example}"
        )
    if race.start.utcoffset() is None:
        reader.fail(
            f"{reader.name('race.start', raw_start)} has no UTC offset, which {needed_by} needs; "
            f"write it such as {example}"
        )


def _check_lift(reader: _Reader, scenario: Scenario, raw_car: dict[str, Any]) -> None:
    """Refuse lift that carries the car's whole weight within the speeds it can drive.

    The normal load is ``W cos(alpha) - L``; where lift reaches the weight, rolling
    resistance turns negative and the model has no meaning (the tyres leave the road).
    The speed range is up to ``race.max_speed_kph`` or the car's top speed on the level,
    whichever is lower, plus any constant headwind.
    """

    car, density = scenario.car, scenario.environment.density
    if car.lift_area_m2 <= 0.0:
        return
    limit_mps = scenario.race.max_speed_kph / 3.6
    top_mps = top_speed_bound_mps(car.max_drive_power_w, car.drag_area_m2, density, car.mass_kg)
    speed_mps = min(limit_mps, top_mps)
    where = "race.max_speed_kph" if limit_mps <= top_mps else "the car's top speed on the level"
    air_mps = speed_mps + scenario.environment.wind_speed_mps
    lift_n = car.lift_area_m2 * 0.5 * density * air_mps**2
    weight_n = car.mass_kg * STANDARD_GRAVITY
    if lift_n < weight_n:
        return
    key = "lift_area_m2" if "lift_area_m2" in raw_car else "lift_coefficient"
    largest = weight_n / (0.5 * density * air_mps**2)
    reader.fail(
        f"{reader.name(f'car.{key}', raw_car[key])} lifts {readable(lift_n)} N at "
        f"{readable(speed_mps * 3.6)} km/h ({where}), at least the car's weight of "
        f"{readable(weight_n)} N, so the tyres would leave the road; "
        f"car.lift_area_m2 must stay below {readable(largest, 3)} m^2"
    )


def _given_keys(sections: dict[str, dict]) -> set[str]:
    """The dotted keys a scenario states, with the alternative forms counted as given."""
    given = {f"{section}.{key}" for section, table in sections.items() for key in table}
    if "car.drag_coefficient" in given:
        given.add("car.drag_area_m2")
    if "car.lift_coefficient" in given:
        given.add("car.lift_area_m2")
    if "environment.air_pressure_pa" in given or "environment.air_temperature_k" in given:
        given.add("environment.air_density_kg_m3")
    return given


def _table_header(path: Path) -> list[str]:
    """The column names of a table's header row ([] when it cannot be read: the table's
    own reader says why, when the sun is built)."""
    try:
        with open(path, encoding="utf-8-sig", newline="") as stream:
            for line in stream:
                if line.strip() and not line.strip().startswith("#"):
                    return [name.strip() for name in next(csv.reader([line]))]
    except (OSError, UnicodeDecodeError, csv.Error):
        pass
    return []


def _solar_keys(solar_model: str, solar_values: dict[str, Any]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The [solar] keys the model needs and those it takes optionally.

    A table of ``power_w`` is the array's power already: it needs no array area and
    efficiency (those apply to a table of ``irradiance_w_m2``).
    """
    needs, takes = _SOLAR_NEEDS[solar_model], _SOLAR_TAKES[solar_model]
    if solar_model == "table" and "file" in solar_values:
        header = _table_header(solar_values["file"])
        if "power_w" in header and "irradiance_w_m2" not in header:
            needs, takes = ("file",), ()
    return needs, takes


def _check_required(reader: _Reader, given: set[str], solar_model: str | None, solar_values: dict[str, Any]) -> None:
    """Every required key, and every key the chosen sun model needs, must be stated."""
    missing = [(key, meaning) for key, meaning in _REQUIRED.items() if key not in given]
    if any(key.startswith("motor.") for key in given):
        # the loss model gives the motor's efficiency
        missing = [(key, meaning) for key, meaning in missing if key != "car.drive_efficiency"]
    if solar_model in _SOLAR_NEEDS:
        missing += [
            (f"solar.{key}", _SOLAR_KEY_MEANING[key])
            for key in _solar_keys(solar_model, solar_values)[0]
            if f"solar.{key}" not in given
        ]
    if not missing:
        return
    def why(key: str) -> str:
        if key.startswith("solar.") and key != "solar.model":
            return f' (solar.model = "{solar_model}" needs it)'
        return ""

    if len(missing) == 1:
        key, meaning = missing[0]
        reader.fail(f"{key}{why(key)} is required and not given; give {meaning}")
    listed = "; ".join(f"{key}{why(key)}: {meaning}" for key, meaning in missing)
    reader.fail(f"{len(missing)} required keys are not given ({listed})")


def _check_applicable(reader: _Reader, raw: dict[str, dict], solar_model: str, solar_values: dict[str, Any]) -> None:
    """A key that the chosen models do not use is an error, not silently ignored."""
    solar = raw["solar"]
    needs, takes = _solar_keys(solar_model, solar_values)
    for key in solar:
        if key not in set(needs) | set(takes) | {"model"}:
            uses = ", ".join(needs + takes)
            what = f'solar.model = "{solar_model}"'
            if solar_model == "table" and needs == ("file",):
                what += " with a power_w table"
            reader.fail(
                f'{reader.name(f"solar.{key}", solar[key])} does not apply to {what}, which takes {uses}; remove it'
            )
    race = raw["race"]
    multiday = "driving_window" in race or "control_stops" in race
    for key in ("charge_while_stopped", "stationary_tilt_deg"):
        if key in race and not multiday:
            reader.fail(
                f"{reader.name(f'race.{key}', race[key])} applies only to races with stops "
                "(race.driving_window or race.control_stops), and this one has none; remove it"
            )
    if "stationary_tilt_deg" in race and solar_model not in ("clear-sky", "weather"):
        reader.fail(
            f"{reader.name('race.stationary_tilt_deg', race['stationary_tilt_deg'])} applies only "
            f'to solar.model = "clear-sky" or "weather" (the parked array turned to the sun), not "{solar_model}"; remove it'
        )
    environment = raw["environment"]
    if "wind_file" in environment:
        for key in ("wind_speed_mps", "wind_from_deg"):
            if key in environment:
                reader.fail(
                    f"{reader.name(f'environment.{key}', environment[key])} and "
                    "environment.wind_file are both given; give the wind as a constant or as a file"
                )


def _build(data: Any, reader: _Reader, overrides: list[str] | dict | None) -> Scenario:
    sections = _check_sections(reader, data)
    if overrides:
        reader.origins = _apply_overrides(reader, sections, overrides)
    _check_keys(reader, sections)
    values = {section: _read_section(reader, sections, section) for section in _SCHEMA}
    raw = {section: sections.get(section, {}) for section in _SCHEMA}
    given = _given_keys(sections)
    _build_route(reader, values["route"])
    motor = _build_motor(reader, raw, values["motor"], "motor" in sections)
    _check_required(reader, given, values["solar"].get("model"), values["solar"])
    _check_applicable(reader, raw, values["solar"]["model"], values["solar"])
    car_values = dict(values["car"])
    if motor is not None:
        _nominal_efficiencies(car_values, motor)
    battery = _build_battery(reader, raw["battery"], values["battery"])
    solar = _build_solar(reader, values["solar"])
    _check_losses(reader, raw, battery, solar)
    scenario = Scenario(
        route=_build_route(reader, values["route"]),
        car=_build_car(reader, raw["car"], car_values),
        battery=battery,
        solar=solar,
        environment=_build_environment(
            reader, raw["environment"], values["environment"], cells=solar.temperature_coefficient_per_k is not None
        ),
        motor=motor,
        race=_build_race(reader, raw["race"], values["race"]),
        solver=SolverOptions(**values["solver"]),
        given=frozenset(given),
    )
    _check_lift(reader, scenario, raw["car"])
    if scenario.solar.model in ("clear-sky", "weather"):
        _require_clock(reader, scenario.race, raw["race"].get("start"), f'solar.model = "{scenario.solar.model}"')
    if scenario.race.driving_window is not None:
        _require_clock(reader, scenario.race, raw["race"].get("start"), "race.driving_window")
    race = scenario.race
    if race.objective == "distance":
        _require_clock(reader, race, raw["race"].get("start"), 'race.objective = "distance"')
        if race.end.utcoffset() is None or race.end <= race.start:
            reader.fail(f"{reader.name('race.end', raw['race'].get('end'))} must be after race.start, with a UTC offset")
    if race.whole_laps and not scenario.route.loop:
        reader.fail("race.whole_laps counts laps of a circuit: it needs route.loop = true")
    if scenario.route.loop and race.objective != "distance":
        reader.fail('route.loop = true repeats the lap until the deadline: it needs race.objective = "distance" and race.end')
    return scenario


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------
def _read_toml(path: Path, label: str) -> dict:
    """The parsed TOML file, or an InputError saying why it cannot be read."""
    try:
        content = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{label}: no such scenario file.") from None
    except IsADirectoryError:
        raise InputError(f"{label}: is a folder, not a scenario file.") from None
    except OSError as error:
        raise InputError(f"{label}: cannot be read ({error.strerror or error}).") from None
    try:
        text = content.decode("utf-8-sig")  # a byte-order mark, as some editors write, is fine
    except UnicodeDecodeError as error:
        line = content[: error.start].count(b"\n") + 1
        message = f"{label} line {line}: not valid TOML (the file is not UTF-8 text)."
        raise InputError(message) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        message = str(error)
        where = re.search(r"\s*\(at line (\d+), column (\d+)\)$", message)
        if where:
            core = message[: where.start()]
            line, column = where.groups()
            message = f"{label} line {line}: not valid TOML ({core}, column {column})."
            raise InputError(message) from None
        raise InputError(f"{label}: not valid TOML ({message}).") from None
    except RecursionError:
        raise InputError(f"{label}: not valid TOML (values are nested too deeply).") from None


def load_scenario(path, overrides: list[str] | dict | None = None) -> Scenario:
    """Read and validate a scenario TOML file.

    Parameters
    ----------
    path : str or Path
        The scenario file; relative paths inside it are resolved against its folder.
    overrides : list of str or dict, optional
        ``"section.key=VALUE"`` strings as given to ``--set`` (``VALUE`` read as a TOML
        value, else as a bare string), or a dict ``{"section.key": value}`` (values used
        as they are; ``{"section": {"key": value}}`` works too).  Applied before
        validation.

    Returns
    -------
    Scenario
        Every value in SI units as named by its key; ``source`` is the absolute file path.

    Raises
    ------
    InputError
        One sentence naming the file, the key or line, the value and what is accepted.
    """
    path = Path(path)
    label = str(path)
    data = _read_toml(path, label)
    scenario = _build(data, _Reader(label, path.resolve().parent), overrides)
    scenario.source = path.resolve()
    return scenario


def scenario_from_dict(data: dict, source: Path | None = None) -> Scenario:
    """Validate a scenario given as a dict of sections, as TOML would give it.

    Parameters
    ----------
    data : dict
        ``{"route": {...}, "car": {...}, ...}`` with the keys of the scenario file.
    source : Path, optional
        The file the data stands for: names it in messages and anchors relative paths
        (its folder).  Without it, paths are relative to the working folder.

    Returns
    -------
    Scenario

    Raises
    ------
    InputError
        As :func:`load_scenario`.
    """
    if source is None:
        reader = _Reader("scenario", Path.cwd())
    else:
        source = Path(source)
        reader = _Reader(str(source), source.resolve().parent)
    scenario = _build(data, reader, None)
    scenario.source = None if source is None else source.resolve()
    return scenario


# --------------------------------------------------------------------------------------
# Describing what was understood
# --------------------------------------------------------------------------------------
def _quantity(value: float, unit: str = "") -> str:
    return f"{_number_text(value)} {unit}".rstrip()


def _clock_text(moment: _dt.datetime) -> str:
    """'2023-10-22 08:30 +09:30' (seconds only when not zero)."""
    with_seconds = moment.second or moment.microsecond
    text = moment.strftime("%Y-%m-%d %H:%M:%S" if with_seconds else "%Y-%m-%d %H:%M")
    offset = moment.utcoffset()
    if offset is None:
        return f"{text} (no UTC offset)"
    minutes = int(offset.total_seconds() // 60)
    sign = "+" if minutes >= 0 else "-"
    return f"{text} {sign}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}"


def _speed_text(speed: float | str) -> str:
    if speed == "initial":
        return "equal to the initial speed"
    return speed if isinstance(speed, str) else _quantity(speed, "km/h")


class _Marks:
    """Appends " (default)" to what a scenario did not state."""

    def __init__(self, given: frozenset[str]):
        self.given = given

    def __call__(self, key: str) -> str:
        return "" if key in self.given else " (default)"


def _describe_route(route: RouteConfig, mark: _Marks) -> list[str]:
    where = f"file {route.file}" if route.file is not None else f'builtin "{route.builtin}"'
    smoothing = "importer default"
    if route.smoothing_m is not None:
        smoothing = _quantity(route.smoothing_m, "m")
    return [
        f"route: {where}, step {_quantity(route.step_m, 'm')}{mark('route.step_m')}, "
        f"elevation smoothing {smoothing}"
    ]


_DESCRIBED_CAR_KEYS = (
    "mass_kg", "effective_mass_ratio", "drag_area_m2", "lift_area_m2", "mu1", "mu2_s_per_m",
    "drive_efficiency", "regen_efficiency", "max_drive_power_w", "max_drive_force_n",
    "max_regen_force_n", "max_brake_force_n", "aux_power_w",
)


def _describe_car(car: Car, mark: _Marks) -> list[str]:
    units = {key: spec.unit for key, spec in _SCHEMA["car"].items()}
    lines = []
    for key in _DESCRIBED_CAR_KEYS:
        lines.append(f"car.{key} = {_quantity(getattr(car, key), units[key])}{mark(f'car.{key}')}")
    lines[0] += f" (M_e = {_quantity(car.effective_mass_kg, 'kg')})"
    if "car.drag_coefficient" in mark.given:
        lines[2] += " (drag_coefficient x frontal_area_m2)"
    if "car.lift_coefficient" in mark.given:
        lines[3] += " (lift_coefficient x frontal_area_m2)"
    if car.regen_efficiency == 0:
        for index, note in ((7, "no regeneration"), (10, "ignored: no regeneration")):
            if lines[index].endswith(" (default)"):
                lines[index] = lines[index][: -len(" (default)")] + f" (default; {note})"
            else:
                lines[index] += f" ({note})"
    if "motor.model" in mark.given:
        for index, key in ((6, "drive_efficiency"), (7, "regen_efficiency")):
            if getattr(car, key) > 0:
                lines[index] = (f"car.{key} = {_number_text(getattr(car, key))} (the loss model's at 60 km/h "
                                "and 40 N, for first guesses only)")
    if car.yaw_table_deg:
        table = zip(car.yaw_table_deg, car.yaw_table_factor)
        pairs = ", ".join(f"{_number_text(a)} deg: {_number_text(f)}" for a, f in table)
        lines.append(f"car.yaw_drag_table = {pairs}")
    else:
        lines.append(f"car.yaw_drag_table: none (drag does not depend on yaw){mark('car.yaw_drag_table')}")
    return lines


def _describe_battery(battery: Battery, mark: _Marks) -> list[str]:
    energy = _quantity(battery.capacity_j / 1e6, "MJ")
    lines = [f"battery.capacity_wh = {_quantity(battery.capacity_wh, 'Wh')} ({energy})"]
    for key in ("initial_soc", "min_soc", "max_soc", "final_soc"):
        soc = getattr(battery, key)
        energy = _quantity(soc * battery.capacity_wh, "Wh")
        lines.append(f"battery.{key} = {_number_text(soc)} ({energy}){mark(f'battery.{key}')}")
    return lines


def _describe_solar(solar: Solar, mark: _Marks) -> list[str]:
    if solar.model == "constant":
        return [f"solar: constant {_quantity(solar.power_w, 'W')}"]
    array = (
        f"array {_quantity(solar.array_area_m2, 'm^2')} at efficiency "
        f"{_number_text(solar.array_efficiency)}"
    )
    if solar.model == "table":
        if "solar.array_area_m2" not in mark.given:
            return [f"solar: table {solar.file} of the array's power"]
        return [f"solar: table {solar.file}, {array}"]
    tilt = f"tilt {_quantity(solar.array_tilt_deg, 'deg')}{mark('solar.array_tilt_deg')}"
    if solar.model == "weather":
        member = f"member {solar.member}" if solar.member is not None else "the mean of its members (if any)"
        return [f"solar: weather file {solar.file} ({member}), {array}, {tilt}"]
    return [f"solar: clear-sky, {array}, {tilt}"]


def _describe_losses(scenario: Scenario, mark: _Marks) -> list[str]:
    """The loss model as understood: the motor's efficiency and the pack's loss at a few
    points, the array's temperature model."""
    lines = []
    motor = scenario.motor
    if motor is not None:
        c = (motor.constant_loss_w, motor.speed_loss_w_s_per_m, motor.speed2_loss_w_s2_per_m2,
             motor.force2_loss_w_per_n2, motor.force_loss_w_per_n)
        fit = motor.map_fit
        if fit is not None:
            lines.append(
                f"motor: map {fit.file} ({fit.points} points) fitted by least squares: loss power "
                f"{_number_text(fit.rms_loss_error_w)} W rms off the map, efficiency at most "
                f"{fit.worst_efficiency_error * 100:.2f} points off"
            )
            if fit.worst_efficiency_error > MAP_FIT_WARNING:
                lines.append(
                    f"motor: warning: the loss model follows this map only within "
                    f"{fit.worst_efficiency_error * 100:.2f} efficiency points; plans use the fit"
                )
        lines.append(
            f"motor: losses {_number_text(c[0])} W + {_number_text(c[1])} W s/m V + {_number_text(c[2])} W s^2/m^2 V^2 "
            f"+ {_number_text(c[3])} W/N^2 F^2"
            + (f" + {_number_text(c[4])} W/N |F|" if c[4] else "")
            + " while moving"
        )
        points = []
        for kph, force in ((60.0, 20.0), (80.0, 60.0)):
            eta = float(losses.motor_efficiency(kph / 3.6, force, *c))
            points.append(f"{eta * 100:.2f} % at {_number_text(kph)} km/h and {_number_text(force)} N")
        lines.append("motor: efficiency " + ", ".join(points))
    battery = scenario.battery
    if battery.has_resistance:
        table = battery.open_circuit_voltage_v
        if isinstance(table, list):
            volts = losses.OpenCircuitVoltage([r[0] for r in table], [r[1] for r in table])
            shown = ", ".join(f"{_number_text(a)}: {_number_text(b)} V" for a, b in table)
            ocv = f"open-circuit voltage over SOC {shown}"
        else:
            volts = losses.OpenCircuitVoltage(float(table))
            ocv = f"open-circuit voltage {_quantity(float(table), 'V')}"
        soc = battery.initial_soc
        v_oc = float(volts(soc))
        r = battery.internal_resistance_ohm
        loss = ", ".join(
            f"{float(losses.battery_loss(p, v_oc, r)):.4g} W at {_number_text(p / 1000)} kW"
            for p in (1000.0, 3000.0)
        )
        limit = float(losses.battery_power_limit(v_oc, r))
        lines.append(f"battery: {ocv}, internal resistance {_quantity(r, 'Ohm')}")
        lines.append(
            f"battery: loss {loss} (at SOC {_number_text(soc)}, V_oc {v_oc:.4g} V); "
            f"largest terminal power V_oc^2/4R {limit:.4g} W"
        )
    for key, word in (("max_discharge_power_w", "discharge"), ("max_charge_power_w", "charge")):
        if f"battery.{key}" in mark.given:
            lines.append(f"battery.{key} = {_quantity(getattr(battery, key), 'W')} (at the terminals, {word})")
    solar = scenario.solar
    if solar.temperature_coefficient_per_k is not None:
        air = scenario.environment.air_temperature_k
        air_text = _quantity(DEFAULT_AIR_TEMPERATURE_K if air is None else air, "K") + mark("environment.air_temperature_k")
        lines.append(
            f"solar: temperature coefficient {_number_text(solar.temperature_coefficient_per_k)} 1/K above 25 degC, "
            f"cells by {solar.cell_temperature_model}{mark('solar.cell_temperature_model')} "
            f"(u0 {_number_text(solar.u0_w_per_m2k)} W/m^2/K{mark('solar.u0_w_per_m2k')}, "
            f"u1 {_number_text(solar.u1_w_s_per_m3k)} W s/m^3/K{mark('solar.u1_w_s_per_m3k')}), air {air_text}"
        )
    return lines


def _describe_environment(environment: Environment, mark: _Marks) -> list[str]:
    density = f"air density {_quantity(environment.density, 'kg/m^3')}"
    if environment.air_pressure_pa is not None and environment.air_temperature_k is not None:
        density += (f" (from {_quantity(environment.air_pressure_pa, 'Pa')} and "
                    f"{_quantity(environment.air_temperature_k, 'K')})")
    else:
        density += mark("environment.air_density_kg_m3")
    if environment.weather_file is not None:
        wind = f"wind from weather file {environment.weather_file} (at the car's height, 1/7 power law)"
    elif environment.wind_file is not None:
        wind = f"wind from file {environment.wind_file}"
    else:
        speed = _quantity(environment.wind_speed_mps, "m/s") + mark("environment.wind_speed_mps")
        direction = _quantity(environment.wind_from_deg, "deg") + mark("environment.wind_from_deg")
        wind = f"wind {speed} from {direction}"
    return [f"environment: {density}, {wind}"]


def _describe_race(race: Race, mark: _Marks) -> list[str]:
    start = "start not given" if race.start is None else f"start {_clock_text(race.start)}"
    lines = [
        f"race: {start}, initial speed {_speed_text(race.initial_speed_kph)}"
        f"{mark('race.initial_speed_kph')}, final speed {_speed_text(race.final_speed_kph)}"
        f"{mark('race.final_speed_kph')}, max {_quantity(race.max_speed_kph, 'km/h')}"
        f"{mark('race.max_speed_kph')}, min {_quantity(race.min_speed_kph, 'km/h')}"
        f"{mark('race.min_speed_kph')}"
    ]
    if race.driving_window is not None:
        opening, closing = race.driving_window
        clock = " on each place's local clock" if race.clock == "local" else ""
        lines.append(f"race.driving_window: driving from {opening} to {closing} each day{clock}")
    else:
        lines.append("race.driving_window: none (drive without stopping for the night)")
    for stop in race.control_stops:
        name = f" {stop.name}" if stop.name else ""
        where = f"km {_number_text(stop.distance_km)}{name}"
        lines.append(f"race.control_stops: {where}, {_quantity(stop.minutes, 'min')}")
    for loop in race.loops:
        times = "once" if loop.max == 1 else f"up to {loop.max} times"
        lines.append(f"race.loops: {loop.name} from km {_number_text(loop.at_km)}, {times} ({loop.file})")
    if race.driving_window is not None or race.control_stops:
        charge = "true" if race.charge_while_stopped else "false"
        lines.append(
            f"race.charge_while_stopped = {charge}{mark('race.charge_while_stopped')}, "
            f"race.stationary_tilt_deg = {_quantity(race.stationary_tilt_deg, 'deg')}"
            f"{mark('race.stationary_tilt_deg')}"
        )
    return lines


def _describe_solver(solver: SolverOptions, mark: _Marks) -> list[str]:
    guess = "on" if solver.global_guess else "off"
    return [f"solver: {solver.transcription}{mark('solver.transcription')}, "
            f"max {solver.max_iterations} iterations{mark('solver.max_iterations')}, "
            f"tolerance {_number_text(solver.tolerance)}{mark('solver.tolerance')}, "
            f"global guess {guess}{mark('solver.global_guess')}"]


def describe_scenario(scenario: Scenario) -> list[str]:
    """Human-readable lines, with units, of every value of a scenario (``planner check``).

    A value the scenario did not state is marked ``(default)``.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    list of str
        e.g. ``"car.mass_kg = 338 kg (M_e = 354.9 kg)"``, ``"car.mu2_s_per_m = 0.0001 s/m
        (default)"``, ``"solar: constant 800 W"``.
    """
    mark = _Marks(scenario.given)
    lines = [f"scenario: {scenario.source}"] if scenario.source is not None else []
    lines += _describe_route(scenario.route, mark)
    lines += _describe_car(scenario.car, mark)
    lines += _describe_battery(scenario.battery, mark)
    lines += _describe_solar(scenario.solar, mark)
    lines += _describe_losses(scenario, mark)
    lines += _describe_environment(scenario.environment, mark)
    lines += _describe_race(scenario.race, mark)
    lines += _describe_solver(scenario.solver, mark)
    return lines
