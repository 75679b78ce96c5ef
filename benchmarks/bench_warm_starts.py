"""What a built solver and a warm start save when a race is solved again for another value
of one of its numbers (a sweep case, a re-plan with a heavier car).

Run by hand from the repository root::

    python benchmarks/bench_warm_starts.py                      # the hilly road
    python benchmarks/bench_warm_starts.py --race survey        # the WSC 2023 survey at 1 km
    python benchmarks/bench_warm_starts.py --key car.drag_area_m2 --share 0.05

The base race is solved once into a :class:`planner.ocp.drive.SolverCache`; then the
changed race (``--key`` times ``1 + --share``) is solved in four ways, each whole
(first guesses, solves, re-simulation, refinement where the check asks for it):

cold
    without the cache: every solver built anew, from the race's own first guesses;
reused solver
    the base's accepted mesh and its built solver, from the base plan's speeds (primal
    only: no previous optimum);
primal warm
    the base's optimum passed as the start, IPOPT's default initialisation (which takes
    the point, pushed off its bounds, and estimates its own multipliers);
primal-dual warm
    the base's optimum with its multipliers and IPOPT's warm-start options
    (:data:`planner.ocp.drive.WARM_START_IPOPT`); ``--mu-init`` tries other barrier starts.

The WSC survey is public data kept outside the project (see ``bench_wsc_survey.py``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.api import Race  # noqa: E402
from planner.ocp import drive  # noqa: E402
from planner.ocp.drive import SolverCache  # noqa: E402
from planner.ocp.parameters import scenario_value  # noqa: E402
from planner.route import load_route  # noqa: E402

ROUTES = Path(__file__).resolve().parents[1] / "routes"


def _race(name: str) -> Race:
    if name == "hilly":
        return Race.from_toml(ROUTES / "hilly_road.toml")
    from bench_wsc_survey import SURVEY, survey_data

    if not SURVEY.is_file():
        raise SystemExit(f"bench_warm_starts: the public WSC 2023 survey {SURVEY} is not present.")
    race = Race.from_dict(survey_data(1000.0))
    return Race(race.scenario, load_route(SURVEY), _data=race._data)


def _timed(race: Race, **options):
    clock = time.perf_counter()
    plan = race.solve(**options)
    summary = plan.summary()
    return time.perf_counter() - clock, summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--race", choices=("hilly", "survey"), default="hilly")
    parser.add_argument("--key", default="car.mass_kg", help="the dotted scenario key changed")
    parser.add_argument("--share", type=float, default=0.01, help="relative change of the key [-]")
    parser.add_argument("--mu-init", type=float, nargs="*", default=[], help="other IPOPT mu_init for the warm start")
    parser.add_argument("--no-refine", action="store_true", help="every solve on its first mesh (the warm start alone)")
    args = parser.parse_args(argv)
    extra = {"refine": False} if args.no_refine else {}
    race = _race(args.race)
    value = scenario_value(race.scenario, args.key)
    changed = race.with_changes({args.key: value * (1.0 + args.share)})

    def with_cache():
        cache = SolverCache()
        seconds, summary = _timed(race, solvers=cache, **extra)
        return cache, seconds, summary

    rows = []
    _, base_s, base = with_cache()
    rows.append(("base (cold, filling the cache)", base_s, base))
    rows.append(("cold", *_timed(changed, **extra)))
    saved_optimum, saved_options = SolverCache.optimum, dict(drive.WARM_START_IPOPT)
    try:
        SolverCache.optimum = lambda self, mesh: None
        cache, _, _ = with_cache()
        rows.append(("reused solver", *_timed(changed, solvers=cache, **extra)))
        SolverCache.optimum = saved_optimum
        drive.WARM_START_IPOPT.clear()
        cache, _, _ = with_cache()
        rows.append(("primal warm", *_timed(changed, solvers=cache, **extra)))
        for mu in [saved_options["ipopt.mu_init"]] + list(args.mu_init):
            drive.WARM_START_IPOPT.clear()
            drive.WARM_START_IPOPT.update(saved_options, **{"ipopt.mu_init": mu})
            cache, _, _ = with_cache()
            rows.append((f"primal-dual warm, mu_init {mu:g}", *_timed(changed, solvers=cache, **extra)))
            # a second case on the same cache: its warm solver is built already
            again = race.with_changes({args.key: value * (1.0 - args.share)})
            rows.append(("  next case, same cache", *_timed(again, solvers=cache, **extra)))
    finally:
        SolverCache.optimum = saved_optimum
        drive.WARM_START_IPOPT.clear()
        drive.WARM_START_IPOPT.update(saved_options)
    print(f"{args.race}: {args.key} {value:g} -> {value * (1 + args.share):g}; {base['nodes']} nodes in the base plan\n")
    print("| solve | wall [s] | IPOPT iterations | solves | nodes | arrival [s] |\n|---|---:|---:|---:|---:|---:|")
    for name, seconds, summary in rows:
        print(
            f"| {name} | {seconds:.2f} | {summary['iterations']} | {len(summary['attempts'])} | {summary['nodes']} "
            f"| {summary['total_time_s']:.6f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
