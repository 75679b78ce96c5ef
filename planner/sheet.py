"""The driver's sheet: target speeds in whole km/h, segment by segment, and what they give.

``sheet.csv`` has one row per segment: ``from_km``, ``to_km``, ``target_speed_kph`` (an
integer), ``arrive_clock`` (the plan's local clock at the segment's end, ISO 8601 with
offset), ``soc_end`` (the plan's SOC there) and ``note`` (the stop or day end the segment
ends at, the finish).  Segments are ``sheet_km`` long, cut at every event, each with the
speed that drives it in the plan's time (length over time, rounded); neighbours with the
same rounded speed are merged.

Driven as written, the sheet is not the plan: :func:`drive_sheet` re-simulates it (numpy,
:func:`planner.resimulate.resimulate`) as piecewise constant speeds joined by the car's
own acceleration and braking limits (:func:`planner.guess.speed_envelope` under the
sheet's speeds), phase by phase from the plan's events: a stop is served for its minutes
after the sheet's arrival, a day starts at the plan's opening, and the charge at each
event is the plan's.  Its arrival and battery against the plan's go into
``summary.json`` (``sheet``) and the sheet's last note.  Constant speeds over hills and
through the day's sun draw more than the plan's profile; where the sheet, driven, would
go below the battery's floor or miss its final SOC, every speed is lowered by the fewest
whole km/h that keeps them (:func:`lowered_to_the_battery`, ``lowered_kph``).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, replace

import numpy as np

from . import physics
from .guess import speed_envelope
from .environment import race_context
from .problem import Boundary
from .resimulate import resimulate
from .text import event_clock_iso

#: Spacing of the re-simulation's nodes, at most [m] ...
SHEET_STEP_M = 100.0
#: ... and within SHEET_FINE_REACH_M of a segment's ends, where the car changes speed [m]
#: (braking 10 km/h at full brakes takes some 10 m).
SHEET_FINE_STEP_M = 5.0
SHEET_FINE_REACH_M = 600.0
#: Sub-steps per re-simulation interval [-].
SHEET_SUBSTEPS = 2
#: The most the sheet's speeds are lowered to keep the battery, whole km/h [km h^-1].
SHEET_MAX_LOWERING_KPH = 16
#: How far past the plan's arrival the sheet's sun must reach [s].
SHEET_HORIZON_MARGIN_S = 2 * 86400.0


@dataclass
class SheetRow:
    """One segment of the sheet (distances [km], speed [km h^-1], SOC [-])."""

    from_km: float
    to_km: float
    target_speed_kph: int
    arrive_clock: str
    soc_end: float
    note: str = ""


@dataclass
class Sheet:
    """The sheet's rows and how its speeds, driven, differ from the plan (``check``)."""

    rows: list
    check: dict

    def csv_text(self) -> str:
        """``sheet.csv`` as text."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(["from_km", "to_km", "target_speed_kph", "arrive_clock", "soc_end", "note"])
        for row in self.rows:
            writer.writerow([f"{row.from_km:.3f}", f"{row.to_km:.3f}", row.target_speed_kph, row.arrive_clock, f"{row.soc_end:.4f}", row.note])
        return buffer.getvalue()


def phase_edges(plan) -> list[tuple[int, int]]:
    """(first, last) node index of each phase: an event lists its distance twice."""
    cuts = list(np.flatnonzero(np.diff(plan.distance_m) == 0.0) + 1)
    starts = [0] + cuts
    ends = [c - 1 for c in cuts] + [plan.distance_m.size - 1]
    return list(zip(starts, ends))


def _clock(plan, time_s: float) -> str:
    text = event_clock_iso(plan.race_start, [time_s])
    return text[0] if text else f"+{time_s:.0f} s"


def _hhmm(plan, time_s: float) -> str:
    text = _clock(plan, time_s)
    return text[11:16] if len(text) >= 16 and text[10] == "T" else text


def event_notes(plan) -> list[str]:
    """What happens at the end of each phase, in words, for the sheet's notes."""
    summary = plan.summary_extra
    stops = summary.get("stops", [])
    days = summary.get("days", [])
    edges = phase_edges(plan)
    notes = []
    for index, (first, last) in enumerate(edges):
        if index == len(edges) - 1:
            notes.append("finish")
            continue
        at, arrival, leave = float(plan.distance_m[last]), float(plan.time_s[last]), float(plan.time_s[last + 1])
        words = []
        for stop in stops:
            if abs(stop["distance_m"] - at) < 1e-3 and abs(stop["arrival_time_s"] - arrival) < 1.0:
                words.append(f"stop {stop['name']} ({stop['minutes']:g} min), leave {_hhmm(plan, stop['departure_time_s'])}")
        for day in days:
            if abs(day["end_distance_m"] - at) < 1e-3 and abs(day["end_time_s"] - arrival) < 1.0 and day["stopped_at"] != "finish":
                words.append(f"day {day['day']} ends {_hhmm(plan, day['end_time_s'])}, next day leave {_hhmm(plan, leave)}")
        notes.append("; ".join(words) or f"parked until {_hhmm(plan, leave)}")
    return notes


def sheet_segments(plan, sheet_km: float, limit_changes_m=()) -> list[tuple[int, float, float, int]]:
    """(phase, from [m], to [m], target speed [km h^-1]) of every segment, merged; cut at
    every ``sheet_km``, every event and every change of the speed limit [m]."""
    step = sheet_km * 1000.0
    changes = np.asarray(limit_changes_m, dtype=float)
    segments = []
    for index, (first, last) in enumerate(phase_edges(plan)):
        s = np.asarray(plan.distance_m[first : last + 1], dtype=float)
        t = np.asarray(plan.time_s[first : last + 1], dtype=float)
        if s[-1] <= s[0]:
            continue
        inner = np.union1d(np.arange(np.floor(s[0] / step) + 1.0, np.ceil(s[-1] / step)) * step, changes)
        cuts = np.r_[s[0], inner[(inner > s[0] + 1e-6) & (inner < s[-1] - 1e-6)], s[-1]]
        times = np.interp(cuts, s, t)
        for a, b, ta, tb in zip(cuts[:-1], cuts[1:], times[:-1], times[1:]):
            speed = int(round(3.6 * (b - a) / max(tb - ta, 1e-9)))
            if segments and segments[-1][0] == index and segments[-1][3] == speed:
                segments[-1] = (index, segments[-1][1], b, speed)
            else:
                segments.append((index, a, b, speed))
    return segments


def _phase_caps(nodes, segments) -> np.ndarray:
    """The sheet's speed at each node [m s^-1]: its segment's, the lower of two at a boundary."""
    caps = np.full(nodes.size, np.inf)
    for _, a, b, speed in segments:
        inside = (nodes >= a - 1e-6) & (nodes <= b + 1e-6)
        caps[inside] = np.minimum(caps[inside], max(speed, 1) / 3.6)
    return caps


def drive_sheet(plan, segments, ctx) -> dict:
    """The sheet's speeds driven (module docstring): arrival and battery against the plan.

    Parameters
    ----------
    plan : the :class:`planner.plan.Plan` the sheet is of
    segments : :func:`sheet_segments`
    ctx : a :class:`planner.ocp.phases.RaceContext` of the race on the whole route (its
        car model, route and battery)

    Returns
    -------
    dict: ``arrival_difference_s`` (sheet minus plan) [s], ``final_soc``,
    ``final_soc_difference`` [-], ``min_soc`` [-], ``above_floor`` and ``final_soc_met``,
    ``day_close_overrun_s`` (latest arrival at a day's end after the plan's) [s],
    ``latest_time_s`` (the latest clock driven, since the race start) [s]
    """
    route, model = ctx.route, ctx.model
    edges = phase_edges(plan)
    stops = plan.summary_extra.get("stops", [])
    time_s, energy_j = float(plan.time_s[0]), float(plan.energy_j[0])
    lowest, overrun, latest = energy_j, 0.0, time_s
    heading = route.heading_at if route.has_coordinates else None
    for index, (first, last) in enumerate(edges):
        a, b = float(plan.distance_m[first]), float(plan.distance_m[last])
        count = max(2, int(np.ceil((b - a) / SHEET_STEP_M)) + 1)
        mine = [g for g in segments if g[0] == index]
        fine = [np.arange(c - SHEET_FINE_REACH_M, c + SHEET_FINE_REACH_M, SHEET_FINE_STEP_M) for c in {g[1] for g in mine} | {g[2] for g in mine}]
        nodes = np.union1d(np.linspace(a, b, count), np.concatenate([np.asarray(plan.distance_m[first : last + 1], dtype=float), *fine]))
        nodes = nodes[(nodes >= a) & (nodes <= b)]
        nodes = nodes[np.r_[True, np.diff(nodes) > 1e-6]]
        stretch = ctx.stretch(nodes)
        caps = np.minimum(stretch.speed_limit_mps, _phase_caps(nodes, mine))
        stretch = replace(stretch, speed_limit_mps=caps)
        final = None if index == len(edges) - 1 else 0.0
        boundary = Boundary(float(plan.speed_mps[first]), final, time_s, energy_j, ctx.min_energy_j, ctx.max_energy_j, ctx.min_energy_j)
        speed = speed_envelope(model, stretch, boundary)
        run = resimulate(
            model, nodes, speed,
            grade_rad_at=lambda s: physics.grade_angle(route.grade_at(s)),
            elevation_m_at=route.elevation_at,
            heading_deg_at=heading,
            start_time_s=time_s,
            initial_energy_j=energy_j,
            max_energy_j=ctx.max_energy_j,
            substeps=SHEET_SUBSTEPS,
            hold_force=False,
        )
        lowest = min(lowest, float(np.min(run.energy_j)))
        arrival, energy_j = run.final_time_s, run.final_energy_j
        latest = max(latest, arrival)
        if index == len(edges) - 1:
            time_s = arrival
            break
        plan_arrival, plan_leave = float(plan.time_s[last]), float(plan.time_s[last + 1])
        served = [s for s in stops if abs(s["distance_m"] - b) < 1e-3 and abs(s["arrival_time_s"] - plan_arrival) < 1.0 and not s["overnight"]]
        if served:
            time_s = arrival + served[0]["minutes"] * 60.0  # a stop within the day: its minutes after the sheet's arrival
        else:
            overrun = max(overrun, arrival - plan_arrival)  # a day's end: the next day opens when it does
            time_s = plan_leave
        charge = float(plan.energy_j[last + 1] - plan.energy_j[last])
        energy_j = min(energy_j + charge, max(ctx.max_energy_j, energy_j))
    capacity = plan.capacity_j
    battery = ctx.scenario.battery
    final_soc = energy_j / capacity
    return {
        "arrival_difference_s": time_s - float(plan.time_s[-1]),
        "final_soc": final_soc,
        "final_soc_difference": final_soc - float(plan.soc[-1]),
        "min_soc": lowest / capacity,
        "above_floor": bool(lowest >= ctx.min_energy_j - 1e-6 * capacity),
        "final_soc_met": bool(final_soc >= battery.final_soc - 1e-6),
        "day_close_overrun_s": overrun,
        "latest_time_s": latest,
        "method": "the sheet's speeds as piecewise constant targets joined by the car's acceleration and braking limits, re-simulated",
    }


def lowered_to_the_battery(plan, segments, ctx, check):
    """The sheet's speeds lowered by the fewest whole km/h, all alike, for which the sheet,
    driven, keeps the battery above its floor and at its final SOC; (lowering [km h^-1],
    segments, its check).  The lowering doubles from 1 km/h until one keeps the battery,
    then bisects (a slower sheet never draws more): a sheet that needs 1 km/h, the usual
    case, is driven twice in all.  Where even :data:`SHEET_MAX_LOWERING_KPH` is not
    enough, that lowering and its check are returned."""
    def lowered(by):
        return [(index, a, b, max(speed - by, 1)) for index, a, b, speed in segments]

    def keeps(result):
        return result["above_floor"] and result["final_soc_met"]

    drives = [check]

    def drive(by):
        laid = lowered(by)
        drives.append(drive_sheet(plan, laid, ctx))
        return by, laid, drives[-1]

    low, best = 0, drive(1)
    while not keeps(best[2]) and best[0] < SHEET_MAX_LOWERING_KPH:
        low, best = best[0], drive(min(2 * best[0], SHEET_MAX_LOWERING_KPH))
    while keeps(best[2]) and best[0] - low > 1:
        middle = drive((low + best[0]) // 2)
        if keeps(middle[2]):
            best = middle
        else:
            low = middle[0]
    # every drive's latest clock, so that the caller knows what the sun had to reach
    best[2]["latest_time_s"] = max(result["latest_time_s"] for result in drives)
    return best


def sheet_context(plan):
    """The race's context on the whole route, to drive a plan's sheet in: on the sun and wind
    the plan was solved with, else on the scenario's own, tabulated
    :data:`SHEET_HORIZON_MARGIN_S` past the plan's arrival (a second or more of sun tables
    on a long route)."""
    horizon_s = float(plan.time_s[-1]) + SHEET_HORIZON_MARGIN_S
    if plan.models is not None:
        route, solar, wind = plan.models
        if route is plan.route:
            return race_context(plan.scenario, plan.route, None, float(getattr(solar, "horizon_s", horizon_s)), solar, wind)
    return race_context(plan.scenario, plan.route, None, horizon_s)


def driver_sheet(plan, sheet_km: float = 5.0, ctx=None) -> Sheet:
    """The sheet of a plan (module docstring) and its re-simulation.

    Parameters
    ----------
    plan : a :class:`planner.plan.Plan` with ``scenario`` and ``route`` (as
        :func:`planner.api.solve` and :func:`planner.api.replan` return them)
    sheet_km : segment length [km]
    ctx : the race's context on the whole route; built from the plan's scenario when None
    """
    own_context = ctx is None
    ctx = sheet_context(plan) if own_context else ctx
    sheet = _sheet(plan, sheet_km, ctx)
    if own_context and sheet.check["latest_time_s"] > _sun_reach_s(ctx):
        # a sheet slower than the sun the plan was solved in reaches: drive it in the scenario's own
        sheet = _sheet(plan, sheet_km, race_context(plan.scenario, plan.route, None, sheet.check["latest_time_s"] + SHEET_HORIZON_MARGIN_S))
    del sheet.check["latest_time_s"]
    return sheet


def _sun_reach_s(ctx) -> float:
    """The latest clock since the race start that the context's sun has values for [s]."""
    return float(getattr(ctx.model.solar_model, "valid_time_s", (0.0, math.inf))[1])


def _sheet(plan, sheet_km: float, ctx) -> Sheet:
    segments = sheet_segments(plan, sheet_km, plan.route.speed_limit_changes())
    notes = event_notes(plan)
    edges = phase_edges(plan)
    rows = []
    for number, (index, a, b, speed) in enumerate(segments):
        first, last = edges[index]
        s = np.asarray(plan.distance_m[first : last + 1], dtype=float)
        arrive = float(np.interp(b, s, plan.time_s[first : last + 1]))
        soc = float(np.interp(b, s, plan.soc[first : last + 1]))
        ends_phase = number == len(segments) - 1 or segments[number + 1][0] != index
        rows.append(SheetRow(a / 1000.0, b / 1000.0, speed, _clock(plan, arrive), soc, notes[index] if ends_phase else ""))
    check = drive_sheet(plan, segments, ctx)
    lowered = 0
    if not (check["above_floor"] and check["final_soc_met"]):
        lowered, segments, check = lowered_to_the_battery(plan, segments, ctx, check)
        for row, segment in zip(rows, segments):
            row.target_speed_kph = segment[3]
    check.update({"sheet_km": sheet_km, "segments": len(rows), "lowered_kph": lowered})
    floor = "stays above the battery floor" if check["above_floor"] else "falls BELOW the battery floor"
    lowering = f"speeds {lowered} km/h below the plan's so as to keep the battery; " if lowered else ""
    rows[-1].note = (
        f"{rows[-1].note}; {lowering}driven as written: arrival {check['arrival_difference_s']:+.0f} s, final SOC "
        f"{check['final_soc']:.3f} ({check['final_soc_difference']:+.3f}), {floor}"
    )
    return Sheet(rows, check)
