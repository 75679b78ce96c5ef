#!/usr/bin/env python
"""Robustness benchmark: random routes and cars, from comfortable to hopeless.

Run by hand from the repository root::

    python benchmarks/robustness.py [--cases 500] [--first 0] [--seed 1] [--workers 2] [--only INDEX] [--log FILE]
        [--kind any|one-stretch|multi-day] [--drawn all|one-stretch|multi-day]

The corpus holds races of one stretch and races in days (:func:`corpus_case`: about
45 %, 235 of the first 500 cases of seed 1, drive in days, with random driving windows,
0 to 9 control stops, charging while parked on or off, both transcriptions and in a third
of them ``battery.max_soc < 1``).  A one-stretch case N is the same race it was before
races in days were added (their days are drawn from a stream of their own).

Each case is drawn from its own generator ``numpy.random.default_rng([seed, index])``,
so any one case can be run again alone with ``--only INDEX`` (``--verbose`` then shows
IPOPT's output).  Every case is solved with ``SolveOptions(quiet=True)`` and ends in one of

``solved``
    a plan; its re-simulation deviation (``plan.summary()["resimulation"]``, time of the
    total and energy of the throughput) is compared with 0.1 %;
``infeasible``
    :class:`planner.errors.InfeasibleError`, the planner's diagnosis;
``failed``
    :class:`planner.errors.SolverFailure`, IPOPT found nothing;
``input error``
    :class:`planner.errors.InputError` on a generated (valid) input: a bug of the
    generator or of the planner;
``traceback``
    any other exception: a bug.

Targets: no traceback, no plan outside 0.1 %, solved or diagnosed for at least 99.5 % of
the cases.  Each solver failure is also sorted into the failure classes of
:data:`FAILURE_CLASSES` (from the scenario, the message and one more solve without mesh
refinement; ``--no-classify`` skips that).  The case generator (:func:`random_case`) is
shared with ``tests/test_robustness.py``.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import statistics
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from planner import physics  # noqa: E402
from planner.errors import InfeasibleError, InputError, SolverFailure  # noqa: E402
from planner.route import Route  # noqa: E402
from planner.scenario import scenario_from_dict  # noqa: E402

#: Largest accepted re-simulation deviation of a plan [-] (0.1 %).
DEVIATION_TARGET = 1e-3
#: Share of the cases that must end in a plan or a diagnosis [-].
SOLVED_OR_DIAGNOSED_TARGET = 0.995
#: Speed at which the battery's size is judged against the route's needs [m s^-1] (60 km/h).
REFERENCE_SPEED_MPS = 60.0 / 3.6
#: Battery size over the rough need at the reference speed: log-uniform in this range [-].
ENERGY_FACTOR_RANGE = (0.03, 4.0)
#: Speed limits a random road may carry [km h^-1].
LIMIT_CHOICES_KPH = (40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 130.0, math.inf)
#: Target number of collocation intervals of a random case [-].
TARGET_INTERVALS = 50
#: Bounds of the collocation step [m].
STEP_RANGE_M = (200.0, 2000.0)
#: J per Wh.
J_PER_WH = 3600.0


# --------------------------------------------------------------------------------------
# Random cases
# --------------------------------------------------------------------------------------
@dataclass
class RandomCase:
    """One random race: a road given as arrays and the scenario's sections.

    Attributes
    ----------
    label : ``"seed S case I"``, enough to draw the case again
    sections : scenario sections as the TOML file would give them (no ``route`` table)
    distance_m, elevation_m : the road's points [m]
    speed_limit_kph : the limit from each point on, ``inf`` for none [km h^-1]
    smoothing_m : the importer's smoothing of the arrays (0 = points as given) [m]
    step_m : collocation step [m]
    energy_factor : battery capacity over the rough need at 60 km/h, ``nan`` when the
        sun covers that need [-]
    """

    label: str
    sections: dict
    distance_m: np.ndarray
    elevation_m: np.ndarray
    speed_limit_kph: np.ndarray
    smoothing_m: float
    step_m: float
    energy_factor: float = math.nan

    def scenario(self):
        """The validated :class:`planner.scenario.Scenario` (route passed separately)."""
        data = {"route": {"builtin": "flat_track", "step_m": self.step_m}}
        data.update({name: dict(table) for name, table in self.sections.items()})
        return scenario_from_dict(data)

    def route(self) -> Route:
        """The :class:`planner.route.Route` of the arrays."""
        return Route.from_arrays(
            self.distance_m,
            self.elevation_m,
            speed_limit_kph=self.speed_limit_kph,
            name=self.label,
            smoothing_m=self.smoothing_m,
        )

    @property
    def multiday(self) -> bool:
        """True for a race in days: a driving window or control stops."""
        race = self.sections["race"]
        return bool(race.get("driving_window") or race.get("control_stops"))

    def describe(self) -> str:
        """One line: length, climb, sun, battery and its size against the rough need."""
        battery, race = self.sections["battery"], self.sections["race"]
        limits = np.unique(self.speed_limit_kph[np.isfinite(self.speed_limit_kph)])
        return (
            f"{self.label}: {self.distance_m[-1] / 1000:.1f} km, climb "
            f"{np.sum(np.clip(np.diff(self.elevation_m), 0, None)):.0f} m, limits "
            f"{', '.join(f'{x:g}' for x in limits) or 'none'} km/h, sun {self.sections['solar']['power_w']:.0f} W, "
            f"battery {battery['capacity_wh']:.0f} Wh (x{self.energy_factor:.2f} of the need), "
            f"start {_speed_text(race['initial_speed_kph'])}, finish {_speed_text(race['final_speed_kph'])}, "
            f"regen {self.sections['car']['regen_efficiency']:.2f}, "
            f"{self.sections['solver']['transcription']}, step {self.step_m:.0f} m"
            + (f", {_days_text(self.sections)}" if self.multiday else "")
        )


def _days_text(sections: dict) -> str:
    """The multi-day part of a case's description."""
    race, battery = sections["race"], sections["battery"]
    window = race.get("driving_window")
    stops = race.get("control_stops", [])
    places = ", ".join(f"{stop['distance_km']:.1f} km {stop['minutes']:.0f} min" for stop in stops) or "-"
    return (
        f"multi-day from {race['start']}, window {'-'.join(window) if window else 'none'}, "
        f"{len(stops)} stops ({places}), "
        f"charging {'on' if race['charge_while_stopped'] else 'off'}, max_soc {battery.get('max_soc', 1.0):.2f}"
    )


def _speed_text(speed) -> str:
    return speed if isinstance(speed, str) else f"{speed:.0f} km/h"


def case_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of case ``index`` of a run with ``seed``."""
    return np.random.default_rng([seed, index])


def random_road(rng: np.random.Generator, length_m: float, noise_m: float = 0.0):
    """A random road: hills of a few wavelengths, survey noise, speed-limit steps.

    Parameters
    ----------
    rng : the random generator
    length_m : the road's length [m]
    noise_m : standard deviation of the survey noise added to the elevation [m]

    Returns
    -------
    (distance [m], elevation [m], speed limit from each point on [km h^-1])
    """
    spacing = rng.uniform(40.0, 400.0)
    points = max(3, math.ceil(length_m / spacing) + 1)
    distance = np.linspace(0.0, length_m, points)
    distance[1:-1] += rng.uniform(-0.3, 0.3, points - 2) * (length_m / (points - 1))
    terrain = rng.choice(["flat", "rolling", "hilly", "steep"], p=[0.2, 0.4, 0.3, 0.1])
    largest_grade = {"flat": 0.0, "rolling": 0.03, "hilly": 0.07, "steep": 0.12}[terrain]
    elevation = np.full(points, rng.uniform(0.0, 1500.0))
    components = int(rng.integers(1, 5))
    # the components' largest grades add up to at most the terrain's largest grade
    shares = rng.dirichlet(np.ones(components)) * rng.uniform(0.5, 1.0)
    for share in shares:
        wavelength = rng.uniform(800.0, 20_000.0)
        # a sine of amplitude A and wavelength L has the largest grade 2 pi A / L
        amplitude = share * largest_grade * wavelength / (2.0 * math.pi)
        elevation += amplitude * np.sin(2.0 * math.pi * distance / wavelength + rng.uniform(0, 2 * math.pi))
    elevation += rng.normal(0.0, noise_m, points)
    limits = np.full(points, math.inf)
    if rng.random() < 0.6:
        changes = np.sort(rng.uniform(0.0, length_m, rng.integers(1, 6)))
        starts = np.r_[0.0, changes]
        values = rng.choice(LIMIT_CHOICES_KPH, starts.size)
        for start, value in zip(starts, values):
            limits[distance >= start] = value
    return distance, elevation, limits


def random_car(rng: np.random.Generator) -> dict:
    """The ``[car]`` table of a random solar car, weak to strong, with or without regen."""
    regen = rng.random() < 0.5
    return {
        "mass_kg": rng.uniform(180.0, 420.0),
        "effective_mass_ratio": rng.uniform(1.0, 1.08),
        "drag_area_m2": rng.uniform(0.06, 0.25),
        "mu1": rng.uniform(0.002, 0.012),
        "mu2_s_per_m": rng.uniform(0.0, 3e-4),
        "drive_efficiency": rng.uniform(0.8, 0.98),
        "regen_efficiency": rng.uniform(0.4, 0.85) if regen else 0.0,
        "max_regen_force_n": rng.uniform(100.0, 800.0) if regen else 0.0,
        "max_drive_power_w": rng.uniform(1500.0, 10_000.0),
        "max_drive_force_n": rng.uniform(300.0, 1500.0),
        "max_brake_force_n": rng.uniform(1000.0, 4000.0),
        "aux_power_w": rng.choice([0.0, rng.uniform(0.0, 150.0)]),
    }


def rough_energy_need_wh(car: dict, distance_m, elevation_m, solar_w: float, speed_mps: float) -> float:
    """Battery energy to drive the road at one speed, roughly: level load, climb, aux, sun [Wh].

    Drag and rolling resistance on level road (:func:`planner.physics.road_load`) over the
    length, plus lifting the car over the total climb, both through the drive efficiency;
    plus the auxiliary load and minus the sun over the driving time.  Descents are not
    credited, so this is an upper estimate for a hilly road.
    """
    length = float(distance_m[-1] - distance_m[0])
    drag, rolling, _ = physics.road_load(
        speed_mps, 0.0, mass=car["mass_kg"], drag_area=car["drag_area_m2"], lift_area=0.0,
        mu1=car["mu1"], mu2=car["mu2_s_per_m"], density=1.184,
    )
    climb = float(np.sum(np.clip(np.diff(elevation_m), 0.0, None)))
    wheel_work = (drag + rolling) * length + car["mass_kg"] * physics.STANDARD_GRAVITY * climb
    hours = length / speed_mps / 3600.0
    return wheel_work / car["drive_efficiency"] / J_PER_WH + (car["aux_power_w"] - solar_w) * hours


def random_battery(rng: np.random.Generator, need_wh: float) -> tuple[dict, float]:
    """The ``[battery]`` table, sized against ``need_wh`` from comfortable to hopeless.

    Returns the table and the energy factor (capacity over need, ``nan`` when the sun
    covers the need).
    """
    if need_wh > 0.0:
        low, high = ENERGY_FACTOR_RANGE
        factor = math.exp(rng.uniform(math.log(low), math.log(high)))
        capacity = max(5.0, factor * need_wh)
    else:
        factor, capacity = math.nan, rng.uniform(100.0, 5000.0)
    initial = 1.0 if rng.random() < 0.6 else rng.uniform(0.3, 1.0)
    floor = 0.0 if rng.random() < 0.6 else rng.uniform(0.0, min(0.2, initial))
    final = floor if rng.random() < 0.6 else rng.uniform(floor, initial)
    table = {"capacity_wh": capacity, "initial_soc": initial, "min_soc": floor, "final_soc": final}
    return table, factor


def random_race(rng: np.random.Generator) -> dict:
    """The ``[race]`` table: standing, flying or free start; free, stopped or lap finish."""
    top = rng.uniform(70.0, 130.0)
    start = rng.choice(["standing", "flying", "free"], p=[0.5, 0.3, 0.2])
    initial = {"standing": 0.0, "flying": rng.uniform(20.0, min(80.0, top)), "free": "free"}[start]
    final = rng.choice(["free", "stop", "initial"], p=[0.6, 0.2, 0.2])
    return {
        "initial_speed_kph": initial,
        "final_speed_kph": {"free": "free", "stop": 0.0, "initial": "initial"}[final],
        "max_speed_kph": top,
    }


def random_case(
    rng: np.random.Generator, min_km: float, max_km: float, label: str = "", intervals: int = TARGET_INTERVALS
) -> RandomCase:
    """A random race on a random road of ``min_km`` to ``max_km``.

    Parameters
    ----------
    rng : the random generator (see :func:`case_rng`)
    min_km, max_km : range of the road's length [km]
    label : the case's name in reports
    intervals : target number of collocation intervals (sets ``route.step_m``, within
        :data:`STEP_RANGE_M`) [-]

    Returns
    -------
    :class:`RandomCase`
    """
    length = 1000.0 * rng.uniform(min_km, max_km)
    # raw survey noise only where the importer smooths it (smoothing_m > 0)
    smoothing = 200.0 if rng.random() < 0.3 else 0.0
    noise = rng.choice([0.1, 0.5]) if smoothing else rng.choice([0.0, 0.05])
    distance, elevation, limits = random_road(rng, length, noise)
    car = random_car(rng)
    solar = float(rng.uniform(0.0, 1500.0))
    race = random_race(rng)
    speed = min(REFERENCE_SPEED_MPS, race["max_speed_kph"] / 3.6)
    battery, factor = random_battery(rng, rough_energy_need_wh(car, distance, elevation, solar, speed))
    transcription = "hermite-simpson" if rng.random() < 0.2 else "trapezoidal"
    sections = {
        "car": car,
        "battery": battery,
        "solar": {"model": "constant", "power_w": solar},
        "race": race,
        "solver": {"transcription": transcription},
    }
    step = float(np.clip(length / intervals, *STEP_RANGE_M))
    return RandomCase(label, _plain(sections), distance, elevation, limits, smoothing, step, factor)


#: Share of the corpus that are races in days [-] (at least 200 of 500 cases).
MULTIDAY_SHARE = 0.45
#: UTC offsets a multi-day race's clock may have.
UTC_OFFSETS = ("+09:30", "+10:00", "+00:00", "-05:00", "+05:45")
#: Range of the daily driving window's opening [h local] and length [h].
WINDOW_OPENING_H = (6.0, 11.0)
WINDOW_LENGTH_H = (0.5, 9.0)
#: Most control stops of a random race [-], and their range of minutes [min].
MAX_STOPS = 9
STOP_MINUTES = (5.0, 60.0)


def multiday_rng(seed: int, index: int) -> np.random.Generator:
    """The generator that decides whether case ``index`` is a race in days, and its days.

    A stream of its own (``[seed, index, 1]``), so that every case draws its road, car,
    sun and battery exactly as before races in days were added: a one-stretch case N is
    the same race as it was, and a multi-day case N drives the same road in days.
    """
    return np.random.default_rng([seed, index, 1])


def _clock(hours: float) -> str:
    """HH:MM of a time of day in hours."""
    minutes = int(round(hours * 60.0))
    return f"{minutes // 60:02d}:{minutes % 60:02d}"


def make_multiday(case: RandomCase, rng: np.random.Generator) -> RandomCase:
    """The same road, car and sun, raced in days: a random driving window or none, 0 to
    :data:`MAX_STOPS` control stops (sorted, at least two steps from each other and from
    the ends, each shorter than the window), charging while parked on or off, and in a
    third of the cases a charge limit ``max_soc < 1``.

    The sun stays the case's constant sun (no coordinates are needed), which parked gives
    its power day and night.  ``race.start`` carries a UTC offset and falls up to an hour
    either side of the window's opening.
    """
    sections = {name: dict(table) for name, table in case.sections.items()}
    race, battery = sections["race"], sections["battery"]
    length_km = float(case.distance_m[-1]) / 1000.0
    windowed = rng.random() < 0.85
    opening = rng.uniform(*WINDOW_OPENING_H)
    window_h = rng.uniform(*WINDOW_LENGTH_H)
    closing = min(opening + window_h, 23.5)
    offset = str(rng.choice(UTC_OFFSETS))
    start = min(max(opening + rng.uniform(-1.0, 1.0), 0.0), closing - 0.25)
    race["start"] = f"2023-10-22T{_clock(start)}:00{offset}"
    if windowed:
        race["driving_window"] = [_clock(opening), _clock(closing)]
    count = int(rng.integers(0, MAX_STOPS + 1)) if windowed else int(rng.integers(1, MAX_STOPS + 1))
    margin_km = 2.0 * case.step_m / 1000.0
    room = length_km - 2.0 * margin_km
    count = min(count, max(int(room / margin_km) - 1, 0 if windowed else 1))
    if count:
        # sorted, spaced at least `margin_km` apart and from both ends
        gaps = rng.dirichlet(np.ones(count + 1)) * (room - (count - 1) * margin_km)
        places = margin_km + np.cumsum(gaps[:-1]) + margin_km * np.arange(count)
        longest = min(STOP_MINUTES[1], 0.8 * 60.0 * (closing - opening)) if windowed else STOP_MINUTES[1]
        race["control_stops"] = [
            {"distance_km": round(float(place), 3), "minutes": round(float(rng.uniform(STOP_MINUTES[0], longest)), 1),
             "name": f"Stop {k + 1}"}
            for k, place in enumerate(places)
        ]
    race["charge_while_stopped"] = bool(rng.random() < 0.7)
    if rng.random() < 1.0 / 3.0:
        top = float(rng.uniform(0.7, 0.99))
        battery["max_soc"] = top
        battery["initial_soc"] = min(battery["initial_soc"], top)
        battery["min_soc"] = min(battery["min_soc"], battery["initial_soc"])
        battery["final_soc"] = min(max(battery["final_soc"], battery["min_soc"]), top)
    label = case.label + " (days)"
    return RandomCase(label, _plain(sections), case.distance_m, case.elevation_m, case.speed_limit_kph,
                      case.smoothing_m, case.step_m, case.energy_factor)


def corpus_case(seed: int, index: int, min_km: float, max_km: float, label: str = "",
                intervals: int = TARGET_INTERVALS, kind: str = "any") -> RandomCase:
    """Case ``index`` of the corpus: :func:`random_case`, raced in days
    (:func:`make_multiday`) where its :func:`multiday_rng` says so (``kind="any"``, a
    share :data:`MULTIDAY_SHARE`), or always (``"multi-day"``) or never (``"one-stretch"``)."""
    case = random_case(case_rng(seed, index), min_km, max_km, label=label, intervals=intervals)
    days = multiday_rng(seed, index)
    chosen = days.random() < MULTIDAY_SHARE
    if kind == "multi-day" or (kind == "any" and chosen):
        return make_multiday(case, days)
    return case


def _plain(value):
    """Python floats and strings instead of numpy scalars (scenario validation wants them)."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, np.str_):
        return str(value)
    if isinstance(value, list):
        return [_plain(item) for item in value]
    if isinstance(value, (np.bool_,)):
        return bool(value)
    return value


# --------------------------------------------------------------------------------------
# Running one case
# --------------------------------------------------------------------------------------
@dataclass
class Outcome:
    """How one case ended.

    Attributes
    ----------
    index : the case's index
    kind : ``solved``, ``infeasible``, ``failed``, ``input error`` or ``traceback``
    message : the error's message, or the traceback's last lines
    seconds : wall time of the solve [s]
    deviation : largest re-simulation deviation of a plan (time or energy) [-]
    shortfall_wh : energy missing, of an InfeasibleError [Wh]
    description : the case in one line
    classes : for a solver failure, the failure classes it shows (:func:`failure_classes`)
    multiday : the case is a race in days
    """

    index: int
    kind: str
    message: str
    seconds: float
    deviation: float = math.nan
    shortfall_wh: float | None = None
    description: str = ""
    classes: tuple[str, ...] = ()
    multiday: bool = False


#: Failure classes seen by the benchmark, with what identifies them.
FAILURE_CLASSES = {
    "A battery at max_soc in strong sun": "the plan (solved once without refinement) holds the battery at "
        "max_soc at two or more nodes after the start with sun shining, or the race starts full in the "
        "sun and no plan exists",
    "B lap from a standing start": 'race.initial_speed_kph = 0 and final_speed_kph = "initial", and no '
        "plan: the constraints cannot all be met",
    "C crawl": "the plan (solved once without refinement) falls below 10 km/h between start and finish",
    "D refinement round failed": "a first mesh converged, a refined one did not, and no plan was kept",
    "E Hermite-Simpson stop at the finish": "hermite-simpson with race.final_speed_kph = 0, and a "
        "non-finite number in the constraints",
    "F Hermite-Simpson mesh doubling": "hermite-simpson whose refined meshes more than double per round",
    "G power check": "the independent check finds the motor's power exceeded",
    "H drives and brakes at once": "the plan (solved once without refinement) drives and brakes at one "
        "node, by more than 0.1 % of the motor's force",
    "I zig-zag speeds": "the plan (solved once without refinement) has a local speed extremum (steps over "
        "1 km/h either side) at more than a fifth of its inner nodes",
    "J near miss": "the independent check fails by less than twice the 0.1 % tolerance, or only on the "
        "battery dipping below its floor between nodes",
}
#: A plan slower than this between its ends is crawling [m s^-1] (10 km/h).
CRAWL_MPS = 10.0 / 3.6
#: Speed steps either side of a node that make it a zig-zag extremum [m s^-1] (1 km/h).
ZIGZAG_STEP_MPS = 1.0 / 3.6


def zigzag_share(speed_mps) -> float:
    """Share of the inner nodes that are local speed extrema with steps over 1 km/h each side [-]."""
    step = np.diff(np.asarray(speed_mps, dtype=float))
    if step.size < 2:
        return 0.0
    turning = (step[:-1] * step[1:] < 0.0) & (np.abs(step[:-1]) > ZIGZAG_STEP_MPS) & (np.abs(step[1:]) > ZIGZAG_STEP_MPS)
    return float(np.mean(turning))


def _mesh_doubles(message: str) -> bool:
    """True when the attempts listed in a message show the node count more than doubling."""
    import re

    nodes = [int(n) for n in re.findall(r"(\d+) nodes", message)]
    return any(b > 2 * a for a, b in zip(nodes, nodes[1:]))


def _near_miss(message: str) -> bool:
    """True when a failed independent check misses the tolerance by less than a factor 2."""
    import re

    if "independent check" not in message:
        return False
    shares = [float(x) / 100.0 for x in re.findall(r"([0-9.]+)% in (?:time|energy)", message)]
    other = re.sub(r"re-simulation differs by [0-9.]+% in time and [0-9.]+% in energy|driven again, the plan runs the battery below its floor "
                   r"between nodes|the optimiser's plan failed its independent check:|[;. ]", "", message)
    return not other and all(share < 2.0 * DEVIATION_TARGET for share in shares)


def failure_classes(case: RandomCase, message: str) -> tuple[str, ...]:
    """The failure classes (keys of :data:`FAILURE_CLASSES`) a solver failure shows.

    Read from the scenario and the message, and from one more solve of the case on its
    first mesh without refinement (whose plan shows the battery, the speeds and the
    forces); a diagnosis for the report, not a proof.
    """
    from planner.errors import PlannerError
    from planner import SolveOptions
    from planner.api import solve

    race, battery = case.sections["race"], case.sections["battery"]
    sun = case.sections["solar"]["power_w"] > 0.0
    hermite = case.sections["solver"]["transcription"] == "hermite-simpson"
    found = []
    if race["initial_speed_kph"] == 0.0 and race["final_speed_kph"] == "initial" and "cannot all be met" in message:
        found.append("B lap from a standing start")
    if hermite and race["final_speed_kph"] == 0.0 and "non-finite" in message:
        found.append("E Hermite-Simpson stop at the finish")
    if _near_miss(message):
        found.append("J near miss")
    if "previous mesh start" in message and "nodes: optimal" in message and "found no plan" in message:
        found.append("D refinement round failed")
    if hermite and _mesh_doubles(message):
        found.append("F Hermite-Simpson mesh doubling")
    if "motor's power" in message:
        found.append("G power check")
    top = battery.get("max_soc", 1.0)
    try:
        plan = solve(case.scenario(), case.route(), SolveOptions(quiet=True, refine=False))
    except PlannerError:
        if sun and battery["initial_soc"] >= top and "A battery at max_soc in strong sun" not in found:
            found.append("A battery at max_soc in strong sun")
        return tuple(found)
    if sun and np.count_nonzero(plan.soc[1:] >= top - 1e-4) >= 2:
        found.append("A battery at max_soc in strong sun")
    if plan.speed_mps.size > 2 and np.min(plan.speed_mps[1:-1]) < CRAWL_MPS:
        found.append("C crawl")
    overlap = np.minimum(plan.drive_force_n, plan.regen_force_n + plan.brake_force_n)
    if np.max(overlap) > 1e-3 * case.sections["car"]["max_drive_force_n"]:
        found.append("H drives and brakes at once")
    if zigzag_share(plan.speed_mps) > 0.2:
        found.append("I zig-zag speeds")
    return tuple(found)


def run_case(
    seed: int, index: int, min_km: float, max_km: float, quiet: bool = True, classify: bool = True,
    kind: str = "any",
) -> Outcome:
    """Draw case ``index`` of ``seed``, solve it and say how it ended (never raises).

    With ``classify``, a solver failure is also given its :func:`failure_classes` (their
    extra solve is not counted in the outcome's time).
    """
    from planner import SolveOptions
    from planner.api import solve

    clock = time.perf_counter()
    description = f"seed {seed} case {index}"
    days = False
    try:
        case = corpus_case(seed, index, min_km, max_km, label=description, kind=kind)
        description, days = case.describe(), case.multiday
        plan = solve(case.scenario(), case.route(), SolveOptions(quiet=quiet))
        report = plan.summary()["resimulation"]
        deviation = max(report["resimulation_time_error"], report["resimulation_energy_error"])
        return Outcome(index, "solved", "", time.perf_counter() - clock, deviation, None, description, multiday=days)
    except InfeasibleError as error:
        return Outcome(index, "infeasible", str(error), time.perf_counter() - clock,
                       shortfall_wh=error.shortfall_wh, description=description, multiday=days)
    except SolverFailure as error:
        seconds = time.perf_counter() - clock
        try:
            classes = failure_classes(case, str(error)) if classify and not case.multiday else ()
        except Exception as trouble:  # noqa: BLE001 - the diagnosis must not lose the outcome
            classes = (f"classification failed: {type(trouble).__name__}: {trouble}",)
        return Outcome(index, "failed", str(error), seconds, description=description, classes=classes, multiday=days)
    except InputError as error:
        return Outcome(index, "input error", str(error), time.perf_counter() - clock, description=description,
                       multiday=days)
    except Exception:  # noqa: BLE001 - counting every other failure is the point
        return Outcome(index, "traceback", traceback.format_exc(), time.perf_counter() - clock,
                       description=description, multiday=days)


def _run_packed(arguments) -> Outcome:
    return run_case(*arguments)


# --------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------
def _traceback_key(text: str) -> str:
    """What identifies a traceback: its last line (the exception) and the raising frame."""
    lines = [line for line in text.strip().splitlines() if line.strip()]
    frames = [line.strip() for line in lines if line.strip().startswith("File ")]
    return f"{lines[-1]} @ {frames[-1] if frames else '?'}"


def report(outcomes: list[Outcome], seed: int, wall_s: float) -> bool:
    """Print the counts, the failure classes and the targets; True when all are met."""
    total = len(outcomes)
    by_kind = {kind: [o for o in outcomes if o.kind == kind]
               for kind in ("solved", "infeasible", "failed", "input error", "traceback")}
    solved = by_kind["solved"]
    outside = [o for o in solved if not o.deviation <= DEVIATION_TARGET]
    worst = max(solved, key=lambda o: o.deviation, default=None)
    times = [o.seconds for o in outcomes]
    days = [o for o in outcomes if o.multiday]
    print(f"\n{total} cases, seed {seed} ({total - len(days)} one stretch, {len(days)} in days)")
    for label, group in (("one stretch", [o for o in outcomes if not o.multiday]), ("in days", days)):
        counts = {kind: sum(o.kind == kind for o in group) for kind in ("solved", "infeasible", "failed", "input error", "traceback")}
        print(f"  {label:12s} " + ", ".join(f"{kind} {count}" for kind, count in counts.items()))
    print(f"  solved                {len(solved):5d}  ({len(outside)} outside the "
          f"{DEVIATION_TARGET:.1%} re-simulation target)")
    if worst is not None:
        print(f"  worst re-simulation   {worst.deviation:.3e}  (case {worst.index})")
    print(f"  infeasible, diagnosed {len(by_kind['infeasible']):5d}")
    no_shortfall = [o for o in by_kind["infeasible"] if o.shortfall_wh is None]
    print(f"      of which with an energy shortfall {len(by_kind['infeasible']) - len(no_shortfall)}, "
          f"other reasons {len(no_shortfall)}")
    print(f"  solver failed         {len(by_kind['failed']):5d}")
    print(f"  input error           {len(by_kind['input error']):5d}")
    print(f"  traceback             {len(by_kind['traceback']):5d}")
    print(f"  time: total {sum(times):.1f} s of solving ({wall_s:.1f} s wall), median {statistics.median(times):.2f} s, "
          f"max {max(times):.1f} s")

    slowest = sorted(outcomes, key=lambda o: -o.seconds)[:5]
    print("  slowest: " + "; ".join(f"case {o.index} {o.kind} {o.seconds:.0f} s" for o in slowest))

    if by_kind["failed"]:
        print("\n  solver failures by class (a case may show several):")
        for name, meaning in FAILURE_CLASSES.items():
            members = [o.index for o in by_kind["failed"] if name in o.classes]
            if members:
                print(f"    {name:40s} {len(members):4d}  cases {', '.join(map(str, members))}")
        unclassified = [o.index for o in by_kind["failed"] if not o.classes]
        if unclassified:
            print(f"    {'unclassified':40s} {len(unclassified):4d}  cases {', '.join(map(str, unclassified))}")

    for kind in ("failed", "input error"):
        for outcome in by_kind[kind]:
            classes = f"\n    classes: {', '.join(outcome.classes) or 'none'}" if kind == "failed" else ""
            print(f"\n[{kind}] case {outcome.index}: {outcome.description}\n    {outcome.message}{classes}")
    for outcome in outside:
        print(f"\n[outside {DEVIATION_TARGET:.1%}] case {outcome.index} ({outcome.deviation:.3e}): {outcome.description}")
    classes: dict[str, list[Outcome]] = {}
    for outcome in by_kind["traceback"]:
        classes.setdefault(_traceback_key(outcome.message), []).append(outcome)
    for key, members in classes.items():
        first = members[0]
        print(f"\n[traceback x{len(members)}] {key}\n  cases {', '.join(str(o.index) for o in members)}; "
              f"first: {first.description}")
        print("  " + "\n  ".join(first.message.strip().splitlines()[-12:]))
    if by_kind["failed"] or by_kind["traceback"] or outside or by_kind["input error"]:
        print(f"\nrun one case again: python benchmarks/robustness.py --seed {seed} --only INDEX --verbose")

    diagnosed = len(solved) + len(by_kind["infeasible"])
    share = diagnosed / max(total, 1)
    met = not by_kind["traceback"] and not outside and share >= SOLVED_OR_DIAGNOSED_TARGET
    print(f"\nsolved or diagnosed {share:.1%} (target {SOLVED_OR_DIAGNOSED_TARGET:.1%}); tracebacks "
          f"{len(by_kind['traceback'])} (target 0); plans outside {DEVIATION_TARGET:.1%}: {len(outside)} (target 0)"
          f" -> {'targets met' if met else 'TARGETS MISSED'}")
    return met


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit code 0 when every target is met."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=500)
    parser.add_argument("--first", type=int, default=0, help="the index of the first case (a run in parts)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--min-km", type=float, default=5.0)
    parser.add_argument("--max-km", type=float, default=100.0)
    parser.add_argument("--only", type=int, default=None, help="run this one case, in this process")
    parser.add_argument("--kind", choices=("any", "one-stretch", "multi-day"), default="any",
                        help="the corpus as drawn (any), or each case forced to one stretch or to days")
    parser.add_argument("--drawn", choices=("all", "one-stretch", "multi-day"), default="all",
                        help="run only the cases the corpus draws as one stretch or in days (the draw unchanged)")
    parser.add_argument("--verbose", action="store_true", help="with --only: IPOPT's output")
    parser.add_argument("--no-classify", action="store_true", help="do not sort solver failures into classes")
    parser.add_argument("--log", type=Path, default=None,
                        help="append one tab-separated line per case as it ends (index, outcome, seconds, deviation)")
    args = parser.parse_args(argv)

    if args.only is not None:
        outcome = run_case(args.seed, args.only, args.min_km, args.max_km, quiet=not args.verbose,
                           classify=not args.no_classify, kind=args.kind)
        print(outcome.description)
        print(f"{outcome.kind} in {outcome.seconds:.2f} s"
              + (f", re-simulation deviation {outcome.deviation:.3e}" if outcome.kind == "solved" else ""))
        if outcome.message:
            print(outcome.message)
        if outcome.classes:
            print("classes: " + ", ".join(outcome.classes))
        return 0 if outcome.kind in ("solved", "infeasible") else 1

    jobs = [(args.seed, index, args.min_km, args.max_km, True, not args.no_classify, args.kind)
            for index in range(args.first, args.first + args.cases)]
    if args.drawn != "all":
        days = args.drawn == "multi-day"
        jobs = [job for job in jobs if corpus_case(*job[:4], kind=args.kind).multiday == days]
    clock = time.perf_counter()
    outcomes = []
    # spawn: every worker starts a fresh interpreter, sharing no CasADi state with this one
    with multiprocessing.get_context("spawn").Pool(args.workers, maxtasksperchild=50) as pool:
        for done, outcome in enumerate(pool.imap_unordered(_run_packed, jobs), start=1):
            outcomes.append(outcome)
            if args.log is not None:
                with args.log.open("a", encoding="utf-8") as log:
                    log.write(f"{outcome.index}\t{outcome.kind}\t{outcome.seconds:.1f}\t"
                              f"{outcome.deviation if outcome.kind == 'solved' else ''}\n")
            # each case that is not a plan within the target, as it ends (a run stopped
            # early still tells what it found)
            outside = outcome.kind == "solved" and not outcome.deviation <= DEVIATION_TARGET
            if outside or outcome.kind not in ("solved", "infeasible"):
                print(f"  case {outcome.index}: {outcome.kind} after {outcome.seconds:.0f} s: "
                      f"{outcome.message.strip().splitlines()[-1][:200] if outcome.message else 'outside the target'}", flush=True)
            if done % 10 == 0 or done == len(jobs):
                print(f"  {done}/{len(jobs)} cases ({time.perf_counter() - clock:.0f} s)", flush=True)
    outcomes.sort(key=lambda o: o.index)
    return 0 if report(outcomes, args.seed, time.perf_counter() - clock) else 1


if __name__ == "__main__":
    sys.exit(main())
