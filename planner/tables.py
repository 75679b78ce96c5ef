"""Reading the project's small input tables: a file's lines and one numeric cell.

Every table reader (the sun's and wind's tables, weather files, motor maps, telemetry and
previous plans) reports a bad file in one sentence naming the file and the line; these
functions are where those sentences are made.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .errors import InputError


def read_lines(path) -> list[str]:
    """The lines of a UTF-8 text file (a byte-order mark allowed).

    Raises
    ------
    InputError : the file is missing or cannot be read
    """
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8-sig").splitlines()
    except FileNotFoundError:
        raise InputError(f"{path}: file not found.") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot be read ({error.__class__.__name__}).") from None


def number_cell(text: str, label: str, line_number: int, column: str) -> float:
    """A cell's finite number.

    Parameters
    ----------
    text : the cell
    label : the file, as messages name it
    line_number : the cell's line in the file [-]
    column : the cell's column name

    Raises
    ------
    InputError : "<label> line <n>: <column> '<text>' is not a (finite) number."
    """
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{label} line {line_number}: {column} '{text}' is not a number.") from None
    if not math.isfinite(value):
        raise InputError(f"{label} line {line_number}: {column} '{text}' is not a finite number.")
    return value


def number_column(frame, column: str, label: str) -> np.ndarray:
    """A column of a table read by pandas (its header on line 1) as finite numbers.

    Parameters
    ----------
    frame : a pandas DataFrame
    column : the column's name
    label : the file, as messages name it

    Raises
    ------
    InputError : as :func:`number_cell`, for the first cell that is not a finite number
        ("... is empty." for an empty one)
    """
    series = frame[column]
    if series.dtype.kind in "fi":
        values = series.to_numpy(dtype=float)
        if np.all(np.isfinite(values)):
            return values
    cells = series.tolist()
    for line, cell in enumerate(cells, start=2):
        if cell is None or (isinstance(cell, float) and math.isnan(cell)):
            raise InputError(f"{label} line {line}: {column} is empty.")
        number_cell(str(cell).strip(), label, line, column)
    return np.asarray([float(cell) for cell in cells], dtype=float)
