"""Where a solve's time goes: the phase clock, the IPOPT rounds and the compiler, for the benchmarks.

The planner's own steps are timed as the driver calls them (its functions, looked up where
the driver calls them, and ``casadi.nlpsol`` are wrapped for the run; no planner file is
changed).  Nested calls count for the innermost phase only:

sun tables
    ``planner.environment.models_for``: the clear-sky grid (pvlib) and its splines
guess
    the first guesses (cruise-speed search, the dynamic-programming guess where it
    applies) and each start's phase guesses (``first_guess``, ``guess_phases``)
NLP build
    ``build_race_nlp`` (the CasADi expression graph) and ``casadi.nlpsol`` (the solver and
    its derivative functions; with compiled evaluation, the compiles or the cache loads)
IPOPT
    the solver calls, split by IPOPT's own statistics into the NLP's function evaluations
    (``t_wall_nlp_*``), the linear solver (IPOPT's ``PDSystemSolverTotal`` timer: MUMPS's
    factorisations and back-solves) and the rest of IPOPT's algorithm
verification
    the re-simulation of every phase after every round (``check_race``)
plan and mesh
    ``phase_plans``, ``phases_of``, ``refined_phases``, ``assemble``

The linear solver's share is read from IPOPT's timing statistics, printed (print level 3,
a summary without the iteration lines) to a file the process's standard output is pointed
at during the solve.

:func:`compiler_log` makes a compiler command that records how long each compile takes,
for a run with an empty cache: the first compile's cost, reported on its own.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import stat
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import casadi

import planner
from planner import environment as _environment
from planner.ocp import drive as _drive

#: (module, name) of each timed step, as the module that calls it sees it, and its phase.
PHASE_OF = {
    (_environment, "models_for"): "sun tables",
    (_drive, "first_guess"): "guess",
    (_drive, "guess_phases"): "guess",
    (_drive, "build_race_nlp"): "NLP build",
    (_drive, "phase_plans"): "plan and mesh",
    (_drive, "phases_of"): "plan and mesh",
    (_drive, "refined_phases"): "plan and mesh",
    (_drive, "assemble"): "plan and mesh",
    (_drive.checks, "check_race"): "verification",
}
PHASES = ("route load", "sun tables", "guess", "NLP build", "IPOPT", "verification", "plan and mesh", "other")
#: IPOPT's timer of its primal-dual linear systems (MUMPS's analysis, factorisations and
#: back-solves with their residuals), as its timing statistics name it.  Its
#: ``LinearSystemFactorization`` timer stays at zero with MUMPS, whose interface does not
#: report to it: summing the ``LinearSystem*`` timers left the factorisations in "the rest".
LINEAR_TIMERS = ("PDSystemSolverTotal",)


def now() -> tuple[float, float]:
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
        self._stack.append([phase, now(), [0.0, 0.0]])
        try:
            return function(*args, **kwargs)
        finally:
            _, start, nested = self._stack.pop()
            end = now()
            wall, cpu = end[0] - start[0], end[1] - start[1]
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


def _linear_solver_seconds(text: str) -> float:
    """Wall time of IPOPT's linear-solver timers in one solve's timing statistics [s]."""
    total = 0.0
    for name in LINEAR_TIMERS:
        match = re.search(rf"^\s*{name}\.*:\s*\S+\s*\(sys:\s*\S+\s*wall:\s*(\S+)\)", text, re.MULTILINE)
        if match:
            total += float(match.group(1))
    return total


@contextmanager
def _standard_output_to(path: Path):
    """The process's file descriptor 1 (where IPOPT prints) pointed at ``path``."""
    saved = os.dup(1)
    with open(path, "w") as target:
        os.dup2(target.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


class TimedSolver:
    """A CasADi nlpsol whose calls are timed as IPOPT and whose statistics are kept."""

    def __init__(self, solver, clock: PhaseClock, rounds: list):
        self._solver, self._clock, self._rounds = solver, clock, rounds

    def __call__(self, **arguments):
        start = time.perf_counter()
        with tempfile.TemporaryDirectory() as folder:
            log = Path(folder) / "ipopt.txt"
            with _standard_output_to(log):
                result = self._clock.run("IPOPT", self._solver, **arguments)
            linear = _linear_solver_seconds(log.read_text())
        stats = self._solver.stats()
        evaluations = {k[len("t_wall_"):]: float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_")}
        self._rounds.append(
            {
                "variables": int(self._solver.size1_in("x0")),
                "iterations": int(stats.get("iter_count", 0)),
                "wall_s": time.perf_counter() - start,
                "evaluations_s": sum(evaluations.values()),
                "linear_solver_s": linear,
                "by_function_s": evaluations,
                "status": stats.get("return_status", "?"),
            }
        )
        return result

    def stats(self):
        return self._solver.stats()


def instrument(clock: PhaseClock, rounds: list) -> list:
    """Wrap the planner's steps, IPOPT's options (timing statistics) and casadi.nlpsol;
    returns what to restore afterwards."""
    saved = [(module, name, getattr(module, name)) for module, name in PHASE_OF]
    for (module, name), phase in PHASE_OF.items():
        setattr(module, name, clock.wrap(phase, getattr(module, name)))
    options = _drive.ipopt_options
    saved.append((_drive, "ipopt_options", options))

    def timed_options(*args, **kwargs):
        chosen = options(*args, **kwargs)
        chosen.update({"ipopt.print_level": max(int(chosen.get("ipopt.print_level", 0)), 3), "ipopt.print_timing_statistics": "yes"})
        return chosen

    _drive.ipopt_options = timed_options
    build = casadi.nlpsol
    saved.append((casadi, "nlpsol", build))

    def timed_nlpsol(*args, **kwargs):
        solver = clock.run("NLP build", build, *args, **kwargs)
        return TimedSolver(solver, clock, rounds)

    casadi.nlpsol = timed_nlpsol
    return saved


def restore(saved: list) -> None:
    """Undo :func:`instrument`."""
    for owner, name, original in saved:
        setattr(owner, name, original)


def ipopt_split(rounds: list) -> dict:
    """IPOPT's wall time over all rounds, split: evaluations, linear solver, the rest [s]."""
    wall = sum(r["wall_s"] for r in rounds)
    evaluations = sum(r["evaluations_s"] for r in rounds)
    linear = sum(r["linear_solver_s"] for r in rounds)
    return {"ipopt_s": wall, "evaluations_s": evaluations, "linear_solver_s": linear, "rest_s": wall - evaluations - linear}


def compiler_log(folder: Path) -> tuple[str, Path]:
    """A compiler command that runs the machine's compiler and appends each call's wall
    time [s] to a log, and that log (one line per compile)."""
    real = next((shutil.which(name) for name in ("cc", "gcc", "clang") if shutil.which(name)), None)
    if real is None:
        raise RuntimeError("no C compiler on this machine")
    log = folder / "compiles.log"
    script = folder / "timed-cc"
    script.write_text(
        "#!/bin/sh\n"
        "start=$(date +%s.%N)\n"
        f'"{real}" "$@"\n'
        "status=$?\n"
        f'echo "$start $(date +%s.%N)" >> "{log}"\n'
        "exit $status\n"
    )
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return str(script), log


def compile_seconds(log: Path) -> tuple[int, float]:
    """Compiles and their summed wall time from a :func:`compiler_log` log [-], [s]."""
    if not log.exists():
        return 0, 0.0
    spans = [tuple(map(float, line.split())) for line in log.read_text().splitlines() if line.strip()]
    return len(spans), sum(end - start for start, end in spans)


def process_age_s() -> float:
    """Wall time since this process started (Linux's /proc; NaN elsewhere) [s]."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        started = int(fields[19]) / os.sysconf("SC_CLK_TCK")
        return float(Path("/proc/uptime").read_text().split()[0]) - started
    except (OSError, ValueError, IndexError):
        return float("nan")


def set_evaluation(mode: str, cold: bool) -> tuple[Path | None, Path | None]:
    """``SOLAR_PLANNER_COMPILED`` set to ``mode``; with ``cold``, an empty cache folder and
    a timed compiler (:func:`compiler_log`).  Returns (temporary folder, compile log)."""
    os.environ["SOLAR_PLANNER_COMPILED"] = mode
    if not cold:
        return None, None
    folder = Path(tempfile.mkdtemp(prefix="planner-cold-cache-"))
    command, log = compiler_log(folder)
    os.environ["SOLAR_PLANNER_CACHE"] = str(folder / "cache")
    os.environ["SOLAR_PLANNER_CC"] = command
    return folder, log


def breakdown_lines(clock: PhaseClock, rounds: list, compile_log: Path | None) -> list[str]:
    """The IPOPT split and the compile line of a run, as Markdown lines."""
    split = ipopt_split(rounds)
    names = sorted({name for r in rounds for name in r["by_function_s"]})
    summed = {name: sum(r["by_function_s"].get(name, 0.0) for r in rounds) for name in names}
    lines = [
        f"IPOPT {split['ipopt_s']:.2f} s: NLP function evaluations {split['evaluations_s']:.2f} s "
        f"({', '.join(f'{n} {summed[n]:.2f}' for n in names if summed[n] > 0.0)}), linear solver "
        f"{split['linear_solver_s']:.2f} s, the rest of IPOPT {split['rest_s']:.2f} s."
    ]
    if compile_log is not None:
        count, seconds = compile_seconds(compile_log)
        lines.append(f"Compiles (empty cache): {count}, {seconds:.2f} s of compiler wall time (inside the NLP build).")
    return lines


def timed_solve(load, path, scenario, step_m: float):
    """Load a route with ``load(path)`` and plan ``scenario`` on it in one stretch, every
    phase timed.  Returns (plan, route, run); ``run`` holds the phase clock, the IPOPT
    rounds and the solve's wall and CPU time [s], for :func:`report`.  A planner error
    propagates (the benchmark says so)."""
    clock, rounds = PhaseClock(), []
    start, cpu_start = now()
    route = clock.run("route load", load, path)
    saved = instrument(clock, rounds)
    solve_start = time.perf_counter()
    try:
        plan = planner.solve(scenario, route, quiet=True, step_m=step_m)
    finally:
        restore(saved)
    total, cpu_total = now()
    total, cpu_total = total - start, cpu_total - cpu_start
    inner = [p for p in PHASES if p not in ("route load", "other")]
    clock.seconds["other"] = (time.perf_counter() - solve_start) - sum(clock.seconds[p] for p in inner)
    clock.cpu_seconds["other"] = cpu_total - clock.cpu_seconds["route load"] - sum(clock.cpu_seconds[p] for p in inner)
    return plan, route, dict(clock=clock, rounds=rounds, total_s=total, cpu_total_s=cpu_total)


def report(plan, run: dict, import_s: float, target_s: float, compile_log: Path | None) -> str:
    """A timed one-stretch solve (:func:`timed_solve`) as Markdown: the phase table with the
    whole process against ``target_s`` [s], the IPOPT rounds, the IPOPT split and the plan."""
    clock, rounds, total = run["clock"], run["rounds"], run["total_s"]
    process_s = process_age_s()
    lines = ["| phase | wall time [s] | share | CPU time [s] |", "|---|---:|---:|---:|", f"| import | {import_s:.2f} | | |"]
    for phase in PHASES:
        lines.append(
            f"| {phase} | {clock.seconds[phase]:.2f} | {clock.seconds[phase] / total:.0%} | {clock.cpu_seconds[phase]:.2f} |"
        )
    verdict = "met" if process_s <= target_s else "NOT met"
    lines += [
        f"| **from the start of the solve** | **{total:.2f}** | | {run['cpu_total_s']:.2f} |",
        f"| **whole process** | **{process_s:.2f}** | target {target_s:g} s: {verdict} | |",
        "",
        "| IPOPT round | variables | iterations | wall [s] | NLP evaluations [s] | linear solver [s] | status |",
        "|---:|---:|---:|---:|---:|---:|---|",
    ]
    for index, r in enumerate(rounds):
        lines.append(
            f"| {index} | {r['variables']:,} | {r['iterations']} | {r['wall_s']:.2f} | {r['evaluations_s']:.2f} "
            f"| {r['linear_solver_s']:.2f} | {r['status']} |"
        )
    lines += [""] + breakdown_lines(clock, rounds, compile_log)
    summary = plan.summary()
    check = summary.get("resimulation", {})
    lines += [
        "",
        f"Result: {plan.total_time_s / 3600:.3f} h ({plan.total_time_s!r} s), {plan.average_speed_kph:.2f} km/h average, "
        f"final SOC {plan.final_soc:.4f}; {summary['nodes']:,} nodes after {summary.get('mesh_refinements', 0)} "
        f"refinement(s), {summary.get('iterations', 0)} IPOPT iterations in all, first guess "
        f"{summary.get('first_guess', '?')}.",
        f"Re-simulation: time {check.get('resimulation_time_error', float('nan')):.1e}, "
        f"energy {check.get('resimulation_energy_error', float('nan')):.1e} (of "
        f"{check.get('energy_throughput_wh', float('nan')):,.0f} Wh throughput); lowest re-simulated SOC "
        f"{check.get('min_resimulated_soc', float('nan')):.4f}.",
    ]
    return "\n".join(lines)
