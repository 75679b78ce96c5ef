"""Cases per minute of ``planner sweep``: local processes against a local Dask cluster.

The cases (``--race flat``, the default): a 20 km flat road at 500 m steps, a constant 500 W
sun, 4 masses x 4 battery sizes (16 plans).  ``--race hilly``: the built-in hilly road
(``routes/hilly_road.toml``, 60 km at 250 m steps, refined as it needs), 10 masses x 10
battery sizes (100 plans), local processes only unless ``--dask``.  Both engines get 2
worker processes (spawn); each starts cold (the workers import CasADi and build their
own functions), which is counted.

    python benchmarks/bench_sweep.py [--workers 2] [--race flat|hilly] [--dask]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from planner.sweep import read_sweep, run_sweep

GRIDS = ["car.mass_kg=260:320:20", "battery.capacity_wh=100:400:100"]
#: The hilly road's grid: 10 masses x 10 battery sizes around the built-in race's 338 kg, 1 kWh.
HILLY_GRIDS = ["car.mass_kg=293:383:10", "battery.capacity_wh=550:1450:100"]
HILLY_SCENARIO = Path(__file__).resolve().parents[1] / "routes" / "hilly_road.toml"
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
    parser.add_argument("--race", choices=("flat", "hilly"), default="flat")
    parser.add_argument("--dask", action="store_true", help="with --race hilly: the Dask cluster too")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        if args.race == "flat":
            (folder / "route.csv").write_text("distance_m,elevation_m\n0,100\n20000,100\n")
            scenario, grids, dask = folder / "race.toml", GRIDS, True
            scenario.write_text(SCENARIO)
        else:
            scenario, grids, dask = HILLY_SCENARIO, HILLY_GRIDS, args.dask
        results = {}
        clock = time.perf_counter()
        run_sweep(scenario, grids, folder / "local", workers=args.workers, plot=False, progress_stream=open(os.devnull, "w"))
        results["local processes"] = (time.perf_counter() - clock, read_sweep(folder / "local" / "sweep.csv"))
        if dask:
            from distributed import LocalCluster

            clock = time.perf_counter()
            with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
                run_sweep(scenario, grids, folder / "dask", scheduler=cluster.scheduler_address, plot=False,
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
