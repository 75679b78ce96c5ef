"""The command line as INTERFACE.md states it, run as a user would (a subprocess).

``python -m planner`` is run from the repository root; the ``planner`` console script is
compared with it where it is installed.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import PROFILE_COLUMNS, SUMMARY_KEYS, assert_consistent, plan_from_profile, read_profile, sun_wholly_taken
from planner.scenario import load_scenario
from planner.solver import load_route_for

ROOT = Path(__file__).resolve().parents[1]
FLAT = ROOT / "routes" / "flat_track.toml"
HILLY = ROOT / "routes" / "hilly_road.toml"
BUILTIN_ROUTES = ("flat_track", "hilly_road", "wsc_stuart_highway")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_planner(*arguments, command=None, timeout=300):
    """Run ``python -m planner ARGUMENTS`` (or ``command``) from the repository root."""
    environment = dict(os.environ)
    environment["PYTHONPATH"] = str(ROOT) + os.pathsep + environment.get("PYTHONPATH", "")
    environment["MPLBACKEND"] = "Agg"
    prefix = [sys.executable, "-m", "planner"] if command is None else [command]
    return subprocess.run(
        prefix + [str(a) for a in arguments],
        cwd=ROOT,
        env=environment,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def error_lines(result) -> list[str]:
    """The non-empty lines a run wrote on standard error."""
    return [line for line in result.stderr.splitlines() if line.strip()]


def assert_one_clean_error_line(result) -> str:
    """Standard error holds exactly one line and no traceback; returns it."""
    lines = error_lines(result)
    assert len(lines) == 1, f"expected one line on stderr, got: {result.stderr!r}"
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    return lines[0]


@pytest.fixture(scope="module")
def flat_solved(tmp_path_factory):
    """``planner solve routes/flat_track.toml --out DIR --quiet``: the run and its folder."""
    out = tmp_path_factory.mktemp("flat") / "out"
    result = run_planner("solve", FLAT, "--out", out, "--quiet")
    return result, out


# --------------------------------------------------------------------------------------
# planner routes / check
# --------------------------------------------------------------------------------------
def test_routes_lists_the_three_builtin_routes():
    result = run_planner("routes")
    assert result.returncode == 0, result.stderr
    listed = [line.split()[0] for line in result.stdout.splitlines() if line.strip()]
    for name in BUILTIN_ROUTES:
        assert name in listed


def test_check_prints_what_was_understood_and_the_route_report():
    result = run_planner("check", HILLY.relative_to(ROOT))
    assert result.returncode == 0, result.stderr
    assert not error_lines(result)
    route = load_route_for(load_scenario(HILLY))
    assert f"{route.length_m / 1000:.3f} km" in result.stdout
    assert "hilly_road" in result.stdout
    for line in route.import_report:
        assert line in result.stdout
    assert "car.mass_kg = 338 kg" in result.stdout


# --------------------------------------------------------------------------------------
# planner solve
# --------------------------------------------------------------------------------------
def test_solve_flat_track_writes_the_four_files(flat_solved):
    result, out = flat_solved
    assert result.returncode == 0, result.stderr
    assert not error_lines(result)
    assert (out / "profile.png").read_bytes()[:8] == PNG_SIGNATURE
    assert sorted(p.name for p in out.iterdir()) == ["profile.csv", "profile.png", "sheet.csv", "summary.json"]

    columns = read_profile(out / "profile.csv")
    for name in PROFILE_COLUMNS:
        assert name in columns, f"profile.csv lacks {name}"
    summary = json.loads((out / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert key in summary, f"summary.json lacks {key}"
    assert summary["status"] == "optimal"
    assert summary["nodes"] == columns["distance_m"].size
    assert summary["total_time_s"] == pytest.approx(columns["time_s"][-1] - columns["time_s"][0], abs=2e-3)
    assert summary["driving_time_s"] == pytest.approx(summary["total_time_s"])
    assert summary["final_soc"] == pytest.approx(columns["soc"][-1], abs=1e-6)
    assert summary["final_battery_energy_wh"] == pytest.approx(columns["battery_energy_wh"][-1], abs=1e-4)
    assert summary["iterations"] > 0 and summary["solve_time_s"] > 0.0

    # the written profile itself drives true on the route
    scenario = load_scenario(FLAT)
    route = load_route_for(scenario)
    assert_consistent(plan_from_profile(columns), scenario, route)
    capacity_wh = scenario.battery.capacity_wh
    assert np.allclose(columns["soc"], columns["battery_energy_wh"] / capacity_wh, atol=1e-5)
    # the sun planned with is the sun asked for, less what a full battery refuses
    taken = sun_wholly_taken(columns["soc"], scenario.battery.max_soc)
    assert np.allclose(columns["solar_power_w"][taken], scenario.solar.power_w)
    assert taken.sum() >= columns["soc"].size - 3 and np.all(columns["solar_power_w"] <= scenario.solar.power_w + 1e-6)


def test_set_overrides_a_key_and_changes_the_result(flat_solved, tmp_path):
    base, base_out = flat_solved
    assert base.returncode == 0, base.stderr
    out = tmp_path / "light"
    result = run_planner("solve", FLAT, "--out", out, "--quiet", "--no-plot", "--set", "car.mass_kg=300")
    assert result.returncode == 0, result.stderr
    assert not (out / "profile.png").exists()
    light = json.loads((out / "summary.json").read_text())
    heavy = json.loads((base_out / "summary.json").read_text())
    # less rolling resistance on the same energy: strictly faster
    assert light["total_time_s"] < heavy["total_time_s"] * (1.0 - 1e-4)
    scenario = load_scenario(FLAT, ["car.mass_kg=300"])
    assert scenario.car.mass_kg == 300.0
    assert_consistent(plan_from_profile(read_profile(out / "profile.csv")), scenario, load_route_for(scenario))


def test_set_of_an_unknown_key_exits_2_naming_the_key(tmp_path):
    out = tmp_path / "out"
    result = run_planner("solve", FLAT, "--out", out, "--quiet", "--set", "car.nonsense=1")
    assert result.returncode == 2
    line = assert_one_clean_error_line(result)
    assert "car.nonsense" in line
    assert not out.exists() or not any(out.iterdir())


def test_missing_scenario_file_exits_2(tmp_path):
    missing = tmp_path / "no_such_scenario.toml"
    result = run_planner("solve", missing, "--out", tmp_path / "out", "--quiet")
    assert result.returncode == 2
    line = assert_one_clean_error_line(result)
    assert "no_such_scenario.toml" in line
    assert not (tmp_path / "out" / "profile.csv").exists()


def test_infeasible_race_exits_1_with_the_energy_missing(tmp_path):
    scenario = tmp_path / "tiny_battery.toml"
    scenario.write_text(
        '[route]\nbuiltin = "flat_track"\n\n[car]\nmass_kg = 338\ndrag_area_m2 = 0.11\nmu1 = 0.004\n'
        'drive_efficiency = 0.9\nmax_drive_power_w = 5000\n\n[battery]\ncapacity_wh = 20\n\n'
        '[solar]\nmodel = "constant"\npower_w = 0\n'
    )
    out = tmp_path / "out"
    result = run_planner("solve", scenario, "--out", out, "--quiet")
    assert result.returncode == 1
    line = assert_one_clean_error_line(result)
    assert "Wh missing" in line
    assert not (out / "profile.csv").exists()
    assert not (out / "summary.json").exists()


# --------------------------------------------------------------------------------------
# python -m planner and the console script
# --------------------------------------------------------------------------------------
def _console_script() -> str | None:
    """The installed ``planner`` script: next to this Python, else on PATH."""
    beside = Path(sys.executable).with_name("planner")
    if beside.exists():
        return str(beside)
    return shutil.which("planner")


def test_python_m_planner_is_the_console_script():
    module = run_planner("routes")
    assert module.returncode == 0
    script = _console_script()
    if script is None:
        pytest.skip("the planner console script is not installed (pip install -e . provides it)")
    installed = run_planner("routes", command=script)
    assert installed.returncode == module.returncode
    assert installed.stdout == module.stdout
    bad_module = run_planner("check", "no_such.toml")
    bad_script = run_planner("check", "no_such.toml", command=script)
    assert bad_module.returncode == bad_script.returncode == 2
    assert bad_module.stderr == bad_script.stderr


# --------------------------------------------------------------------------------------
# Checks before the solve: required keys, the scenario on its route, estimates, clocks
# --------------------------------------------------------------------------------------
REQUIRED_TOML = """\
[car]
mass_kg = 338
drag_area_m2 = 0.11
mu1 = 0.004
drive_efficiency = 0.9
max_drive_power_w = 5000
[battery]
capacity_wh = 400
[solar]
model = "constant"
power_w = 600
"""


def test_a_missing_required_key_exits_2_naming_it(tmp_path):
    scenario = tmp_path / "no_mass.toml"
    scenario.write_text('[route]\nbuiltin = "flat_track"\n' + REQUIRED_TOML.replace("mass_kg = 338\n", ""))
    result = run_planner("solve", scenario, "--out", tmp_path / "out", "--quiet")
    assert result.returncode == 2
    line = assert_one_clean_error_line(result)
    assert line == f"planner: {scenario}: car.mass_kg is required and not given; give the total mass with driver, in kg."
    assert not (tmp_path / "out").exists()


def test_check_marks_defaults_prints_overrides_and_an_estimate():
    result = run_planner("check", FLAT, "--set", "car.aux_power_w=25")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "car.aux_power_w = 25 W" in lines, "a value from --set is not a default"
    assert "car.lift_area_m2 = 0 m^2 (default)" in lines
    assert "car.mass_kg = 338 kg (M_e = 354.9 kg)" in lines
    estimate = [line for line in lines if line.startswith("estimate: ")]
    assert len(estimate) == 1
    # 20 km at 250 m steps, refined near the standing start: 92 nodes (the solve's own count)
    assert estimate[0].startswith("estimate: 92 collocation nodes (refinement may grow them to 368); memory about ")


def test_a_control_stop_beyond_the_finish_exits_2_naming_the_scenario(tmp_path):
    scenario = tmp_path / "stops.toml"
    scenario.write_text('[route]\nbuiltin = "flat_track"\n' + REQUIRED_TOML
                        + '[race]\ncontrol_stops = [{distance_km = 25, name = "Nowhere"}]\n')
    for command in (["check", scenario], ["solve", scenario, "--out", tmp_path / "out", "--quiet"]):
        result = run_planner(*command)
        assert result.returncode == 2
        line = assert_one_clean_error_line(result)
        assert line == (f"planner: {scenario}: race.control_stops[0] (Nowhere) at distance_km = 25 is not before the "
                        "end of the route (20 km); give stops inside the route.")


def test_an_unknown_builtin_route_exits_2_naming_the_scenario(tmp_path):
    scenario = tmp_path / "where.toml"
    scenario.write_text('[route]\nbuiltin = "nurburgring"\n' + REQUIRED_TOML)
    result = run_planner("check", scenario)
    assert result.returncode == 2
    assert assert_one_clean_error_line(result).startswith(f'planner: {scenario}: route.builtin = "nurburgring" is not a built-in route')


def test_a_message_without_its_file_is_given_the_scenario_s_name():
    from types import SimpleNamespace

    from planner.cli import _message
    from planner.errors import InputError

    args = SimpleNamespace(scenario=Path("race.toml"))
    assert _message(InputError("race.control_stops[0]: too far."), args) == "race.toml: race.control_stops[0]: too far."
    assert _message(InputError("routes/x.csv line 4: bad."), args) == "routes/x.csv line 4: bad."
    assert _message(InputError("/tmp/a b/x.toml: bad."), args) == "/tmp/a b/x.toml: bad."


def test_a_utc_start_puts_the_wsc_window_at_night_and_check_says_so(capsys):
    from planner.cli import main

    wsc = ROOT / "routes" / "wsc.toml"
    assert main(["check", str(wsc), "--set", "race.start=2023-10-22T08:30:00Z"]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1
    # 08:00-17:00 UTC is 17:30-02:30 in Darwin: 85 % of it after sunset
    assert lines[0] == (f"planner: warning: {wsc}: race.driving_window 08:00-17:00 is on race.start's clock (UTC+00:00) "
                        "and is 85 % dark at the route's start (-12.46, 130.85; sunrise 20:49 and sunset 09:14 on that "
                        "clock); is race.start written in the event's local time?")
    assert main(["check", str(wsc)]) == 0
    assert not capsys.readouterr().err.strip(), "08:00-17:00 ACST is daylight in Darwin"


def test_an_absurd_speed_limit_solves_in_bounded_memory(tmp_path):
    import resource

    out = tmp_path / "out"
    result = run_planner("solve", FLAT, "--out", out, "--quiet", "--no-plot", "--set", "race.max_speed_kph=1e6")
    assert result.returncode == 0, result.stderr
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # the largest child so far
    assert peak_kb < 1_000_000, f"{peak_kb / 1e6:.1f} GB"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["max_speed_kph"] < 160.0, "5 kW against 0.11 m^2 of drag cannot go faster"


def test_a_step_too_small_for_any_machine_exits_2_before_meshing(tmp_path):
    result = run_planner("check", FLAT, "--set", "route.step_m=1e-9")
    assert result.returncode == 2
    line = assert_one_clean_error_line(result)
    assert line == (f"planner: {FLAT}: route.step_m = 1.000e-09 makes about 2.0e+13 collocation nodes on this 20 km route, "
                    "which would need about 1.2e+09 GB; give route.step_m of at least 0.02 m (at most 1,000,000 nodes).")
