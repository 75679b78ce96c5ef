"""IPOPT's options measured on the planner's own problems, not guessed.

Run by hand from the repository root::

    python benchmarks/bench_ipopt_options.py             # the hilly road, the WSC survey, the WSC in days
    python benchmarks/bench_ipopt_options.py --repeats 3 --races "hilly road"

Each variant changes some of the planner's IPOPT options (``planner.ocp.program.ipopt_options``)
for the whole solve, refinement rounds included; the variants are run in turn, ``--repeats``
times, and the best wall time of each is printed with its IPOPT iterations and its arrival
against the planner's own options'.  A variant whose arrival moves by more than 1e-4 of the
planner's would change plans and is marked so.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import planner  # noqa: E402
from planner.ocp import drive  # noqa: E402
from planner.route import load_route  # noqa: E402

#: The variants: a name and the IPOPT options it sets over the planner's.
VARIANTS = {
    "planner's options (adaptive barrier, never the monotone mode)": {},
    "adaptive barrier, IPOPT's default globalization (monotone fallback)": {"ipopt.adaptive_mu_globalization": "obj-constr-filter"},
    "adaptive barrier, KKT-error globalization": {"ipopt.adaptive_mu_globalization": "kkt-error"},
    "monotone barrier": {"ipopt.mu_strategy": "monotone"},
    "adaptive barrier, probing oracle": {"ipopt.mu_oracle": "probing"},
    "no MUMPS scaling or permutation": {"ipopt.mumps_scaling": 0, "ipopt.mumps_permuting_scaling": 0},
    "no second-order corrections": {"ipopt.max_soc": 0},
    "MUMPS pivot tolerance 1e-4": {"ipopt.mumps_pivtol": 1e-4},
}


def races(root: Path) -> dict:
    """name -> (scenario, route or None, solve options) of the benchmark's races."""
    out = {"hilly road": (planner.load_scenario(root / "routes" / "hilly_road.toml"), None, {})}
    import bench_wsc_survey

    if bench_wsc_survey.SURVEY.is_file():
        out["WSC survey, 1 km"] = (bench_wsc_survey.survey_scenario(1000.0), load_route(bench_wsc_survey.SURVEY), {"step_m": 1000.0})
    out["WSC in days (routes/wsc.toml)"] = (planner.load_scenario(root / "routes" / "wsc.toml"), None, {})
    return out


def solve_with(overrides: dict, scenario, route, options: dict):
    """One solve with ``overrides`` over the planner's IPOPT options: (wall [s], plan)."""
    original = drive.ipopt_options

    def changed(*args, **kwargs):
        chosen = original(*args, **kwargs)
        chosen.update(overrides)
        return chosen

    drive.ipopt_options = changed
    try:
        start = time.perf_counter()
        plan = planner.solve(scenario, route, quiet=True, **options)
        return time.perf_counter() - start, plan
    finally:
        drive.ipopt_options = original


def main(argv=None) -> int:
    """Run every variant on every race and print one table per race."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2, help="runs of each variant, the best kept")
    parser.add_argument("--races", nargs="*", help="only these races, by name")
    args = parser.parse_args(argv)
    root = Path(__file__).resolve().parents[1]
    for race, (scenario, route, options) in races(root).items():
        if args.races and race not in args.races:
            continue
        best = {}
        for _ in range(args.repeats):
            for name, overrides in VARIANTS.items():
                try:
                    wall, plan = solve_with(overrides, scenario, route, options)
                except planner.PlannerError as error:
                    best.setdefault(name, (float("inf"), None, str(error)))
                    continue
                if name not in best or wall < best[name][0]:
                    best[name] = (wall, plan, "")
        reference = best[next(iter(VARIANTS))][1]
        print(f"\n{race}\n\n| variant | best wall [s] | IPOPT iterations | refinements | arrival against the planner's options |")
        print("|---|---:|---:|---:|---|")
        for name, (wall, plan, failure) in best.items():
            if plan is None:
                print(f"| {name} | - | - | - | no plan: {failure} |")
                continue
            summary, change = plan.summary(), (plan.total_time_s - reference.total_time_s) / reference.total_time_s
            moved = " (changes the plan)" if abs(change) > 1e-4 else ""
            print(f"| {name} | {wall:.2f} | {summary['iterations']} | {summary['mesh_refinements']} | {change:+.1e}{moved} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
