"""Re-planning the rest of the World Solar Challenge from half-way, cold and warm-started.

Solves ``routes/wsc.toml`` once, then re-plans from the plan's node nearest half the route
with the plan's state there (distance, SOC, clock, speed): once from the first guesses
(cold) and once warm-started from the plan (``--from``), and prints the wall times, the
IPOPT iterations and the arrivals against the plan's.

    python benchmarks/bench_replan.py [--scenario routes/wsc.toml] [--share 0.5]
"""

from __future__ import annotations

import argparse
import datetime as dt
import time
from pathlib import Path

import numpy as np

from planner import Race

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "routes" / "wsc.toml"))
    parser.add_argument("--share", type=float, default=0.5, help="where to re-plan from, as a share of the route")
    args = parser.parse_args()
    race = Race.from_toml(args.scenario)
    clock = time.perf_counter()
    plan = race.solve()
    print(f"solve: {time.perf_counter() - clock:.2f} s wall, {plan.summary()['iterations']} iterations, "
          f"arrival {plan.time_s[-1] / 3600.0:.4f} h, {plan.distance_m.size} nodes")
    moving = np.flatnonzero(plan.speed_mps > 0.0)
    k = int(moving[np.argmin(np.abs(plan.distance_m[moving] - args.share * race.route.length_m))])
    at = dict(
        at_km=float(plan.distance_m[k]) / 1000.0,
        soc=float(plan.soc[k]),
        clock=race.scenario.race.start + dt.timedelta(seconds=float(plan.time_s[k])),
        speed_kph=float(plan.speed_mps[k]) * 3.6,
    )
    remaining = float(plan.time_s[-1] - plan.time_s[k])
    print(f"from km {at['at_km']:.1f}, SOC {at['soc']:.3f}, {at['clock'].isoformat()}, {at['speed_kph']:.1f} km/h")
    for name, previous in (("cold", None), ("warm", plan)):
        clock = time.perf_counter()
        rest = race.replan(previous=previous, **at)
        wall = time.perf_counter() - clock
        summary = rest.summary()
        deviation = (float(rest.time_s[-1]) - float(plan.time_s[-1])) / remaining
        print(f"{name}: {wall:.2f} s wall, {summary['solve_time_s']:.2f} s solving, {summary['iterations']} iterations, "
              f"{rest.distance_m.size} nodes, {summary.get('ordering_iterations', 1)} orderings, "
              f"{summary['mesh_refinements']} refinements, arrival {deviation:+.2e} of the remaining time")


if __name__ == "__main__":
    main()
