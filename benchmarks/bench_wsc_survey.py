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

    try:
        plan, route, run = breakdown.timed_solve(load_route, args.survey, survey_scenario(args.step_m, args.constant_sun_w), args.step_m)
    except planner.PlannerError as error:
        print(f"bench_wsc_survey: no plan: {error}", file=sys.stderr)
        return 1
    summary = plan.summary()
    print(
        f"WSC 2023 survey: {route.length_m / 1000:,.1f} km, {route.distance_m.size:,} route points; "
        f"step {args.step_m:g} m; "
        f"{'clear sky' if args.constant_sun_w is None else f'constant {args.constant_sun_w:g} W sun'} "
        f"from 2023-10-22 08:30 +09:30, one stretch; evaluation {summary.get('evaluation', '?')} "
        f"({'empty cache' if args.cold else 'cache as found'}).\n"
    )
    print(breakdown.report(plan, run, IMPORT_S, TARGET_S, compile_log))
    return 0


if __name__ == "__main__":
    sys.exit(main())
