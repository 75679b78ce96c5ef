"""Re-planning the rest of the World Solar Challenge from half-way, cold and warm-started.

Solves ``routes/wsc.toml`` once, then re-plans from the plan's node nearest half the route
in two states: the plan's own there (distance, SOC, clock, speed: the principle of
optimality says the arrival must not move), and a perturbed one, the realistic race-day
case (the battery ``--soc-drop`` lower, the clock ``--late-min`` later than planned).
Each state is re-planned cold (from the first guesses), warm from the plan in the process
(``Race.replan(previous=plan)``) and warm from the plan's folder (``--from``), and the
script prints the re-plans' wall times (without writing their folders), where they went,
the IPOPT iterations and the arrivals.

    python benchmarks/bench_replan.py [--scenario routes/wsc.toml] [--share 0.5]

Where the time goes (seconds of wall time inside each stage; "other" is the rest):
``tables`` the whole route's sun and wind (built once a process for a race, so the first
re-plan pays them), ``cruise`` the fastest cruise of the cold first guess, ``guess`` the
guesses laid on a mesh, ``nlp`` laying the NLP, ``build`` CasADi's solver construction
(derivatives and their sparsity), ``ipopt`` the solves, ``check`` the independent
re-simulation, ``output`` writing the plan's folder (profile, summary, sheet; no plot).
"""

from __future__ import annotations

import argparse
import datetime as dt
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import casadi
import numpy as np

from planner import Race, api, replan
from planner.ocp import drive

ROOT = Path(__file__).resolve().parents[1]


class StageClock:
    """Wall time spent inside named functions, patched on their modules while measuring."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self._patches = []

    def wrap(self, owner, name: str, stage: str) -> None:
        original = getattr(owner, name)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[stage] += time.perf_counter() - start

        self._patches.append((owner, name, original))
        setattr(owner, name, timed)

    def restore(self) -> None:
        for owner, name, original in reversed(self._patches):
            setattr(owner, name, original)
        self._patches.clear()


def measured(run):
    """Run ``run()`` with the stages timed: (its result, wall time [s], seconds by stage)."""
    stages = StageClock()
    stages.wrap(replan.MidRaceStart, "models", "tables")
    stages.wrap(api, "fastest_cruise", "cruise")
    stages.wrap(drive, "fastest_cruise", "cruise")
    stages.wrap(drive, "guess_phases", "guess")
    stages.wrap(drive, "build_race_nlp", "nlp")
    stages.wrap(casadi, "nlpsol", "build")
    stages.wrap(drive, "run_solver", "ipopt")
    stages.wrap(drive, "_plans", "check")
    start = time.perf_counter()
    try:
        result = run()
    finally:
        stages.restore()
    return result, time.perf_counter() - start, dict(stages.seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "routes" / "wsc.toml"))
    parser.add_argument("--share", type=float, default=0.5, help="where to re-plan from, as a share of the route")
    parser.add_argument("--soc-drop", type=float, default=0.02, help="the perturbed state's battery below the plan's [-]")
    parser.add_argument("--late-min", type=float, default=10.0, help="the perturbed state's clock behind the plan's [min]")
    args = parser.parse_args()
    race = Race.from_toml(args.scenario)
    clock = time.perf_counter()
    plan = race.solve()
    print(f"solve: {time.perf_counter() - clock:.2f} s wall, {plan.summary()['iterations']} iterations, "
          f"arrival {plan.time_s[-1] / 3600.0:.4f} h, {plan.distance_m.size} nodes")
    moving = np.flatnonzero(plan.speed_mps > 0.0)
    k = int(moving[np.argmin(np.abs(plan.distance_m[moving] - args.share * race.route.length_m))])
    own = dict(
        at_km=float(plan.distance_m[k]) / 1000.0,
        soc=float(plan.soc[k]),
        clock=race.scenario.race.start + dt.timedelta(seconds=float(plan.time_s[k])),
        speed_kph=float(plan.speed_mps[k]) * 3.6,
    )
    perturbed = dict(own, soc=own["soc"] - args.soc_drop, clock=own["clock"] + dt.timedelta(minutes=args.late_min))
    remaining = float(plan.time_s[-1] - plan.time_s[k])
    folder = Path(tempfile.mkdtemp(prefix="bench-replan-"))
    plan.write(folder / "plan", plot=False)
    stage_names = ("tables", "cruise", "guess", "nlp", "build", "ipopt", "check", "output")
    print(f"from km {own['at_km']:.1f}, SOC {own['soc']:.3f}, {own['clock'].isoformat()}, {own['speed_kph']:.1f} km/h; "
          f"perturbed: SOC {args.soc_drop:.3f} lower, {args.late_min:g} min late")
    print("state      start   re-plan [s] iterations nodes orderings refinements layout  arrival vs plan  "
          + " ".join(f"{name:>6}" for name in stage_names) + "  other")
    for state_name, at in (("plan's", own), ("perturbed", perturbed)):
        arrivals = {}
        for name, previous in (("cold", None), ("warm", plan), ("folder", folder / "plan")):
            def run():
                rest = race.replan(previous=previous, **at)
                start = time.perf_counter()
                rest.write(folder / f"rest-{name}", plot=False)
                return rest, time.perf_counter() - start

            (rest, writing), wall, stages = measured(run)
            wall -= writing  # the re-plan itself; its folder's writing is the output column
            stages["output"] = writing
            summary = rest.summary()
            arrivals[name] = float(rest.time_s[-1])
            deviation = (float(rest.time_s[-1]) - float(plan.time_s[-1])) / remaining
            other = wall - sum(stages.get(stage, 0.0) for stage in stage_names[:-1])
            layout = "yes" if summary["replan"]["previous_layout"] == "used" else "no"
            print(f"{state_name:<10} {name:<7} {wall:11.2f} {summary['iterations']:10d} {rest.distance_m.size:5d} "
                  f"{summary.get('ordering_iterations', 1):9d} {summary['mesh_refinements']:11d} {layout:>6} {deviation:+16.2e}  "
                  + " ".join(f"{stages.get(stage, 0.0):6.2f}" for stage in stage_names) + f" {other:6.2f}")
        spread = max(arrivals.values()) - min(arrivals.values())
        print(f"{state_name}: warm and cold arrivals within {spread:.2f} s ({spread / remaining:.1e} of the remaining time)")


if __name__ == "__main__":
    main()
