"""Numbers as people read them, for messages, the console and the files.

Two rules hold everywhere a number is shown: a value is never printed with hundreds of
digits (large and small magnitudes switch to powers of ten), and a value that rounds to
zero is printed as ``0``, never ``-0.000``.
"""

from __future__ import annotations

import datetime as _dt
import math

import numpy as np


def fixed(value: float, decimals: int) -> str:
    """``value`` with ``decimals`` places, ``-0.000`` written ``0.000``.

    Parameters
    ----------
    value : the number
    decimals : places after the point [-]

    Returns
    -------
    str, e.g. ``fixed(-4e-9, 3) == "0.000"``, ``fixed(2.5, 1) == "2.5"``
    """
    value = float(value)
    if not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    text = f"{value:.{decimals}f}"
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


def readable(value: float, digits: int = 4) -> str:
    """A number for a sentence: ``7,712``, ``0.0321``, ``1.5e+12``, never ``-0``.

    Parameters
    ----------
    value : the number
    digits : significant digits kept [-]

    Returns
    -------
    str; thousands separated by commas below 1e9, powers of ten beyond it and below 1e-4
    """
    value = float(value)
    if not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if value == 0.0:
        return "0"
    magnitude = abs(value)
    if magnitude >= 1e9 or magnitude < 1e-4:
        return f"{value:.{max(digits - 1, 0)}e}"
    rounded = float(f"{value:.{digits}g}")
    if rounded == 0.0:
        return "0"
    if abs(rounded) >= 1000 or rounded == int(rounded):
        return f"{rounded:,.0f}" if abs(rounded) >= 1000 else str(int(rounded))
    return f"{rounded:.{digits}g}"


def event_clock_iso(race_start, time_s) -> list[str] | None:
    """The race's clock at ``time_s`` after ``race_start`` [s], ISO 8601 with the start's
    UTC offset (the event clock), to the second; None without a start with an offset.

    Every local clock the plan's files show comes from here.
    """
    if race_start is None or race_start.utcoffset() is None:
        return None
    seconds = np.round(np.asarray(time_s, dtype=float))
    return [(race_start + _dt.timedelta(seconds=float(t))).isoformat() for t in np.atleast_1d(seconds)]
