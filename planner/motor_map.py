"""A motor and controller's efficiency map, read from CSV and reduced to the loss model.

The file has a header row with ``speed_mps``, ``force_n`` and ``efficiency`` (``#`` comment
lines allowed), one point of the map per row: the wheel speed [m s^-1], the wheel force [N]
(negative rows are regeneration; without them regeneration has the same losses at the same
force) and the efficiency there as a fraction.  :func:`planner.losses.fit_motor_losses`
turns the points into the loss model's five coefficients, which the optimiser, the plans
and the re-simulation then use as if the scenario had given them.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .losses import fit_motor_losses
from .tables import number_cell, read_lines

MAP_COLUMNS = ("speed_mps", "force_n", "efficiency")
#: Fewest points of a map: the fitted loss model has five coefficients.
MIN_MAP_POINTS = 5
#: ``planner check`` warns when the fit misses a map's point by more than this [-].
MAP_FIT_WARNING = 0.01


@dataclass(frozen=True)
class MotorMapFit:
    """A map's points and the loss model fitted to them.

    Attributes
    ----------
    file : Path
    points : int
    coefficients : tuple of float
        c0 [W], c1 [W per m s^-1], c2 [W per (m s^-1)^2], k [W N^-2], c_F [W N^-1]
    rms_loss_error_w : float
        root-mean-square of the fitted minus the map's loss power [W]
    worst_efficiency_error : float
        largest |fitted - map| efficiency over the points [-]
    """

    file: Path
    points: int
    coefficients: tuple[float, float, float, float, float]
    rms_loss_error_w: float
    worst_efficiency_error: float


def _content_rows(path: Path) -> list[tuple[int, list[str]]]:
    rows = []
    for number, line in enumerate(read_lines(path), start=1):
        if line.strip() and not line.lstrip().startswith("#"):
            rows.append((number, [cell.strip() for cell in next(csv.reader([line]))]))
    return rows


def read_motor_map(path) -> MotorMapFit:
    """Read an efficiency map and fit the loss model to it.

    Parameters
    ----------
    path : str or Path
        the CSV file

    Returns
    -------
    MotorMapFit

    Raises
    ------
    InputError
        naming the file and line of the first thing wrong
    """
    path = Path(path)
    rows = _content_rows(path)
    if not rows:
        raise InputError(f"{path}: the file has no header row.")
    header_line, header = rows[0]
    missing = [name for name in MAP_COLUMNS if name not in header]
    if missing:
        raise InputError(f"{path} line {header_line}: the header needs the columns {', '.join(missing)}.")
    columns = [header.index(name) for name in MAP_COLUMNS]
    points = []
    for number, cells in rows[1:]:
        if len(cells) != len(header):
            raise InputError(f"{path} line {number}: expected {len(header)} fields, found {len(cells)}.")
        speed, force, efficiency = (number_cell(cells[column], str(path), number, name) for name, column in zip(MAP_COLUMNS, columns))
        if speed <= 0.0:
            raise InputError(f"{path} line {number}: speed_mps must be above 0 (a map says nothing at rest).")
        if force == 0.0:
            raise InputError(f"{path} line {number}: force_n must not be 0 (the efficiency is undefined at no load).")
        if not 0.0 < efficiency <= 1.0:
            hint = " (a fraction, not a percentage)" if 1.0 < efficiency <= 100.0 else ""
            raise InputError(f"{path} line {number}: efficiency {efficiency:g} must be in (0, 1]{hint}.")
        points.append((speed, force, efficiency))
    if len(points) < MIN_MAP_POINTS:
        raise InputError(f"{path}: the map needs at least {MIN_MAP_POINTS} points, found {len(points)}.")
    speed, force, efficiency = np.array(points).T
    if np.unique(speed).size < 2 or np.unique(np.abs(force)).size < 2:
        raise InputError(f"{path}: the map needs at least 2 speeds and 2 forces to tell speed losses from copper losses.")
    coefficients, rms, worst = fit_motor_losses(speed, force, efficiency)
    return MotorMapFit(path, len(points), coefficients, rms, worst)
