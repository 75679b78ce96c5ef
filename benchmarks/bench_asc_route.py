"""The American Solar Challenge 2026 route in one stretch: a hilly real survey's mesh and time.

Run by hand from the repository root::

    python benchmarks/bench_asc_route.py                 # 1 km steps
    python benchmarks/bench_asc_route.py --step-m 2000

The route is stages 1A to 4A of the ASC 2026 route as one team planned it, about 2,485 km
with about 10,600 m of climb (``../shared/routes/asc2026_seg1a-4a.gpx``, from the
WillNHansen/solar-strategy-26 repository; see that folder's README).  It is public data
kept outside the project and is read where it lies; the benchmark exits with code 2 when it
is absent.  Its first two points have no elevation; the importer holds them at the first
given one.

The race is the case measured when the speed issue was filed: 290 kg, ``drag_area_m2 =
0.20``, ``mu1 = 0.005``, ``mu2 = 0``, effective mass ratio 1, drive efficiency 0.97, no
regeneration, 5,180 Wh from full with a 250 Wh floor and finish, 4 m^2 at 20 % under a
clear sky, from 2026-07-13T09:00-05:00 with free start and finish speeds, 104.6 km/h top
speed, air at 1.225 kg m^-3, and a 5 kW motor (the case gave none); one driving stretch (no window, no stops).  The breakdown is
:mod:`breakdown`'s, as for ``bench_wsc_survey.py``.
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

#: The route, located as the tests locate shared data (the repository is a sibling of shared/).
ASC_ROUTE = Path(__file__).resolve().parents[2] / "shared" / "routes" / "asc2026_seg1a-4a.gpx"
#: Target of the whole process [s] (the speed issue's).
TARGET_S = 5.0
#: Battery capacity, floor and finish of the measured case [Wh].
CAPACITY_WH, RESERVE_WH = 5180.0, 250.0
#: The motor's largest power at the wheel [W]: not part of the measured case, which did not
#: bound it; the contract's example motor.
MAX_DRIVE_POWER_W = 5000.0


def asc_data(step_m: float) -> dict:
    """The measured case's scenario as a dict of sections (module docstring)."""
    reserve_soc = RESERVE_WH / CAPACITY_WH
    return {
        "route": {"builtin": "flat_track", "step_m": step_m},  # replaced by the survey
        "car": {
            "mass_kg": 290.0, "drag_area_m2": 0.20, "mu1": 0.005, "mu2_s_per_m": 0.0, "effective_mass_ratio": 1.0,
            "drive_efficiency": 0.97, "max_drive_power_w": MAX_DRIVE_POWER_W, "regen_efficiency": 0.0, "max_regen_force_n": 0.0,
        },
        "battery": {"capacity_wh": CAPACITY_WH, "initial_soc": 1.0, "min_soc": reserve_soc, "final_soc": reserve_soc},
        "solar": {"model": "clear-sky", "array_area_m2": 4.0, "array_efficiency": 0.20},
        "environment": {"air_density_kg_m3": 1.225},
        "race": {
            "start": "2026-07-13T09:00:00-05:00", "initial_speed_kph": "free", "final_speed_kph": "free",
            "max_speed_kph": 104.6,
        },
    }


def main(argv=None) -> int:
    """Run the benchmark once and print the phase table and the result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step-m", type=float, default=1000.0, help="collocation step [m]")
    parser.add_argument("--route", type=Path, default=ASC_ROUTE, help="the ASC 2026 GPX track")
    parser.add_argument("--evaluation", choices=("auto", "always", "off"), default="auto", help="SOLAR_PLANNER_COMPILED")
    parser.add_argument("--cold", action="store_true", help="an empty cache of compiled functions")
    args = parser.parse_args(argv)
    if not args.route.is_file():
        print(f"bench_asc_route: the public ASC 2026 route {args.route} is not present.", file=sys.stderr)
        return 2
    _, compile_log = breakdown.set_evaluation(args.evaluation, args.cold)
    try:
        plan, route, run = breakdown.timed_solve(load_route, args.route, planner.scenario_from_dict(asc_data(args.step_m)), args.step_m)
    except planner.PlannerError as error:
        print(f"bench_asc_route: no plan: {error}", file=sys.stderr)
        return 1
    climb_m = float(sum(max(dz, 0.0) for dz in route.elevation_m[1:] - route.elevation_m[:-1]))
    print(
        f"ASC 2026 route (stages 1A-4A): {route.length_m / 1000:,.1f} km, {route.distance_m.size:,} route points, "
        f"{climb_m:,.0f} m of climb between them; step {args.step_m:g} m; clear sky from 2026-07-13 09:00 -05:00, "
        f"one stretch; evaluation {plan.summary().get('evaluation', '?')} "
        f"({'empty cache' if args.cold else 'cache as found'}).\n"
    )
    print(breakdown.report(plan, run, IMPORT_S, TARGET_S, compile_log))
    return 0


if __name__ == "__main__":
    sys.exit(main())
