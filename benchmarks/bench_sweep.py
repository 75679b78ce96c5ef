"""Cases per minute of ``planner sweep``: local processes against a local Dask cluster.

The cases: a 20 km flat road at 500 m steps, a constant 500 W sun, 4 masses x 4 battery
sizes (16 plans).  Both engines get 2 worker processes (spawn); each starts cold (the
workers import CasADi and build their own functions), which is counted.

    python benchmarks/bench_sweep.py [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from planner.sweep import read_sweep, run_sweep

GRIDS = ["car.mass_kg=260:320:20", "battery.capacity_wh=100:400:100"]
SCENARIO = """[route]
file = "route.csv"
step_m = 500
[car]
mass_kg = 300
drag_area_m2 = 0.1
mu1 = 0.004
drive_efficiency = 0.9
max_drive_power_w = 5000
[battery]
capacity_wh = 100
[solar]
model = "constant"
power_w = 500
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        (folder / "route.csv").write_text("distance_m,elevation_m\n0,100\n20000,100\n")
        scenario = folder / "race.toml"
        scenario.write_text(SCENARIO)
        results = {}
        clock = time.perf_counter()
        run_sweep(scenario, GRIDS, folder / "local", workers=args.workers, plot=False, progress_stream=open(os.devnull, "w"))
        results["local processes"] = (time.perf_counter() - clock, read_sweep(folder / "local" / "sweep.csv"))
        from distributed import LocalCluster

        clock = time.perf_counter()
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            run_sweep(scenario, GRIDS, folder / "dask", scheduler=cluster.scheduler_address, plot=False,
                      progress_stream=open(os.devnull, "w"))
        results["Dask LocalCluster"] = (time.perf_counter() - clock, read_sweep(folder / "dask" / "sweep.csv"))
    print(f"| engine | workers | cases | wall [s] | cases per minute | summed solve time [s] |")
    print("|---|---|---|---|---|---|")
    for name, (wall, rows) in results.items():
        solved = sum(float(row["solve_time_s"]) for row in rows)
        plans = sum(row["status"] == "optimal" for row in rows)
        print(f"| {name} | {args.workers} | {plans}/{len(rows)} | {wall:.1f} | {60.0 * len(rows) / wall:.1f} | {solved:.1f} |")


if __name__ == "__main__":
    main()
