"""The wind over the route: calm, a constant wind, or a table against time and distance.

Every model answers ``velocity(distance_m, time_s)``: the air's velocity over the ground,
east and north components, i.e. the direction it blows *towards*.  Scenarios give the
wind meteorologically, by the direction it blows *from* (clockwise from north); the
conversion is made once, here.  The relative wind seen by the car is
:func:`planner.physics.relative_wind_from_velocity`.

Tables are interpolated component by component (never by angle, so a wind veering from
350 deg to 10 deg passes through north) with the same smooth B-splines as the solar
tables (:class:`planner.solar.GridSpline`); numeric and CasADi inputs go through one
CasADi function.  Beyond their data, tables hold their edge values.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import mathops as m
from .errors import InputError
from .solar import GridSpline, GridTable, read_grid_table
from .weather import read_weather

__all__ = ["WindModel", "ConstantWind", "TableWind", "wind_velocity", "weather_wind", "make_wind_model"]

#: Height of the wind that acts on the car [m]: about half a solar car's height, where the
#: bulk of its frontal area sits (an assumption of this project).
CAR_WIND_HEIGHT_M = 0.5
#: Height of a weather file's wind [m].
WEATHER_WIND_HEIGHT_M = 10.0
#: Exponent of the wind profile power law over open level ground, u(z) ~ z^(1/7)
#: (Peterson and Hennessey 1978, J. Appl. Meteorol. 17, 390-394) [-].
WIND_PROFILE_EXPONENT = 1.0 / 7.0


def wind_velocity(speed_mps, from_deg):
    """East and north velocity of a wind given meteorologically.

    Parameters
    ----------
    speed_mps : wind speed [m s^-1]
    from_deg : direction the wind blows from, clockwise from north [deg]

    Returns
    -------
    (east, north) : velocity of the air over the ground [m s^-1]
    """
    towards = from_deg * (np.pi / 180.0)
    return -speed_mps * m.sin(towards), -speed_mps * m.cos(towards)


class WindModel:
    """The air's velocity over the ground along the route.

    Attributes
    ----------
    is_calm : True when there is no wind anywhere, at any time (the NLP then drops the
        yaw terms)
    """

    is_calm: bool = True

    def velocity(self, distance_m, time_s):
        """Velocity of the air over the ground, towards east and north.

        Parameters
        ----------
        distance_m : distance along the route [m]; float, numpy or CasADi SX/MX
        time_s : time since the race start [s]; broadcast against ``distance_m``

        Returns
        -------
        (east, north) [m s^-1], each of the broadcast shape
        """
        raise NotImplementedError


class ConstantWind(WindModel):
    """The same wind everywhere, all the time.

    Parameters
    ----------
    speed_mps : wind speed, non-negative [m s^-1]
    from_deg : direction it blows from, clockwise from north [deg]
    """

    def __init__(self, speed_mps: float = 0.0, from_deg: float = 0.0):
        self.speed_mps = float(speed_mps)
        self.from_deg = float(from_deg)
        self.is_calm = self.speed_mps == 0.0
        self.east_mps, self.north_mps = (float(v) for v in wind_velocity(self.speed_mps, self.from_deg))

    def velocity(self, distance_m, time_s):
        """The constant velocity, shaped like the inputs [m s^-1] (see :meth:`WindModel.velocity`)."""
        zero = 0.0 * distance_m + 0.0 * time_s
        return self.east_mps + zero, self.north_mps + zero


class TableWind(WindModel):
    """Wind from a table against time, and optionally distance.

    Parameters
    ----------
    table : a :class:`planner.solar.GridTable` with columns ``speed_mps`` [m s^-1] and
        ``from_deg`` [deg]; the components ``east_mps`` and ``north_mps`` [m s^-1] are
        added to it
    source : file name, for messages
    """

    def __init__(self, table, source: str = ""):
        self.table = table
        self.source = source
        east, north = wind_velocity(table.columns["speed_mps"], table.columns["from_deg"])
        table.columns["east_mps"], table.columns["north_mps"] = east, north
        self.is_calm = bool(np.all(table.columns["speed_mps"] == 0.0))
        self._east = GridSpline("table_wind_east", *table.padded("east_mps"))
        self._north = GridSpline("table_wind_north", *table.padded("north_mps"))

    @classmethod
    def from_csv(cls, path) -> "TableWind":
        """Read a wind CSV.

        Columns: ``time_s`` or ``time_h`` (since the race start); ``speed_mps``;
        ``from_deg`` (meteorological); optionally ``distance_m`` or ``distance_km``, then
        every (distance, time) pair once.  See :func:`planner.solar.read_grid_table`.

        Raises
        ------
        InputError : the file is missing or malformed (naming the file and line)
        """
        table = read_grid_table(path, [("speed_mps",), ("from_deg",)], non_negative=("speed_mps",))
        return cls(table, source=Path(path).name)

    def velocity(self, distance_m, time_s):
        """Interpolated east and north components [m s^-1] (see :meth:`WindModel.velocity`)."""
        return self._east(distance_m, time_s), self._north(distance_m, time_s)


def weather_wind(path, route, race_start, member=None) -> WindModel:
    """The wind of a weather file at the car's height, as a table over (distance, time).

    The file's ``wind_speed_10m`` is brought from ``WEATHER_WIND_HEIGHT_M`` down to
    ``CAR_WIND_HEIGHT_M`` by the power law with exponent ``WIND_PROFILE_EXPONENT``
    (0.5 m: 0.65 of the 10 m wind); the direction is kept.  The table's distances are the
    locations' places on the route and its times the periods' midpoints
    (:mod:`planner.weather`); the components are splined as :class:`TableWind` does.
    Without ``wind_speed_10m`` and ``wind_direction_10m`` the air is calm.

    Parameters
    ----------
    path : the weather file
    route : the route, with coordinates
    race_start : the race's start, with a time zone
    member : the ensemble member, or None for the mean over the members

    Raises
    ------
    InputError : the file is malformed, a location is far from the route
    """
    weather = read_weather(path)
    if not (weather.has("wind_speed_10m") and weather.has("wind_direction_10m")):
        return ConstantWind(0.0, 0.0)
    weather.on_route(route)
    weather.check_starts(race_start)
    scale = (CAR_WIND_HEIGHT_M / WEATHER_WIND_HEIGHT_M) ** WIND_PROFILE_EXPONENT
    speed = weather.values("wind_speed_10m", member) * scale
    from_deg = weather.values("wind_direction_10m", member)
    if member is None and len(weather.members) > 1:
        # the members' mean wind is the mean of their velocities, not of their angles
        east, north = wind_velocity(weather.columns["wind_speed_10m"], weather.columns["wind_direction_10m"])
        east, north = east.mean(axis=0), north.mean(axis=0)
        speed = np.hypot(east, north) * scale
        from_deg = np.degrees(np.arctan2(-east, -north)) % 360.0
    distance = weather.distance_m if weather.distance_m.size > 1 else None
    table = GridTable(
        distance_m=distance,
        time_s=weather.midpoints_s(race_start),
        columns={"speed_mps": speed, "from_deg": from_deg},
    )
    if table.time_s.size == 1:
        table.time_s = np.array([table.time_s[0] - 1.0, table.time_s[0] + 1.0])
        table.columns = {name: np.repeat(values, 2, axis=1) for name, values in table.columns.items()}
    wind = WeatherWind(table, source=weather.source)
    wind.weather, wind.race_start = weather, race_start
    return wind


class WeatherWind(TableWind):
    """A weather file's wind (:func:`weather_wind`): a table that refuses a plan beyond the file."""

    weather = None
    race_start = None

    def check_plan_times(self, time_s) -> None:
        """Refuse a plan whose clock leaves the file's span (:class:`InputError`)."""
        self.weather.check_covers(self.race_start, time_s)


def make_wind_model(environment, route=None, race_start=None, member=None) -> WindModel:
    """The wind model a scenario asks for.

    Parameters
    ----------
    environment : :class:`planner.scenario.Environment`
    route : the route (a weather file's wind needs it)
    race_start : the race's start (a weather file's wind needs it)
    member : a weather file's ensemble member, or None for the members' mean

    Returns
    -------
    :class:`TableWind` when ``wind_file`` is given, else :class:`ConstantWind` (calm at
    zero speed)

    Raises
    ------
    InputError : a wind key is wrong, or the table is malformed
    """
    if getattr(environment, "weather_file", None) is not None:
        return weather_wind(environment.weather_file, route, race_start, member)
    if environment.wind_file is not None:
        if environment.wind_speed_mps:
            raise InputError(
                "environment.wind_file and environment.wind_speed_mps are both given; use one of them."
            )
        return TableWind.from_csv(environment.wind_file)
    speed, direction = environment.wind_speed_mps, environment.wind_from_deg
    if not (math.isfinite(speed) and speed >= 0.0):
        raise InputError(f"environment.wind_speed_mps must be a non-negative speed in m/s, not {speed!r}.")
    if not math.isfinite(direction):
        raise InputError(f"environment.wind_from_deg must be a direction in degrees, not {direction!r}.")
    return ConstantWind(speed, direction)
