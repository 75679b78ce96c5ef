"""Where the time goes when the whole WSC 2023 survey is planned in one stretch.

Run by hand from the repository root::

    python benchmarks/bench_wsc_survey.py                 # 1 km steps
    python benchmarks/bench_wsc_survey.py --step-m 2000

The route is the public Bridgestone World Solar Challenge 2023 survey, Darwin to Adelaide
(``../shared/routes/wsc2023_baseroute_lat_lon_elev.csv``, from the blueskysolarracing
gen12_strategy repository; see that folder's README).  It is public data kept outside the
project and is read where it lies; the benchmark exits with code 2 when it is absent.

The race: one driving stretch (no driving window, no control stops) from
2023-10-22T08:30+09:30 under a clear sky (pvlib, horizontal array of 4 m^2 at 24 %), a
Challenger-class car (300 kg, c_D A_D 0.1 m^2, 5 kW motor, the planner's defaults
otherwise), a 5 kWh battery from full to empty, a standing start and a free finish.

The wall time is split into phases by :mod:`breakdown` (the planner's steps, IPOPT's
function evaluations, its linear solver and the rest of it), with the import of the
package and the whole process's wall time.  ``--evaluation`` chooses how the NLP's
interval functions are evaluated (``SOLAR_PLANNER_COMPILED``: ``auto``, ``always`` or
``off``); ``--cold`` starts from an empty cache of compiled functions and reports the
compiles' own wall time.
"""

from __future__ import annotations

import time

_START = time.perf_counter()

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import planner  # noqa: E402
from planner.route import load_route  # noqa: E402

IMPORT_S = time.perf_counter() - _START

import breakdown  # noqa: E402

#: The survey, located as the tests locate it (the repository is a sibling of shared/).
SURVEY = Path(__file__).resolve().parents[2] / "shared" / "routes" / "wsc2023_baseroute_lat_lon_elev.csv"
#: Target of the whole process [s].
TARGET_S = 2.0


def survey_scenario(step_m: float, constant_sun_w: float | None = None):
    """The benchmark race (module docstring); the route is passed to solve separately.

    ``constant_sun_w`` [W] replaces the clear sky by a constant sun, for comparison.
    """
    return planner.scenario_from_dict(survey_data(step_m, constant_sun_w))


def survey_data(step_m: float, constant_sun_w: float | None = None) -> dict:
    """The benchmark race's scenario as a dict of sections (:func:`survey_scenario`)."""
    sun = {"model": "clear-sky", "array_area_m2": 4.0, "array_efficiency": 0.24}
    if constant_sun_w is not None:
        sun = {"model": "constant", "power_w": constant_sun_w}
    return (
        {
            "route": {"builtin": "flat_track", "step_m": step_m},  # replaced by the survey
            "car": {"mass_kg": 300.0, "drag_area_m2": 0.1, "mu1": 0.004, "drive_efficiency": 0.90, "max_drive_power_w": 5000.0},
            "battery": {"capacity_wh": 5000.0, "initial_soc": 1.0, "min_soc": 0.0, "final_soc": 0.0},
            "solar": sun,
            "race": {"start": "2023-10-22T08:30:00+09:30", "initial_speed_kph": 0.0, "final_speed_kph": "free"},
        }
    )


def main(argv=None) -> int:
    """Run the benchmark once and print the phase table and the result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step-m", type=float, default=1000.0, help="collocation step [m]")
    parser.add_argument("--survey", type=Path, default=SURVEY, help="the WSC 2023 survey CSV")
    parser.add_argument(
        "--constant-sun-w", type=float, default=None, help="a constant sun [W] instead of the clear sky (comparison)"
    )
    parser.add_argument("--evaluation", choices=("auto", "always", "off"), default="auto", help="SOLAR_PLANNER_COMPILED")
    parser.add_argument("--cold", action="store_true", help="an empty cache of compiled functions")
    args = parser.parse_args(argv)
    if not args.survey.is_file():
        print(f"bench_wsc_survey: the public WSC 2023 survey {args.survey} is not present.", file=sys.stderr)
        return 2
    _, compile_log = breakdown.set_evaluation(args.evaluation, args.cold)

    clock, rounds = breakdown.PhaseClock(), []
    start, cpu_start = breakdown.now()
    route = clock.run("route load", load_route, args.survey)
    scenario = survey_scenario(args.step_m, args.constant_sun_w)
    saved = breakdown.instrument(clock, rounds)
    solve_start = time.perf_counter()
    try:
        plan = planner.solve(scenario, route, quiet=True, step_m=args.step_m)
    except planner.PlannerError as error:
        print(f"bench_wsc_survey: no plan: {error}", file=sys.stderr)
        return 1
    finally:
        breakdown.restore(saved)
    total, cpu_total = breakdown.now()
    total, cpu_total = total - start, cpu_total - cpu_start
    inner = [p for p in breakdown.PHASES if p not in ("route load", "other")]
    clock.seconds["other"] = (time.perf_counter() - solve_start) - sum(clock.seconds[p] for p in inner)
    clock.cpu_seconds["other"] = cpu_total - clock.cpu_seconds["route load"] - sum(clock.cpu_seconds[p] for p in inner)
    process_s = breakdown.process_age_s()

    summary = plan.summary()
    check = summary.get("resimulation", {})
    print(
        f"WSC 2023 survey: {route.length_m / 1000:,.1f} km, {route.distance_m.size:,} route points; "
        f"step {args.step_m:g} m; "
        f"{'clear sky' if args.constant_sun_w is None else f'constant {args.constant_sun_w:g} W sun'} "
        f"from 2023-10-22 08:30 +09:30, one stretch; evaluation {summary.get('evaluation', '?')} "
        f"({'empty cache' if args.cold else 'cache as found'}).\n"
    )
    print("| phase | wall time [s] | share | CPU time [s] |\n|---|---:|---:|---:|")
    print(f"| import | {IMPORT_S:.2f} | | |")
    for phase in breakdown.PHASES:
        print(
            f"| {phase} | {clock.seconds[phase]:.2f} | {clock.seconds[phase] / total:.0%} "
            f"| {clock.cpu_seconds[phase]:.2f} |"
        )
    verdict = "met" if process_s <= TARGET_S else "NOT met"
    print(f"| **from the start of the solve** | **{total:.2f}** | | {cpu_total:.2f} |")
    print(f"| **whole process** | **{process_s:.2f}** | target {TARGET_S:g} s: {verdict} | |\n")
    print(
        "| IPOPT round | variables | iterations | wall [s] | NLP evaluations [s] | linear solver [s] | status |\n"
        "|---:|---:|---:|---:|---:|---:|---|"
    )
    for index, r in enumerate(rounds):
        print(
            f"| {index} | {r['variables']:,} | {r['iterations']} | {r['wall_s']:.2f} | {r['evaluations_s']:.2f} "
            f"| {r['linear_solver_s']:.2f} | {r['status']} |"
        )
    print("\n" + "\n".join(breakdown.breakdown_lines(clock, rounds, compile_log)))
    print(
        f"\nResult: {plan.total_time_s / 3600:.3f} h ({plan.total_time_s!r} s), {plan.average_speed_kph:.2f} km/h average, "
        f"final SOC {plan.final_soc:.4f}; {summary['nodes']:,} nodes after {summary.get('mesh_refinements', 0)} "
        f"refinement(s), {summary.get('iterations', 0)} IPOPT iterations in all, first guess "
        f"{summary.get('first_guess', '?')}.\n"
        f"Re-simulation: time {check.get('resimulation_time_error', float('nan')):.1e}, "
        f"energy {check.get('resimulation_energy_error', float('nan')):.1e} (of "
        f"{check.get('energy_throughput_wh', float('nan')):,.0f} Wh throughput); lowest re-simulated SOC "
        f"{check.get('min_resimulated_soc', float('nan')):.4f}."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
