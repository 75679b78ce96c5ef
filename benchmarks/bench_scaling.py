"""How the solve time grows with the number of collocation nodes.

Run by hand from the repository root::

    python benchmarks/bench_scaling.py              # about 300, 1,000, 3,000, 10,000 nodes
    python benchmarks/bench_scaling.py --sizes 300 1000 --dp-nodes 300

The route is synthetic: 3,000 km of rolling hills,
``elevation = 40 sin(2 pi s / 41 km) + 25 sin(2 pi s / 73 km + 1) + 60 sin(2 pi s / 131 km)``
[m], with the planner's default car (chapter-2 force model), a 5 kWh battery, a constant
1000 W sun and a standing start.  Each size asks for ``step_m = L / n``; the planner grades
the mesh down at the start and may refine it after the first solve, so the node count it
reports is shown as well.

The timing runs use ``global_guess=False`` (the cruise-speed first guess), so that the
table measures the NLP alone; one more run at ``--dp-nodes`` starts from the
dynamic-programming guess for comparison.  Printed: a Markdown table per run (nodes,
wall time, IPOPT iterations summed over the refinement rounds, time per iteration,
optimal time, the re-simulation deviations in time and energy) and the least-squares
exponent of wall time against nodes on log-log axes, then each run's breakdown
(:mod:`breakdown`): guess, NLP build, IPOPT's function evaluations, its linear solver and
the rest of IPOPT.  ``--evaluation`` chooses how the interval functions are evaluated
(``SOLAR_PLANNER_COMPILED``: ``auto``, ``always``, ``off``); ``--cold`` starts from an
empty cache of compiled functions and reports the compiles' wall time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from planner import PlannerError, Route, SolveOptions, scenario_from_dict  # noqa: E402
from planner.api import solve  # noqa: E402

import breakdown  # noqa: E402

#: Route length [m].
LENGTH_M = 3_000_000.0
#: Spacing of the route's elevation points [m].
POINT_SPACING_M = 500.0
#: Hill components: amplitude [m], wavelength [m], phase [rad].
HILLS = ((40.0, 41_000.0, 0.0), (25.0, 73_000.0, 1.0), (60.0, 131_000.0, 0.0))
#: Node counts asked for [-].
SIZES = (300, 1_000, 3_000, 10_000)


def rolling_hills(length_m: float = LENGTH_M, spacing_m: float = POINT_SPACING_M) -> Route:
    """The benchmark road: summed sines over ``length_m`` [m], points every ``spacing_m`` [m]."""
    s = np.arange(0.0, length_m + 0.5 * spacing_m, spacing_m)
    z = sum(a * np.sin(2.0 * np.pi * s / w + p) for a, w, p in HILLS)
    return Route.from_arrays(s, z, name="rolling hills", source="bench_scaling")


def benchmark_scenario():
    """Default car, 5 kWh battery from full to empty, constant 1000 W sun, standing start."""
    return scenario_from_dict(
        {
            "route": {"builtin": "flat_track"},  # replaced by the synthetic route below
            "car": {"mass_kg": 338.0, "drag_area_m2": 0.11, "mu1": 0.004, "drive_efficiency": 0.90, "max_drive_power_w": 5000.0},
            "battery": {"capacity_wh": 5000.0, "initial_soc": 1.0, "min_soc": 0.0, "final_soc": 0.0},
            "solar": {"model": "constant", "power_w": 1000.0},
            "race": {"initial_speed_kph": 0.0, "final_speed_kph": "free"},
            "solver": {"transcription": "trapezoidal"},
        }
    )


def run_once(scenario, route, nodes: int, global_guess: bool) -> dict:
    """Solve at ``step_m = L / nodes`` and collect the table row.

    Parameters
    ----------
    scenario : the benchmark scenario
    route : the benchmark route
    nodes : node count asked for [-]
    global_guess : start from the dynamic-programming guess

    Returns
    -------
    dict: asked, nodes, wall_s, iterations, per_iteration_s, time_h, time_error,
    energy_error, refinements, guess, status
    """
    options = SolveOptions(quiet=True, step_m=route.length_m / nodes, global_guess=global_guess)
    phases, rounds = breakdown.PhaseClock(), []
    saved = breakdown.instrument(phases, rounds)
    clock = time.perf_counter()
    try:
        plan = solve(scenario, route, options)
    except PlannerError as error:
        return {"asked": nodes, "wall_s": time.perf_counter() - clock, "status": f"failed: {error}"}
    finally:
        breakdown.restore(saved)
    wall = time.perf_counter() - clock
    summary = plan.summary()
    check = summary.get("resimulation", {})
    iterations = int(summary.get("iterations", 0))
    return {
        "asked": nodes,
        "nodes": summary["nodes"],
        "wall_s": wall,
        "iterations": iterations,
        "per_iteration_s": wall / max(iterations, 1),
        "time_h": summary["total_time_s"] / 3600.0,
        "time_error": check.get("resimulation_time_error", float("nan")),
        "energy_error": check.get("resimulation_energy_error", float("nan")),
        "refinements": summary.get("mesh_refinements", 0),
        "guess": summary.get("first_guess", "?"),
        "status": summary["status"],
        "evaluation": summary.get("evaluation", "?"),
        "guess_s": phases.seconds["guess"],
        "build_s": phases.seconds["NLP build"],
        **breakdown.ipopt_split(rounds),
    }


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table."""
    head = (
        "| nodes asked | nodes | wall time [s] | IPOPT iterations | time/iteration [ms] | optimal time [h] "
        "| re-sim time error | re-sim energy error | refinements | first guess |\n"
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    )
    lines = [head]
    for r in rows:
        if r.get("status") != "optimal":
            lines.append(f"| {r['asked']:,} | - | {r['wall_s']:.2f} | - | - | - | - | - | - | {r['status']} |")
            continue
        lines.append(
            f"| {r['asked']:,} | {r['nodes']:,} | {r['wall_s']:.2f} | {r['iterations']} | "
            f"{1000.0 * r['per_iteration_s']:.1f} | {r['time_h']:.4f} | {r['time_error']:.1e} | "
            f"{r['energy_error']:.1e} | {r['refinements']} | {r['guess']} |"
        )
    return "\n".join(lines)


def breakdown_table(rows: list[dict]) -> str:
    """Where each run's wall time went, as a Markdown table [s]."""
    lines = [
        "| nodes | evaluation | guess [s] | NLP build [s] | IPOPT [s] | NLP evaluations [s] | linear solver [s] "
        "| rest of IPOPT [s] |\n|---:|---|---:|---:|---:|---:|---:|---:|"
    ]
    for r in rows:
        if r.get("status") != "optimal":
            continue
        lines.append(
            f"| {r['nodes']:,} | {r['evaluation']} | {r['guess_s']:.2f} | {r['build_s']:.2f} | {r['ipopt_s']:.2f} "
            f"| {r['evaluations_s']:.2f} | {r['linear_solver_s']:.2f} | {r['rest_s']:.2f} |"
        )
    return "\n".join(lines)


def wall_time_exponent(rows: list[dict]) -> float:
    """Least-squares slope of log(wall time) against log(nodes) over the solved rows [-]."""
    solved = [r for r in rows if r.get("status") == "optimal"]
    if len(solved) < 2:
        return float("nan")
    nodes = np.log([r["nodes"] for r in solved])
    wall = np.log([r["wall_s"] for r in solved])
    return float(np.polyfit(nodes, wall, 1)[0])


def main(argv=None) -> int:
    """Run the benchmark and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="node counts to ask for")
    parser.add_argument("--dp-nodes", type=int, default=1_000, help="node count of the run with the DP guess (0: none)")
    parser.add_argument("--evaluation", choices=("auto", "always", "off"), default="auto", help="SOLAR_PLANNER_COMPILED")
    parser.add_argument("--cold", action="store_true", help="an empty cache of compiled functions")
    args = parser.parse_args(argv)
    _, compile_log = breakdown.set_evaluation(args.evaluation, args.cold)

    route = rolling_hills()
    scenario = benchmark_scenario()
    print(
        f"Route: {route.length_m / 1000:,.0f} km of rolling hills, max grade {route.max_abs_grade() * 100:.2f} %, "
        f"climb {route.total_climb_m():,.0f} m; 5 kWh battery, 1000 W constant sun, standing start, "
        f"{scenario.solver.transcription}.\n"
    )
    rows = []
    for nodes in args.sizes:
        row = run_once(scenario, route, nodes, global_guess=False)
        rows.append(row)
        print(f"  solved {nodes:,} nodes asked in {row['wall_s']:.2f} s ({row['status']})", flush=True)
    print("\nTiming runs (global_guess=False, cruise-speed first guess):\n")
    print(markdown_table(rows))
    print(f"\nFitted exponent of wall time against nodes (least squares, log-log): {wall_time_exponent(rows):.2f}")
    print("\nWhere the time went:\n")
    print(breakdown_table(rows))
    if compile_log is not None:
        count, seconds = breakdown.compile_seconds(compile_log)
        print(f"\nCompiles (empty cache): {count}, {seconds:.2f} s of compiler wall time (inside the NLP builds).")
    if args.dp_nodes:
        dp_row = run_once(scenario, route, args.dp_nodes, global_guess=True)
        print("\nOne run with the dynamic-programming first guess (global_guess=True):\n")
        print(markdown_table([dp_row]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
