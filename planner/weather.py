"""Weather files as teams receive them: Solcast-style CSV, read, checked and put on the route.

A weather file holds one row per location and period (INTERFACE.md, "Weather files"):
``period_end`` (ISO 8601 with its UTC offset or ``Z``), ``period`` (an ISO 8601 duration
such as ``PT30M``), ``latitude``, ``longitude`` and the period's means: ``ghi``, ``dni``,
``dhi`` [W m^-2], ``cloud_opacity`` [%], ``air_temp`` [degC], ``wind_speed_10m``
[m s^-1] and ``wind_direction_10m`` [deg, where the wind blows from]; an optional
``member`` column names the ensemble member of each row.

The rules, each a clear error (:class:`planner.errors.InputError`, naming the file and the
row or column) where a plan made from the file would be wrong:

* every row has every column of the header, a number in each value column, a
  ``period_end`` with a UTC offset and a positive ``period``;
* each location lies within ``MAX_LOCATION_OFFSET_M`` of the route (geodesic distance on
  WGS84 to the nearest point of the route) and is put at that point's distance along it;
  two locations at the same place of the route are an error;
* every location (and member) has the same periods, one after the other without a gap
  (a period starts where the one before it ends); a gap or a missing row is an error;
* the race must lie inside the file's span, from the first period's start to the last
  period's end: a race that starts before it is refused when the model is made, and a
  plan whose clock leaves it is refused when it is checked
  (:meth:`WeatherTable.check_covers`).

Between locations the values are interpolated linearly in distance and held constant
before the first and after the last; in time they are interpolated linearly between the
periods' midpoints (each value is the mean over its period).
"""

from __future__ import annotations

import csv
import datetime as _dt
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .tables import number_cell, read_lines

#: Farthest a location of the file may be from the route [m].
MAX_LOCATION_OFFSET_M = 50_000.0
#: Closest two locations may be along the route before they count as the same place [m].
MIN_LOCATION_SPACING_M = 1.0
#: Columns every weather CSV needs.
REQUIRED_COLUMNS = ("period_end", "period", "latitude", "longitude")
#: Value columns read when present, with their units (for messages).
VALUE_COLUMNS = {
    "ghi": "W m^-2",
    "dni": "W m^-2",
    "dhi": "W m^-2",
    "cloud_opacity": "%",
    "air_temp": "degC",
    "wind_speed_10m": "m s^-1",
    "wind_direction_10m": "deg",
    "surface_pressure": "hPa",
}
#: Value columns that may not be negative.
NON_NEGATIVE_COLUMNS = ("ghi", "dni", "dhi", "cloud_opacity", "wind_speed_10m", "surface_pressure")

_DURATION = re.compile(r"^P(?:(\d+(?:\.\d+)?)D)?(?:T(?:(\d+(?:\.\d+)?)H)?(?:(\d+(?:\.\d+)?)M)?(?:(\d+(?:\.\d+)?)S)?)?$")


def parse_duration_s(text: str) -> float:
    """An ISO 8601 duration of days, hours, minutes and seconds (``PT30M``, ``PT1H``) [s].

    Raises
    ------
    ValueError : the text is not such a duration, or it is zero
    """
    match = _DURATION.match(text.strip().upper())
    if not match or not any(match.groups()):
        raise ValueError(text)
    days, hours, minutes, seconds = (float(g) if g else 0.0 for g in match.groups())
    total = ((days * 24.0 + hours) * 60.0 + minutes) * 60.0 + seconds
    if total <= 0.0:
        raise ValueError(text)
    return total


def parse_moment(text: str) -> _dt.datetime:
    """An ISO 8601 date-time with a UTC offset or ``Z``, as an aware datetime.

    Raises
    ------
    ValueError : not an ISO 8601 date-time, or it has no offset
    """
    moment = _dt.datetime.fromisoformat(text.strip().replace("z", "Z").replace("Z", "+00:00"))
    if moment.tzinfo is None or moment.utcoffset() is None:
        raise ValueError(text)
    return moment


@dataclass
class WeatherTable:
    """A weather file on a grid of (member, location, period).

    Attributes
    ----------
    source : the file's name, for messages
    latitude_deg, longitude_deg : one per location [deg]
    rows : where each location's first row is, for messages ("line 5", "location 2 hour 0")
    period_start : the periods' starts, aware datetimes, one per period
    period_s : the periods' lengths [s]
    members : member names, in order of first appearance ([""] without a member column)
    columns : value columns, each of shape (members, locations, periods), in the file's units
    distance_m : locations' distances along the route, once :meth:`on_route` placed them [m]
    offset_m : locations' distances from the route [m]
    """

    source: str
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    rows: list[str]
    period_start: list[_dt.datetime]
    period_s: np.ndarray
    members: list[str]
    columns: dict[str, np.ndarray]
    distance_m: np.ndarray | None = None
    offset_m: np.ndarray | None = None
    _order: np.ndarray | None = field(default=None, repr=False)

    @property
    def span(self) -> tuple[_dt.datetime, _dt.datetime]:
        """Start of the first period and end of the last (aware datetimes)."""
        return self.period_start[0], self.period_start[-1] + _dt.timedelta(seconds=float(self.period_s[-1]))

    def has(self, column: str) -> bool:
        """True when the file has the column."""
        return column in self.columns

    def on_route(self, route) -> "WeatherTable":
        """Place each location at the distance of the route's nearest point.

        Parameters
        ----------
        route : a :class:`planner.route.Route` with coordinates

        Returns
        -------
        self, with ``distance_m`` and ``offset_m`` set and the locations sorted by distance

        Raises
        ------
        InputError : the route has no coordinates, a location is farther than
            ``MAX_LOCATION_OFFSET_M`` from it, or two locations fall on the same place
        """
        import pyproj

        if not route.has_coordinates:
            raise InputError(
                f"{self.source}: a weather file needs a route with latitude_deg and longitude_deg, "
                f"and {getattr(route, 'source', '') or getattr(route, 'name', 'the route')} has none."
            )
        geod = pyproj.Geod(ellps="WGS84")
        route_lat, route_lon = np.asarray(route.latitude_deg), np.asarray(route.longitude_deg)
        distance, offset = np.empty(self.latitude_deg.size), np.empty(self.latitude_deg.size)
        for k, (lat, lon) in enumerate(zip(self.latitude_deg, self.longitude_deg)):
            _, _, gap = geod.inv(np.full(route_lon.shape, lon), np.full(route_lat.shape, lat), route_lon, route_lat)
            nearest = int(np.argmin(gap))
            offset[k], distance[k] = gap[nearest], route.distance_m[nearest]
            if gap[nearest] > MAX_LOCATION_OFFSET_M:
                raise InputError(
                    f"{self.source} {self.rows[k]}: the location ({lat:g}, {lon:g}) is "
                    f"{gap[nearest] / 1000.0:.1f} km from the route, farther than "
                    f"{MAX_LOCATION_OFFSET_M / 1000.0:g} km."
                )
        order = np.argsort(distance, kind="stable")
        for a, b in zip(order[:-1], order[1:]):
            if distance[b] - distance[a] < MIN_LOCATION_SPACING_M:
                raise InputError(
                    f"{self.source} {self.rows[b]}: the location ({self.latitude_deg[b]:g}, "
                    f"{self.longitude_deg[b]:g}) falls on the same place of the route "
                    f"({distance[b] / 1000.0:.3f} km) as the one of {self.rows[a]}."
                )
        self.latitude_deg, self.longitude_deg = self.latitude_deg[order], self.longitude_deg[order]
        self.rows = [self.rows[k] for k in order]
        self.columns = {name: values[:, order, :] for name, values in self.columns.items()}
        self.distance_m, self.offset_m = distance[order], offset[order]
        return self

    def midpoints_s(self, race_start: _dt.datetime) -> np.ndarray:
        """The periods' midpoints on the race clock, seconds since ``race_start`` [s]."""
        return np.array(
            [(start - race_start).total_seconds() for start in self.period_start]
        ) + 0.5 * self.period_s

    def span_s(self, race_start: _dt.datetime) -> tuple[float, float]:
        """The file's span on the race clock, seconds since ``race_start`` [s]."""
        first, last = self.span
        return (first - race_start).total_seconds(), (last - race_start).total_seconds()

    def check_starts(self, race_start: _dt.datetime) -> None:
        """Refuse a race that starts outside the file's span.

        Raises
        ------
        InputError : naming the file, the race's start and the span
        """
        first, last = self.span
        if not first <= race_start < last:
            raise InputError(
                f"{self.source}: race.start {race_start.isoformat()} is outside the file's periods, "
                f"{first.isoformat()} to {last.isoformat()}."
            )

    def check_covers(self, race_start: _dt.datetime, time_s) -> None:
        """Refuse a plan whose clock leaves the file's span.

        Parameters
        ----------
        race_start : the race's start
        time_s : the plan's clock, seconds since the start [s]

        Raises
        ------
        InputError : naming the file, the clock time the plan reaches and the span's end
        """
        first_s, last_s = self.span_s(race_start)
        times = np.asarray(time_s, dtype=float)
        late, early = float(np.max(times)), float(np.min(times))
        if late > last_s + 1e-6 or early < first_s - 1e-6:
            moment = race_start + _dt.timedelta(seconds=late if late > last_s else early)
            first, last = self.span
            raise InputError(
                f"{self.source}: the plan's clock reaches {moment.isoformat(timespec='minutes')}, outside the "
                f"file's periods ({first.isoformat()} to {last.isoformat()}); give a file that covers the race."
            )

    def values(self, column: str, member: str | None = None) -> np.ndarray:
        """One column of one member (or the mean over the members), shape (locations, periods).

        Parameters
        ----------
        column : a value column of the file
        member : a member's name, or None for the ensemble mean
        """
        data = self.columns[column]
        if member is None:
            return data.mean(axis=0)
        if member not in self.members:
            raise InputError(f"{self.source}: there is no member '{member}' (members: {', '.join(self.members)}).")
        return data[self.members.index(member)]

    def interpolate(self, values: np.ndarray, distance_m, time_s, race_start: _dt.datetime) -> np.ndarray:
        """Bilinear interpolation of a (locations, periods) array at route points.

        Linear in distance between the locations, held beyond the first and last; linear
        in time between the periods' midpoints, held beyond them.

        Parameters
        ----------
        values : shape (locations, periods) [any unit]
        distance_m : distances along the route [m]; 1-D
        time_s : times since ``race_start`` [s]; 1-D, one per distance

        Returns
        -------
        values at the points, 1-D [same unit]
        """
        distance = np.asarray(distance_m, dtype=float)
        time = np.asarray(time_s, dtype=float)
        mid = self.midpoints_s(race_start)
        if values.shape[1] == 1:
            in_time = np.repeat(values, distance.size, axis=1)
        else:
            in_time = np.stack([np.interp(time, mid, row) for row in values])
        if values.shape[0] == 1:
            return in_time[0]
        position = np.interp(distance, self.distance_m, np.arange(self.distance_m.size))
        low = np.clip(np.floor(position).astype(int), 0, self.distance_m.size - 2)
        share = position - low
        columns = np.arange(distance.size)
        return (1.0 - share) * in_time[low, columns] + share * in_time[low + 1, columns]


def read_weather_csv(path) -> WeatherTable:
    """Read and check a Solcast-style weather CSV (see the module's rules).

    Parameters
    ----------
    path : the CSV file

    Returns
    -------
    :class:`WeatherTable` (not yet placed on a route)

    Raises
    ------
    InputError : one sentence naming the file and the row or column
    """
    path = Path(path)
    label = path.name
    lines = [(number, line) for number, line in enumerate(read_lines(path), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{label}: the weather file has no header row.")
    header_line, header_text = lines[0]
    header = [name.strip() for name in next(csv.reader([header_text]))]
    for column in REQUIRED_COLUMNS:
        if column not in header:
            raise InputError(f"{label} line {header_line}: the header has no column '{column}', which is required.")
    present = [column for column in VALUE_COLUMNS if column in header]
    if "ghi" not in present and "cloud_opacity" not in present:
        raise InputError(f"{label} line {header_line}: the header needs a column 'ghi' or 'cloud_opacity'.")
    if ("dni" in present) != ("dhi" in present):
        raise InputError(f"{label} line {header_line}: give both 'dni' and 'dhi' or neither.")
    if ("dni" in present) and "ghi" not in present:
        raise InputError(f"{label} line {header_line}: 'dni' and 'dhi' need 'ghi' too.")
    has_member = "member" in header
    records = []
    for number, line in lines[1:]:
        cells = [cell.strip() for cell in next(csv.reader([line]))]
        if len(cells) != len(header):
            raise InputError(f"{label} line {number}: expected {len(header)} fields, found {len(cells)}.")
        cell = dict(zip(header, cells))
        try:
            end = parse_moment(cell["period_end"])
        except ValueError:
            raise InputError(
                f"{label} line {number}: period_end '{cell['period_end']}' is not an ISO 8601 time with a UTC "
                "offset, such as 2023-10-22T09:00:00+09:30 or 2023-10-21T23:30:00Z."
            ) from None
        try:
            period = parse_duration_s(cell["period"])
        except ValueError:
            raise InputError(
                f"{label} line {number}: period '{cell['period']}' is not a positive ISO 8601 duration such as PT30M."
            ) from None
        numbers = {}
        for column in ("latitude", "longitude", *present):
            value = number_cell(cell[column], label, number, column)
            if column in NON_NEGATIVE_COLUMNS and value < 0.0:
                raise InputError(f"{label} line {number}: {column} {value:g} is negative.")
            numbers[column] = value
        if not (-90.0 <= numbers["latitude"] <= 90.0 and -180.0 <= numbers["longitude"] <= 360.0):
            raise InputError(f"{label} line {number}: ({numbers['latitude']:g}, {numbers['longitude']:g}) is not a WGS84 position.")
        if "cloud_opacity" in numbers and numbers["cloud_opacity"] > 100.0:
            raise InputError(f"{label} line {number}: cloud_opacity {numbers['cloud_opacity']:g} is above 100 %.")
        member = cell["member"] if has_member else ""
        records.append((f"line {number}", member, (round(numbers["latitude"], 6), round(numbers["longitude"], 6)), end, period, numbers))
    if not records:
        raise InputError(f"{label}: the weather file has no data rows.")
    return _gridded(records, present, label)


def _gridded(records, present, label) -> WeatherTable:
    """The records on a (member, location, period) grid, checked for gaps and repeats."""
    members = list(dict.fromkeys(member for _, member, *_ in records))
    places = list(dict.fromkeys(place for _, _, place, *_ in records))
    first_row = {}
    for number, _, place, *_ in records:
        first_row.setdefault(place, number)
    # the periods of the first member's first location set the grid
    groups: dict[tuple[str, tuple], list] = {}
    for record in records:
        groups.setdefault((record[1], record[2]), []).append(record)
    for rows in groups.values():
        rows.sort(key=lambda record: record[3])
        for before, after in zip(rows[:-1], rows[1:]):
            start = after[3] - _dt.timedelta(seconds=after[4])
            if after[3] == before[3]:
                raise InputError(f"{label} {after[0]}: this location's period ending {after[3].isoformat()} repeats {before[0]}.")
            if abs((start - before[3]).total_seconds()) > 1e-3:
                what = "a gap" if start > before[3] else "an overlap"
                raise InputError(
                    f"{label} {after[0]}: {what} in this location's periods: the period before ends "
                    f"{before[3].isoformat()} ({before[0]}), this one starts {start.isoformat()}."
                )
    reference = groups[(members[0], places[0])]
    ends = [record[3] for record in reference]
    periods = np.array([record[4] for record in reference])
    shape = (len(members), len(places), len(ends))
    columns = {column: np.empty(shape) for column in present}
    for m_index, member in enumerate(members):
        for p_index, place in enumerate(places):
            rows = groups.get((member, place))
            what = f"location ({place[0]:g}, {place[1]:g})" + (f" of member '{member}'" if member else "")
            if rows is None:
                raise InputError(f"{label}: the {what} has no rows, but others have; every location needs every period.")
            if [record[3] for record in rows] != ends:
                extra = sorted(set(record[3] for record in rows) ^ set(ends))[0]
                raise InputError(
                    f"{label} {rows[0][0]}: the {what} does not have the same periods as the first location "
                    f"({reference[0][0]}); they differ at the period ending {extra.isoformat()}."
                )
            for column in present:
                columns[column][m_index, p_index] = [record[5][column] for record in rows]
    starts = [end - _dt.timedelta(seconds=float(length)) for end, length in zip(ends, periods)]
    return WeatherTable(
        source=label,
        latitude_deg=np.array([place[0] for place in places]),
        longitude_deg=np.array([place[1] for place in places]),
        rows=[first_row[place] for place in places],
        period_start=starts,
        period_s=periods,
        members=members,
        columns=columns,
    )


#: Open-Meteo's hourly variables and the CSV columns they stand for.
OPEN_METEO_COLUMNS = {
    "shortwave_radiation": "ghi",
    "direct_normal_irradiance": "dni",
    "diffuse_radiation": "dhi",
    "cloud_cover": "cloud_opacity",
    "temperature_2m": "air_temp",
    "wind_speed_10m": "wind_speed_10m",
    "wind_direction_10m": "wind_direction_10m",
    "surface_pressure": "surface_pressure",
}
#: Open-Meteo's wind speed units, to m s^-1.
_WIND_UNITS = {"km/h": 1.0 / 3.6, "m/s": 1.0, "mph": 0.44704, "kn": 0.514444, "kt": 0.514444}


def read_open_meteo(path) -> WeatherTable:
    """Read Open-Meteo's hourly JSON (one location object, or a list of them).

    Each ``hourly.time`` is taken as the end of a period as long as the step between
    times (Open-Meteo's radiation is the mean of the preceding hour; its temperature,
    wind and cloud cover, instantaneous, are taken as that period's value).  Times are
    local to ``utc_offset_seconds`` (or Unix seconds with ``timeformat=unixtime``).
    ``hourly_units`` converts wind speed (km/h by default) and temperature (degF).
    The rules of :func:`read_weather_csv` then apply, with "location k, hour i" for rows.

    Raises
    ------
    InputError : one sentence naming the file and the location or key
    """
    import json

    path = Path(path)
    label = path.name
    try:
        data = json.loads("\n".join(read_lines(path)))
    except ValueError as error:
        raise InputError(f"{label}: is not readable JSON ({error.__class__.__name__}).") from None
    locations = data if isinstance(data, list) else [data]
    records, present = [], None
    for index, location in enumerate(locations, start=1):
        where = f"{label} location {index}"
        if not isinstance(location, dict) or not isinstance(location.get("hourly"), dict):
            raise InputError(f"{where}: has no 'hourly' object.")
        hourly, units = location["hourly"], location.get("hourly_units", {}) or {}
        try:
            latitude, longitude = float(location["latitude"]), float(location["longitude"])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}: needs numbers 'latitude' and 'longitude'.") from None
        times = hourly.get("time")
        if not isinstance(times, list) or len(times) < 1:
            raise InputError(f"{where}: hourly.time is missing or empty.")
        columns = {column: name for name, column in OPEN_METEO_COLUMNS.items() if name in hourly}
        if "ghi" not in columns and "cloud_opacity" not in columns:
            raise InputError(f"{where}: hourly needs shortwave_radiation or cloud_cover.")
        if present is None:
            present = [column for column in VALUE_COLUMNS if column in columns]
        elif sorted(present) != sorted(c for c in VALUE_COLUMNS if c in columns):
            raise InputError(f"{where}: has other hourly variables than location 1.")
        offset = _dt.timezone(_dt.timedelta(seconds=float(location.get("utc_offset_seconds", 0) or 0)))
        ends = []
        for hour, stamp in enumerate(times):
            try:
                if isinstance(stamp, (int, float)):
                    ends.append(_dt.datetime.fromtimestamp(float(stamp), tz=_dt.timezone.utc))
                else:
                    moment = _dt.datetime.fromisoformat(str(stamp))
                    ends.append(moment if moment.tzinfo else moment.replace(tzinfo=offset))
            except ValueError:
                raise InputError(f"{where}: hourly.time[{hour}] '{stamp}' is not an ISO 8601 time.") from None
        if len(ends) > 1:
            step = (ends[1] - ends[0]).total_seconds()
        else:
            step = 3600.0
        for column, name in columns.items():
            values = hourly[name]
            if not isinstance(values, list) or len(values) != len(times):
                raise InputError(f"{where}: hourly.{name} does not have one value per hourly.time.")
        for hour, end in enumerate(ends):
            numbers = {"latitude": latitude, "longitude": longitude}
            for column, name in columns.items():
                value = hourly[name][hour]
                if value is None or not isinstance(value, (int, float)) or not math.isfinite(value):
                    raise InputError(f"{where}: hourly.{name}[{hour}] ({end.isoformat()}) is {value!r}, not a number.")
                value = float(value)
                if column == "wind_speed_10m":
                    unit = units.get(name, "km/h")
                    if unit not in _WIND_UNITS:
                        raise InputError(f"{where}: hourly_units.{name} '{unit}' is not one of {', '.join(_WIND_UNITS)}.")
                    value *= _WIND_UNITS[unit]
                if column == "air_temp" and "F" in str(units.get(name, "")):
                    value = (value - 32.0) * 5.0 / 9.0
                if column in NON_NEGATIVE_COLUMNS and value < 0.0:
                    raise InputError(f"{where}: hourly.{name}[{hour}] {value:g} is negative.")
                numbers[column] = value
            records.append((f"location {index} hour {hour}", "", (round(latitude, 6), round(longitude, 6)), end, step, numbers))
    table = _gridded(records, present, label)
    return table


def read_weather(path) -> WeatherTable:
    """A weather file: Open-Meteo's hourly JSON (``.json``) or the Solcast-style CSV."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        return read_open_meteo(path)
    return read_weather_csv(path)
