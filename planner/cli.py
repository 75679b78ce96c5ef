"""The command line: ``planner solve``, ``planner replan``, ``planner compare``, ``planner rates``,
``planner sweep``, ``planner check``, ``planner routes`` (INTERFACE.md).

Exit codes: 0 a plan was written; 1 no plan (infeasible, the solver failed, or its files
could not be written); 2 bad input.  Every error is one sentence on standard error,
never a traceback.  ``solve`` checks everything it can before the solve starts: the
scenario, the route, the scenario on the route, and the output folder.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import re
import sys
from pathlib import Path

from .api import SolveOptions, load_route_for, replan, solve
from .compare import compare, comparison_files
from .errors import InputError, PlannerError
from .ocp.sensitivity import rates_table
from .output import check_output_folder, write_output_set
from .preflight import check_on_route, estimate_resources, warnings_on_route
from .progress import ProgressReporter
from .replan import CarState, check_state, read_previous_plan
from .route import list_builtin_routes
from .scenario import describe_scenario, load_scenario
from .sweep import run_sweep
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
    _plan_output_arguments(solve)
    replan = commands.add_parser("replan", help="plan the rest of a race from where the car is")
    replan.add_argument("scenario", type=Path)
    replan.add_argument("--at-km", type=float, required=True, help="the car's distance from the route's start [km]")
    replan.add_argument("--soc", type=float, required=True, help="its state of charge [0..1]")
    replan.add_argument("--clock", required=True, help="the local time there, ISO 8601 with UTC offset")
    replan.add_argument("--speed-kph", type=float, default=None, help="its speed [km/h] (free when not given)")
    replan.add_argument("--served-min", type=float, default=None, help="minutes already served at the control stop the car is at")
    replan.add_argument("--from", dest="previous", type=Path, default=None, help="a previous plan's folder, to start from")
    replan.add_argument("--out", type=Path, required=True, help="output folder (created if needed)")
    replan.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    _plan_output_arguments(replan)
    compare = commands.add_parser("compare", help="compare telemetry with a plan, and re-plan from its last row")
    compare.add_argument("plan_dir", type=Path, help="a plan's folder (profile.csv, summary.json)")
    compare.add_argument("telemetry", type=Path, help="telemetry CSV: distance, time, speed, soc")
    compare.add_argument("--out", type=Path, required=True, help="output folder (created if needed)")
    compare.add_argument("--scenario", type=Path, default=None, help="the race's scenario (default: the plan's own)")
    compare.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    compare.add_argument("--no-plot", action="store_true", help="do not write compare.png")
    compare_noise = compare.add_mutually_exclusive_group()
    compare_noise.add_argument("--quiet", action="store_true", help="no progress on standard error")
    compare_noise.add_argument("--verbose", action="store_true", help="IPOPT's own log too")
    check = commands.add_parser("check", help="validate a scenario and print what was understood")
    check.add_argument("scenario", type=Path)
    check.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    commands.add_parser("routes", help="list the built-in routes")
    rates = commands.add_parser("rates", help="plan a race and print its exchange rates (seconds per unit and per 1 %%)")
    rates.add_argument("scenario", type=Path)
    rates.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    _sweep_parser(commands)
    return parser


def _plan_output_arguments(command) -> None:
    """The options every command that writes a plan takes."""
    command.add_argument("--no-plot", action="store_true", help="do not write profile.png")
    command.add_argument("--sheet-km", type=float, default=5.0, help="segment length of the driver's sheet [km]")
    noise = command.add_mutually_exclusive_group()
    noise.add_argument("--quiet", action="store_true", help="no progress on standard error")
    noise.add_argument("--verbose", action="store_true", help="IPOPT's own log too")


def _sweep_parser(commands) -> None:
    sweep = commands.add_parser("sweep", help="many plans: grids of keys and weather members; writes sweep.csv")
    sweep.add_argument("scenario", type=Path)
    sweep.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...|KEY=START:STOP:STEP")
    sweep.add_argument("--members", action="store_true", help="one case per member of the weather file, and the mean")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler, tcp://HOST:PORT (default: local processes)")
    sweep.add_argument("--workers", type=int, help="local processes (default: the machine's cores)")
    sweep.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    sweep.add_argument("--no-plot", action="store_true", help="do not write sweep.png")
    sweep.add_argument("--out", type=Path, required=True, help="output folder (created if needed)")


def _command_sweep(args) -> int:
    if not args.grid and not args.members:
        raise InputError("planner sweep needs at least one --grid KEY=... or --members.")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: give at least 1 process.")
    check_output_folder(args.out)
    try:
        result = run_sweep(args.scenario, args.grid, args.out, members=args.members, scheduler=args.scheduler,
                           workers=args.workers, overrides=args.overrides, plot=not args.no_plot)
    except KeyboardInterrupt:
        print(f"planner: sweep stopped; {args.out / 'sweep.csv'} keeps the cases that finished; "
              "run the same command again to resume.", file=sys.stderr)
        return 1
    print(f"{len(result['ran'])} cases run, {result['skipped']} already in {args.out / 'sweep.csv'}; wrote {args.out}")
    return 0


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
    _sheet_km(args)
    for sentence in warnings_on_route(scenario, route):
        _warn(sentence)
    if not args.quiet:
        print(f"planning {args.scenario} ...", flush=True)
    plan = solve(scenario, route, options=SolveOptions(quiet=not args.verbose), reporter=_reporter(args))
    return _write_plan(plan, scenario, route, args)


def _write_plan(plan, scenario, route, args) -> int:
    """Write a plan's files and say what was written."""
    plan.summary_extra["scenario_overrides"] = list(args.overrides)
    written = plan.write_set(args.out, plot=not args.no_plot, sheet_km=_sheet_km(args))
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


def _reporter(args):
    """The progress lines on standard error, unless ``--quiet``."""
    return None if args.quiet else ProgressReporter(sys.stderr)


def _sheet_km(args) -> float:
    if not args.sheet_km > 0.0:
        raise InputError(f"--sheet-km {args.sheet_km:g} must be a positive length in km.")
    return args.sheet_km


def _clock_argument(text: str):
    """The ``--clock`` argument as a datetime with its offset (exit 2 when it is not one)."""
    try:
        moment = _dt.datetime.fromisoformat(text)
    except ValueError:
        raise InputError(f"--clock {text!r} is not an ISO 8601 time, such as 2023-10-23T11:30:00+09:30.") from None
    return moment


def _command_replan(args) -> int:
    scenario, route = _load(args)
    check_output_folder(args.out)
    _sheet_km(args)
    state = CarState(
        distance_m=args.at_km * 1000.0,
        soc=args.soc,
        clock=_clock_argument(args.clock),
        speed_mps=None if args.speed_kph is None else args.speed_kph / 3.6,
        served_s=None if args.served_min is None else args.served_min * 60.0,
    )
    previous = None if args.previous is None else read_previous_plan(args.previous)
    check_state(scenario, route, state)
    if not args.quiet:
        print(f"re-planning {args.scenario} from km {args.at_km:g} ...", flush=True)
    plan = replan(scenario, state, route, SolveOptions(quiet=not args.verbose), previous, _reporter(args))
    return _write_plan(plan, scenario, route, args)


def _command_compare(args) -> int:
    check_output_folder(args.out)
    scenario = None if args.scenario is None else load_scenario(args.scenario, args.overrides)
    table, result, _ = compare(args.plan_dir, args.telemetry, scenario, _reporter(args))
    write_output_set(args.out, comparison_files(table, result, plot=not args.no_plot))
    last, rest = result["last"], result["replan"]
    print(
        f"{result['rows']} telemetry rows; at km {fixed(last['distance_m'] / 1000, 1)}: {fixed(last['time_behind_s'], 0)} s behind the plan, "
        f"SOC {fixed(last['soc_deviation'], 3)} against it; "
        + (f"re-planned arrival {fixed(rest['arrival_difference_s'], 0)} s against the plan's" if "arrival_difference_s" in rest else rest["status"])
        + f"; wrote {args.out}"
    )
    return 0


def _command_rates(args) -> int:
    """Solve the race and print its exchange rates as a table (nothing is written)."""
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
        if args.command == "replan":
            return _command_replan(args)
        if args.command == "compare":
            return _command_compare(args)
        if args.command == "sweep":
            return _command_sweep(args)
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
