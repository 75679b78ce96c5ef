"""``planner compare``: telemetry against the plan, and the re-plan from the last row.

Telemetry is made from the flat track's plan itself, shifted by known amounts (a minute
late, 0.02 of SOC short): the table must show exactly those deviations (catches a
comparison at the wrong distance or clock, or a unit slip in km and km/h), and the re-plan
from a car only late must arrive that much later (the sun is constant, so the rest of the
race is the same race a minute later: the principle of optimality), later still with less
energy.  Each re-plan is driven forward independently (tests/test_replan.py's check).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from planner import Race
from planner.cli import main
from planner.compare import compare
from test_replan import forward_check

ROOT = Path(__file__).resolve().parents[1]
FLAT = ROOT / "routes" / "flat_track.toml"
START = "2024-05-01T09:00:00+02:00"


@pytest.fixture(scope="module")
def flat_plan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plan")
    assert main(["solve", str(FLAT), "--set", f"race.start={START}", "--out", str(folder), "--quiet", "--no-plot"]) == 0
    return folder


def telemetry(plan_dir, path, late_s=0.0, soc_short=0.0, up_to_m=10_000.0, iso=False):
    profile = pd.read_csv(plan_dir / "profile.csv")
    # past the standing start's first 100 m, where the speed climbs 8 km/h in a metre and the
    # CSV's millimetres of distance alone would read as 0.01 km/h of deviation
    part = profile[(profile.distance_m <= up_to_m) & (profile.distance_m >= 100.0)]
    frame = pd.DataFrame({"distance_km": part.distance_km, "speed_kph": part.speed_kph, "soc": part.soc - soc_short})
    if iso:
        frame["time"] = (pd.Timestamp(START) + pd.to_timedelta(part.time_s + late_s, unit="s")).map(lambda t: t.isoformat())
    else:
        frame["time_s"] = part.time_s + late_s
    frame.to_csv(path, index=False)
    return path


def test_a_car_a_minute_late_arrives_a_minute_late(flat_plan, tmp_path):
    race = Race.from_toml(FLAT, {"race.start": START})
    table, result, rest = compare(flat_plan, telemetry(flat_plan, tmp_path / "t.csv", late_s=60.0, iso=True))
    assert np.allclose(table["time_behind_s"], 60.0, atol=0.5)
    assert np.allclose(table["speed_deviation_kph"], 0.0, atol=1e-3) and np.allclose(table["soc_deviation"], 0.0, atol=1e-6)
    assert np.all(table["distance_behind_m"] > 0.0)
    remaining = result["plan_arrival_time_s"] - float(table["plan_time_s"].iloc[-1])
    assert result["replan"]["arrival_difference_s"] == pytest.approx(60.0, abs=5e-4 * remaining)
    forward_check(rest, race)


def test_less_energy_arrives_later_still_and_the_files_are_written(flat_plan, tmp_path):
    race = Race.from_toml(FLAT, {"race.start": START})
    source = telemetry(flat_plan, tmp_path / "t.csv", late_s=60.0, soc_short=0.02)
    assert main(["compare", str(flat_plan), str(source), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.png", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["last"]["soc_deviation"] == pytest.approx(-0.02, abs=1e-6)
    assert summary["replan"]["arrival_difference_s"] > 61.0
    with open(out / "compare.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == summary["rows"] and float(rows[-1]["time_behind_s"]) == pytest.approx(60.0, abs=1e-3)
    _, _, rest = compare(flat_plan, source)
    forward_check(rest, race)


def test_telemetry_without_a_speed_column_is_exit_2(flat_plan, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("distance_km,time_s,soc\n1.0,30,0.9\n")
    assert main(["compare", str(flat_plan), str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "no speed column" in error[0] and str(bad) in error[0]


def test_a_car_logged_above_the_limit_is_replanned_from_the_limit(flat_plan, tmp_path):
    """Telemetry whose last row is 5 km/h over the limit there (logging noise, or a car a
    little fast): the comparison still re-plans, from the limit, which the plan keeps from
    its first node.  Catches: race-day telemetry refused as bad input, or a re-plan that
    starts above the limit."""
    race = Race.from_toml(FLAT, {"race.start": START})
    source = telemetry(flat_plan, tmp_path / "t.csv")
    frame = pd.read_csv(source)
    limit_kph = race.scenario.race.max_speed_kph
    frame.loc[frame.index[-1], "speed_kph"] = limit_kph + 5.0
    frame.to_csv(source, index=False)
    _, result, rest = compare(flat_plan, source)
    assert result["last"]["speed_kph"] == pytest.approx(limit_kph + 5.0)
    assert rest.speed_mps[0] * 3.6 == pytest.approx(limit_kph, abs=1e-6)
    forward_check(rest, race)


def test_a_plan_without_a_race_start_is_compared_but_not_replanned(tmp_path, capsys):
    """A plan of a race with no ``race.start``: the table is made against its clock since
    the start, and the re-plan (which needs a clock with a UTC offset) is declined in words
    in the summary.  Catches: a traceback where the start is missing."""
    folder = tmp_path / "plan"
    assert main(["solve", str(FLAT), "--out", str(folder), "--quiet", "--no-plot"]) == 0
    source = telemetry(folder, tmp_path / "t.csv", late_s=30.0)
    assert main(["compare", str(folder), str(source), "--out", str(tmp_path / "out"), "--quiet", "--no-plot"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["last"]["time_behind_s"] == pytest.approx(30.0, abs=1e-3)
    assert summary["replan"]["status"].startswith("not re-planned: the race has no race.start")
    assert "Traceback" not in capsys.readouterr().err
