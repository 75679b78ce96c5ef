"""Checks of a scenario on its route, before any solve: what needs both to be judged.

* :func:`check_on_route` refuses (exit 2, naming the scenario file) what cannot be raced
  on this route, such as a control stop at or beyond the finish.
* :func:`warnings_on_route` returns sentences for what is allowed but probably not meant:
  a driving window that falls at night at the route's start (a ``race.start`` written in
  UTC, ``Z``, where the event's local clock was meant), or a problem too large for the
  machine's memory.
* :func:`estimate_resources` says how large the problem is and roughly what it costs
  (``planner check`` prints it).

The cost figures are measured on a 2-core machine (see README, "How time and memory
grow"): about 60 kB of memory per collocation node above a 100 MB base, and about 40 us
per node per IPOPT iteration, with 30 to 200 iterations typical.
"""

from __future__ import annotations

import datetime as _dt
import os
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .mesh import build_mesh
from .text import readable
from .weather import read_weather

#: Memory of the process before the problem: Python, numpy, CasADi, pvlib [bytes].
BASE_MEMORY_BYTES = 100e6
#: Memory per collocation node, measured on the hilly road at 1,000 and 4,000 nodes [bytes].
MEMORY_PER_NODE_BYTES = 60e3
#: Wall time per node and IPOPT iteration, measured at 1,000 to 10,000 nodes [s].
SECONDS_PER_NODE_ITERATION = 40e-6
#: The range of IPOPT iterations of a first solve, seen on the built-in and random races [-].
TYPICAL_ITERATIONS = (30, 200)
#: The refinement may grow a mesh to this many times its first nodes [-].
REFINEMENT_GROWTH = 4
#: Most collocation nodes a first mesh may have: 1,000,000 nodes need about 60 GB [-].
MAX_NODES = 1_000_000
#: Share of the sampled driving window in the dark above which a warning is given [-].
NIGHT_SHARE_WARNING = 0.25


@dataclass
class ResourceEstimate:
    """How large a scenario's problem is, and roughly what it costs.

    Attributes
    ----------
    nodes : collocation nodes of the first mesh [-]
    memory_bytes : (low, high) peak memory, first mesh and fully refined mesh [bytes]
    seconds : (low, high) wall time of the first solve [s]
    multiday : a race in days (solved again for each ordering of its stops tried)
    """

    nodes: int
    memory_bytes: tuple[float, float]
    seconds: tuple[float, float]

    multiday: bool = False

    def text(self) -> str:
        """One line for ``planner check``."""
        low_mb, high_mb = (value / 1e6 for value in self.memory_bytes)
        low_s, high_s = self.seconds
        again = "; a race in days has more (each day and stop is meshed on its own) and is solved once per ordering of its stops tried, usually 1 to 3" if self.multiday else ""
        return (
            f"estimate: {self.nodes:,} collocation nodes (refinement may grow them to "
            f"{REFINEMENT_GROWTH * self.nodes:,}); memory about {readable(low_mb, 2)} MB, up to "
            f"{readable(high_mb, 2)} MB; first solve roughly {_duration(low_s)} to {_duration(high_s)} "
            f"on a 2-core machine{again}"
        )


def _duration(seconds: float) -> str:
    if seconds < 60.0:
        return f"{readable(max(seconds, 0.1), 2)} s"
    if seconds < 3600.0:
        return f"{readable(seconds / 60.0, 2)} min"
    return f"{readable(seconds / 3600.0, 2)} h"


def estimate_resources(scenario, route) -> ResourceEstimate:
    """The problem's size and a rough cost of solving it.

    Parameters
    ----------
    scenario : :class:`planner.scenario.Scenario`
    route : :class:`planner.route.Route`

    Returns
    -------
    ResourceEstimate
    """
    changes = list(route.speed_limit_changes())
    nodes = int(build_mesh(route.length_m, scenario.route.step_m, changes, changes + [0.0]).size)
    memory = (
        BASE_MEMORY_BYTES + MEMORY_PER_NODE_BYTES * nodes,
        BASE_MEMORY_BYTES + MEMORY_PER_NODE_BYTES * REFINEMENT_GROWTH * nodes,
    )
    seconds = tuple(SECONDS_PER_NODE_ITERATION * nodes * n for n in TYPICAL_ITERATIONS)
    multiday = scenario.race.driving_window is not None or bool(scenario.race.control_stops)
    return ResourceEstimate(nodes, memory, seconds, multiday)


def _label(scenario) -> str:
    return str(scenario.source) if scenario.source is not None else "scenario"


def check_on_route(scenario, route) -> None:
    """Refuse what the scenario asks that this route cannot give.

    Raises
    ------
    InputError
        naming the scenario file and the key: a control stop at or beyond the finish, or
        a ``route.step_m`` so small that the mesh would not fit in any machine.
    """
    length_km = route.length_m / 1000.0
    nodes = route.length_m / scenario.route.step_m
    if nodes > MAX_NODES:
        needed_gb = MEMORY_PER_NODE_BYTES * nodes / 1e9
        raise InputError(
            f"{_label(scenario)}: route.step_m = {readable(scenario.route.step_m)} makes about "
            f"{readable(nodes, 2)} collocation nodes on this {readable(length_km)} km route, which would need about "
            f"{readable(needed_gb, 2)} GB; give route.step_m of at least {readable(route.length_m / MAX_NODES, 2)} m "
            f"(at most {MAX_NODES:,} nodes)."
        )
    if scenario.solar.model == "weather":

        weather = read_weather(scenario.solar.file).on_route(route)
        weather.check_starts(scenario.race.start)
    stops = sorted(scenario.race.control_stops, key=lambda stop: stop.distance_km)
    for index, stop in enumerate(stops):
        if stop.distance_km * 1000.0 >= route.length_m:
            name = f" ({stop.name})" if stop.name else ""
            raise InputError(
                f"{_label(scenario)}: race.control_stops[{index}]{name} at distance_km = "
                f"{readable(stop.distance_km, 6)} is not before the end of the route "
                f"({readable(length_km, 6)} km); give stops inside the route."
            )


def warnings_on_route(scenario, route, estimate: ResourceEstimate | None = None) -> list[str]:
    """Sentences about what is allowed but probably not meant (printed as warnings).

    Parameters
    ----------
    scenario : :class:`planner.scenario.Scenario`
    route : :class:`planner.route.Route`
    estimate : the scenario's :class:`ResourceEstimate`, computed when None

    Returns
    -------
    list of str, each one sentence naming the scenario file
    """
    warnings = []
    night = night_window_warning(scenario, route)
    if night:
        warnings.append(night)
    estimate = estimate or estimate_resources(scenario, route)
    available = _physical_memory_bytes()
    if available and estimate.memory_bytes[0] > 0.5 * available:
        warnings.append(
            f"{_label(scenario)}: {estimate.nodes:,} collocation nodes (route {readable(route.length_m / 1000.0)} km "
            f"at route.step_m = {readable(scenario.route.step_m)}) need about "
            f"{readable(estimate.memory_bytes[0] / 1e9, 2)} GB, more than half of this machine's "
            f"{readable(available / 1e9, 2)} GB; a larger route.step_m uses less."
        )
    return warnings


def _physical_memory_bytes() -> float | None:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def night_window_warning(scenario, route) -> str | None:
    """A warning when the first day's driving window is mostly dark at the route's start.

    The sun's elevation (pvlib's solar position) is sampled every 10 minutes through the
    window on ``race.start``'s date and clock, at the route's first coordinate.

    Returns
    -------
    str or None
        One sentence naming the file, the window, the clock and the sunrise and sunset on
        that clock; None when the window is in daylight or cannot be judged (no window,
        no coordinates, no offset).
    """
    race = scenario.race
    if race.driving_window is None or race.start is None or race.start.utcoffset() is None:
        return None
    if not route.has_coordinates:
        return None
    import pandas as pd
    from pvlib import solarposition

    zone = race.start.tzinfo
    day = race.start.date()
    opening, closing = (_dt.time.fromisoformat(clock) for clock in race.driving_window)
    start = _dt.datetime.combine(day, opening, zone)
    end = _dt.datetime.combine(day, closing, zone)
    times = pd.date_range(start, end, freq="10min")
    latitude, longitude = float(route.latitude_deg[0]), float(route.longitude_deg[0])
    elevation = solarposition.get_solarposition(times, latitude, longitude)["apparent_elevation"].to_numpy()
    dark = float(np.mean(elevation < 0.0))
    if dark <= NIGHT_SHARE_WARNING:
        return None
    whole_day = pd.date_range(_dt.datetime.combine(day, _dt.time(0, 0), zone), periods=24 * 60, freq="1min")
    above = solarposition.get_solarposition(whole_day, latitude, longitude)["apparent_elevation"].to_numpy() >= 0.0
    rises = np.flatnonzero(~above[:-1] & above[1:]) + 1
    sets = np.flatnonzero(above[:-1] & ~above[1:]) + 1
    clock = [whole_day[i].strftime("%H:%M") for i in (rises[:1].tolist() + sets[:1].tolist())]
    sun = f"sunrise {clock[0]} and sunset {clock[1]}" if len(clock) == 2 else "no sunrise and sunset that day"
    offset = race.start.strftime("%z")
    offset = f"UTC{offset[:3]}:{offset[3:]}"
    return (
        f"{_label(scenario)}: race.driving_window {race.driving_window[0]}-{race.driving_window[1]} is on "
        f"race.start's clock ({offset}) and is {round(100 * dark)} % dark at the route's start "
        f"({latitude:.2f}, {longitude:.2f}; {sun} on that clock); is race.start written in the event's local time?"
    )
