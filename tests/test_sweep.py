"""planner sweep: grids of keys on local processes and on a Dask cluster, resuming, ensembles.

The cases are small: a 5 km flat road, 500 m steps, a constant sun; 2 masses x 4
battery sizes.  Every case's plan passed the planner's own re-simulation check; the rows
carry its errors, asserted here within 0.1 %.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from planner.cli import main
from planner.errors import InputError
from planner.sweep import grid_values, read_sweep, run_sweep
from test_weather import CHALLENGER_CAR, SHORT_ROUTE, write_weather

GRIDS = ["car.mass_kg=280,320", "battery.capacity_wh=20:80:20"]
KEYS = ["car.mass_kg", "battery.capacity_wh"]


def write_scenario(folder: Path) -> Path:
    (folder / "route.csv").write_text("distance_m,elevation_m\n0,100\n5000,100\n")
    path = folder / "race.toml"
    path.write_text(
        '[route]\nfile = "route.csv"\nstep_m = 500\n'
        "[car]\n" + "".join(f"{key} = {value}\n" for key, value in CHALLENGER_CAR.items())
        + "[battery]\ncapacity_wh = 100\n[solar]\nmodel = \"constant\"\npower_w = 500\n"
    )
    return path


def by_case(rows) -> dict:
    return {tuple(row[key] for key in KEYS): row for row in rows}


def assert_plans(rows) -> None:
    for row in rows:
        assert row["status"] == "optimal", row
        assert float(row["resimulation_time_error"]) <= 1e-3 and float(row["resimulation_energy_error"]) <= 1e-3


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    scenario = write_scenario(folder)
    result = run_sweep(scenario, GRIDS, folder / "local", workers=2)
    return scenario, folder / "local", result


def test_grids_are_read_as_written():
    assert grid_values("battery.capacity_wh=20:80:20") == ("battery.capacity_wh", ["20", "40", "60", "80"])
    assert grid_values("car.mu1=0.004:0.005:0.0005") == ("car.mu1", ["0.004", "0.0045", "0.005"])
    assert grid_values("car.mass_kg=280, 320") == ("car.mass_kg", ["280", "320"])
    for bad in ("car.mass_kg", "car.mass_kg=3:1:1", "car.mass_kg=1:3:0", "mass=1,2", "car.mass_kg=1,,2"):
        with pytest.raises(InputError):
            grid_values(bad)


def test_a_sweep_writes_one_row_per_case_and_the_plot(local_sweep):
    """8 cases: 8 rows with the contract's columns, every plan re-simulated within 0.1 %;
    the arrival falls as the battery grows (more energy for the same 5 km) and rises with
    the mass (an independent sign check of what each row holds)."""
    _, out, result = local_sweep
    rows = read_sweep(out / "sweep.csv")
    assert len(rows) == 8 and len(result["ran"]) == 8
    for column in KEYS + ["member", "status", "total_time_s", "final_soc", "solve_time_s"]:
        assert column in rows[0]
    assert_plans(rows)
    cases = by_case(rows)
    for mass in ("280", "320"):
        times = [float(cases[(mass, size)]["total_time_s"]) for size in ("20", "40", "60", "80")]
        assert np.all(np.diff(times) < 0.0)
    assert float(cases[("320", "40")]["total_time_s"]) > float(cases[("280", "40")]["total_time_s"])
    assert (out / "sweep.png").stat().st_size > 1000


@pytest.mark.slow
def test_the_same_cases_on_a_dask_cluster_give_the_same_results(local_sweep):
    """A local Dask cluster (2 worker processes, started here) runs the same 8 cases to
    the same plans: same status, arrival and final SOC to 1e-9 (IPOPT is deterministic)."""
    distributed = pytest.importorskip("distributed")
    scenario, out, _ = local_sweep
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run_sweep(scenario, GRIDS, out.parent / "dask", scheduler=cluster.scheduler_address)
    local, dask = by_case(read_sweep(out / "sweep.csv")), by_case(read_sweep(out.parent / "dask" / "sweep.csv"))
    assert local.keys() == dask.keys() and len(dask) == 8
    assert_plans(dask.values())
    for case, row in local.items():
        for column in ("total_time_s", "final_soc"):
            assert float(dask[case][column]) == pytest.approx(float(row[column]), rel=1e-9, abs=1e-9), (case, column)


def test_a_stopped_sweep_resumes_with_the_cases_it_has_not_finished(local_sweep, capsys):
    """Three rows taken out of a finished sweep.csv (as if stopped after five) are run
    again and the five kept are not: a kept row's solve_time_s, marked -1, stays."""
    scenario, out, _ = local_sweep
    resumed = out.parent / "resumed"
    resumed.mkdir()
    table = pd.read_csv(out / "sweep.csv", dtype=str, keep_default_na=False)
    kept = table.iloc[:5].copy()
    kept.loc[kept.index[0], "solve_time_s"] = "-1"
    kept.to_csv(resumed / "sweep.csv", index=False)
    code = main(["sweep", str(scenario), *[arg for grid in GRIDS for arg in ("--grid", grid)],
                 "--workers", "1", "--no-plot", "--out", str(resumed)])
    printed = capsys.readouterr().out
    assert code == 0 and "3 cases run, 5 already in" in printed
    rows = read_sweep(resumed / "sweep.csv")
    assert len(rows) == 8 and rows[0]["solve_time_s"] == "-1"
    original = by_case(read_sweep(out / "sweep.csv"))
    for case, row in by_case(rows).items():
        assert float(row["total_time_s"]) == pytest.approx(float(original[case]["total_time_s"]), rel=1e-9)


def test_a_bad_grid_exits_2(tmp_path, capsys):
    scenario = write_scenario(tmp_path)
    assert main(["sweep", str(scenario), "--grid", "car.mass_kg=3:1:1", "--out", str(tmp_path / "o")]) == 2
    assert main(["sweep", str(scenario), "--grid", "car.mass=300", "--out", str(tmp_path / "o")]) == 2
    assert main(["sweep", str(scenario), "--members", "--out", str(tmp_path / "o")]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and all(line.startswith("planner: ") for line in errors)
    assert "weather" in errors[2]


@pytest.mark.slow
def test_members_give_a_plan_each_and_the_mean_plan_on_every_member(tmp_path):
    """A two-member file (the clear sky, and 30 % of it): one plan per member and one for
    the mean, which spends the battery to its floor; re-simulated on the clear member it
    finishes above the floor, on the cloudy one below it.  The sun's energy is linear in
    the file's values, so the two members' re-simulated final SOC average to the mean
    plan's (1e-3): this catches the mean plan re-simulated on the wrong member, or a
    "mean" that is not the members' mean."""
    route = tmp_path / "route.csv"
    pd.DataFrame({"latitude_deg": SHORT_ROUTE.latitude_deg, "longitude_deg": SHORT_ROUTE.longitude_deg,
                  "elevation_m": SHORT_ROUTE.elevation_m}).to_csv(route, index=False)
    clear = pd.read_csv(write_weather(tmp_path / "clear.csv", route=SHORT_ROUTE, locations=3))
    cloudy = clear.assign(ghi=0.3 * clear["ghi"], dni=0.3 * clear["dni"], dhi=0.3 * clear["dhi"])
    pd.concat([clear.assign(member="sunny"), cloudy.assign(member="cloudy")]).to_csv(tmp_path / "ensemble.csv", index=False)
    scenario = tmp_path / "race.toml"
    scenario.write_text(
        '[route]\nfile = "route.csv"\nstep_m = 1000\n'
        "[car]\n" + "".join(f"{key} = {value}\n" for key, value in CHALLENGER_CAR.items())
        + "[battery]\ncapacity_wh = 150\n"
        '[solar]\nmodel = "weather"\nfile = "ensemble.csv"\narray_area_m2 = 4.0\narray_efficiency = 0.24\n'
        '[race]\nstart = "2023-10-22T10:00:00+09:30"\n'
    )
    run_sweep(scenario, [], tmp_path / "out", members=True, workers=2, plot=False)
    rows = {row["member"]: row for row in read_sweep(tmp_path / "out" / "sweep.csv")}
    assert set(rows) == {"mean", "sunny", "cloudy"}
    assert_plans(rows.values())
    assert float(rows["sunny"]["total_time_s"]) < float(rows["mean"]["total_time_s"]) < float(rows["cloudy"]["total_time_s"])
    ensemble = {row["member"]: row for row in read_sweep(tmp_path / "out" / "ensemble.csv")}
    print(f"\nmean plan final SOC {rows['mean']['final_soc']}; on the members: "
          + ", ".join(f"{m} {r['final_soc']} ({r['finishes']})" for m, r in ensemble.items()))
    assert ensemble["sunny"]["finishes"] == "yes" and ensemble["cloudy"]["finishes"] == "no"
    average = 0.5 * (float(ensemble["sunny"]["final_soc"]) + float(ensemble["cloudy"]["final_soc"]))
    assert average == pytest.approx(float(rows["mean"]["final_soc"]), abs=1e-3)


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_cases_and_the_sweep_resumes(tmp_path):
    """Ctrl-C (SIGINT to the command's process group, as a terminal sends it) once two
    cases are in sweep.csv: exit 1, one sentence, no traceback, the finished rows kept;
    the same command again runs only the rest."""
    import os
    import signal
    import subprocess
    import sys
    import time

    scenario = write_scenario(tmp_path)
    command = [sys.executable, "-m", "planner", "sweep", str(scenario), "--grid", "car.mass_kg=260:400:20",
               "--workers", "2", "--no-plot", "--out", str(tmp_path / "out")]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    table = tmp_path / "out" / "sweep.csv"
    deadline = time.monotonic() + 300.0
    while not (table.exists() and len(table.read_text().splitlines()) >= 3):
        assert process.poll() is None and time.monotonic() < deadline, "the sweep ended before it could be stopped"
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGINT)
    _, errors = process.communicate(timeout=120)
    finished = read_sweep(table)
    assert process.returncode == 1 and "Traceback" not in errors
    assert "sweep stopped" in errors.splitlines()[-1].split("\r")[-1]
    assert 2 <= len(finished) < 8
    rerun = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0 and f"{8 - len(finished)} cases run, {len(finished)} already in" in rerun.stdout
    rows = read_sweep(table)
    assert len(rows) == 8 and rows[: len(finished)] == finished
    assert_plans(rows)
