"""Many plans at once: ``planner sweep`` over grids of scenario keys and ensemble members.

Cases are the product of the ``--grid`` keys (``KEY=V1,V2,...`` or ``KEY=START:STOP:STEP``,
STOP included when the steps reach it) and, with ``--members``, of the members of the
scenario's weather file (``solar.model = "weather"``).  Each case is one ``planner solve``
with those keys set (as ``--set`` would), run in a separate process: local processes
(:class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start method) or, with
``--scheduler tcp://HOST:PORT``, the workers of a Dask distributed cluster.

``sweep.csv`` gets one row per case as the case ends (appended and flushed, so a stopped
sweep keeps every finished case): the swept keys, ``member``, ``status``,
``total_time_s``, ``final_soc``, ``solve_time_s`` (INTERFACE.md), then the re-simulation's
``resimulation_time_error`` and ``resimulation_energy_error`` and a ``message``.  A sweep
started again on the same folder skips the cases already in ``sweep.csv`` (same keys and
values, as written).  ``sweep.png`` (arrival and final SOC per case) is written whole at
the end.

With ``--members`` each grid case also solves the ensemble's mean (``member`` =
``mean``) and re-simulates that plan on every member's sun: ``ensemble.csv`` has, per
grid case and member, the re-simulated final and lowest SOC and whether the mean plan
finishes above the floors on that member.  The re-simulation drives each phase (day) from
the plan's own state; the member's energy deviations are carried from phase to phase
(the sun's energy does not depend on the battery's state below the ceiling).
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import InfeasibleError, InputError, PlannerError, SolverFailure
from .scenario import load_scenario
from .weather import read_weather
from .api import Race, SolveOptions, solve

#: The columns of sweep.csv after the swept keys.
RESULT_COLUMNS = (
    "member",
    "status",
    "total_time_s",
    "final_soc",
    "solve_time_s",
    "resimulation_time_error",
    "resimulation_energy_error",
    "message",
)
ENSEMBLE_COLUMNS = ("member", "final_soc", "lowest_soc", "finishes")
MEAN_MEMBER = "mean"


@dataclass(frozen=True)
class Case:
    """One case: the swept values, as written, and the member ("" for none)."""

    values: tuple[tuple[str, str], ...]
    member: str = ""

    def overrides(self) -> list[str]:
        """The ``--set`` strings of the case."""
        sets = [f"{key}={value}" for key, value in self.values]
        if self.member and self.member != MEAN_MEMBER:
            sets.append(f'solar.member="{self.member}"')
        return sets

    def key(self) -> tuple:
        return self.values + (("member", self.member),)


def grid_values(text: str) -> tuple[str, list[str]]:
    """``KEY=V1,V2,...`` or ``KEY=START:STOP:STEP`` as (key, values as written).

    Raises
    ------
    InputError : not of either form, or a range that is empty or does not step forward
    """
    key, equals, spec = text.partition("=")
    key, spec = key.strip(), spec.strip()
    if not equals or not key or "." not in key or not spec:
        raise InputError(f"--grid {text!r} is not of the form section.key=V1,V2,... or section.key=START:STOP:STEP.")
    if spec.count(":") == 2 and "," not in spec:
        try:
            start, stop, step = (float(part) for part in spec.split(":"))
        except ValueError:
            raise InputError(f"--grid {text!r}: START:STOP:STEP must be three numbers.") from None
        if not (math.isfinite(start) and math.isfinite(stop) and math.isfinite(step)) or step <= 0.0 or stop < start:
            raise InputError(f"--grid {text!r}: the range needs START <= STOP and a positive STEP.")
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        return key, [f"{start + k * step:.10g}" for k in range(count)]
    values = [value.strip() for value in spec.split(",")]
    if any(not value for value in values):
        raise InputError(f"--grid {text!r} has an empty value.")
    return key, values


def make_cases(grids: list[str], members: list[str] | None) -> list[Case]:
    """The product of the grids (and the members, and the mean, when given)."""
    axes = [grid_values(text) for text in grids]
    keys = [key for key, _ in axes]
    if len(set(keys)) != len(keys):
        raise InputError(f"--grid: a key is given twice ({', '.join(keys)}).")
    cases = []
    for combination in itertools.product(*(values for _, values in axes)):
        values = tuple(zip(keys, combination))
        for member in ([MEAN_MEMBER] + list(members)) if members else [""]:
            cases.append(Case(values, member))
    return cases


def scenario_members(scenario_path: Path, overrides: list[str]) -> list[str]:
    """The members of the scenario's weather file (InputError without one, or with one member)."""
    scenario = load_scenario(scenario_path, overrides)
    if scenario.solar.model != "weather":
        raise InputError(f'{scenario_path}: --members needs solar.model = "weather" with a file that has a member column.')
    weather = read_weather(scenario.solar.file)
    if weather.members == [""]:
        raise InputError(f"{weather.source}: --members needs a member column, and this weather file has none.")
    return list(weather.members)


# --------------------------------------------------------------------------------------
# One case, in a worker
# --------------------------------------------------------------------------------------
def run_case(scenario_path: str, overrides: list[str], members: list[str] | None = None) -> dict:
    """Solve one case; with ``members``, also re-simulate its plan on each member.

    Returns
    -------
    {"row": the sweep.csv columns after the keys, "ensemble": rows of ensemble.csv}
    """
    started = time.perf_counter()
    row = {column: "" for column in RESULT_COLUMNS}
    ensemble = []
    try:
        scenario = load_scenario(scenario_path, overrides)
        plan = solve(scenario, options=SolveOptions(quiet=True))
        summary = plan.summary()
        check = summary.get("resimulation", {})
        row.update(
            status=summary["status"],
            total_time_s=f"{summary['total_time_s']:.6f}",
            final_soc=f"{summary['final_soc']:.8f}",
            resimulation_time_error=f"{check.get('resimulation_time_error', float('nan')):.3e}",
            resimulation_energy_error=f"{check.get('resimulation_energy_error', float('nan')):.3e}",
        )
        for member in members or ():
            ensemble.append(_on_member(Race, scenario_path, overrides, member, plan))
    except InfeasibleError as error:
        row.update(status="infeasible", message=str(error))
    except SolverFailure as error:
        row.update(status="failed", message=str(error))
    except InputError as error:
        row.update(status="bad input", message=str(error))
    except PlannerError as error:
        row.update(status="failed", message=str(error))
    row["solve_time_s"] = f"{time.perf_counter() - started:.3f}"
    return {"row": row, "ensemble": ensemble}


def _on_member(race_class, scenario_path, overrides, member, plan) -> dict:
    """The plan re-simulated on one member's sun: final and lowest SOC, and whether it finishes."""
    race = race_class(load_scenario(scenario_path, overrides + [f'solar.member="{member}"']))
    check = race.resimulate(plan)
    battery = race.scenario.battery
    capacity = battery.capacity_j
    carried = 0.0
    lowest = math.inf
    for run, phase in zip(check.runs, check.phases):
        lowest = min(lowest, float(min(run.energy_j)) + carried)
        carried += phase["energy_deviation_wh"] * 3600.0
    final = float(plan.energy_j[-1]) + carried
    finishes = final >= battery.final_soc * capacity - 1e-6 * capacity and lowest >= battery.min_soc * capacity - 1e-6 * capacity
    return {"member": member, "final_soc": f"{final / capacity:.8f}", "lowest_soc": f"{lowest / capacity:.8f}",
            "finishes": "yes" if finishes else "no"}


# --------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------
def finished_cases(path: Path, keys: list[str]) -> set[tuple]:
    """The cases already in sweep.csv (same keys), as :meth:`Case.key` tuples."""
    if not path.exists():
        return set()
    with path.open(newline="", encoding="utf-8") as stream:
        reader = csv.DictReader(stream)
        if reader.fieldnames is None:
            return set()
        if list(reader.fieldnames[: len(keys)]) != keys:
            raise InputError(
                f"{path}: its columns ({', '.join(reader.fieldnames[: len(keys)])}) are not this sweep's keys "
                f"({', '.join(keys)}); give another --out folder."
            )
        return {tuple((key, row[key]) for key in keys) + (("member", row["member"]),) for row in reader}


class Progress:
    """A progress bar on standard error, redrawn as cases end."""

    def __init__(self, total: int, done: int, stream=sys.stderr):
        self.total, self.done, self.failed = total, done, 0
        self.stream = stream
        self.started = time.perf_counter()
        self.draw()

    def step(self, status: str) -> None:
        self.done += 1
        self.failed += status != "optimal"
        self.draw()

    def draw(self) -> None:
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        minutes = (time.perf_counter() - self.started) / 60.0
        self.stream.write(
            f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} cases, "
            f"{self.failed} without a plan, {minutes:.1f} min"
        )
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def _append(path: Path, columns: list[str], row: dict) -> None:
    """One row appended to a CSV (header first if the file is new), flushed to disk."""
    new = not path.exists() or path.stat().st_size == 0
    with path.open("a", newline="", encoding="utf-8") as stream:
        writer = csv.DictWriter(stream, fieldnames=columns)
        if new:
            writer.writeheader()
        writer.writerow(row)
        stream.flush()
        os.fsync(stream.fileno())


def run_sweep(scenario_path, grids: list[str], out, members: bool = False, scheduler: str | None = None,
              workers: int | None = None, overrides: list[str] | None = None, plot: bool = True,
              progress_stream=sys.stderr) -> dict:
    """Run a sweep into ``out`` (see the module's docstring).

    Parameters
    ----------
    scenario_path : the scenario TOML
    grids : ``KEY=...`` texts
    out : the output folder (created if needed)
    members : also sweep the weather file's members (and the ensemble mean)
    scheduler : a Dask scheduler's address, or None for local processes
    workers : local processes [-] (default: the machine's cores)
    overrides : ``--set`` strings for every case

    Returns
    -------
    {"cases": all cases, "ran": cases run now, "skipped": cases found in sweep.csv}
    """
    scenario_path = Path(scenario_path).resolve()
    overrides = list(overrides or [])
    load_scenario(scenario_path, overrides)
    member_names = scenario_members(scenario_path, overrides) if members else None
    cases = make_cases(grids, member_names)
    for case in cases:  # a bad key or value: exit 2 naming it, before any case runs
        load_scenario(scenario_path, overrides + case.overrides())
    keys = [key for key, _ in cases[0].values] if cases else []
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table, ensemble_table = out / "sweep.csv", out / "ensemble.csv"
    done = finished_cases(table, keys)
    pending = [case for case in cases if case.key() not in done]
    progress = Progress(len(cases), len(cases) - len(pending), progress_stream)
    jobs = [
        (str(scenario_path), overrides + case.overrides(), member_names if case.member == MEAN_MEMBER else None)
        for case in pending
    ]

    def record(case: Case, result: dict) -> None:
        row = dict(case.values) | result["row"] | {"member": case.member}
        _append(table, keys + list(RESULT_COLUMNS), row)
        for entry in result["ensemble"]:
            _append(ensemble_table, keys + list(ENSEMBLE_COLUMNS), dict(case.values) | entry)
        progress.step(row["status"])

    try:
        if scheduler:
            _run_on_dask(scheduler, pending, jobs, record)
        else:
            _run_locally(workers, pending, jobs, record)
    finally:
        progress.close()
    if plot:
        write_plot(table, keys, out / "sweep.png")
    return {"cases": cases, "ran": pending, "skipped": len(cases) - len(pending)}


def _run_locally(workers, cases, jobs, record) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    if not jobs:
        return
    with ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(run_case, *job): case for case, job in zip(cases, jobs)}
        try:
            for future in as_completed(futures):
                record(futures[future], future.result())
        except BaseException:
            for future in futures:
                future.cancel()
            raise


def _run_on_dask(address: str, cases, jobs, record) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("--scheduler needs the 'distributed' package (pip install distributed).") from None
    try:
        client = Client(address, timeout=30)
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler there ({error}).") from None
    try:
        futures = {client.submit(run_case, *job, pure=False): case for case, job in zip(cases, jobs)}
        for future in as_completed(list(futures)):
            record(futures[future], future.result())
    finally:
        client.close()


def read_sweep(path) -> list[dict]:
    """The rows of a sweep.csv, as written."""
    with Path(path).open(newline="", encoding="utf-8") as stream:
        return list(csv.DictReader(stream))


def write_plot(table: Path, keys: list[str], path: Path) -> None:
    """sweep.png: arrival [h] and final SOC of every finished case, written whole."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [row for row in read_sweep(table) if row["status"] == "optimal"] if table.exists() else []
    figure, (upper, lower) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    labels = [", ".join([f"{key.split('.')[-1]}={row[key]}" for key in keys] + ([row["member"]] if row["member"] else []))
              for row in rows]
    positions = range(len(rows))
    upper.bar(positions, [float(row["total_time_s"]) / 3600.0 for row in rows], color="tab:blue")
    upper.set_ylabel("arrival [h]")
    lower.bar(positions, [float(row["final_soc"]) for row in rows], color="tab:green")
    lower.set_ylabel("final SOC [-]")
    lower.set_xticks(list(positions), labels, rotation=60, ha="right", fontsize=7)
    upper.set_title(f"{len(rows)} plans")
    figure.tight_layout()
    staging = path.with_name(f".{path.name}.partial")
    figure.savefig(staging, format="png", dpi=100)
    plt.close(figure)
    os.replace(staging, path)  # whole or not at all
