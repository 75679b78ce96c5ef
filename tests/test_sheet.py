"""The driver's sheet (``sheet.csv``): whole-km/h targets per segment, and the sheet driven.

The segmenting is checked on hand-made profiles against arithmetic done here; the sheet's
re-simulation (the rounded speeds driven with the car's acceleration between them) on the
flat track against this file's own integration of the launch at full force and power and
of the cruise at the sheet's speed: it would catch a re-simulation that drives the plan's
speeds instead of the sheet's, forgets the launch, or counts the sun or drag wrongly.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from helpers import solar_power_of
from planner import Race, physics
from planner.environment import race_context
from planner.sheet import driver_sheet, event_notes, sheet_segments

ROOT = Path(__file__).resolve().parents[1]
START = "2024-05-01T09:00:00+02:00"


def profile(distance_m, speed_mps):
    """A hand-made plan: node distances and speeds, the clock from ds / mean speed."""
    distance_m, speed_mps = np.asarray(distance_m, dtype=float), np.asarray(speed_mps, dtype=float)
    dt_s = np.where(np.diff(distance_m) > 0, 2 * np.diff(distance_m) / np.maximum(speed_mps[1:] + speed_mps[:-1], 1e-9), 0.0)
    return SimpleNamespace(distance_m=distance_m, time_s=np.r_[0.0, np.cumsum(dt_s)], summary_extra={}, race_start=dt.datetime.fromisoformat(START))


def test_segments_are_cut_every_sheet_km_and_merged_where_the_speed_stays():
    """20 m/s to 12 km then 25 m/s: 0-10 km at 72 km/h (two 5 km segments merged), 10-15 km
    at 5000 m / (2000/20 + 3000/25) s = 81.8 -> 82 km/h, 15-20 km at 90 km/h; a limit change
    at 17 km cuts 15-20 km in two at the same speed, merged again; 2 km segments follow the
    speed change exactly (0-12 km at 72, 12-20 km at 90)."""
    s = np.r_[np.arange(0.0, 12_000.0, 100.0), 12_000.0, np.arange(12_100.0, 20_001.0, 100.0)]
    v = np.where(s <= 12_000.0, 20.0, 25.0)
    v[s == 12_000.0] = 20.0
    plan = profile(s, v)
    # the interval into 12 km ends at 20 m/s, the next starts there: the clock is piecewise exact
    segments = sheet_segments(plan, 5.0)
    assert [(a, b, speed) for _, a, b, speed in segments] == [(0.0, 10_000.0, 72), (10_000.0, 15_000.0, 82), (15_000.0, 20_000.0, 90)]
    with_limit = sheet_segments(plan, 5.0, [17_000.0])
    assert [(a, b, speed) for _, a, b, speed in with_limit][-1] == (15_000.0, 20_000.0, 90)
    assert [(a, b, speed) for _, a, b, speed in sheet_segments(plan, 2.0)] == [(0.0, 12_000.0, 72), (12_000.0, 20_000.0, 90)]


def test_an_event_cuts_the_sheet_and_is_noted():
    """A stop at 8 km (the distance listed twice) ends a segment; its note names it and
    its departure on the local clock; the last segment is the finish."""
    s = np.r_[np.linspace(0.0, 8_000.0, 81), np.linspace(8_000.0, 20_000.0, 121)]
    v = np.full(s.size, 20.0)
    plan = profile(s, v)
    plan.time_s[81:] += 1800.0  # 30 minutes parked at 8 km
    arrival = float(plan.time_s[80])
    plan.summary_extra["stops"] = [
        {"name": "Town", "distance_m": 8_000.0, "minutes": 30.0, "arrival_time_s": arrival, "departure_time_s": arrival + 1800.0, "overnight": False}
    ]
    segments = sheet_segments(plan, 5.0)
    assert [(a, b) for _, a, b, _ in segments] == [(0.0, 8_000.0), (8_000.0, 20_000.0)]
    notes = event_notes(plan)
    assert notes[0] == "stop Town (30 min), leave 09:36" and notes[1] == "finish"


@pytest.fixture(scope="module")
def flat():
    race = Race.from_toml(ROOT / "routes" / "flat_track.toml", {"race.start": START, "route.step_m": 500})
    return race, race.solve()


def test_sheet_of_the_flat_track_driven_independently(flat, tmp_path):
    """The flat track's sheet: its rows cover the route in whole km/h with ISO clocks; its
    re-simulated arrival and final battery match a launch at full force and power
    integrated here, then the sheet's speeds held."""
    race, plan = flat
    plan.write(tmp_path, plot=False)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "sheet.csv").read_text())))
    assert float(rows[0]["from_km"]) == 0.0 and float(rows[-1]["to_km"]) == pytest.approx(20.0)
    assert all(float(a["to_km"]) == float(b["from_km"]) for a, b in zip(rows[:-1], rows[1:]))
    assert all(r["target_speed_kph"].isdigit() for r in rows)
    assert all(dt.datetime.fromisoformat(r["arrive_clock"]).utcoffset() == dt.timedelta(hours=2) for r in rows)
    assert rows[-1]["note"].startswith("finish; ") and "driven as written" in rows[-1]["note"]
    import json

    check = json.loads((tmp_path / "summary.json").read_text())["sheet"]
    assert "sheet.csv" in json.loads((tmp_path / "summary.json").read_text())["files"]

    # this file's own drive of the sheet, stepped in time: full drive (force and power) up
    # to a segment's speed, that speed held, full brakes into a lower one (ending at its
    # start), the battery paying F V / eta while driving and aux less sun throughout
    scenario = race.scenario
    car, battery = scenario.car, scenario.battery
    mass_e = car.mass_kg * car.effective_mass_ratio
    sun = solar_power_of(scenario)

    def resisting(v):
        drag, rolling, _ = physics.road_load(v, 0.0, mass=car.mass_kg, drag_area=car.drag_area_m2, lift_area=car.lift_area_m2,
                                             mu1=car.mu1, mu2=car.mu2_s_per_m, density=scenario.environment.density)
        return drag + rolling

    ends = np.array([float(r["to_km"]) * 1000.0 for r in rows])
    speeds = np.array([int(r["target_speed_kph"]) / 3.6 for r in rows])
    x, v, t, used, h = 0.0, 0.0, 0.0, 0.0, 2e-3
    while x < ends[-1]:
        k = int(np.searchsorted(ends, x, side="right"))
        target, gap = speeds[k], ends[k] - x
        slower = k + 1 < speeds.size and speeds[k + 1] < v
        if slower and mass_e * (v**2 - speeds[k + 1] ** 2) / (2.0 * (car.max_brake_force_n + resisting(v))) >= gap:
            a, force = -(car.max_brake_force_n + resisting(v)) / mass_e, 0.0
        elif v < target:
            force = min(car.max_drive_force_n, car.max_drive_power_w / max(v, 1e-9))
            a = (force - resisting(v)) / mass_e
        else:
            a, force, v = 0.0, resisting(target), target
        v_next = max(min(v + h * a, target) if a > 0 else v + h * a, 0.0)
        step = h * 0.5 * (v + v_next)
        if step > gap and v > 0.0:  # the segment's end within the step: its share of the step
            share = gap / step
            step, v_next = gap, v + share * (v_next - v)
        else:
            share = 1.0
        used += share * h * force * 0.5 * (v + v_next) / car.drive_efficiency
        x, v, t = x + step, v_next, t + share * h
    final = battery.initial_soc * battery.capacity_j - used + (sun - car.aux_power_w) * t
    print(f"\nsheet: {check}; here: {t:.2f} s, {final / 3600:.3f} Wh")
    assert check["arrival_difference_s"] == pytest.approx(t - plan.time_s[-1], abs=0.2)
    assert check["final_soc"] * battery.capacity_j == pytest.approx(final, abs=1e-3 * battery.capacity_j)
    assert check["above_floor"] == (check["min_soc"] >= battery.min_soc - 1e-6)


# ---- profile.csv's race-day columns -------------------------------------------------------------
def test_profile_has_distance_km_and_the_local_clock(flat, tmp_path):
    """``distance_km`` is ``distance_m`` / 1000 and ``clock_local`` is race.start plus
    ``time_s`` with race.start's offset (catches a clock in UTC or from the wrong origin);
    a route without coordinates writes no latitude or longitude."""
    race, plan = flat
    plan.write(tmp_path, plot=False)
    with open(tmp_path / "profile.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    start = dt.datetime.fromisoformat(START)
    for row in rows[:: max(1, len(rows) // 20)]:
        assert float(row["distance_km"]) == pytest.approx(float(row["distance_m"]) / 1000.0, abs=1e-6)
        clock = dt.datetime.fromisoformat(row["clock_local"])
        assert clock.utcoffset() == start.utcoffset()
        assert abs((clock - start).total_seconds() - float(row["time_s"])) <= 0.5
    assert "latitude_deg" not in rows[0] and "longitude_deg" not in rows[0]


def test_profile_coordinates_where_the_route_has_them(flat):
    """On a route with coordinates, each node's latitude and longitude: here a meridian
    laid linearly in distance, so the latitude at ``s`` is ``lat0 + s / L (lat1 - lat0)``."""
    from planner.api import annotate_plan
    from planner.route import Route

    race, plan = flat
    length = race.route.length_m
    meridian = Route.from_arrays([0.0, length], [100.0, 100.0], latitude_deg=[-12.0, -12.0 - length / 111_000.0],
                                 longitude_deg=[131.0, 131.0], name="meridian")
    copy = type(plan)(**{f: getattr(plan, f) for f in plan.__dataclass_fields__})
    annotate_plan(copy, race.scenario, meridian)
    columns = copy.profile_columns()
    expected = -12.0 - copy.distance_m / length * (length / 111_000.0)
    assert np.allclose(columns["latitude_deg"], expected, atol=1e-9)
    assert np.allclose(columns["longitude_deg"], 131.0)


def test_figures_of_a_plan(flat):
    """One stretch without coordinates: the profile figure only; with coordinates, the map too."""
    from planner.api import annotate_plan
    from planner.plot import plan_figures_png
    from planner.route import Route

    race, plan = flat
    assert sorted(plan_figures_png(plan)) == ["profile.png"]
    length = race.route.length_m
    meridian = Route.from_arrays([0.0, length], [100.0, 100.0], latitude_deg=[-12.0, -12.2], longitude_deg=[131.0, 131.0])
    copy = type(plan)(**{f: getattr(plan, f) for f in plan.__dataclass_fields__})
    annotate_plan(copy, race.scenario, meridian)
    figures = plan_figures_png(copy)
    assert sorted(figures) == ["map.png", "profile.png"] and all(data[:8] == b"\x89PNG\r\n\x1a\n" for data in figures.values())


def test_a_hilly_sheet_is_lowered_just_enough_to_keep_the_battery(tmp_path):
    """Held over hills, the plan's segment speeds draw more than its profile (the hilly road's
    sheet ends 0.03 of SOC short): every speed is lowered by the fewest whole km/h for which
    the sheet, driven (the re-simulation the flat-track test checks), keeps the floor and
    the final SOC.  Catches: a sheet handed to the driver that runs the battery flat, or a
    lowering by more than needed (one km/h less must fail)."""
    from planner.sheet import drive_sheet, lowered_to_the_battery, sheet_segments
    from planner.api import SolveOptions, race_context

    race = Race.from_toml(ROOT / "routes" / "hilly_road.toml", {"race.start": START})
    plan = race.solve()
    plan.write(tmp_path, plot=False)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "sheet.csv").read_text())))
    import json

    check = json.loads((tmp_path / "summary.json").read_text())["sheet"]
    ctx = race_context(plan.scenario, plan.route, SolveOptions(), float(plan.time_s[-1]) + 2 * 86400.0)
    segments = sheet_segments(plan, 5.0, plan.route.speed_limit_changes())
    raw = drive_sheet(plan, segments, ctx)
    print(f"\nas rounded: final SOC {raw['final_soc']:.4f}; lowered by {check['lowered_kph']} km/h: {check['final_soc']:.4f}")
    assert not (raw["above_floor"] and raw["final_soc_met"]), "the rounded plan's speeds alone overdraw"
    assert check["lowered_kph"] >= 1 and check["above_floor"] and check["final_soc_met"]
    assert [int(r["target_speed_kph"]) for r in rows] == [max(g[3] - check["lowered_kph"], 1) for g in segments]
    one_less = [(i, a, b, max(v - check["lowered_kph"] + 1, 1)) for i, a, b, v in segments]
    fewer = drive_sheet(plan, one_less, ctx)
    assert not (fewer["above_floor"] and fewer["final_soc_met"]), "one km/h less lowering would do"
    assert f"speeds {check['lowered_kph']} km/h below the plan's" in rows[-1]["note"]


@pytest.mark.parametrize("charge_limit", [False, True])
def test_a_replans_sheet_is_driven_in_the_sun_where_the_car_is(tmp_path, charge_limit):
    """A re-plan's sheet is driven on the whole route in the sun the re-plan was solved in
    (not tabulated again): its check must equal the same sheet driven in the scenario's sun
    built anew.  The sun here grows along the road (a forecast table by distance, 300 W at
    the start to 1,300 W at the finish), so a sun read at the wrong place shows; with a
    charge limit the car's model wraps the sun for its parked charge.  Catches: the sheet
    driven in the rest's sun with the car's distance added twice (the rest's models read
    the whole route further along, also from inside the car's wrapper), or in the wrong
    race's sun."""
    table = tmp_path / "sun.csv"
    table.write_text("distance_km,time_h,power_w\n" + "".join(
        f"{km},{hour},{300.0 + 1000.0 * km / 60.0}\n" for km in (0, 30, 60) for hour in (0, 48)))
    changes = {"race.start": START, "solar.model": "table", "solar.file": str(table)}
    if charge_limit:
        changes["battery.max_charge_power_w"] = 5000.0
    race = Race.from_toml(ROOT / "routes" / "hilly_road.toml", changes)
    plan = race.solve()
    k = int(np.argmin(np.abs(plan.distance_m - 30_000.0)))
    clock = race.scenario.race.start + dt.timedelta(seconds=float(plan.time_s[k]))
    rest = race.replan(float(plan.distance_m[k]) / 1000.0, float(plan.soc[k]), clock, previous=plan)
    written = driver_sheet(rest).check
    own = race_context(rest.scenario, rest.route, None, float(rest.time_s[-1]) + 2 * 86400.0)
    anew = driver_sheet(rest, ctx=own).check
    print(f"\nre-plan's sheet: final SOC {written['final_soc']:.6f}, arrival {written['arrival_difference_s']:+.3f} s; "
          f"in the sun built anew {anew['final_soc']:.6f}, {anew['arrival_difference_s']:+.3f} s")
    assert written["final_soc"] == pytest.approx(anew["final_soc"], abs=1e-9)
    assert written["min_soc"] == pytest.approx(anew["min_soc"], abs=1e-9)
    assert written["arrival_difference_s"] == pytest.approx(anew["arrival_difference_s"], abs=1e-6)
