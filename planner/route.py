"""The road: distance, elevation, speed limits and (optionally) coordinates and heading.

A :class:`Route` is an immutable profile over distance along the road.  Routes come
from a CSV or GPX file (:func:`load_route`), from the files shipped in ``routes/``
(:func:`load_builtin_route`) or from arrays (:meth:`Route.from_arrays`).

What the importer does to a file, in order (each step adds one sentence to
``Route.import_report``):

1. **Read and validate.**  Bad input raises :class:`planner.errors.InputError` naming the
   file and the line (or, for GPX, the point index).
2. **Distances.**  A ``distance_m``/``distance_km`` column is authoritative (published
   road distance); coordinates then serve only the sun, heading and wind.  Without one,
   distances are summed along the WGS84 ellipsoid between consecutive points
   (``pyproj.Geod(ellps="WGS84").inv``).  A route not starting at 0 is shifted to start
   at 0.
3. **Duplicates.**  A point less than :data:`DUPLICATE_SPACING_M` (0.5 m) beyond the last
   kept point (including a repeated distance) is dropped; a speed-limit change it
   carried moves to the kept point.  A distance column that decreases is an error.
4. **Resampling** (only when smoothing, ``smoothing_m > 0``): a uniform grid with the
   median input spacing clamped to [:data:`MIN_SPACING_M`, :data:`MAX_SPACING_M`]
   (20 m to 200 m).  Elevation and coordinates are interpolated linearly, speed limits
   are carried as steps, and every speed-limit change point is inserted at its exact
   distance (a uniform node closer than a quarter spacing to it gives way).
5. **Smoothing** of elevation with a Gaussian kernel over distance (standard deviation
   ``smoothing_m``, truncated at 4 sigma) on the uniform grid, with odd ("point")
   reflection at both ends: the start and end elevations are kept exactly and a
   constant grade passes unchanged.  The default is :data:`DEFAULT_SMOOTHING_M`
   (200 m); a file may ask for its own default with a comment line
   ``# planner: smoothing_m = VALUE`` (the built-in synthetic routes ask for 0).  The
   report states the largest and RMS deviation from the raw profile, the largest grade
   and the total climb before and after.
6. **Heading** (with coordinates): the WGS84 forward azimuth of travel at every node,
   smoothed on the circle (sine and cosine smoothed separately) with the same kernel.

Two fallbacks read the public survey formats seen in solar-car teams' repositories:
(a) a headerless CSV whose first row is three numbers is read as ``latitude_deg,
longitude_deg, elevation_m``; (b) ``;``- or tab-separated files are accepted (the
delimiter is the most frequent of ``,``, ``;`` and tab on the header line), and the
header names ``Latitude``, ``Longitude``, ``Elevation (metres)`` and ``Distance (KMs)``
(any case) mean ``latitude_deg``, ``longitude_deg``, ``elevation_m`` and
``distance_km``.  A ``name`` column (e.g. town names) is reported and otherwise ignored;
other unknown columns are ignored with a note in the report.  In ``speed_limit_kph`` an
empty cell keeps the previous row's limit and ``none`` lifts the limit from that row on.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError

#: Elevation smoothing length (Gaussian standard deviation) for files that do not say [m].
DEFAULT_SMOOTHING_M = 200.0
#: Bounds of the uniform resampling spacing [m].
MIN_SPACING_M = 20.0
MAX_SPACING_M = 200.0
#: Points closer than this to the previous kept point are duplicates [m].
DUPLICATE_SPACING_M = 0.5
#: The Gaussian kernel is truncated at this many standard deviations [-].
KERNEL_TRUNCATION_SIGMAS = 4.0
#: Stated tolerances of the default smoothing on a highway profile: every raw survey point
#: stays within ELEVATION_TOLERANCE_M of the smoothed profile, and the RMS deviation within
#: ELEVATION_RMS_TOLERANCE_M [m].  A Gaussian of standard deviation sigma lowers a crest of
#: curvature kappa by about kappa sigma^2 / 2: a grade reversal from +7 % to -7 % over 300 m
#: (kappa ~ 4.7e-4 m^-1) loses ~9 m at sigma = 200 m.  Checked on the public WSC 2019 and
#: 2023 surveys (tests/test_route.py); the import report flags a route beyond them.
ELEVATION_TOLERANCE_M = 12.0
ELEVATION_RMS_TOLERANCE_M = 1.0

@functools.lru_cache(maxsize=1)
def _geod():
    """The WGS84 ellipsoid's geodesics (pyproj imported where a route has coordinates)."""
    import pyproj

    return pyproj.Geod(ellps="WGS84")

_STANDARD_COLUMNS = (
    "distance_m",
    "distance_km",
    "latitude_deg",
    "longitude_deg",
    "elevation_m",
    "speed_limit_kph",
    "name",
)
#: Header aliases of public survey files (compared in lower case) -> standard names.
_COLUMN_ALIASES = {
    "latitude": "latitude_deg",
    "longitude": "longitude_deg",
    "elevation": "elevation_m",
    "elevation (metres)": "elevation_m",
    "elevation (m)": "elevation_m",
    "distance (kms)": "distance_km",
    "distance (km)": "distance_km",
    "distance (m)": "distance_m",
}
_SMOOTHING_DIRECTIVE = re.compile(r"^#\s*planner:\s*smoothing_m\s*=\s*(\S+)\s*$")


# --------------------------------------------------------------------------------------
# The route
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Route:
    """A road profile over distance, immutable (its arrays are read-only).

    Parameters
    ----------
    name : short name of the route
    distance_m : node distances along the road, strictly increasing, starting at 0 [m]
    elevation_m : node elevations above sea level, cleaned and smoothed [m]
    speed_limit_kph : speed limit applying from each node on; ``np.inf`` where there is
        none [km h^-1]
    latitude_deg, longitude_deg : node coordinates on WGS84, or None [deg]
    heading_deg : bearing of travel, clockwise from north, or None without coordinates;
        computed from the coordinates when omitted [deg]
    source : file path, or ``"builtin:NAME"``
    import_report : one sentence per thing the importer did

    Notes
    -----
    Equality is identity (``eq=False``): routes hold arrays, which have no single truth
    value.  Evaluations clamp ``s`` to ``[0, length_m]``.
    """

    name: str
    distance_m: np.ndarray
    elevation_m: np.ndarray
    speed_limit_kph: np.ndarray
    latitude_deg: np.ndarray | None = None
    longitude_deg: np.ndarray | None = None
    heading_deg: np.ndarray | None = None
    source: str = ""
    import_report: tuple[str, ...] = ()
    _grade: np.ndarray | None = field(default=None, init=False, repr=False)
    _longitude_unwrapped: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self):
        label = self.source or self.name or "route"
        distance = _frozen_array(self.distance_m)
        n = distance.size
        if distance.ndim != 1 or n < 2:
            raise InputError(f"{label}: a route needs at least 2 points, got {n}.")
        if distance[0] != 0.0:
            raise InputError(f"{label}: distance_m must start at 0, not {distance[0]:g} m.")
        _require_strictly_increasing(distance, label)
        elevation = _frozen_array(self.elevation_m)
        limits = _frozen_array(self.speed_limit_kph)
        for column, values in (("elevation_m", elevation), ("speed_limit_kph", limits)):
            if values.shape != distance.shape:
                raise InputError(f"{label}: {column} has {values.size} values for {n} points.")
        _require_finite(elevation, "elevation_m", label)
        if np.any(np.isnan(limits)) or np.any(limits <= 0.0):
            raise InputError(f"{label}: speed_limit_kph must be positive (np.inf for none).")
        object.__setattr__(self, "distance_m", distance)
        object.__setattr__(self, "elevation_m", elevation)
        object.__setattr__(self, "speed_limit_kph", limits)
        object.__setattr__(self, "import_report", tuple(self.import_report))
        object.__setattr__(self, "_grade", _frozen_array(node_slopes(distance, elevation)))
        self._freeze_coordinates(label)

    def _freeze_coordinates(self, label):
        if (self.latitude_deg is None) != (self.longitude_deg is None):
            raise InputError(f"{label}: give both latitude_deg and longitude_deg, or neither.")
        if self.latitude_deg is None:
            if self.heading_deg is not None:
                raise InputError(f"{label}: heading_deg needs latitude_deg and longitude_deg.")
            return
        latitude = _frozen_array(self.latitude_deg)
        longitude = _frozen_array(self.longitude_deg)
        for column, values in (("latitude_deg", latitude), ("longitude_deg", longitude)):
            if values.shape != self.distance_m.shape:
                raise InputError(
                    f"{label}: {column} has {values.size} values for {self.distance_m.size} points."
                )
            _require_finite(values, column, label)
        _require_coordinate_ranges(latitude, longitude, label)
        if self.heading_deg is None:
            heading = node_headings(latitude, longitude, label)
        else:
            heading = np.asarray(self.heading_deg, dtype=float)
            if heading.shape != self.distance_m.shape:
                raise InputError(
                    f"{label}: heading_deg has {heading.size} values for {self.distance_m.size} points."
                )
            _require_finite(heading, "heading_deg", label)
        object.__setattr__(self, "latitude_deg", latitude)
        object.__setattr__(self, "longitude_deg", longitude)
        object.__setattr__(self, "heading_deg", _frozen_array(_wrap_degrees(heading)))
        object.__setattr__(self, "_longitude_unwrapped", _frozen_array(np.unwrap(longitude, period=360.0)))

    def __repr__(self):
        return (
            f"Route(name={self.name!r}, length {self.length_m / 1000.0:.3f} km, "
            f"{self.distance_m.size} points, coordinates={self.has_coordinates}, "
            f"source={self.source!r})"
        )

    # ---- size ------------------------------------------------------------------------
    @property
    def length_m(self) -> float:
        """Length of the route [m]."""
        return float(self.distance_m[-1])

    @property
    def has_coordinates(self) -> bool:
        """True when the route carries latitude, longitude and heading."""
        return self.latitude_deg is not None

    def _clamp(self, s):
        return np.clip(np.asarray(s, dtype=float), 0.0, self.length_m)

    # ---- elevation and grade ---------------------------------------------------------
    def elevation_at(self, s) -> np.ndarray:
        """Elevation at distances ``s``, linear between nodes.

        Parameters
        ----------
        s : distance(s) along the route [m]

        Returns
        -------
        elevation, shaped like ``s`` [m]
        """
        return np.interp(self._clamp(s), self.distance_m, self.elevation_m)

    def grade_at(self, s) -> np.ndarray:
        """Road grade (rise over run) at distances ``s``, continuous in ``s``.

        The grade at a node is the second-order finite-difference slope of the (smoothed)
        elevation (:func:`node_slopes`); between nodes it is interpolated linearly.

        Parameters
        ----------
        s : distance(s) along the route [m]

        Returns
        -------
        grade, shaped like ``s`` [-]
        """
        return np.interp(self._clamp(s), self.distance_m, self._grade)

    def mean_grade_between(self, s0, s1) -> np.ndarray:
        """Mean grade between two distances, (elev(s1) - elev(s0)) / (s1 - s0).

        Where ``s1 == s0`` the grade at that point is returned.

        Parameters
        ----------
        s0, s1 : start and end distance(s) [m]

        Returns
        -------
        mean grade [-]
        """
        s0 = self._clamp(s0)
        s1 = self._clamp(s1)
        run = s1 - s0
        same = run == 0.0
        rise = self.elevation_at(s1) - self.elevation_at(s0)
        mean = rise / np.where(same, 1.0, run)
        return np.where(same, self.grade_at(s0), mean)

    def segment_grade_at(self, s) -> np.ndarray:
        """Grade (rise over run) of the polyline segment between the route's points that
        holds each distance: the segment ahead at a point, the end segments beyond the ends.

        Parameters
        ----------
        s : distance(s) along the route [m]

        Returns
        -------
        grade, shaped like ``s`` [-]
        """
        points = self.distance_m
        segment = np.clip(np.searchsorted(points, np.asarray(s, dtype=float), side="right") - 1, 0, points.size - 2)
        return (self.elevation_m[segment + 1] - self.elevation_m[segment]) / (points[segment + 1] - points[segment])

    def total_climb_m(self) -> float:
        """Sum of the positive elevation steps between consecutive nodes [m]."""
        return float(np.sum(np.clip(np.diff(self.elevation_m), 0.0, None)))

    def max_abs_grade(self) -> float:
        """Largest |grade_at| anywhere on the route (reached at a node) [-]."""
        return float(np.max(np.abs(self._grade)))

    # ---- speed limits ----------------------------------------------------------------
    def speed_limit_at(self, s) -> np.ndarray:
        """Speed limit at distances ``s``, a right-continuous step.

        At a change point the new limit applies.

        Parameters
        ----------
        s : distance(s) along the route [m]

        Returns
        -------
        speed limit, ``np.inf`` where there is none [km h^-1]
        """
        index = np.searchsorted(self.distance_m, self._clamp(s), side="right") - 1
        return self.speed_limit_kph[np.clip(index, 0, self.distance_m.size - 1)]

    def speed_limit_changes(self) -> np.ndarray:
        """Distances where the speed limit changes value, excluding the start [m]."""
        changed = self.speed_limit_kph[1:] != self.speed_limit_kph[:-1]
        return self.distance_m[1:][changed].copy()

    # ---- coordinates -----------------------------------------------------------------
    def _require_coordinates(self, what):
        if not self.has_coordinates:
            raise InputError(
                f"{self.source or self.name or 'route'}: {what} needs a route with "
                "latitude_deg and longitude_deg, and this one has none."
            )

    def heading_at(self, s) -> np.ndarray:
        """Bearing of travel at distances ``s``, interpolated on the circle.

        The sine and cosine of the node headings are interpolated linearly and recombined,
        so a heading crossing north does not swing through south.

        Parameters
        ----------
        s : distance(s) along the route [m]

        Returns
        -------
        heading clockwise from north, in [0, 360) [deg]

        Raises
        ------
        InputError : the route has no coordinates
        """
        self._require_coordinates("the heading")
        s = self._clamp(s)
        radians = np.radians(self.heading_deg)
        east = np.interp(s, self.distance_m, np.sin(radians))
        north = np.interp(s, self.distance_m, np.cos(radians))
        return _wrap_degrees(np.degrees(np.arctan2(east, north)))

    def position_at(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude at distances ``s``, linear between nodes.

        Parameters
        ----------
        s : distance(s) along the route [m]

        Returns
        -------
        (latitude [deg], longitude in [-180, 180) [deg])

        Raises
        ------
        InputError : the route has no coordinates
        """
        self._require_coordinates("a position")
        s = self._clamp(s)
        latitude = np.interp(s, self.distance_m, self.latitude_deg)
        longitude = np.interp(s, self.distance_m, self._longitude_unwrapped)
        return latitude, (longitude + 180.0) % 360.0 - 180.0

    # ---- construction ----------------------------------------------------------------
    @classmethod
    def from_arrays(
        cls,
        distance_m,
        elevation_m,
        speed_limit_kph=None,
        latitude_deg=None,
        longitude_deg=None,
        name="",
        source="",
        smoothing_m=0.0,
    ) -> "Route":
        """Build a route from arrays, optionally resampled and smoothed.

        Parameters
        ----------
        distance_m : distances along the road, strictly increasing [m]; None to sum them
            along the WGS84 ellipsoid from the coordinates.  Shifted to start at 0.
        elevation_m : elevations [m]
        speed_limit_kph : limit applying from each point on, ``np.inf`` for none; None
            for no limits [km h^-1]
        latitude_deg, longitude_deg : WGS84 coordinates, or None [deg]
        name, source : labels carried by the route
        smoothing_m : Gaussian smoothing length [m]; 0 keeps the points exactly as given
            (no resampling, no smoothing)

        Returns
        -------
        Route

        Raises
        ------
        InputError : arrays of different lengths, non-finite values, distance not
            strictly increasing, fewer than 2 points, coordinates out of range or a
            speed limit that is not positive
        """
        label = source or name or "route"
        profile = _profile_from_arrays(
            distance_m, elevation_m, speed_limit_kph, latitude_deg, longitude_deg, label
        )
        return _build_route(profile, name, source, _check_smoothing(smoothing_m, label))


    def repeated(self, laps: int) -> "Route":
        """A circuit driven ``laps`` times: this route (one lap) laid end to end [-].

        The next lap starts at the lap's last point, with the values of the lap's first
        point (its elevation and the limit from there on); a circuit whose end is not at
        its start's height gets a step there, as the data say.
        """
        lap = self.length_m
        count = self.distance_m.size - 1
        pick = lambda values: None if values is None else np.concatenate([values[:-1]] * laps + [values[-1:]])
        distance = np.concatenate([self.distance_m[:-1] + k * lap for k in range(laps)] + [self.distance_m[-1:] + (laps - 1) * lap])
        return Route.from_arrays(
            distance,
            pick(self.elevation_m),
            speed_limit_kph=pick(self.speed_limit_kph),
            latitude_deg=pick(self.latitude_deg),
            longitude_deg=pick(self.longitude_deg),
            name=f"{self.name or 'circuit'} x {laps} laps" if count else self.name,
            source=self.source,
        )

    def section(self, start_m: float, end_m: float) -> "Route":
        """The part of the route from ``start_m`` to ``end_m`` [m], its distance from 0.

        Its first and last points take the elevation, position and limit the route has
        there (linear between points, as everywhere); the points between stay.
        """
        start_m, end_m = float(start_m), float(end_m)
        if not 0.0 <= start_m < end_m <= self.length_m:
            raise ValueError(f"no section {start_m:.1f} m to {end_m:.1f} m of a route of {self.length_m:.1f} m")
        inside = (self.distance_m > start_m) & (self.distance_m < end_m)
        ends = np.array([start_m, end_m])

        def cut(values):
            if values is None:
                return None
            at = np.interp(ends, self.distance_m, values)
            return np.r_[at[0], values[inside], at[1]]

        limits = np.r_[self.speed_limit_at(start_m), self.speed_limit_kph[inside], self.speed_limit_at(end_m)]
        return Route.from_arrays(
            cut(self.distance_m) - start_m,
            cut(self.elevation_m),
            speed_limit_kph=limits,
            latitude_deg=cut(self.latitude_deg),
            longitude_deg=cut(self.longitude_deg),
            name=self.name,
            source=self.source,
        )

    def truncated(self, length_m: float) -> "Route":
        """The route from its start to ``length_m`` [m] (:meth:`section`)."""
        return self.section(0.0, length_m)

    @staticmethod
    def joined(parts, name: str | None = None) -> "Route":
        """Routes driven one after the other, as one route.

        Each part starts where the one before ends, with its own first point's values
        (the one before loses its last point), as :meth:`repeated` lays laps; positions
        are kept only when every part has them.
        """
        parts = list(parts)
        keep_position = all(part.has_coordinates for part in parts)
        pieces = {key: [] for key in ("distance", "elevation", "limit", "latitude", "longitude")}
        offset = 0.0
        for index, part in enumerate(parts):
            last = index == len(parts) - 1
            take = slice(None) if last else slice(None, -1)
            pieces["distance"].append(part.distance_m[take] + offset)
            pieces["elevation"].append(part.elevation_m[take])
            pieces["limit"].append(part.speed_limit_kph[take])
            if keep_position:
                pieces["latitude"].append(part.latitude_deg[take])
                pieces["longitude"].append(part.longitude_deg[take])
            offset += part.length_m
        position = lambda key: np.concatenate(pieces[key]) if keep_position else None
        return Route.from_arrays(
            np.concatenate(pieces["distance"]),
            np.concatenate(pieces["elevation"]),
            speed_limit_kph=np.concatenate(pieces["limit"]),
            latitude_deg=position("latitude"),
            longitude_deg=position("longitude"),
            name=name or " + ".join(str(part.name or "route") for part in parts),
            source=parts[0].source,
        )


# --------------------------------------------------------------------------------------
# Loading files
# --------------------------------------------------------------------------------------
def load_route(path, smoothing_m: float | None = None, name: str | None = None) -> Route:
    """Read a route from a CSV, GPX or KML file (see :func:`_load_route`).

    Every failure the checks do not name more precisely (numbers too large to resample or
    smooth, a cell beyond the CSV reader's limit) still ends in one sentence naming the
    file, never another exception.
    """
    try:
        return _load_route(path, smoothing_m, name)
    except InputError:
        raise
    except (ValueError, OverflowError, MemoryError, csv.Error) as error:
        reason = " ".join(str(error).split()) or type(error).__name__
        raise InputError(f"{path}: cannot be used as a route ({reason}).") from None


def _load_route(path, smoothing_m: float | None = None, name: str | None = None) -> Route:
    """Read a route from a CSV or GPX file, clean, resample and smooth it.

    See the module docstring for the cleaning steps and the accepted CSV dialects (the
    headerless ``latitude,longitude,elevation`` and the ``;``-separated survey files).
    GPX files (by the ``.gpx`` extension or an XML start) are read with gpxpy: all
    track segments concatenated, or the route points (``<rte><rtept>``) if there is no
    track; a point without ``<ele>`` is repaired at the track's ends only.  KML files (by
    the ``.kml`` extension or a ``<kml`` root) are read with the standard library's XML
    parser: a ``gx:Track``'s ``gx:coord`` points, else every ``LineString`` joined.

    Parameters
    ----------
    path : the CSV, GPX or KML file
    smoothing_m : Gaussian elevation smoothing length [m]; None = the file's
        ``# planner: smoothing_m = VALUE`` comment if any, else
        :data:`DEFAULT_SMOOTHING_M`; 0 = no resampling and no smoothing
    name : route name; None = the file name without extension

    Returns
    -------
    Route, with ``import_report`` saying what was done

    Raises
    ------
    InputError : the file is missing, empty or malformed (one sentence naming the file
        and the line or point)
    """
    path = Path(path)
    label = str(path)
    text = _read_text(path, label)
    if _looks_like_kml(path, text):
        profile = _read_kml(text, label)
    elif _looks_like_gpx(path, text):
        profile = _read_gpx(text, label)
    else:
        profile = _read_csv(text, label)
    if smoothing_m is None:
        smoothing_m = profile.file_smoothing_m
        if smoothing_m is None:
            smoothing_m = DEFAULT_SMOOTHING_M
        else:
            profile.report.append(
                f"Used the smoothing of {smoothing_m:g} m asked for by the file's "
                "'planner: smoothing_m' comment."
            )
    smoothing_m = _check_smoothing(smoothing_m, label)
    return _build_route(profile, name if name is not None else path.stem, label, smoothing_m)


def builtin_routes_dir() -> Path:
    """The folder of the routes shipped with the planner, ``<repo>/routes``."""
    return Path(__file__).resolve().parents[1] / "routes"


def _builtin_files() -> list[Path]:
    folder = builtin_routes_dir()
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in (".csv", ".gpx"))


def list_builtin_routes() -> list[tuple[str, str]]:
    """Names and one-line descriptions of the routes in ``routes/``.

    Returns
    -------
    list of (name, description): the name is the file name without extension; the
    description is the file's first line when it is a ``# `` comment (for GPX, the
    file's ``<desc>`` or ``<name>``), else ``""``
    """
    return [(p.stem, _description(p)) for p in _builtin_files()]


def _description(path: Path) -> str:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError):
        return ""
    if path.suffix.lower() == ".gpx":
        match = re.search(r"<desc>(.*?)</desc>", text, re.S) or re.search(r"<name>(.*?)</name>", text, re.S)
        return match.group(1).strip() if match else ""
    first = _text_lines(text)[0] if text else ""
    return first[2:].strip() if first.startswith("# ") else ""


def load_builtin_route(name: str, smoothing_m=None) -> Route:
    """Load one of the routes shipped in ``routes/`` by name.

    Parameters
    ----------
    name : file name without extension (the extension is also accepted)
    smoothing_m : as for :func:`load_route` [m]

    Returns
    -------
    Route with ``source == "builtin:NAME"``

    Raises
    ------
    InputError : no built-in route has that name (the message lists those available)
    """
    path = find_builtin_route(name)
    if path is not None:
        route = load_route(path, smoothing_m=smoothing_m, name=path.stem)
        return dataclasses.replace(route, source=f"builtin:{path.stem}")
    available = ", ".join(builtin_route_names()) or "none"
    raise InputError(
        f"{builtin_routes_dir()}: there is no built-in route named '{str(name).strip()}'; "
        f"the built-in routes are {available}."
    )


def builtin_route_names() -> list[str]:
    """Names of the routes shipped in ``routes/`` (file names without extension)."""
    return [path.stem for path in _builtin_files()]


def find_builtin_route(name: str) -> Path | None:
    """The file of the built-in route ``name`` (with or without extension), or None."""
    wanted = str(name).strip()
    for path in _builtin_files():
        if wanted in (path.stem, path.name):
            return path
    return None


# --------------------------------------------------------------------------------------
# Raw profile: what a file or array said, before cleaning
# --------------------------------------------------------------------------------------
@dataclass
class _RawProfile:
    label: str
    elevation: np.ndarray
    distance: np.ndarray | None = None          # [m], None = from coordinates
    latitude: np.ndarray | None = None
    longitude: np.ndarray | None = None
    limits: np.ndarray | None = None            # [km/h], NaN = unchanged, after reading
    where: list[str] | None = None              # per point: "line 12" / "point 3"
    report: list[str] = field(default_factory=list)
    file_smoothing_m: float | None = None
    drop_duplicates: bool = True                # files yes; from_arrays keeps every point


def _profile_from_arrays(distance, elevation, limits, latitude, longitude, label):
    elevation = _float_array(elevation, "elevation_m", label)
    n = elevation.size
    columns = {"distance_m": distance, "speed_limit_kph": limits,
               "latitude_deg": latitude, "longitude_deg": longitude}
    arrays = {}
    for column, values in columns.items():
        if values is None:
            arrays[column] = None
            continue
        arrays[column] = _float_array(values, column, label)
        if arrays[column].size != n:
            raise InputError(f"{label}: {column} has {arrays[column].size} values for {n} elevations.")
    if n < 2:
        raise InputError(f"{label}: a route needs at least 2 points, got {n}.")
    _require_finite(elevation, "elevation_m", label)
    _require_elevation_range(elevation, label)
    lat, lon = arrays["latitude_deg"], arrays["longitude_deg"]
    if (lat is None) != (lon is None):
        raise InputError(f"{label}: give both latitude_deg and longitude_deg, or neither.")
    if lat is not None:
        _require_finite(lat, "latitude_deg", label)
        _require_finite(lon, "longitude_deg", label)
        _require_coordinate_ranges(lat, lon, label)
    distance = arrays["distance_m"]
    if distance is None and lat is None:
        raise InputError(f"{label}: give distance_m or latitude_deg and longitude_deg.")
    report = []
    if distance is None:
        distance = cumulative_geodesic_distance(lat, lon)
        report.append(
            f"Distances summed along the WGS84 ellipsoid between consecutive points: "
            f"{distance[-1] / 1000.0:,.3f} km."
        )
    _require_finite(distance, "distance_m", label)
    _require_strictly_increasing(distance, label)
    limits = arrays["speed_limit_kph"]
    if limits is None:
        limits = np.full(n, np.inf)
    if np.any(np.isnan(limits)) or np.any(limits <= 0.0):
        raise InputError(f"{label}: speed_limit_kph must be positive (np.inf for none).")
    return _RawProfile(label=label, elevation=elevation, distance=distance, latitude=lat,
                       longitude=lon, limits=limits, report=report, drop_duplicates=False)


# ---- text files ----------------------------------------------------------------------
def _read_text(path: Path, label: str) -> str:
    if not path.exists():
        raise InputError(f"{label}: route file not found.")
    if not path.is_file():
        raise InputError(f"{label}: is not a file.")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as error:
        raise InputError(f"{label}: is not UTF-8 text ({error.reason} at byte {error.start}).") from None
    except OSError as error:
        raise InputError(f"{label}: cannot be read ({error.strerror}).") from None
    if not text.strip():
        raise InputError(f"{label}: the route file is empty.")
    return text


def _text_lines(text: str) -> list[str]:
    r"""The lines of a text file, ended by \n, \r\n or \r only (``str.splitlines`` also
    ends a line at a form feed, U+2028 and other separators, which may sit inside a row)."""
    lines = re.split(r"\r\n|\r|\n", text)
    return lines[:-1] if lines and lines[-1] == "" else lines


def _looks_like_kml(path: Path, text: str) -> bool:
    if path.suffix.lower() == ".kml":
        return True
    head = text.lstrip()[:1000].lower()
    return "<kml" in head


def _looks_like_gpx(path: Path, text: str) -> bool:
    if path.suffix.lower() == ".gpx":
        return True
    head = text.lstrip()[:1000].lower()
    return head.startswith("<?xml") or head.startswith("<gpx")


def _read_csv(text: str, label: str) -> _RawProfile:
    lines = [(number, line) for number, line in enumerate(_text_lines(text), start=1)]
    data = [(number, line) for number, line in lines if line.strip() and not line.lstrip().startswith("#")]
    file_smoothing = _smoothing_directive(lines, label)
    if not data:
        raise InputError(f"{label}: has comment lines but no header and no data.")
    header_number, header_line = data[0]
    delimiter = _delimiter(header_line)
    rows = list(csv.reader([line for _, line in data], delimiter=delimiter))
    numbers = [number for number, _ in data]
    header = [cell.strip() for cell in rows[0]]
    report = []
    if _is_numeric_row(header):
        if len(header) != 3:
            raise InputError(
                f"{label} line {header_number}: there is no header row; name the columns "
                "(distance_m or distance_km, or latitude_deg and longitude_deg, and elevation_m)."
            )
        columns = {"latitude_deg": 0, "longitude_deg": 1, "elevation_m": 2}
        body, body_numbers = rows, numbers
        report.append(
            "The file has no header: its three columns were read as latitude_deg, "
            "longitude_deg and elevation_m."
        )
    else:
        columns, ignored = _map_header(header, label, header_number)
        body, body_numbers = rows[1:], numbers[1:]
        if ignored:
            report.append(f"Ignored unknown column(s): {', '.join(ignored)}.")
    if delimiter != ",":
        report.append(f"Columns separated by {'tab' if delimiter == chr(9) else repr(delimiter)}.")
    if len(body) < 2:
        raise InputError(f"{label}: a route needs at least 2 data rows, found {len(body)}.")
    width = max(columns.values()) + 1
    for row, number in zip(body, body_numbers):
        if len(row) < width:
            raise InputError(
                f"{label} line {number}: has {len(row)} fields, fewer than the {width} the header needs."
            )
    where = [f"line {number}" for number in body_numbers]

    def cells(column):
        return [row[columns[column]].strip() for row in body]

    elevation = _parse_column(cells("elevation_m"), "elevation_m", label, where)
    _require_elevation_range(elevation, label, where)
    profile = _RawProfile(label=label, elevation=elevation, where=where, report=report,
                          file_smoothing_m=file_smoothing)
    if "latitude_deg" in columns:
        profile.latitude = _parse_column(cells("latitude_deg"), "latitude_deg", label, where)
        profile.longitude = _parse_column(cells("longitude_deg"), "longitude_deg", label, where)
        _require_coordinate_ranges(profile.latitude, profile.longitude, label, where)
    if "distance_m" in columns:
        profile.distance = _parse_column(cells("distance_m"), "distance_m", label, where)
    elif "distance_km" in columns:
        profile.distance = 1000.0 * _parse_column(cells("distance_km"), "distance_km", label, where)
    if "speed_limit_kph" in columns:
        limit_cells = ["inf" if c.lower() == "none" else c for c in cells("speed_limit_kph")]
        profile.limits = _parse_column(limit_cells, "speed_limit_kph", label, where,
                                       allow_empty=True, allow_inf=True)
        bad = np.flatnonzero(profile.limits <= 0.0)
        if bad.size:
            i = bad[0]
            raise InputError(
                f"{label} {where[i]}: speed_limit_kph {profile.limits[i]:g} must be positive."
            )
    if "name" in columns:
        names = [name for name in cells("name") if name]
        if names:
            report.append(
                f"The name column labels {len(names)} point(s) ({names[0]} ... {names[-1]}); "
                "the planner does not use it."
            )
    report.insert(0, f"Read {len(body)} points from {label}.")
    return profile


def _smoothing_directive(lines, label):
    for number, line in lines:
        match = _SMOOTHING_DIRECTIVE.match(line.strip())
        if match:
            try:
                value = float(match.group(1))
            except ValueError:
                value = float("nan")
            if not math.isfinite(value) or value < 0.0:
                raise InputError(f"{label} line {number}: smoothing_m '{match.group(1)}' is not a non-negative number.")
            return value
    return None


def _delimiter(header_line: str) -> str:
    counts = {d: header_line.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=counts.get)
    return best if counts[best] > 0 else ","


def _is_numeric_row(cells) -> bool:
    try:
        [float(c) for c in cells]
    except ValueError:
        return False
    return bool(cells)


def _map_header(header, label, line_number):
    columns = {}
    ignored = []
    for index, raw in enumerate(header):
        key = raw.strip().strip('"').lower()
        key = _COLUMN_ALIASES.get(key, key)
        if key not in _STANDARD_COLUMNS:
            ignored.append(raw or f"(unnamed column {index + 1})")
            continue
        if key in columns:
            raise InputError(f"{label} line {line_number}: the header names {key} twice.")
        columns[key] = index
    where = f"{label} line {line_number}"
    if "distance_m" in columns and "distance_km" in columns:
        raise InputError(f"{where}: the header gives both distance_m and distance_km; keep one.")
    if ("latitude_deg" in columns) != ("longitude_deg" in columns):
        raise InputError(f"{where}: the header needs both latitude_deg and longitude_deg, or neither.")
    if "elevation_m" not in columns:
        raise InputError(f"{where}: the header has no elevation_m column (found: {', '.join(header)}).")
    if not ({"distance_m", "distance_km", "latitude_deg"} & columns.keys()):
        raise InputError(
            f"{where}: the header needs distance_m or distance_km, or latitude_deg and "
            f"longitude_deg (found: {', '.join(header)})."
        )
    return columns, ignored


def _parse_column(cells, column, label, where, allow_empty=False, allow_inf=False):
    """Cells of one column as floats; empty cells are NaN where ``allow_empty``."""
    empty = np.array([not cell for cell in cells])
    try:
        values = np.array(["nan" if e else c for c, e in zip(cells, empty)], dtype=float)
        fine = np.isfinite(values) | (empty & allow_empty) | (np.isposinf(values) & allow_inf)
        if fine.all():
            return values
    except ValueError:
        pass
    for cell, place in zip(cells, where):
        if not cell:
            if allow_empty:
                continue
            raise InputError(f"{label} {place}: {column} is empty.")
        try:
            value = float(cell)
        except ValueError:
            raise InputError(f"{label} {place}: {column} '{cell}' is not a number.") from None
        if not math.isfinite(value) and not (allow_inf and value == math.inf):
            raise InputError(f"{label} {place}: {column} '{cell}' is not a finite number.")
    raise AssertionError("unreachable: a bad cell was not found")  # pragma: no cover


# ---- GPX -----------------------------------------------------------------------------
def _read_gpx(text: str, label: str) -> _RawProfile:
    import gpxpy
    import gpxpy.gpx

    try:
        gpx = gpxpy.parse(text)
    except Exception as error:  # gpxpy raises several types (XML, GPX, value errors)
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise InputError(f"{label}: is not a readable GPX file ({reason}).") from None
    points = [p for track in gpx.tracks for segment in track.segments for p in segment.points]
    if points:
        segments = sum(len(track.segments) for track in gpx.tracks)
        what = f"{len(gpx.tracks)} track(s), {segments} segment(s) joined"
        kind = "track point"
    else:
        points = [p for route in gpx.routes for p in route.points]
        what = f"{len(gpx.routes)} route(s)"
        kind = "route point"
    if len(points) < 2:
        raise InputError(f"{label}: a route needs at least 2 track or route points, found {len(points)}.")
    where = [f"{kind} {i}" for i in range(1, len(points) + 1)]
    latitude = np.array([p.latitude for p in points], dtype=float)
    longitude = np.array([p.longitude for p in points], dtype=float)
    for column, values in (("latitude", latitude), ("longitude", longitude)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise InputError(f"{label} {where[bad[0]]}: {column} is not a finite number.")
    _require_coordinate_ranges(latitude, longitude, label, where)
    report = [f"Read {len(points)} points from {label} ({what})."]
    missing = np.array([p.elevation is None for p in points])
    elevation = np.array([np.nan if p.elevation is None else p.elevation for p in points], dtype=float)
    bad = np.flatnonzero(~missing & ~np.isfinite(elevation))
    if bad.size:
        raise InputError(f"{label} {where[bad[0]]}: <ele> is not a finite number.")
    if missing.any():
        elevation = _repaired_elevation(elevation, missing, latitude, longitude, label, where, kind, report)
    _require_elevation_range(elevation, label, where)
    return _RawProfile(label=label, elevation=elevation, latitude=latitude, longitude=longitude,
                       where=where, report=report)


# ---- KML -----------------------------------------------------------------------------
def _kml_points(root) -> tuple[list[tuple[float, ...]], str]:
    """The points of a KML document's tracks: ``gx:Track``'s ``gx:coord`` (lon lat alt)
    if it has any, else every ``LineString``'s ``coordinates`` (lon,lat[,alt] tuples),
    in document order; and what was read."""
    local = lambda element: element.tag.rsplit("}", 1)[-1]
    coords = [element.text or "" for element in root.iter() if local(element) == "coord"]
    if coords:
        return [tuple(text.split()) for text in coords], f"{len(coords)} gx:coord point(s) of gx:Track"
    strings = [element for element in root.iter() if local(element) == "LineString"]
    points = []
    for string in strings:
        for child in string:
            if local(child) == "coordinates":
                points.extend(tuple(item.split(",")) for item in (child.text or "").split())
    return points, f"{len(strings)} LineString(s) joined"


def _read_kml(text: str, label: str) -> _RawProfile:
    """A KML track (Google Earth's ``LineString`` or ``gx:Track``) as a route profile.

    Positions are WGS84 longitude, latitude and altitude [m] (KML's order).  Points
    without an altitude are repaired as a GPX's first points without ``<ele>`` are; a
    track whose altitudes are all 0 (KML's ``clampToGround``) is read as level at 0 m,
    and the import report says so.
    """
    import xml.etree.ElementTree as ElementTree

    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as error:
        raise InputError(f"{label}: is not a readable KML file ({error}).") from None
    points, what = _kml_points(root)
    kind = "KML point"
    if len(points) < 2:
        raise InputError(f"{label}: a route needs at least 2 LineString or gx:Track points, found {len(points)}.")
    where = [f"{kind} {i}" for i in range(1, len(points) + 1)]
    values = np.full((len(points), 3), np.nan)
    for index, point in enumerate(points):
        if len(point) not in (2, 3):
            raise InputError(f"{label} {where[index]}: '{' '.join(point)}' is not longitude, latitude[, altitude].")
        for column, (name, cell) in enumerate(zip(("longitude", "latitude", "altitude"), point)):
            try:
                values[index, column] = float(cell)
            except ValueError:
                raise InputError(f"{label} {where[index]}: {name} '{cell}' is not a number.") from None
            if not math.isfinite(values[index, column]):
                raise InputError(f"{label} {where[index]}: {name} '{cell}' is not a finite number.")
    longitude, latitude, elevation = values.T
    _require_coordinate_ranges(latitude, longitude, label, where)
    report = [f"Read {len(points)} points from {label} ({what})."]
    missing = np.isnan(elevation)
    if missing.any():
        elevation = _repaired_elevation(elevation, missing, latitude, longitude, label, where, kind, report, "altitude")
    if np.all(elevation == 0.0):
        report.append("Every altitude is 0 m (KML's clampToGround): the route is read as level at 0 m.")
    _require_elevation_range(elevation, label, where)
    return _RawProfile(label=label, elevation=elevation, latitude=latitude, longitude=longitude,
                       where=where, report=report)


def _repaired_elevation(elevation, missing, latitude, longitude, label, where, kind, report, field="<ele> elevation") -> np.ndarray:
    """Elevations of the first (or last) points without ``<ele>`` (a KML's altitude: ``field``), filled in and reported.

    A track whose first points have no elevation (a public ASC 2026 track starts so) is
    not refused: those points take the first elevation given, the last points without one
    the last given (nothing lies beyond them to interpolate from; the grade there is taken
    as level), and the report says over how many points and km.  A point without an
    elevation between two that have one is still refused, naming it: it is more likely a
    broken file than a track recorded so.
    """
    known = np.flatnonzero(~missing)
    if known.size < 2:
        raise InputError(
            f"{label}: only {known.size} of {missing.size} {kind}s have an {field}; at least 2 are needed."
        )
    inner = np.flatnonzero(missing[known[0]:known[-1] + 1])
    if inner.size:
        raise InputError(f"{label} {where[known[0] + inner[0]]}: has no {field}.")
    along = cumulative_geodesic_distance(latitude, longitude)
    filled = elevation.copy()
    filled[: known[0]] = elevation[known[0]]
    filled[known[-1] + 1 :] = elevation[known[-1]]
    for count, stretch_m, which, value in (
        (known[0], along[known[0]], "first", elevation[known[0]]),
        (missing.size - 1 - known[-1], along[-1] - along[known[-1]], "last", elevation[known[-1]]),
    ):
        if count:
            report.append(
                f"Repaired the {which} {count} {kind}(s), which have no {field}, over "
                f"{stretch_m / 1000.0:.3f} km: held at the {which} elevation given, {value:g} m."
            )
    return filled


# --------------------------------------------------------------------------------------
# Cleaning
# --------------------------------------------------------------------------------------
def _build_route(profile: _RawProfile, name: str, source: str, smoothing_m: float) -> Route:
    report = profile.report
    distance = _profile_distances(profile)
    keep = _kept_after_duplicates(distance) if profile.drop_duplicates else np.arange(distance.size)
    limits = _forward_filled_limits(profile.limits, distance.size)
    if keep.size < distance.size:
        dropped = distance.size - keep.size
        report.append(
            f"Dropped {dropped} duplicate point(s) less than {DUPLICATE_SPACING_M:g} m beyond "
            "the previous one."
        )
        group_last = np.append(keep[1:] - 1, distance.size - 1)
        limits = limits[group_last]
    else:
        limits = limits[keep]
    if keep.size < 2:
        raise InputError(f"{profile.label}: fewer than 2 distinct points remain after dropping duplicates.")
    distance = distance[keep]
    if distance[0] != 0.0:
        report.append(f"Distances shifted by {-distance[0]:g} m so that the route starts at 0.")
        distance = distance - distance[0]
    elevation = profile.elevation[keep]
    latitude = None if profile.latitude is None else profile.latitude[keep]
    longitude = None if profile.longitude is None else profile.longitude[keep]
    if smoothing_m > 0.0:
        grid, elevation_out, lat_out, lon_out, heading, limits_out = _resample_and_smooth(
            distance, elevation, latitude, longitude, limits, smoothing_m, report, profile.label)
    else:
        grid, elevation_out, lat_out, lon_out, limits_out = distance, elevation, latitude, longitude, limits
        heading = None
        report.append("No resampling and no smoothing (smoothing_m = 0): the points are used as given.")
    route = Route(name=name, distance_m=grid, elevation_m=elevation_out, speed_limit_kph=limits_out,
                  latitude_deg=lat_out, longitude_deg=lon_out, heading_deg=heading, source=source)
    report.extend(_quality_sentences(distance, elevation, route, smoothing_m))
    if route.has_coordinates:
        how = (f"smoothed on the circle with sigma {smoothing_m:g} m" if smoothing_m > 0.0
               else "not smoothed")
        report.append(f"Heading from the WGS84 forward azimuth between consecutive points, {how}.")
    changes = route.speed_limit_changes()
    if changes.size or np.isfinite(route.speed_limit_kph).any():
        report.append(f"Speed limit changes at {changes.size} point(s).")
    object.__setattr__(route, "import_report", tuple(report))
    return route


def _profile_distances(profile: _RawProfile) -> np.ndarray:
    if profile.distance is None:
        distance = cumulative_geodesic_distance(profile.latitude, profile.longitude)
        profile.report.append(
            "Distances summed along the WGS84 ellipsoid between consecutive points: "
            f"{distance[-1] / 1000.0:,.3f} km."
        )
        return distance
    distance = profile.distance
    if profile.where is not None:
        step = np.diff(distance)
        bad = np.flatnonzero(step < 0.0)
        if bad.size:
            i = bad[0] + 1
            raise InputError(
                f"{profile.label} {profile.where[i]}: distance {distance[i]:g} m is less than the "
                f"previous row's {distance[i - 1]:g} m; distance must increase along the route."
            )
        if profile.latitude is not None:
            chord = cumulative_geodesic_distance(profile.latitude, profile.longitude)[-1]
            span = distance[-1] - distance[0]
            profile.report.append(
                f"Distances from the distance column ({span / 1000.0:,.3f} km, authoritative); the "
                f"coordinates, whose geodesic length is {chord / 1000.0:,.3f} km, serve sun, heading "
                "and wind."
            )
    return distance


def _kept_after_duplicates(distance: np.ndarray) -> np.ndarray:
    """Indices of the points kept: each at least DUPLICATE_SPACING_M beyond the last kept."""
    close = np.flatnonzero(np.diff(distance) < DUPLICATE_SPACING_M) + 1
    if close.size == 0:
        return np.arange(distance.size)
    keep = []
    last = -math.inf
    for i, d in enumerate(distance.tolist()):
        if d - last >= DUPLICATE_SPACING_M:
            keep.append(i)
            last = d
    return np.array(keep)


def _forward_filled_limits(limits, n):
    if limits is None:
        return np.full(n, np.inf)
    filled = np.array(limits, dtype=float)
    current = np.inf
    for i, value in enumerate(filled.tolist()):
        if math.isnan(value):
            filled[i] = current
        else:
            current = value
    return filled


def _resample_and_smooth(distance, elevation, latitude, longitude, limits, smoothing_m, report, label="route"):
    length = distance[-1]
    median = float(np.median(np.diff(distance)))
    target = min(max(median, MIN_SPACING_M), MAX_SPACING_M)
    intervals = max(1, math.ceil(length / target - 1e-9))
    uniform = np.linspace(0.0, length, intervals + 1)
    spacing = length / intervals
    report.append(
        f"Resampled to a uniform {spacing:.1f} m spacing ({uniform.size} points; median input "
        f"spacing {median:.1f} m, clamped to {MIN_SPACING_M:g}-{MAX_SPACING_M:g} m)."
    )
    smooth_uniform = gaussian_smooth(np.interp(uniform, distance, elevation), spacing, smoothing_m)
    report.append(
        f"Smoothed elevation with a Gaussian kernel over distance, sigma {smoothing_m:g} m, "
        "odd reflection at the ends (start and end elevation kept)."
    )
    change_points = distance[1:][limits[1:] != limits[:-1]]
    grid = _grid_with_change_points(uniform, change_points, spacing)
    if change_points.size:
        report.append(
            f"Kept {change_points.size} speed-limit change point(s) at their exact distances in the grid."
        )
    elevation_out = np.interp(grid, uniform, smooth_uniform)
    limit_index = np.searchsorted(distance, grid, side="right") - 1
    limits_out = limits[np.clip(limit_index, 0, distance.size - 1)]
    if latitude is None:
        return grid, elevation_out, None, None, None, limits_out
    lon_unwrapped = np.unwrap(longitude, period=360.0)
    lat_u = np.interp(uniform, distance, latitude)
    lon_u = np.interp(uniform, distance, lon_unwrapped)
    heading_u = smooth_on_circle(node_headings(lat_u, lon_u, label), spacing, smoothing_m)
    radians = np.radians(heading_u)
    heading = np.degrees(np.arctan2(np.interp(grid, uniform, np.sin(radians)),
                                    np.interp(grid, uniform, np.cos(radians))))
    lat_out = np.interp(grid, distance, latitude)
    lon_out = (np.interp(grid, distance, lon_unwrapped) + 180.0) % 360.0 - 180.0
    return grid, elevation_out, lat_out, lon_out, _wrap_degrees(heading), limits_out


def _grid_with_change_points(uniform, change_points, spacing):
    """The uniform grid plus the change points; inner uniform nodes within spacing/4 give way."""
    if change_points.size == 0:
        return uniform
    targets = np.sort(change_points)
    above = np.clip(np.searchsorted(targets, uniform), 0, targets.size - 1)
    below = np.clip(above - 1, 0, targets.size - 1)
    nearest = np.minimum(np.abs(uniform - targets[above]), np.abs(uniform - targets[below]))
    crowded = nearest < 0.25 * spacing
    crowded[[0, -1]] = False
    return np.union1d(uniform[~crowded], targets)


def _quality_sentences(raw_distance, raw_elevation, route: Route, smoothing_m):
    raw_grade = _max_segment_grade(raw_distance, raw_elevation)
    new_grade = _max_segment_grade(route.distance_m, route.elevation_m)
    raw_climb = float(np.sum(np.clip(np.diff(raw_elevation), 0.0, None)))
    sentences = [
        f"Length {route.length_m / 1000.0:,.3f} km, {route.distance_m.size} points.",
        f"Largest point-to-point |grade| {100 * raw_grade:.2f} % before and {100 * new_grade:.2f} % "
        f"after cleaning; total climb {raw_climb:,.0f} m before and {route.total_climb_m():,.0f} m after.",
    ]
    if smoothing_m > 0.0:
        deviation = route.elevation_at(raw_distance) - raw_elevation
        worst = int(np.argmax(np.abs(deviation)))
        largest = float(abs(deviation[worst]))
        rms = float(np.sqrt(np.mean(deviation ** 2)))
        within = largest <= ELEVATION_TOLERANCE_M and rms <= ELEVATION_RMS_TOLERANCE_M
        sentences.append(
            f"Smoothed elevation differs from the raw points by {largest:.2f} m at most (at "
            f"{raw_distance[worst] / 1000.0:,.3f} km) and {rms:.2f} m RMS, "
            f"{'within' if within else 'BEYOND'} the stated tolerances of "
            f"{ELEVATION_TOLERANCE_M:g} m and {ELEVATION_RMS_TOLERANCE_M:g} m RMS."
        )
    return sentences


def _max_segment_grade(distance, elevation) -> float:
    return float(np.max(np.abs(np.diff(elevation) / np.diff(distance))))


# --------------------------------------------------------------------------------------
# Numerical building blocks (public for tests and notebooks)
# --------------------------------------------------------------------------------------
def cumulative_geodesic_distance(latitude_deg, longitude_deg) -> np.ndarray:
    """Distance along a polyline on the WGS84 ellipsoid, from its first point.

    Parameters
    ----------
    latitude_deg, longitude_deg : polyline vertices [deg]

    Returns
    -------
    cumulative geodesic distance at each vertex, starting at 0 [m]
    """
    lat = np.asarray(latitude_deg, dtype=float)
    lon = np.asarray(longitude_deg, dtype=float)
    _, _, step = _geod().inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
    return np.concatenate(([0.0], np.cumsum(step)))


def node_slopes(distance_m, elevation_m) -> np.ndarray:
    """Second-order slope of a profile at its nodes, from the slopes of its segments.

    Inside, the two adjacent segment slopes are weighted by the opposite segment's
    length (exact for a parabola, like ``numpy.gradient``); at the ends the first (last)
    segment slope is extrapolated with the next one.  A level profile gives exactly 0.

    Parameters
    ----------
    distance_m : node distances, strictly increasing [m]
    elevation_m : node elevations [m]

    Returns
    -------
    slope at every node [-]
    """
    d = np.asarray(distance_m, dtype=float)
    run = np.diff(d)
    slope = np.diff(np.asarray(elevation_m, dtype=float)) / run
    if slope.size == 1:
        return np.repeat(slope, 2)
    before, after = run[:-1], run[1:]
    inner = (after * slope[:-1] + before * slope[1:]) / (before + after)
    first = slope[0] + (slope[0] - slope[1]) * run[0] / (run[0] + run[1])
    last = slope[-1] + (slope[-1] - slope[-2]) * run[-1] / (run[-1] + run[-2])
    return np.concatenate(([first], inner, [last]))


def node_headings(latitude_deg, longitude_deg, label="route") -> np.ndarray:
    """Bearing of travel at each vertex of a polyline on the WGS84 ellipsoid.

    At an inner vertex the direction of the arriving geodesic (reversed back azimuth)
    and of the leaving one (forward azimuth) are averaged as unit vectors weighted by
    their lengths; zero-length segments take the heading of the nearest vertex that
    has one.

    Parameters
    ----------
    latitude_deg, longitude_deg : polyline vertices [deg]
    label : name used in the error message

    Returns
    -------
    heading clockwise from north, in [0, 360) [deg]

    Raises
    ------
    InputError : all vertices are the same point
    """
    lat = np.asarray(latitude_deg, dtype=float)
    lon = np.asarray(longitude_deg, dtype=float)
    forward, back, length = _geod().inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
    arriving = np.radians(np.asarray(back) + 180.0)
    leaving = np.radians(np.asarray(forward))
    length = np.asarray(length)
    east = np.zeros(lat.size)
    north = np.zeros(lat.size)
    east[:-1] += length * np.sin(leaving)
    north[:-1] += length * np.cos(leaving)
    east[1:] += length * np.sin(arriving)
    north[1:] += length * np.cos(arriving)
    defined = np.hypot(east, north) > 1e-9
    if not defined.any():
        raise InputError(f"{label}: all coordinates are the same point, so there is no heading.")
    heading = np.degrees(np.arctan2(east, north))
    if not defined.all():
        index = np.flatnonzero(defined)
        nearest = index[np.clip(np.searchsorted(index, np.arange(lat.size)), 0, index.size - 1)]
        heading = heading[nearest]
    return _wrap_degrees(heading)


def gaussian_smooth(values, spacing_m: float, sigma_m: float) -> np.ndarray:
    """Gaussian smoothing of samples on a uniform grid, odd reflection at both ends.

    The padded signal is point-symmetric about each end sample (``2 y0 - y[k]``), so the
    end values are kept exactly and a linear trend passes through unchanged.

    Parameters
    ----------
    values : samples on a uniform grid
    spacing_m : grid spacing [m]
    sigma_m : standard deviation of the kernel [m]; 0 returns a copy

    Returns
    -------
    smoothed samples, same length
    """
    values = np.asarray(values, dtype=float)
    half_width = math.ceil(KERNEL_TRUNCATION_SIGMAS * sigma_m / spacing_m) if sigma_m > 0 else 0
    if half_width == 0 or values.size < 2:
        return values.copy()
    offsets = np.arange(-half_width, half_width + 1) * spacing_m
    kernel = np.exp(-0.5 * (offsets / sigma_m) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(values, half_width, mode="reflect", reflect_type="odd")
    return np.convolve(padded, kernel, mode="valid")


def smooth_on_circle(angles_deg, spacing_m: float, sigma_m: float) -> np.ndarray:
    """Gaussian smoothing of angles via their sine and cosine (see :func:`gaussian_smooth`).

    Parameters
    ----------
    angles_deg : angles on a uniform grid [deg]
    spacing_m : grid spacing [m]
    sigma_m : kernel standard deviation [m]

    Returns
    -------
    smoothed angles in [0, 360) [deg]
    """
    radians = np.radians(np.asarray(angles_deg, dtype=float))
    east = gaussian_smooth(np.sin(radians), spacing_m, sigma_m)
    north = gaussian_smooth(np.cos(radians), spacing_m, sigma_m)
    return _wrap_degrees(np.degrees(np.arctan2(east, north)))


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------
def _wrap_degrees(angle):
    wrapped = np.mod(angle, 360.0)
    return np.where(wrapped >= 360.0, 0.0, wrapped)


def _frozen_array(values) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


def _float_array(values, column, label) -> np.ndarray:
    try:
        array = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{label}: {column} must be numbers.") from None
    return array


def _require_finite(values, column, label):
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise InputError(f"{label}: {column}[{bad[0]}] is {values[bad[0]]}, not a finite number.")


def _require_strictly_increasing(distance, label):
    bad = np.flatnonzero(np.diff(distance) <= 0.0)
    if bad.size:
        i = bad[0] + 1
        raise InputError(
            f"{label}: distance_m[{i}] = {distance[i]:g} is not greater than "
            f"distance_m[{i - 1}] = {distance[i - 1]:g}; distance must strictly increase."
        )


#: Elevations a road can have [m]: the shore of the Dead Sea is at -430 m, the highest
#: roads lie below 6,000 m; beyond these bounds a value is a unit or typing error.
ELEVATION_RANGE_M = (-1000.0, 10000.0)


def _require_elevation_range(elevation, label, where=None):
    low, high = ELEVATION_RANGE_M
    bad = np.flatnonzero((elevation < low) | (elevation > high))
    if bad.size:
        i = bad[0]
        place = f"{label} {where[i]}" if where is not None else f"{label}: point {i}"
        raise InputError(f"{place}: elevation_m {elevation[i]:g} is outside [{low:g}, {high:g}] m.")


def _require_coordinate_ranges(latitude, longitude, label, where=None):
    for column, values, limit in (("latitude_deg", latitude, 90.0), ("longitude_deg", longitude, 180.0)):
        bad = np.flatnonzero(np.abs(values) > limit)
        if bad.size:
            i = bad[0]
            place = f"{label} {where[i]}" if where is not None else f"{label}: point {i}"
            raise InputError(f"{place}: {column} {values[i]:g} is outside [-{limit:g}, {limit:g}].")


def _check_smoothing(smoothing_m, label) -> float:
    try:
        value = float(smoothing_m)
    except (TypeError, ValueError):
        raise InputError(f"{label}: smoothing_m {smoothing_m!r} is not a number.") from None
    if not math.isfinite(value) or value < 0.0:
        raise InputError(f"{label}: smoothing_m {smoothing_m!r} must be zero or positive.")
    return value
