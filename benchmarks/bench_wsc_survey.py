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

The wall time is split into phases by timing the planner's own steps as ``solve`` calls
them (the core's functions, looked up where the driver calls them, and ``casadi.nlpsol``
are wrapped for the run; no planner file is changed).  Nested calls count for the
innermost phase only:

route load
    ``planner.route.load_route`` (read, clean, resample, smooth, headings)
solar model
    ``planner.api.models_for``: the clear-sky grid (pvlib) and its splines
guess
    the first guesses (cruise-speed search, the dynamic-programming guess where it
    applies) and each start's phase guesses (``first_guess``, ``guess_phases``)
NLP build
    ``build_race_nlp`` (the CasADi expression graph) and ``casadi.nlpsol`` (the solver)
IPOPT
    the solver calls; their iterations, and the share IPOPT reports for evaluating the
    NLP functions (``t_wall_nlp_*``)
verification
    the re-simulation of every phase after every round (``check_race``)
plan and mesh
    ``phase_plans``, ``phases_of``, ``refined_phases``, ``assemble``
other
    the rest of ``solve`` (scales, bookkeeping)
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import casadi

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import planner  # noqa: E402
from planner import api as _api  # noqa: E402  (instrumented, not called)
from planner.ocp import drive as _drive  # noqa: E402  (instrumented, not called)
from planner.route import load_route  # noqa: E402
#: The survey, located as the tests locate it (the repository is a sibling of shared/).
SURVEY = Path(__file__).resolve().parents[2] / "shared" / "routes" / "wsc2023_baseroute_lat_lon_elev.csv"
#: Target of the whole run [s].
TARGET_S = 10.0

#: (module, name) of each timed step, as the module that calls it sees it, and its phase.
PHASE_OF = {
    (_api, "models_for"): "solar model",
    (_drive, "first_guess"): "guess",
    (_drive, "guess_phases"): "guess",
    (_drive, "build_race_nlp"): "NLP build",
    (_drive, "phase_plans"): "plan and mesh",
    (_drive, "phases_of"): "plan and mesh",
    (_drive, "refined_phases"): "plan and mesh",
    (_drive, "assemble"): "plan and mesh",
    (_drive.checks, "check_race"): "verification",
}
PHASES = ("route load", "solar model", "guess", "NLP build", "IPOPT", "verification", "plan and mesh", "other")


def _now() -> tuple[float, float]:
    """(wall clock, CPU time of this process) [s]."""
    return time.perf_counter(), time.process_time()


class PhaseClock:
    """Exclusive wall and CPU time per phase: a nested call's time counts for its own phase only.

    CPU time is shown too because on a busy machine the wall time overstates the work.
    """

    def __init__(self):
        self.seconds = dict.fromkeys(PHASES, 0.0)
        self.cpu_seconds = dict.fromkeys(PHASES, 0.0)
        self._stack: list[list] = []  # [phase, start (wall, cpu), nested (wall, cpu)]

    def run(self, phase: str, function, *args, **kwargs):
        """Call ``function`` and charge its time, less nested phases', to ``phase``."""
        self._stack.append([phase, _now(), [0.0, 0.0]])
        try:
            return function(*args, **kwargs)
        finally:
            _, start, nested = self._stack.pop()
            now = _now()
            wall, cpu = now[0] - start[0], now[1] - start[1]
            self.seconds[phase] += wall - nested[0]
            self.cpu_seconds[phase] += cpu - nested[1]
            if self._stack:
                self._stack[-1][2][0] += wall
                self._stack[-1][2][1] += cpu

    def wrap(self, phase: str, function):
        """``function`` timed as ``phase``."""

        @functools.wraps(function)
        def timed(*args, **kwargs):
            return self.run(phase, function, *args, **kwargs)

        return timed


class TimedSolver:
    """A CasADi nlpsol whose calls are timed as IPOPT and whose statistics are kept."""

    def __init__(self, solver, clock: PhaseClock, rounds: list):
        self._solver, self._clock, self._rounds = solver, clock, rounds

    def __call__(self, **arguments):
        start = time.perf_counter()
        result = self._clock.run("IPOPT", self._solver, **arguments)
        stats = self._solver.stats()
        evaluations = {k[len("t_wall_"):]: float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_")}
        self._rounds.append(
            {
                "variables": int(self._solver.size1_in("x0")),
                "iterations": int(stats.get("iter_count", 0)),
                "wall_s": time.perf_counter() - start,
                "evaluations_s": sum(evaluations.values()),
                "by_function_s": evaluations,
                "status": stats.get("return_status", "?"),
            }
        )
        return result

    def stats(self):
        return self._solver.stats()


def instrument(clock: PhaseClock, rounds: list) -> list:
    """Wrap the planner's steps and casadi.nlpsol; returns what to restore afterwards."""
    saved = [(module, name, getattr(module, name)) for module, name in PHASE_OF]
    for (module, name), phase in PHASE_OF.items():
        setattr(module, name, clock.wrap(phase, getattr(module, name)))
    build = casadi.nlpsol
    saved.append((casadi, "nlpsol", build))

    def timed_nlpsol(*args, **kwargs):
        solver = clock.run("NLP build", build, *args, **kwargs)
        return TimedSolver(solver, clock, rounds)

    casadi.nlpsol = timed_nlpsol
    return saved


def restore(saved: list) -> None:
    for owner, name, original in saved:
        setattr(owner, name, original)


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
    args = parser.parse_args(argv)
    if not args.survey.is_file():
        print(f"bench_wsc_survey: the public WSC 2023 survey {args.survey} is not present.", file=sys.stderr)
        return 2

    clock, rounds = PhaseClock(), []
    start, cpu_start = _now()
    route = clock.run("route load", load_route, args.survey)
    scenario = survey_scenario(args.step_m, args.constant_sun_w)
    saved = instrument(clock, rounds)
    solve_start = time.perf_counter()
    try:
        plan = planner.solve(scenario, route, quiet=True, step_m=args.step_m)
    except planner.PlannerError as error:
        print(f"bench_wsc_survey: no plan: {error}", file=sys.stderr)
        return 1
    finally:
        restore(saved)
    total, cpu_total = _now()
    total, cpu_total = total - start, cpu_total - cpu_start
    inner = [p for p in PHASES if p not in ("route load", "other")]
    clock.seconds["other"] = (time.perf_counter() - solve_start) - sum(clock.seconds[p] for p in inner)
    clock.cpu_seconds["other"] = cpu_total - clock.cpu_seconds["route load"] - sum(clock.cpu_seconds[p] for p in inner)

    summary = plan.summary()
    check = summary.get("resimulation", {})
    print(
        f"WSC 2023 survey: {route.length_m / 1000:,.1f} km, {route.distance_m.size:,} route points; "
        f"step {args.step_m:g} m; "
        f"{'clear sky' if args.constant_sun_w is None else f'constant {args.constant_sun_w:g} W sun'} "
        "from 2023-10-22 08:30 +09:30, one stretch.\n"
    )
    print("| phase | wall time [s] | share | CPU time [s] |\n|---|---:|---:|---:|")
    for phase in PHASES:
        print(
            f"| {phase} | {clock.seconds[phase]:.2f} | {clock.seconds[phase] / total:.0%} "
            f"| {clock.cpu_seconds[phase]:.2f} |"
        )
    verdict = "met" if total <= TARGET_S else "NOT met"
    print(f"| **total** | **{total:.2f}** | target {TARGET_S:g} s: {verdict} | {cpu_total:.2f} |\n")
    print(
        "| IPOPT round | variables | iterations | wall [s] | of which NLP evaluations [s] | status |\n"
        "|---:|---:|---:|---:|---:|---|"
    )
    for index, r in enumerate(rounds):
        print(
            f"| {index} | {r['variables']:,} | {r['iterations']} | {r['wall_s']:.2f} | {r['evaluations_s']:.2f} "
            f"| {r['status']} |"
        )
    if rounds:
        names = sorted(rounds[0]["by_function_s"])
        summed = {name: sum(r["by_function_s"].get(name, 0.0) for r in rounds) for name in names}
        print("\nNLP evaluations, all rounds [s]: " + ", ".join(f"{n} {summed[n]:.2f}" for n in names))
    print(
        f"\nResult: {plan.total_time_s / 3600:.3f} h, {plan.average_speed_kph:.2f} km/h average, "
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
