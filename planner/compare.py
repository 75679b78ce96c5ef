"""The plan against what happened: ``planner compare PLAN_DIR TELEMETRY.csv --out DIR``.

Telemetry is a CSV with, per row, the car's distance (``distance_m`` or ``distance_km``),
its clock (``time``, ISO 8601 with offset, or ``time_s`` since the race start), its speed
(``speed_kph`` or ``speed_mps``) and ``soc``.  Each row is set against the plan:

- at the car's distance, the plan's clock, speed and SOC there: ``time_behind_s`` (the car
  is late by that much; negative: early), ``speed_deviation_kph``, ``soc_deviation``;
- at the car's clock, the plan's distance: ``distance_behind_m``.

``compare.csv`` holds the table, ``compare.png`` the figure, and ``summary.json`` the last
row's deviations and what they mean for the arrival: the rest of the race re-planned from
the last row (:func:`planner.api.replan`, warm-started from the plan), its arrival
against the plan's.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .api import load_route_for, replan
from .errors import InputError, PlannerError
from .plan import jsonable
from .problem import node_speed_limits
from .replan import CarState, read_previous_plan
from .scenario import load_scenario
from .tables import number_column
from .text import event_clock_iso

if TYPE_CHECKING:
    import pandas as pd

#: Columns of compare.csv, in order.
COMPARE_COLUMNS = (
    "distance_m", "time_s", "clock", "speed_kph", "soc",
    "plan_time_s", "plan_speed_kph", "plan_soc", "plan_distance_m",
    "time_behind_s", "distance_behind_m", "speed_deviation_kph", "soc_deviation",
)


def _one_of(frame, names, path, what):
    for name in names:
        if name in frame:
            return name
    raise InputError(f"{path}: no {what} column; give one of {', '.join(names)}.")


def read_telemetry(path, race_start: _dt.datetime | None) -> pd.DataFrame:
    """The telemetry as SI columns ``distance_m``, ``time_s`` (since the race start),
    ``speed_mps``, ``soc``, in file order.

    Raises
    ------
    InputError : a missing file or column, a value that is not a number or a time
    """
    import pandas as pd  # pandas is imported by the commands that read tables only

    path = Path(path)
    try:
        frame = pd.read_csv(path, comment="#", skipinitialspace=True)
    except FileNotFoundError:
        raise InputError(f"{path}: the telemetry file does not exist.") from None
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: cannot be read as a CSV ({error}).") from None
    if frame.empty:
        raise InputError(f"{path}: has no telemetry rows.")
    distance = _one_of(frame, ("distance_m", "distance_km"), path, "distance")
    clock = _one_of(frame, ("time", "time_s"), path, "time")
    speed = _one_of(frame, ("speed_kph", "speed_mps"), path, "speed")
    _one_of(frame, ("soc",), path, "state of charge")
    out = pd.DataFrame()
    for column, name, factor in ((distance, "distance_m", 1000.0 if distance == "distance_km" else 1.0),
                                 (speed, "speed_mps", 1 / 3.6 if speed == "speed_kph" else 1.0), ("soc", "soc", 1.0)):
        out[name] = number_column(frame, column, str(path)) * factor
    if clock == "time_s":
        out["time_s"] = number_column(frame, "time_s", str(path))
    else:
        if race_start is None:
            raise InputError(f"{path}: the plan has no race start to read ISO times against; give time_s instead.")
        seconds = []
        for line, text in enumerate(frame["time"].astype(str), start=2):
            try:
                moment = _dt.datetime.fromisoformat(text.strip())
            except ValueError:
                raise InputError(f"{path} line {line}: time {text!r} is not an ISO 8601 time.") from None
            if moment.utcoffset() is None:
                raise InputError(f"{path} line {line}: time {text!r} has no UTC offset.")
            seconds.append((moment - race_start).total_seconds())
        out["time_s"] = seconds
    return out


def read_plan(folder):
    """A plan folder's profile columns, its summary, and its race start (or None)."""

    profile, summary = read_previous_plan(folder)
    if summary is None:
        raise InputError(f"{folder}: there is no readable summary.json beside profile.csv.")
    start = summary.get("race_start")
    return profile, summary, None if start is None else _dt.datetime.fromisoformat(start)


def deviations(profile: dict, telemetry: pd.DataFrame, race_start) -> pd.DataFrame:
    """The table of compare.csv (module docstring)."""
    import pandas as pd  # pandas is imported by the commands that read tables only

    s, t, v, soc = (np.asarray(profile[name], dtype=float) for name in ("distance_m", "time_s", "speed_mps", "soc"))
    # at an event the distance is listed twice (arrival, departure): by distance, the arrival
    keep = np.r_[True, np.diff(s) > 0.0]
    table = pd.DataFrame()
    table["distance_m"] = telemetry["distance_m"]
    table["time_s"] = telemetry["time_s"]
    clock = event_clock_iso(race_start, telemetry["time_s"].to_numpy())
    table["clock"] = clock if clock is not None else ""
    table["speed_kph"] = telemetry["speed_mps"] * 3.6
    table["soc"] = telemetry["soc"]
    at = telemetry["distance_m"].to_numpy()
    table["plan_time_s"] = np.interp(at, s[keep], t[keep])
    table["plan_speed_kph"] = np.interp(at, s[keep], v[keep]) * 3.6
    table["plan_soc"] = np.interp(at, s[keep], soc[keep])
    table["plan_distance_m"] = np.interp(telemetry["time_s"].to_numpy(), t, s)
    table["time_behind_s"] = table["time_s"] - table["plan_time_s"]
    table["distance_behind_m"] = table["plan_distance_m"] - table["distance_m"]
    table["speed_deviation_kph"] = table["speed_kph"] - table["plan_speed_kph"]
    table["soc_deviation"] = table["soc"] - table["plan_soc"]
    return table[list(COMPARE_COLUMNS)]


def compare_figure_png(table: pd.DataFrame, title: str) -> bytes:
    """Three panels over distance: time behind the plan, speed and SOC against the plan's."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 7.5), layout="constrained")
    axes = figure.subplots(3, 1, sharex=True)
    km = table["distance_m"] / 1000.0
    axes[0].plot(km, table["time_behind_s"] / 60.0, color="tab:red")
    axes[0].axhline(0.0, color="0.5", lw=0.8)
    axes[0].set_ylabel("behind the plan [min]")
    axes[1].plot(km, table["plan_speed_kph"], color="0.5", label="plan")
    axes[1].plot(km, table["speed_kph"], color="tab:blue", label="telemetry")
    axes[1].set_ylabel("speed [km/h]")
    axes[1].legend(fontsize=8)
    axes[2].plot(km, table["plan_soc"], color="0.5", label="plan")
    axes[2].plot(km, table["soc"], color="tab:green", label="telemetry")
    axes[2].set_ylabel("SOC [-]")
    axes[2].set_xlabel("distance [km]")
    axes[2].legend(fontsize=8)
    figure.suptitle(title)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


def compare(plan_dir, telemetry_path, scenario=None, reporter=None):
    """The comparison table, its summary, and the re-plan from the last row (a
    :class:`planner.plan.Plan`, or None where there is none).

    Parameters
    ----------
    plan_dir : a plan's folder (``profile.csv`` and ``summary.json``)
    telemetry_path : the telemetry CSV
    scenario : the race's scenario for the re-plan; from the plan's summary
        (``scenario_file``, ``scenario_overrides``) when None
    reporter : told of each stage of the re-plan's solve, or None
    """

    profile, summary, race_start = read_plan(plan_dir)
    telemetry = read_telemetry(telemetry_path, race_start)
    table = deviations(profile, telemetry, race_start)
    last = table.iloc[-1]
    result = {
        "plan": str(plan_dir),
        "telemetry": str(telemetry_path),
        "rows": int(len(table)),
        "last": {name: (float(last[name]) if name != "clock" else str(last[name])) for name in COMPARE_COLUMNS},
        "plan_arrival_time_s": float(profile["time_s"][-1]),
    }
    if scenario is None and summary.get("scenario_file"):
        scenario = load_scenario(summary["scenario_file"], list(summary.get("scenario_overrides", [])))
    if scenario is None:
        result["replan"] = {"status": "not re-planned: the plan's summary names no scenario file"}
        return table, result, None
    if race_start is None:
        race_start = scenario.race.start
    if race_start is None or race_start.utcoffset() is None:
        result["replan"] = {"status": "not re-planned: the race has no race.start with a UTC offset, which a re-plan needs"}
        return table, result, None
    distance_m = float(last["distance_m"])
    route = load_route_for(scenario)
    # a car logged above the limit is re-planned from the limit: the plan keeps it from its first node
    limit_mps = float(node_speed_limits(route, [distance_m], scenario.race.max_speed_kph)[0])
    state = CarState(
        distance_m=distance_m,
        soc=float(last["soc"]),
        clock=race_start + _dt.timedelta(seconds=float(last["time_s"])),
        speed_mps=min(float(last["speed_kph"]) / 3.6, limit_mps),
    )
    try:
        rest = replan(scenario, state, route, options=None, previous=(profile, summary), reporter=reporter)
    except InputError as error:
        raise InputError(f"{telemetry_path}: its last row cannot be re-planned from: {error}") from None
    except PlannerError as error:
        result["replan"] = {"status": f"no plan: {error}"}
        return table, result, None
    arrival = float(rest.time_s[-1])
    result["replan"] = {
        "status": rest.status,
        "arrival_time_s": arrival,
        "arrival_clock": _arrival_clock(rest),
        "arrival_difference_s": arrival - result["plan_arrival_time_s"],
        "final_soc": rest.final_soc,
        "solve_time_s": rest.summary_extra.get("solve_time_s"),
    }
    return table, result, rest


def _arrival_clock(plan) -> str | None:
    text = event_clock_iso(plan.race_start, [float(plan.time_s[-1])])
    return None if text is None else text[0]


def comparison_files(table: pd.DataFrame, result: dict, plot: bool = True) -> dict[str, bytes]:
    """The files of ``planner compare``: compare.csv, compare.png (with ``plot``), summary.json."""

    contents = {"compare.csv": table.to_csv(index=False, float_format="%.4f").encode()}
    if plot:
        contents["compare.png"] = compare_figure_png(table, f"plan {Path(result['plan']).name} against {Path(result['telemetry']).name}")
    result = dict(result, files=sorted([*contents, "summary.json"]))
    contents["summary.json"] = (json.dumps(jsonable(result), indent=2) + "\n").encode()
    return contents
