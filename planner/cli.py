"""The command line: ``planner solve``, ``planner check``, ``planner routes``, ``planner rates`` (INTERFACE.md).

Exit codes: 0 a plan was written; 1 no plan (infeasible, the solver failed, or its files
could not be written); 2 bad input.  Every error is one sentence on standard error,
never a traceback.  ``solve`` checks everything it can before the solve starts: the
scenario, the route, the scenario on the route, and the output folder.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from .api import SolveOptions, load_route_for, solve
from .errors import InputError, PlannerError
from .output import check_output_folder
from .preflight import check_on_route, estimate_resources, warnings_on_route
from .route import list_builtin_routes
from .scenario import describe_scenario, load_scenario
from .text import fixed

#: A message that starts with a file name ("routes/x.toml: ...", "/tmp/r.csv line 4: ...").
_NAMES_A_FILE = re.compile(r"^[^\s:]*(/|\.(toml|csv|gpx|json|png))[^:]*:")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="planner", description="Minimum-time speed profiles for solar-car races.")
    commands = parser.add_subparsers(dest="command", required=True)
    solve = commands.add_parser("solve", help="plan a race and write profile.csv, summary.json, profile.png")
    solve.add_argument("scenario", type=Path)
    solve.add_argument("--out", type=Path, required=True, help="output folder (created if needed)")
    solve.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    solve.add_argument("--no-plot", action="store_true", help="do not write profile.png")
    solve.add_argument("--quiet", action="store_true", help="no solver progress")
    check = commands.add_parser("check", help="validate a scenario and print what was understood")
    check.add_argument("scenario", type=Path)
    check.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    commands.add_parser("routes", help="list the built-in routes")
    rates = commands.add_parser("rates", help="plan a race and print its exchange rates (seconds per unit and per 1 %%)")
    rates.add_argument("scenario", type=Path)
    rates.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    return parser


def _warn(sentence: str) -> None:
    print(f"planner: warning: {sentence}", file=sys.stderr)


def _command_routes() -> int:

    for name, description in list_builtin_routes():
        print(f"{name:24s} {description}")
    return 0


def _load(args):
    """The scenario, its route, and the route checks (exit 2 on bad input)."""

    scenario = load_scenario(args.scenario, args.overrides)
    route = load_route_for(scenario)
    check_on_route(scenario, route)
    return scenario, route


def _command_check(args) -> int:

    scenario, route = _load(args)
    for line in describe_scenario(scenario):
        print(line)
    print(
        f"route: {route.name or route.source}, {fixed(route.length_m / 1000, 3)} km, {route.distance_m.size} points, "
        f"climb {fixed(route.total_climb_m(), 0)} m, max grade {fixed(route.max_abs_grade() * 100, 2)} %, "
        f"{'with' if route.has_coordinates else 'without'} coordinates"
    )
    for line in route.import_report:
        print(f"  import: {line}")
    estimate = estimate_resources(scenario, route)
    print(estimate.text())
    for sentence in warnings_on_route(scenario, route, estimate):
        _warn(sentence)
    return 0


def _command_solve(args) -> int:

    scenario, route = _load(args)
    check_output_folder(args.out)
    for sentence in warnings_on_route(scenario, route):
        _warn(sentence)
    if not args.quiet:
        print(f"planning {args.scenario} ...", flush=True)
    plan = solve(scenario, route, options=SolveOptions(quiet=args.quiet))
    written = plan.write_set(args.out, plot=not args.no_plot)
    summary = plan.summary()
    hours = summary["total_time_s"] / 3600.0
    replaced = f" (replacing an earlier run's {', '.join(written.replaced)})" if written.replaced else ""
    print(
        f"optimal: {fixed(summary['distance_m'] / 1000, 1)} km in {fixed(hours, 3)} h "
        f"({fixed(summary['average_speed_kph'], 1)} km/h average), final SOC {fixed(summary['final_soc'], 3)}, "
        f"{summary.get('iterations', '?')} iterations, {fixed(summary.get('solve_time_s', 0.0), 2)} s; "
        f"wrote {args.out}{replaced}"
    )
    return 0


def _command_rates(args) -> int:
    """Solve the race and print its exchange rates as a table (nothing is written)."""
    from .ocp.sensitivity import rates_table

    scenario, route = _load(args)
    for sentence in warnings_on_route(scenario, route):
        _warn(sentence)
    plan = solve(scenario, route, options=SolveOptions(quiet=True))
    summary = plan.summary()
    rates = summary["exchange_rates"]
    values = {key: float(getattr(getattr(scenario, key.split(".")[0]), key.split(".")[1])) for key in rates}
    goal = "arrival" if "seconds_per_unit" in next(iter(rates.values()), {"seconds_per_unit": 0}) else "distance"
    print(f"{args.scenario}: {goal} {fixed(summary['total_time_s'] / 3600.0, 4)} h, final SOC {fixed(summary['final_soc'], 3)}; "
          f"change of the {goal} per unit and per 1 % of each key, at this optimum:")
    for line in rates_table(rates, values):
        print(line)
    for note in summary.get("exchange_rate_notes", []):
        print(f"note: {note}")
    return 0


def _message(error: PlannerError, args) -> str:
    """The error's sentence; bad input that does not name its file names the scenario."""
    text = str(error)
    scenario = getattr(args, "scenario", None)
    if isinstance(error, InputError) and scenario is not None and not _NAMES_A_FILE.match(text):
        text = f"{scenario}: {text}"
    return text


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "routes":
            return _command_routes()
        if args.command == "check":
            return _command_check(args)
        if args.command == "rates":
            return _command_rates(args)
        return _command_solve(args)
    except PlannerError as error:
        print(f"planner: {_message(error, args)}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print("planner: interrupted; no files were written.", file=sys.stderr)
        return 1
    except MemoryError:
        print(
            "planner: out of memory; `planner check` estimates the memory the scenario needs, "
            "and a larger route.step_m needs less.",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
