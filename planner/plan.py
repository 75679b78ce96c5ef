"""The solution: a plan with per-node arrays, derived forces, and its files.

``profile.csv`` and ``summary.json`` follow INTERFACE.md.  :meth:`Plan.write` writes the
run's files as one whole set (:func:`planner.output.write_output_set`): the folder then
holds this run's files and no other run's, a failed write leaves it as it was, and the
files follow the umask.  ``summary.json`` lists the run's files under ``files``.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .output import write_output_set
from .sheet import driver_sheet
from .text import event_clock_iso, fixed

J_PER_WH = 3600.0


@dataclass(frozen=True)
class DaySummary:
    """One day of a race in days (``summary.json``'s ``days``).

    Attributes
    ----------
    day : day number, 1 first [-]
    start_time_s, end_time_s : clock since the race start [s]
    start_clock, end_clock : local clock, ISO 8601 with offset (or None)
    start_distance_m, end_distance_m : [m]
    driving_time_s : [s]
    stopped_at : "roadside", a control stop's name, or "finish"
    start_energy_wh, end_energy_wh : battery [Wh]
    solar_driving_wh, stop_charge_wh, overnight_charge_wh, overnight_charge_available_wh : [Wh]
    energy_in_wh, energy_out_wh : [Wh]
    """

    day: int
    start_time_s: float
    end_time_s: float
    start_clock: str | None
    end_clock: str | None
    start_distance_m: float
    end_distance_m: float
    driving_time_s: float
    stopped_at: str
    start_energy_wh: float
    end_energy_wh: float
    solar_driving_wh: float
    stop_charge_wh: float
    overnight_charge_wh: float
    overnight_charge_available_wh: float
    energy_in_wh: float
    energy_out_wh: float


@dataclass(frozen=True)
class StopSummary:
    """One control stop of a race (``summary.json``'s ``stops``).

    Attributes
    ----------
    name : its name; distance_m : where [m]; minutes : how long [min]; day : day number [-]
    arrival_time_s, departure_time_s : clock since the race start [s]
    arrival_clock, departure_clock : local clock, ISO 8601 with offset (or None)
    overnight : reached in the day's last minutes, served partly the next morning
    charge_wh, charge_available_wh : what the battery took, and what the array gave [Wh]
    """

    name: str
    distance_m: float
    minutes: float
    day: int
    arrival_time_s: float
    departure_time_s: float
    arrival_clock: str | None
    departure_clock: str | None
    overnight: bool
    charge_wh: float
    charge_available_wh: float


@dataclass
class Plan:
    """An optimal speed profile and everything derived from it, per collocation node.

    Attributes
    ----------
    distance_m : node distances [m]
    speed_mps : speed [m s^-1]
    time_s : clock since the race start, stops included [s]
    energy_j : battery energy [J]
    drive_force_n, regen_force_n, brake_force_n : wheel forces, each >= 0 [N]
    elevation_m : route elevation [m]
    grade_rad : road angle [rad]
    speed_limit_mps : speed bound at the node [m s^-1]
    solar_power_w : array power into the bus [W]
    battery_power_w : battery power, positive = discharge [W]
    drag_n, rolling_n, grade_force_n : the chapter-2 resisting forces [N]
    capacity_j : battery capacity [J]
    heading_deg : direction of travel [deg], where the route has coordinates
    node_wheel_force_n : signed wheel force at the node itself [N] where the controls are
        constant over intervals (the mean of the node's two intervals); the battery power
        is evaluated with it
    latitude_deg, longitude_deg : node coordinates [deg], where the route has them
    race_start : the race's start with its UTC offset (the clock of ``clock_local``), or None
    scenario_name : the scenario file's name without its suffix, or None
    scenario, route : the scenario and (whole) route planned, for the driver's sheet, or None
    models : (route, solar model, wind model) the plan was solved with, so that the driver's
        sheet drives in the same sun and wind without tabulating them again, or None
    multipliers : IPOPT's multipliers of the solve (:class:`planner.ocp.multipliers.RaceMultipliers`),
        in memory only, for a warm re-plan from this plan, or None
    status : "optimal" or why there is no plan
    summary_extra : further summary entries (solver, re-simulation, days, stops)
    """

    distance_m: np.ndarray
    speed_mps: np.ndarray
    time_s: np.ndarray
    energy_j: np.ndarray
    drive_force_n: np.ndarray
    regen_force_n: np.ndarray
    brake_force_n: np.ndarray
    elevation_m: np.ndarray
    grade_rad: np.ndarray
    speed_limit_mps: np.ndarray
    solar_power_w: np.ndarray
    battery_power_w: np.ndarray
    drag_n: np.ndarray
    rolling_n: np.ndarray
    grade_force_n: np.ndarray
    capacity_j: float
    status: str = "optimal"
    driving_time_s: float | None = None
    day_index: np.ndarray | None = None
    heading_deg: np.ndarray | None = None
    node_wheel_force_n: np.ndarray | None = None
    latitude_deg: np.ndarray | None = None
    longitude_deg: np.ndarray | None = None
    race_start: object = None
    scenario_name: str | None = None
    scenario: object = field(default=None, repr=False)
    route: object = field(default=None, repr=False)
    models: object = field(default=None, repr=False)
    multipliers: object = field(default=None, repr=False)
    summary_extra: dict = field(default_factory=dict)

    # ---- derived ---------------------------------------------------------------
    @property
    def days(self) -> list[DaySummary]:
        """The days of a race in days (empty for one stretch)."""
        return [DaySummary(**entry) for entry in self.summary_extra.get("days", [])]

    @property
    def stops(self) -> list[StopSummary]:
        """The control stops of the race, in order (empty without)."""
        return [StopSummary(**entry) for entry in self.summary_extra.get("stops", [])]

    @property
    def min_soc_floor(self) -> float | None:
        """The battery's floor as a state of charge [-], where the plan records it."""
        return self.summary_extra.get("min_soc_floor")

    def to_frame(self):
        """The profile as a pandas DataFrame, one row per node, units in the column
        names (the columns of ``profile.csv``)."""
        import pandas as pd  # imported where a frame is asked for: it costs a second to import

        return pd.DataFrame({name: np.asarray(values) for name, values in self.profile_columns().items()})

    @property
    def soc(self) -> np.ndarray:
        """State of charge [-]."""
        return self.energy_j / self.capacity_j

    @property
    def wheel_force_n(self) -> np.ndarray:
        """Signed wheel force: drive positive, regen and friction braking negative [N]."""
        return self.drive_force_n - self.regen_force_n - self.brake_force_n

    @property
    def total_time_s(self) -> float:
        """Elapsed time from start to finish, stops included [s]."""
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def final_soc(self) -> float:
        return float(self.soc[-1])

    @property
    def average_speed_kph(self) -> float:
        """Route length over elapsed time [km h^-1]."""
        return float((self.distance_m[-1] - self.distance_m[0]) / self.total_time_s * 3.6)

    # ---- files -----------------------------------------------------------------
    PROFILE_COLUMNS = (
        ("distance_m", "distance_m", "{:.3f}"),
        ("time_s", "time_s", "{:.3f}"),
        ("speed_mps", "speed_mps", "{:.5f}"),
        ("speed_kph", None, "{:.4f}"),
        ("soc", None, "{:.6f}"),
        ("battery_energy_wh", None, "{:.4f}"),
        ("elevation_m", "elevation_m", "{:.3f}"),
        ("grade_percent", None, "{:.4f}"),
        ("speed_limit_kph", None, "{:.3f}"),
        # forces to the micronewton: a warm re-plan from the folder starts IPOPT at them, and
        # an idle force rounded onto its bound of 0 cost the WSC's rest 20 iterations, not 7
        ("drive_force_n", None, "{:.6f}"),
        ("motor_drive_force_n", "drive_force_n", "{:.6f}"),
        ("regen_force_n", "regen_force_n", "{:.6f}"),
        ("brake_force_n", "brake_force_n", "{:.6f}"),
        ("battery_power_w", "battery_power_w", "{:.3f}"),
        ("solar_power_w", "solar_power_w", "{:.3f}"),
        ("drag_n", "drag_n", "{:.4f}"),
        ("rolling_resistance_n", "rolling_n", "{:.4f}"),
        ("grade_force_n", "grade_force_n", "{:.4f}"),
    )

    def profile_columns(self) -> dict[str, np.ndarray]:
        """The columns of ``profile.csv`` by name (INTERFACE.md names first)."""
        derived = {
            "speed_kph": self.speed_mps * 3.6,
            "soc": self.soc,
            "battery_energy_wh": self.energy_j / J_PER_WH,
            "grade_percent": np.tan(self.grade_rad) * 100.0,
            "speed_limit_kph": self.speed_limit_mps * 3.6,
            "drive_force_n": self.wheel_force_n if self.node_wheel_force_n is None else self.node_wheel_force_n,
        }
        columns = {}
        for name, attribute, _ in self.PROFILE_COLUMNS:
            columns[name] = derived[name] if attribute is None else getattr(self, attribute)
        columns["distance_km"] = self.distance_m / 1000.0
        clock = event_clock_iso(self.race_start, self.time_s)
        if clock is not None:
            columns["clock_local"] = np.asarray(clock, dtype=object)
        if self.latitude_deg is not None:
            columns["latitude_deg"] = self.latitude_deg
            columns["longitude_deg"] = self.longitude_deg
        if self.day_index is not None:
            columns["day"] = self.day_index
        return columns

    def profile_csv(self) -> str:
        """``profile.csv`` as text."""
        columns = self.profile_columns()
        formats = {name: fmt for name, _, fmt in self.PROFILE_COLUMNS} | EXTRA_FORMATS
        cells = {name: _column_text(formats.get(name, "{:d}"), values) for name, values in columns.items()}
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(columns.keys())
        writer.writerows(zip(*cells.values()))
        return buffer.getvalue()

    def summary(self) -> dict:
        """``summary.json`` as a dictionary."""
        driving = self.total_time_s if self.driving_time_s is None else self.driving_time_s
        result = {
            "status": self.status,
            "total_time_s": self.total_time_s,
            "total_time_h": self.total_time_s / 3600.0,
            "driving_time_s": float(driving),
            "distance_m": float(self.distance_m[-1] - self.distance_m[0]),
            "average_speed_kph": self.average_speed_kph,
            "final_soc": self.final_soc,
            "final_battery_energy_wh": float(self.energy_j[-1] / J_PER_WH),
            "min_soc": float(np.min(self.soc)),
            "max_speed_kph": float(np.max(self.speed_mps) * 3.6),
            "nodes": int(self.distance_m.size),
        }
        result.update(self.summary_extra)
        return result

    def output_files(self, plot: bool = True, sheet_km: float = 5.0) -> dict[str, bytes]:
        """The run's files by name: ``profile.csv``, ``sheet.csv`` (a plan that knows its
        scenario and route), ``profile.png`` (with ``plot``) and ``summary.json``, whose
        ``files`` lists them all (itself included) and ``sheet`` how the sheet's speeds,
        driven, differ from the plan."""
        contents = {"profile.csv": self.profile_csv().encode()}
        sheet = None
        if self.scenario is not None and self.route is not None:
            sheet = driver_sheet(self, sheet_km)
            contents["sheet.csv"] = sheet.csv_text().encode()
        if plot:
            from .plot import plan_figures_png  # matplotlib is imported only when a figure is drawn

            contents.update(plan_figures_png(self))
        summary = self.summary()
        if sheet is not None:
            summary["sheet"] = sheet.check
        summary["files"] = sorted([*contents, "summary.json"])
        contents["summary.json"] = (json.dumps(jsonable(summary), indent=2) + "\n").encode()
        return contents

    def write(self, out_dir, plot: bool = True, sheet_km: float = 5.0) -> list[Path]:
        """Write the run's files as the whole content of the folder ``out_dir``.

        Parameters
        ----------
        out_dir : str or Path
            The output folder, created if needed.  An earlier run's files there are
            replaced, including a ``profile.png`` this run does not write; other files
            in it are left alone.
        plot : bool
            Write ``profile.png`` too.
        sheet_km : float
            Segment length of ``sheet.csv`` [km].

        Returns
        -------
        list of Path
            The files written.

        Raises
        ------
        InputError
            ``out_dir`` is a file, cannot be created or written, or a plan file's name
            is a folder in it (nothing is written).
        OutputError
            A write failed (a full disk): nothing of this run is left behind.
        """
        return self.write_set(out_dir, plot, sheet_km).files

    def write_set(self, out_dir, plot: bool = True, sheet_km: float = 5.0):
        """:meth:`write`, returning the :class:`planner.output.WrittenSet` (the files and
        the earlier run's files replaced)."""

        return write_output_set(out_dir, self.output_files(plot, sheet_km))


#: Formats of the columns beyond PROFILE_COLUMNS.
EXTRA_FORMATS = {"distance_km": "{:.6f}", "clock_local": "{}", "latitude_deg": "{:.6f}", "longitude_deg": "{:.6f}", "day": "{:d}"}


_FIXED_FORMAT = re.compile(r"^\{:\.(\d+)f\}$")


def _column_text(fmt: str, values) -> list[str]:
    """One column's cells: fixed-point formats never write ``-0.000``."""
    values = np.asarray(values)
    match = _FIXED_FORMAT.match(fmt)
    if match:
        decimals = int(match.group(1))
        return [fixed(value, decimals) for value in values.tolist()]
    return [fmt.format(value) for value in values.tolist()]


def jsonable(value):
    """Plain JSON types from numpy scalars and arrays."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
