"""Electrical power from the solar array: a constant, a clear sky (pvlib) or a forecast table.

Every model answers ``power_w(distance_m, time_s)``: the power the array delivers into the
battery bus while the car drives, at a place on the route and a clock time counted in
seconds from the race start.  The optimiser calls it inside the NLP on CasADi symbols; the
re-simulator and the plots call it on numpy arrays.  Both go through one CasADi function,
so they agree to rounding.

Time-dependent models are smooth functions of (distance, time): values on a tensor grid,
interpolated by a cubic B-spline (:class:`GridSpline`).  The spline is the one CasADi's
``interpolant(..., "bspline", ...)`` builds (not-a-knot end conditions, passes through every
grid value); it is fitted here axis by axis, which gives the same function far faster on
the large grids of a multi-day race (the tests check the two agree).

A B-spline is zero outside its grid.  Grids are therefore made wider than the race:
the clear-sky grid runs from 1 h before the start to 2 h after the horizon and one step
beyond each end of the route (``ClearSkySolar.valid_time_s``: later than that the
clear-sky power is zero, so the caller's horizon must bound the race); tables are padded
with copies of their edge values out to ``TABLE_REACH_S`` and ``TABLE_REACH_M`` beyond
their data, so beyond its last row a table holds its last value.
"""

from __future__ import annotations

import csv
import datetime as _dt
import functools
import hashlib
import importlib.metadata
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np

from . import mathops as m
from .cache import stored_arrays
from .errors import InputError
from .tables import number_cell, read_lines
from .weather import read_weather

#: Clear-sky grid spacing along the route [m].  The sun's position moves by about 0.4 deg
#: of latitude or 2 min of solar time per 40 km, so the spline error in distance is small
#: against its error in time.  Measured on the WSC 2023 survey (4 m^2 at 24 %, 4,000
#: random points over 4 days): max 5.8 W, mean 0.36 W against pvlib directly (20 km:
#: 4.5 W and 0.24 W, at three times the build time: 3.1 s against 1.1 s).
CLEAR_SKY_DISTANCE_STEP_M = 40_000.0
#: Clear-sky grid spacing in time [s].
CLEAR_SKY_TIME_STEP_S = 600.0
#: Clear-sky grid margin before the race start and after the horizon [s].
CLEAR_SKY_TIME_BEFORE_S = 3600.0
CLEAR_SKY_TIME_AFTER_S = 7200.0
#: How far beyond their data tables hold their edge values, in time [s] and distance [m].
TABLE_REACH_S = 100 * 86400.0
TABLE_REACH_M = 20_000_000.0
#: Copies of a table's edge values at its own edge spacing before the padding grows [-].
HOLD_UNIFORM_STEPS = 6
#: Time step of the numerical integral of the stationary power [s].
STATIONARY_ENERGY_STEP_S = 60.0
#: Ground reflectance seen by a tilted array (pvlib's default albedo) [-].
GROUND_ALBEDO = 0.25
#: Sampling of the heading for a tilted driving array [m].
HEADING_STEP_M = 2_000.0
#: Width over which the beam on a tilted array is clipped at zero [W m^-2].
BEAM_CLIP_SMOOTHING_W_M2 = 0.5
#: Weather files: clear sky below which the clear-sky index is regularised [W m^-2].
CLEAR_SKY_INDEX_FLOOR_W_M2 = 20.0
#: Weather files: sub-steps of the clear sky's mean over a period [s].
WEATHER_SUBSTEP_S = 300.0
#: Weather files: finest distance step of the grid [m].
WEATHER_MIN_DISTANCE_STEP_M = 5_000.0
#: Cloud cover to GHI (Larson et al. 2016): the share of the clear sky left under full cover [%].
CLOUD_COVER_OFFSET_PERCENT = 35.0

__all__ = [
    "SolarModel",
    "ConstantSolar",
    "ClearSkySolar",
    "TableSolar",
    "WeatherSolar",
    "GridSpline",
    "GridTable",
    "read_grid_table",
    "make_solar_model",
]


# --------------------------------------------------------------------------------------
# A smooth function on a (distance, time) grid
# --------------------------------------------------------------------------------------
def _spline_degree(points: int) -> int:
    """Cubic where the grid has at least 4 points, else the highest degree it carries."""
    return min(3, points - 1)


def _spline_knots(grid: np.ndarray, degree: int) -> np.ndarray:
    """Knots of the not-a-knot interpolating spline of ``degree`` through ``grid``.

    Each end knot is repeated ``degree + 1`` times; for a cubic the interior knots are the
    grid points except the second and the second to last (the not-a-knot condition).
    """
    interior = grid[2:-2] if degree == 3 else grid[:0]
    return np.concatenate([np.repeat(grid[0], degree + 1), interior, np.repeat(grid[-1], degree + 1)])


def _collocation_matrix(grid: np.ndarray, knots: np.ndarray, degree: int) -> np.ndarray:
    """B-spline basis functions evaluated at the grid points, one row per point [-]."""
    return _cached_collocation(grid.tobytes(), knots.tobytes(), degree)


@functools.lru_cache(maxsize=8)
def _cached_collocation(grid_bytes: bytes, knot_bytes: bytes, degree: int) -> np.ndarray:
    grid, knots = np.frombuffer(grid_bytes), np.frombuffer(knot_bytes)
    n = grid.size
    basis = ca.Function.bspline("basis", [list(knots)], list(np.eye(n).ravel()), [degree], n)
    matrix = np.asarray(basis(grid[None, :])).T
    matrix.setflags(write=False)
    return matrix


class GridSpline:
    """Smooth function of (distance, time) through values on a tensor grid.

    A cubic B-spline (lower degree along an axis with fewer than 4 points) that passes
    through every grid value.  It evaluates on floats, numpy arrays and CasADi SX/MX
    symbols through one CasADi function, so numeric and symbolic values agree to rounding.
    Outside the grid it is zero: make the grid wider than any query.

    Parameters
    ----------
    name : name of the CasADi function
    distance_grid_m : grid distances, strictly increasing, at least 2 [m]
    time_grid_s : grid times, strictly increasing, at least 2 [s]
    values : grid values, shape (len(distance_grid_m), len(time_grid_s)) [any unit]
    """

    def __init__(self, name: str, distance_grid_m, time_grid_s, values):
        grids = [np.asarray(distance_grid_m, dtype=float), np.asarray(time_grid_s, dtype=float)]
        values = np.asarray(values, dtype=float)
        if values.shape != (grids[0].size, grids[1].size):
            raise ValueError(f"{name}: values of shape {values.shape} do not match the grid")
        for grid in grids:
            if grid.size < 2 or np.any(np.diff(grid) <= 0.0):
                raise ValueError(f"{name}: a grid axis needs at least 2 increasing points")
        degrees = [_spline_degree(grid.size) for grid in grids]
        knots = [_spline_knots(grid, degree) for grid, degree in zip(grids, degrees)]
        distance_basis, time_basis = (
            _collocation_matrix(grid, knot, degree) for grid, knot, degree in zip(grids, knots, degrees)
        )
        # Tensor-product interpolation separates: values = B_s C B_t^T.
        coefficients = np.linalg.solve(distance_basis, np.linalg.solve(time_basis, values.T).T)
        self.distance_grid_m = grids[0]
        self.time_grid_s = grids[1]
        self._knots, self._degrees, self._coefficients = knots, degrees, coefficients
        spline = ca.Function.bspline(
            name + "_bspline", [list(k) for k in knots], list(coefficients.ravel(order="F")), degrees, 1
        )
        # A wrapper kept as one call node, so that SX expressions can call it (the B-spline
        # node itself cannot be expanded to SX), as they call CasADi's own interpolants.
        point = ca.MX.sym("point", 2)
        self.function = ca.Function(name, [point], [spline(point)], {"never_inline": True})

    def __call__(self, distance_m, time_s):
        """The spline at (distance, time): float, numpy array or CasADi value.

        Parameters
        ----------
        distance_m : distance(s) along the route [m]
        time_s : time(s) since the race start [s]; broadcast against ``distance_m``

        Returns
        -------
        value(s): a float for float inputs, an array of the broadcast shape for arrays, a
        CasADi expression of the (non-scalar) input's shape for symbols
        """
        if m.is_symbolic(distance_m, time_s):
            return _call_symbolic(self.function, distance_m, time_s)
        return _call_numeric(self.function, distance_m, time_s)

    def on_grid(self, distance_m, time_s) -> np.ndarray:
        """The spline on the tensor grid of ``distance_m`` by ``time_s`` (numpy), of shape
        (distances, times), zero outside its grid: the basis matrices of the two axes
        around the coefficients (a night's charge table, 85 places by 900 times, in a few
        milliseconds instead of 60 ms point by point).

        Parameters
        ----------
        distance_m : distances along the route [m]
        time_s : times since the race start [s]
        """
        rows, columns = (
            _basis_matrix(np.asarray(x, dtype=float).ravel(), knots, degree)
            for x, knots, degree in zip((distance_m, time_s), self._knots, self._degrees)
        )
        # only the coefficients some point reaches
        used = [np.flatnonzero(np.any(matrix != 0.0, axis=0)) for matrix in (rows, columns)]
        if not all(u.size for u in used):
            return np.zeros((rows.shape[0], columns.shape[0]))
        (a, b), (c, d) = ((u[0], u[-1] + 1) for u in used)
        return (rows[:, a:b] @ self._coefficients[a:b, c:d]) @ columns[:, c:d].T


def _basis_matrix(points: np.ndarray, knots: np.ndarray, degree: int) -> np.ndarray:
    """The B-spline basis functions of ``knots`` at ``points``, one row a point (de Boor's
    recursion, the ``degree + 1`` functions alive at each point), rows of points outside
    the knots zero (the spline is zero there)."""
    count = knots.size - degree - 1
    matrix = np.zeros((points.size, count))
    inside = (points >= knots[0]) & (points <= knots[-1])
    x = points[inside]
    # the knot span of each point; the last point of the last span belongs to it
    span = np.clip(np.searchsorted(knots, x, side="right") - 1, degree, count - 1)
    basis = [np.ones(x.size)]
    for j in range(1, degree + 1):
        left = [x - knots[span + 1 - r] for r in range(1, j + 1)]
        right = [knots[span + r] - x for r in range(1, j + 1)]
        saved, grown = np.zeros(x.size), []
        for r in range(j):
            temp = basis[r] / (right[r] + left[j - r - 1])
            grown.append(saved + right[r] * temp)
            saved = left[j - r - 1] * temp
        basis = grown + [saved]
    rows = np.flatnonzero(inside)
    for r, values in enumerate(basis):
        matrix[rows, span - degree + r] = values
    return matrix


def _call_numeric(function: ca.Function, distance_m, time_s):
    distance, time = np.broadcast_arrays(np.asarray(distance_m, dtype=float), np.asarray(time_s, dtype=float))
    if distance.size == 0:
        return np.zeros(distance.shape)
    values = np.asarray(function(np.vstack([distance.ravel(), time.ravel()]))).reshape(distance.shape)
    return float(values) if values.ndim == 0 else values


def _as_casadi(value):
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        return value
    return ca.DM(np.asarray(value, dtype=float))


def _call_symbolic(function: ca.Function, distance_m, time_s):
    distance, time = _as_casadi(distance_m), _as_casadi(time_s)
    shape = distance.shape if distance.numel() > 1 else time.shape
    count = shape[0] * shape[1]
    rows = []
    for value in (distance, time):
        if value.numel() == 1:
            rows.append(ca.repmat(value, 1, count))
        elif value.numel() == count:
            rows.append(ca.reshape(value, 1, count))
        else:
            raise ValueError(f"cannot broadcast shapes {distance.shape} and {time.shape}")
    # one mapped call node rather than one call per point: a smaller graph, built faster
    mapped = function.map(count) if count > 1 else function
    return ca.reshape(mapped(ca.vertcat(*rows)), shape[0], shape[1])


# --------------------------------------------------------------------------------------
# The models
# --------------------------------------------------------------------------------------
class SolarModel:
    """Power from the solar array into the battery bus.

    Attributes
    ----------
    time_dependent : True when the power changes with the clock (the NLP then needs time
        as a state)
    """

    time_dependent: bool = False

    def power_w(self, distance_m, time_s):
        """Power into the battery bus while driving.

        Parameters
        ----------
        distance_m : distance along the route [m]; float, numpy or CasADi SX/MX
        time_s : time since the race start [s]; broadcast against ``distance_m``

        Returns
        -------
        power [W], of the broadcast shape (a float for float inputs)
        """
        raise NotImplementedError

    def stationary_power_w(self, distance_m, time_s):
        """Power into the battery bus while parked (array at its stationary tilt).

        Parameters
        ----------
        distance_m : where the car is parked [m]; numpy
        time_s : time since the race start [s]

        Returns
        -------
        power [W]
        """
        return self.power_w(distance_m, time_s)

    def stationary_energy_j(self, distance_m: float, t0_s: float, t1_s: float) -> float:
        """Energy collected while parked at one place from ``t0_s`` to ``t1_s``.

        The trapezoidal integral of :meth:`stationary_power_w` on steps of at most
        ``STATIONARY_ENERGY_STEP_S``; negative when ``t1_s < t0_s``.

        Parameters
        ----------
        distance_m : where the car is parked [m]
        t0_s, t1_s : start and end of the stop, since the race start [s]

        Returns
        -------
        energy [J]
        """
        return float(self.stationary_energies_j([distance_m], [t0_s], [t1_s])[0])

    def stationary_energies_j(self, distance_m, t0_s, t1_s) -> np.ndarray:
        """:meth:`stationary_energy_j` of many stops at once, with one call of
        :meth:`stationary_power_w` for them all (a charge table's values).

        A subclass that gives its own :meth:`stationary_energy_j` and not this method
        gets this method as a loop over its own (:meth:`__init_subclass__`).

        Parameters
        ----------
        distance_m, t0_s, t1_s : places [m] and the starts and ends of the stops, since
            the race start [s]; arrays of one length

        Returns
        -------
        energies [J], one a stop
        """
        places, starts, ends = (np.asarray(values, dtype=float).ravel() for values in (distance_m, t0_s, t1_s))
        energies = np.zeros(places.size)
        # the class's own (a wrapper forwarding attributes to its base must not hand over the base's)
        on_grid = getattr(type(self), "stationary_power_grid_w", None)
        alone = np.arange(places.size)
        if on_grid is not None:
            # the places of one span (a night's table) on one grid of times, in one product
            spans = {}
            for k, span in enumerate(zip(starts, ends)):
                spans.setdefault(span, []).append(k)
            for (a, b), stops in spans.items():
                if len(stops) > 1:
                    grid = np.linspace(a, b, max(2, math.ceil(abs(b - a) / STATIONARY_ENERGY_STEP_S)) + 1)
                    power = on_grid(self, places[stops], grid)
                    energies[stops] = np.sum(0.5 * (power[:, 1:] + power[:, :-1]) * np.diff(grid), axis=1)
            alone = np.asarray([stops[0] for stops in spans.values() if len(stops) == 1], dtype=int)
        if alone.size:
            energies[alone] = _energies_point_by_point(self, places[alone], starts[alone], ends[alone])
        return energies

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "stationary_energy_j" in vars(cls) and "stationary_energies_j" not in vars(cls):
            cls.stationary_energies_j = _energies_one_by_one


    def check_plan_times(self, time_s) -> None:
        """Refuse a plan whose clock the model does not cover; every time is covered here.

        Parameters
        ----------
        time_s : the plan's clock, seconds since the start [s]
        """


def _energies_point_by_point(model, places, starts, ends) -> np.ndarray:
    """Parked charges of stops on spans of their own, every stop's times in one call of
    ``model.stationary_power_w`` [J]."""
    grids = [np.linspace(a, b, max(2, math.ceil(abs(b - a) / STATIONARY_ENERGY_STEP_S)) + 1) for a, b in zip(starts, ends)]
    times = np.concatenate(grids)
    sizes = [grid.size for grid in grids]
    power = np.broadcast_to(np.asarray(model.stationary_power_w(np.repeat(places, sizes), times), dtype=float), times.shape)
    energies, first = np.empty(len(grids)), 0
    for k, grid in enumerate(grids):
        own = power[first : first + grid.size]
        energies[k] = np.sum(0.5 * (own[1:] + own[:-1]) * np.diff(grid))
        first += grid.size
    return energies


def _energies_one_by_one(model, distance_m, t0_s, t1_s) -> np.ndarray:
    """:meth:`SolarModel.stationary_energies_j` of a model with its own single-stop integral [J]."""
    return np.asarray([model.stationary_energy_j(float(d), float(a), float(b)) for d, a, b in zip(
        np.ravel(distance_m), np.ravel(t0_s), np.ravel(t1_s))], dtype=float)


class ConstantSolar(SolarModel):
    """The same power day and night, driving or parked (INTERFACE.md, ``model = "constant"``).

    Parameters
    ----------
    power_w : power into the battery bus [W]
    """

    time_dependent = False

    def __init__(self, power_w: float):
        self.power = float(power_w)

    def power_w(self, distance_m, time_s):
        """The constant power, shaped like the inputs [W] (see :meth:`SolarModel.power_w`)."""
        return self.power + 0.0 * distance_m + 0.0 * time_s

    def stationary_energy_j(self, distance_m: float, t0_s: float, t1_s: float) -> float:
        """``power * (t1_s - t0_s)`` [J] (see :meth:`SolarModel.stationary_energy_j`)."""
        return self.power * (float(t1_s) - float(t0_s))

    def stationary_energies_j(self, distance_m, t0_s, t1_s) -> np.ndarray:
        """``power * (t1_s - t0_s)`` of each stop [J]."""
        return self.power * (np.asarray(t1_s, dtype=float).ravel() - np.asarray(t0_s, dtype=float).ravel())


def _timestamps(race_start: _dt.datetime, time_s):
    import pandas as pd

    return pd.Timestamp(race_start) + pd.to_timedelta(np.asarray(time_s, dtype=float), unit="s")


def _sun_and_turbidity(latitude, longitude, altitude, timestamps, places):
    """Sun position and Linke turbidity at each point, one pvlib call per distinct place.

    Parameters
    ----------
    latitude, longitude, altitude : per distinct place [deg], [deg], [m]
    timestamps : per point, a pandas DatetimeIndex with time zone
    places : per point, the index of its place

    Returns
    -------
    (apparent zenith [deg], azimuth [deg], Linke turbidity [-]), per point
    """
    import pvlib

    zenith, azimuth, turbidity = (np.empty(len(timestamps)) for _ in range(3))
    order = np.argsort(places, kind="stable")
    bounds = np.searchsorted(places[order], np.arange(len(latitude) + 1))
    for k in range(len(latitude)):
        here = order[bounds[k] : bounds[k + 1]]
        if here.size == 0:
            continue
        location = pvlib.location.Location(latitude[k], longitude[k], altitude=altitude[k])
        sun = location.get_solarposition(timestamps[here])
        zenith[here] = sun["apparent_zenith"].to_numpy()
        azimuth[here] = sun["azimuth"].to_numpy()
        turbidity[here] = np.asarray(
            pvlib.clearsky.lookup_linke_turbidity(timestamps[here], latitude[k], longitude[k])
        )
    return zenith, azimuth, turbidity


def _clear_sky(zenith, turbidity, altitude, timestamps) -> dict:
    """Ineichen-Perez clear-sky ghi, dni, dhi [W m^-2], as ``Location.get_clearsky`` does it."""
    import pvlib

    airmass = pvlib.atmosphere.get_absolute_airmass(
        pvlib.atmosphere.get_relative_airmass(zenith), pvlib.atmosphere.alt2pres(altitude)
    )
    dni_extra = np.asarray(pvlib.irradiance.get_extra_radiation(timestamps), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        sky = pvlib.clearsky.ineichen(zenith, airmass, turbidity, altitude=altitude, dni_extra=dni_extra)
    return {key: np.nan_to_num(np.asarray(sky[key], dtype=float), nan=0.0) for key in ("ghi", "dni", "dhi")}


def _plane_of_array(zenith, azimuth, sky, tilt_deg, surface_azimuth_deg) -> np.ndarray:
    """Irradiance on an array of tilt and azimuth, isotropic sky [W m^-2]; a flat array sees GHI."""
    import pvlib

    if np.isscalar(tilt_deg) and tilt_deg == 0.0:
        # the same as the transposition where dhi = ghi - dni cos(z) (Ineichen's clear sky),
        # and the file's own GHI where a weather file's three columns do not close
        return np.nan_to_num(np.asarray(sky["ghi"], dtype=float), nan=0.0)

    total = pvlib.irradiance.get_total_irradiance(
        surface_tilt=tilt_deg,
        surface_azimuth=surface_azimuth_deg,
        solar_zenith=zenith,
        solar_azimuth=azimuth,
        dni=sky["dni"],
        ghi=sky["ghi"],
        dhi=sky["dhi"],
        albedo=GROUND_ALBEDO,
        model="isotropic",
    )
    return np.nan_to_num(np.asarray(total["poa_global"], dtype=float), nan=0.0)


def _smooth_positive_part(value, width):
    """``max(value, 0)`` smoothed over ``width``: 0 at 0, off by at most ``width / 2``."""
    return 0.5 * (value + m.smooth_abs(value, width) - width)


#: The names of :func:`_tilted_parts`.
TILTED_PARTS = ("diffuse", "beam_level", "beam_north", "beam_east")


@functools.lru_cache(maxsize=1)
def _source_digest() -> str:
    """This module's source, hashed: any change to how the tables are computed is a new key."""
    return hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


def _tilted_parts(zenith, azimuth, sky, tilt_deg) -> dict[str, np.ndarray]:
    """Irradiance on a tilted array split so the array's azimuth enters linearly [W m^-2].

    For an array of tilt beta facing azimuth gamma, pvlib's isotropic model gives
    ``diffuse + max(dni cos(aoi), 0)`` with diffuse = sky (isotropic) + ground reflected
    and ``cos(aoi) = cos z cos beta + sin z sin beta cos(gamma_sun - gamma)``; expanding
    the cosine, the beam is ``level + north * cos(gamma) + east * sin(gamma)``.
    """
    import pvlib

    tilt = np.radians(tilt_deg)
    zen, sun_azimuth = np.radians(zenith), np.radians(azimuth)
    side = sky["dni"] * np.sin(zen) * np.sin(tilt)
    diffuse = np.asarray(pvlib.irradiance.isotropic(tilt_deg, sky["dhi"]), dtype=float) + np.asarray(
        pvlib.irradiance.get_ground_diffuse(tilt_deg, sky["ghi"], albedo=GROUND_ALBEDO), dtype=float
    )
    return {
        "diffuse": diffuse,
        "beam_level": sky["dni"] * np.cos(zen) * np.cos(tilt),
        "beam_north": side * np.cos(sun_azimuth),
        "beam_east": side * np.sin(sun_azimuth),
    }


class ClearSkySolar(SolarModel):
    """Clear-sky sun along the route: pvlib sun position and Ineichen irradiance.

    The sun's position is pvlib's NREL SPA (``Location.get_solarposition``); the clear-sky
    irradiance is Ineichen-Perez with the Linke turbidity looked up in the climatology that
    pvlib ships (``LinkeTurbidities.h5``, read offline), computed as
    ``Location.get_clearsky`` does.  The array is horizontal, or tilted by
    ``array_tilt_deg`` facing the car's heading while driving; parked, it is tilted by
    ``stationary_tilt_deg`` facing the sun's azimuth.  Plane-of-array irradiance is pvlib's
    isotropic-sky transposition with ground albedo ``GROUND_ALBEDO``.
    Power = irradiance * array_area_m2 * array_efficiency.

    Inside the NLP the power is made of :class:`GridSpline` s over a grid every
    ``distance_step_m`` along the route (at least 4 points, plus one step beyond each end)
    and every ``time_step_s`` from ``-CLEAR_SKY_TIME_BEFORE_S`` to ``horizon_s +
    CLEAR_SKY_TIME_AFTER_S``; beyond that window the power is zero.  A tilted driving
    array needs the heading at every metre, not every grid step: its irradiance is split
    into parts that do not depend on the heading (:func:`_tilted_parts`), recombined with
    splines of the heading's sine and cosine every ``HEADING_STEP_M``, and the beam's
    clipping at zero (sun behind the array) is smoothed over
    ``BEAM_CLIP_SMOOTHING_W_M2``.  :meth:`reference_power_w` evaluates pvlib directly,
    to measure the splines' error.

    Parameters
    ----------
    route : a :class:`planner.route.Route` with coordinates
    race_start : start of the race, with a time zone
    horizon_s : latest time the race may need [s]
    array_area_m2 : array area [m^2]
    array_efficiency : array and MPPT, irradiance to bus [-]
    array_tilt_deg : array tilt while driving, facing the heading [deg]
    stationary_tilt_deg : array tilt while parked, facing the sun [deg]
    distance_step_m : grid spacing along the route [m]
    time_step_s : grid spacing in time [s]
    distance_grid_m : the grid along the route instead, beyond both ends [m]
    """

    time_dependent = True

    def __init__(
        self,
        route,
        race_start: _dt.datetime,
        horizon_s: float,
        array_area_m2: float,
        array_efficiency: float,
        array_tilt_deg: float = 0.0,
        stationary_tilt_deg: float = 0.0,
        distance_step_m: float = CLEAR_SKY_DISTANCE_STEP_M,
        time_step_s: float = CLEAR_SKY_TIME_STEP_S,
        distance_grid_m: np.ndarray | None = None,
    ):
        self.route = route
        self.race_start = race_start
        self.horizon_s = float(horizon_s)
        self.power_per_irradiance_m2 = float(array_area_m2) * float(array_efficiency)
        self.array_tilt_deg = float(array_tilt_deg)
        self.stationary_tilt_deg = float(stationary_tilt_deg)
        self.distance_grid_m = (
            _clear_sky_distance_grid(float(route.length_m), distance_step_m)
            if distance_grid_m is None
            else np.asarray(distance_grid_m, dtype=float)
        )
        self.time_grid_s = _clear_sky_time_grid(self.horizon_s, time_step_s)
        #: Times the splines cover; outside them the power is zero [s].
        self.valid_time_s = (float(self.time_grid_s[0]), float(self.time_grid_s[-1]))
        grid_distance, grid_time = np.meshgrid(self.distance_grid_m, self.time_grid_s, indexing="ij")
        # pvlib's sun over the grid is the same for the same places, times and array: kept
        # on disk, a second run of the race neither imports pvlib nor computes it
        tables = stored_arrays(
            "clear-sky", self._table_key(), lambda: self._irradiance_tables(grid_distance.ravel(), grid_time.ravel())
        )

        def spline(name, irradiance):
            values = irradiance.reshape(grid_distance.shape)
            return GridSpline(name, self.distance_grid_m, self.time_grid_s, values)

        self._parked = spline("clear_sky_parked", tables["parked"])
        if self.array_tilt_deg:
            parts = {name: tables[name] for name in TILTED_PARTS}
            self._tilted = {name: spline(f"clear_sky_{name}", values) for name, values in parts.items()}
            self._heading_east, self._heading_north = _heading_splines(route)
        else:
            self._flat = spline("clear_sky_flat", tables["flat"])

    def _table_key(self) -> bytes:
        """Everything the irradiance tables depend on, as bytes (see :func:`planner.cache.stored_arrays`)."""
        latitude, longitude = (np.asarray(v, dtype=float) for v in self.route.position_at(self.distance_grid_m))
        altitude = np.asarray(self.route.elevation_at(self.distance_grid_m), dtype=float)
        try:
            pvlib_version = importlib.metadata.version("pvlib")
        except importlib.metadata.PackageNotFoundError:
            pvlib_version = "?"
        shape = self.distance_grid_m.shape
        numbers = (self.distance_grid_m, self.time_grid_s, *(np.broadcast_to(a, shape) for a in (latitude, longitude, altitude)))
        words = (
            f"{_source_digest()}; pvlib {pvlib_version}; {self.race_start.isoformat()}; {self.route.length_m!r}; "
            f"{self.array_tilt_deg!r}; {self.stationary_tilt_deg!r}"
        )
        return words.encode() + b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in numbers)

    def _irradiance_tables(self, distance_m: np.ndarray, time_s: np.ndarray) -> dict:
        """Plane-of-array irradiance at the grid's points, parked and driving [W m^-2]."""
        zenith, azimuth, sky = self._sun_and_sky(distance_m, time_s)
        tables = {"parked": _plane_of_array(zenith, azimuth, sky, self.stationary_tilt_deg, azimuth)}
        if self.array_tilt_deg:
            tables.update(_tilted_parts(zenith, azimuth, sky, self.array_tilt_deg))
        else:
            tables["flat"] = _plane_of_array(zenith, azimuth, sky, 0.0, 180.0)
        return tables

    def _sun_and_sky(self, distance_m: np.ndarray, time_s: np.ndarray):
        """Apparent zenith [deg], azimuth [deg] and clear sky {ghi, dni, dhi} [W m^-2] per point.

        Parameters
        ----------
        distance_m : 1-D distances along the route, clamped to it [m]
        time_s : 1-D times since the race start, one per distance [s]
        """
        places, index = np.unique(np.clip(distance_m, 0.0, self.route.length_m), return_inverse=True)
        latitude, longitude = (
            np.broadcast_to(np.asarray(v, dtype=float), places.shape) for v in self.route.position_at(places)
        )
        altitude = np.broadcast_to(np.asarray(self.route.elevation_at(places), dtype=float), places.shape)
        timestamps = _timestamps(self.race_start, time_s)
        with warnings.catch_warnings():
            # pvlib 0.16 still calls pandas' deprecated DatetimeIndex.dayofyear.
            warnings.filterwarnings("ignore", message=".*dayofyear is deprecated.*")
            zenith, azimuth, turbidity = _sun_and_turbidity(latitude, longitude, altitude, timestamps, index)
            return zenith, azimuth, _clear_sky(zenith, turbidity, altitude[index], timestamps)

    def power_w(self, distance_m, time_s):
        """Clear-sky power while driving [W] (see :meth:`SolarModel.power_w`)."""
        if not self.array_tilt_deg:
            return self.power_per_irradiance_m2 * self._flat(distance_m, time_s)
        parts = {name: part(distance_m, time_s) for name, part in self._tilted.items()}
        east = self._heading_east(distance_m, 0.0 * time_s)
        north = self._heading_north(distance_m, 0.0 * time_s)
        beam = parts["beam_level"] + parts["beam_north"] * north + parts["beam_east"] * east
        irradiance = parts["diffuse"] + _smooth_positive_part(beam, BEAM_CLIP_SMOOTHING_W_M2)
        return self.power_per_irradiance_m2 * irradiance

    def stationary_power_w(self, distance_m, time_s):
        """Clear-sky power while parked, array facing the sun [W]; also takes CasADi values."""
        return self.power_per_irradiance_m2 * self._parked(distance_m, time_s)

    def stationary_power_grid_w(self, distance_m, time_s) -> np.ndarray:
        """:meth:`stationary_power_w` at every place of ``distance_m`` [m] at every time of
        ``time_s`` [s] (numpy): shape (places, times) [W]."""
        return self.power_per_irradiance_m2 * self._parked.on_grid(distance_m, time_s)

    def reference_power_w(self, distance_m, time_s, stationary: bool = False) -> np.ndarray:
        """Power computed by pvlib directly at each point, without the splines.

        Parameters
        ----------
        distance_m : distances along the route [m]; numpy
        time_s : times since the race start [s]; broadcast against ``distance_m``
        stationary : the parked array instead of the driving one

        Returns
        -------
        power [W], of the broadcast shape
        """
        distance, time = np.broadcast_arrays(
            np.asarray(distance_m, dtype=float), np.asarray(time_s, dtype=float)
        )
        zenith, azimuth, sky = self._sun_and_sky(distance.ravel(), time.ravel())
        if stationary:
            irradiance = _plane_of_array(zenith, azimuth, sky, self.stationary_tilt_deg, azimuth)
        elif self.array_tilt_deg:
            places = np.clip(distance.ravel(), 0.0, self.route.length_m)
            heading = np.asarray(self.route.heading_at(places), dtype=float)
            irradiance = _plane_of_array(zenith, azimuth, sky, self.array_tilt_deg, heading)
        else:
            irradiance = _plane_of_array(zenith, azimuth, sky, 0.0, 180.0)
        return irradiance.reshape(distance.shape) * self.power_per_irradiance_m2


class WeatherSolar(ClearSkySolar):
    """The sun of a weather file along the route, on the array's plane (``model = "weather"``).

    The file (:mod:`planner.weather`) gives each location's mean irradiance over each
    period.  Each mean is turned into a clear-sky index, its ratio to the mean over the
    same period of the clear sky at that location (:class:`ClearSkySolar`'s Ineichen sky,
    averaged on ``WEATHER_SUBSTEP_S`` sub-steps), per component (GHI, and DNI and DHI when
    the file has them).  The indices are interpolated linearly between locations (held
    beyond the first and last) and between the periods' midpoints, and multiply the clear
    sky on the clear-sky model's grid; so the diurnal shape inside a period is the sun's,
    and a file equal to the clear sky gives the clear sky.  Where the clear sky is below
    ``CLEAR_SKY_INDEX_FLOOR_W_M2`` (the sun at the horizon) the index is
    ``(file + floor - clear) / floor``: 1 where the file equals the clear sky, without
    the ratio's blow-up at sunrise.

    Without DNI and DHI the sky's GHI is split by Erbs' model (``pvlib.irradiance.erbs``)
    for a tilted array.  A file with ``cloud_opacity`` and no ``ghi`` scales the clear
    sky's GHI by the linear cloud-cover model of Larson et al. (2016), as pvlib's former
    forecast module did (``cloud_cover_to_ghi_linear``): ``ghi = ghi_clear (offset + (100
    - offset)(1 - cloud/100)) / 100`` with ``offset = CLOUD_COVER_OFFSET_PERCENT`` (35 %),
    then Erbs' split.  Transposition, the car's heading and the parked array turned to the
    sun are :class:`ClearSkySolar`'s (pvlib's isotropic sky); a flat array sees GHI.

    The grid along the route passes through every location (so the splines pass through
    the file's values there) and splits each stretch between two locations into at least
    two steps (the cubic's overshoot at a sharp change of the sky settles over them), of
    at most ``CLEAR_SKY_DISTANCE_STEP_M``, where the stretch is longer than
    ``WEATHER_MIN_DISTANCE_STEP_M``; its time step is the clear sky's or the shortest
    period, whichever is shorter.

    The race must stay inside the file's span: a start outside it is refused here, a plan
    whose clock leaves it by :meth:`check_plan_times`.

    Parameters
    ----------
    route : a :class:`planner.route.Route` with coordinates
    race_start : start of the race, with a time zone
    horizon_s : latest time the race may need [s]
    array_area_m2 : array area [m^2]
    array_efficiency : array and MPPT, irradiance to bus [-]
    weather : a :class:`planner.weather.WeatherTable` (placed on the route here)
    member : the ensemble member to use, or None for the mean over the members
    array_tilt_deg : array tilt while driving, facing the heading [deg]
    stationary_tilt_deg : array tilt while parked, facing the sun [deg]
    """

    def __init__(self, route, race_start, horizon_s, array_area_m2, array_efficiency, weather, member=None,
                 array_tilt_deg: float = 0.0, stationary_tilt_deg: float = 0.0):
        self.weather = weather.on_route(route)
        weather.check_starts(race_start)
        self.member = member
        self.indices = _clear_sky_indices(weather, route, race_start, member)
        super().__init__(
            route, race_start, horizon_s, array_area_m2, array_efficiency, array_tilt_deg=array_tilt_deg,
            stationary_tilt_deg=stationary_tilt_deg, distance_grid_m=_weather_distance_grid(weather, route),
            time_step_s=min(CLEAR_SKY_TIME_STEP_S, float(np.min(weather.period_s))),
        )

    def _table_key(self) -> bytes:
        """The clear sky's key and the file's: its indices, where and when they hold (a
        weather file's tables must never be read back as the clear sky's or another file's)."""
        parts = [np.asarray(self.indices[name], dtype=float) for name in sorted(self.indices)]
        parts += [np.asarray(self.weather.distance_m, dtype=float), np.asarray(self.weather.midpoints_s(self.race_start), dtype=float)]
        words = f"weather; {sorted(self.indices)}; {[a.shape for a in parts]}".encode()
        return super()._table_key() + words + b"".join(np.ascontiguousarray(a).tobytes() for a in parts)

    def _sun_and_sky(self, distance_m: np.ndarray, time_s: np.ndarray):
        """Sun position [deg] and the file's sky {ghi, dni, dhi} [W m^-2] per point."""
        import pvlib

        zenith, azimuth, clear = super()._sun_and_sky(distance_m, time_s)
        places = np.clip(distance_m, 0.0, self.route.length_m)
        index = {
            name: self.weather.interpolate(values, places, time_s, self.race_start)
            for name, values in self.indices.items()
        }
        sky = {"ghi": index["ghi"] * clear["ghi"]}
        if "dni" in index:
            sky["dni"], sky["dhi"] = index["dni"] * clear["dni"], index["dhi"] * clear["dhi"]
        else:
            day = np.asarray(_timestamps(self.race_start, time_s).day_of_year, dtype=float)
            split = pvlib.irradiance.erbs(sky["ghi"], zenith, day)
            sky["dni"] = np.nan_to_num(np.asarray(split["dni"], dtype=float), nan=0.0)
            sky["dhi"] = np.nan_to_num(np.asarray(split["dhi"], dtype=float), nan=0.0)
        return zenith, azimuth, sky

    def check_plan_times(self, time_s) -> None:
        """Refuse a plan whose clock leaves the file's span (:class:`InputError`)."""
        self.weather.check_covers(self.race_start, time_s)


def _weather_distance_grid(weather, route) -> np.ndarray:
    """Grid along the route through the locations, 0 and the finish, one step beyond each end [m]."""
    length = max(float(route.length_m), 1.0)
    nodes = np.unique(np.concatenate([[0.0, length], np.clip(weather.distance_m, 0.0, length)]))
    pieces = [nodes[:1]]
    for low, high in zip(nodes[:-1], nodes[1:]):
        gap = high - low
        steps = math.ceil(gap / CLEAR_SKY_DISTANCE_STEP_M)
        if gap > WEATHER_MIN_DISTANCE_STEP_M:
            steps = max(steps, 2)
        pieces.append(np.linspace(low, high, max(steps, 1) + 1)[1:])
    inner = np.concatenate(pieces)
    if inner.size < 4:
        inner = np.linspace(0.0, length, 4)
    return np.concatenate([[inner[0] - (inner[1] - inner[0])], inner, [inner[-1] + (inner[-1] - inner[-2])]])


def _period_clear_sky(weather, route, race_start) -> dict[str, np.ndarray]:
    """Mean clear sky {ghi, dni, dhi} over each period at each location, shape (locations, periods) [W m^-2]."""
    periods = weather.period_s.size
    substeps = max(1, int(math.ceil(float(np.max(weather.period_s)) / WEATHER_SUBSTEP_S)))
    fractions = (np.arange(substeps) + 0.5) / substeps
    start_s = np.array([(start - race_start).total_seconds() for start in weather.period_start])
    times = (start_s[:, None] + weather.period_s[:, None] * fractions[None, :]).ravel()
    locations = weather.latitude_deg.size
    altitude = np.asarray(route.elevation_at(np.clip(weather.distance_m, 0.0, route.length_m)), dtype=float)
    altitude = np.broadcast_to(altitude, (locations,))
    timestamps = _timestamps(race_start, np.tile(times, locations))
    places = np.repeat(np.arange(locations), times.size)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*dayofyear is deprecated.*")
        zenith, _, turbidity = _sun_and_turbidity(
            weather.latitude_deg, weather.longitude_deg, altitude, timestamps, places
        )
        sky = _clear_sky(zenith, turbidity, altitude[places], timestamps)
    return {name: values.reshape(locations, periods, substeps).mean(axis=2) for name, values in sky.items()}


def _clear_sky_indices(weather, route, race_start, member) -> dict[str, np.ndarray]:
    """The file's clear-sky indices per component, shape (locations, periods) [-] (see :class:`WeatherSolar`)."""
    clear = _period_clear_sky(weather, route, race_start)
    floor = CLEAR_SKY_INDEX_FLOOR_W_M2
    if weather.has("ghi"):
        names = ("ghi", "dni", "dhi") if weather.has("dni") else ("ghi",)
        return {
            name: (weather.values(name, member) + np.maximum(floor - clear[name], 0.0)) / np.maximum(clear[name], floor)
            for name in names
        }
    cloud = weather.values("cloud_opacity", member)
    offset = CLOUD_COVER_OFFSET_PERCENT
    return {"ghi": (offset + (100.0 - offset) * (1.0 - cloud / 100.0)) / 100.0}


def _heading_splines(route) -> tuple[GridSpline, GridSpline]:
    """Splines over distance of the sine (east) and cosine (north) of the heading [-]."""
    length = max(float(route.length_m), 1.0)
    intervals = max(3, math.ceil(length / HEADING_STEP_M))
    inner = np.linspace(0.0, length, intervals + 1)
    spacing = inner[1] - inner[0]
    distance = np.concatenate([[-spacing], inner, [length + spacing]])
    heading = np.radians(np.asarray(route.heading_at(np.clip(distance, 0.0, length)), dtype=float))
    heading = np.broadcast_to(heading, distance.shape)
    time = np.array([-TABLE_REACH_S, TABLE_REACH_S])
    return tuple(
        GridSpline(f"heading_{name}", distance, time, np.repeat(values[:, None], 2, axis=1))
        for name, values in (("east", np.sin(heading)), ("north", np.cos(heading)))
    )


def _clear_sky_distance_grid(length_m: float, step_m: float) -> np.ndarray:
    """Grid over [0, length] every ~step (at least 4 points) plus one step beyond each end [m]."""
    length = max(length_m, 1.0)
    intervals = max(3, math.ceil(length / step_m))
    inner = np.linspace(0.0, length, intervals + 1)
    spacing = inner[1] - inner[0]
    return np.concatenate([[-spacing], inner, [length + spacing]])


def _clear_sky_time_grid(horizon_s: float, step_s: float) -> np.ndarray:
    """Grid from 1 h before the start to 2 h after the horizon, every ~step [s]."""
    start = -CLEAR_SKY_TIME_BEFORE_S
    end = max(horizon_s, 0.0) + CLEAR_SKY_TIME_AFTER_S
    intervals = max(3, math.ceil((end - start) / step_s))
    return np.linspace(start, end, intervals + 1)


class TableSolar(SolarModel):
    """Power from a forecast table, smooth in time (and distance, when the table has it).

    Parameters
    ----------
    table : a :class:`GridTable` whose ``columns`` hold ``power_w`` [W]
    source : file name, for messages
    """

    time_dependent = True

    def __init__(self, table: "GridTable", source: str = ""):
        self.table = table
        self.source = source
        distance_grid, time_grid, power = table.padded("power_w")
        self._power = GridSpline("table_solar_power", distance_grid, time_grid, power)

    @classmethod
    def from_csv(cls, path, array_area_m2: float, array_efficiency: float) -> "TableSolar":
        """Read a forecast CSV (see :func:`read_grid_table`).

        Columns: ``time_s`` or ``time_h``; ``irradiance_w_m2`` (times area and efficiency)
        or ``power_w``; optionally ``distance_m`` or ``distance_km``.

        Parameters
        ----------
        path : the CSV file
        array_area_m2 : array area, used with ``irradiance_w_m2`` [m^2]
        array_efficiency : irradiance to bus, used with ``irradiance_w_m2`` [-]

        Raises
        ------
        InputError : the file is missing or malformed (naming the file and line)
        """
        columns = ("irradiance_w_m2", "power_w")
        table = read_grid_table(path, [columns], non_negative=columns)
        per_array = "irradiance_w_m2" in table.columns
        if per_array:
            irradiance = table.columns.pop("irradiance_w_m2")
            table.columns["power_w"] = irradiance * (array_area_m2 * array_efficiency)
        model = cls(table, source=Path(path).name)
        model.per_array = per_array  # the power scales with the array's area and efficiency
        return model

    def power_w(self, distance_m, time_s):
        """Tabled power while driving [W] (see :meth:`SolarModel.power_w`)."""
        return self._power(distance_m, time_s)


# --------------------------------------------------------------------------------------
# Tables over (distance, time), shared with the wind model
# --------------------------------------------------------------------------------------
@dataclass
class GridTable:
    """Values read from a CSV on a (distance, time) grid.

    Attributes
    ----------
    distance_m : grid distances, or None for a table in time only [m]
    time_s : grid times, strictly increasing [s]
    columns : value columns, each of shape (len(distance_m) or 1, len(time_s))
    """

    distance_m: np.ndarray | None
    time_s: np.ndarray
    columns: dict[str, np.ndarray]

    def padded(self, column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Grid and values with the edge values held out to the table reach.

        Returns
        -------
        (distance grid [m], time grid [s], values of shape (distances, times))
        """
        values = self.columns[column]
        if self.distance_m is None:
            distance = np.array([-TABLE_REACH_M, TABLE_REACH_M])
            values = np.repeat(values[:1], 2, axis=0)
        else:
            distance, values = _hold_edges(self.distance_m, values, 0, TABLE_REACH_M)
        time, values = _hold_edges(self.time_s, values, 1, TABLE_REACH_S)
        return distance, time, values


def _hold_edges(grid: np.ndarray, values: np.ndarray, axis: int, reach: float):
    """Extend a grid ``reach`` beyond each end, repeating the edge values.

    ``HOLD_UNIFORM_STEPS`` copies at the edge interval come first, over which the spline
    settles onto the held value (a cubic spline's response to the edge decays by about
    2 - sqrt(3) per interval), then steps that double until ``reach`` is passed.
    """
    below = grid[0] - _hold_offsets(grid[1] - grid[0], reach)
    above = grid[-1] + _hold_offsets(grid[-1] - grid[-2], reach)
    low_values = np.repeat(np.take(values, [0], axis=axis), below.size, axis=axis)
    high_values = np.repeat(np.take(values, [-1], axis=axis), above.size, axis=axis)
    return (
        np.concatenate([below[::-1], grid, above]),
        np.concatenate([low_values, values, high_values], axis=axis),
    )


def _hold_offsets(step: float, reach: float) -> np.ndarray:
    """Offsets from a grid end: uniform steps, then doubling steps out past ``reach``."""
    offsets = list(step * np.arange(1, HOLD_UNIFORM_STEPS + 1))
    growing = step
    while offsets[-1] < reach:
        growing *= 2.0
        offsets.append(offsets[-1] + growing)
    return np.array(offsets)


_TIME_COLUMNS = {"time_s": 1.0, "time_h": 3600.0}
_DISTANCE_COLUMNS = {"distance_m": 1.0, "distance_km": 1000.0}


def read_grid_table(path, groups: Sequence[Sequence[str]], non_negative: Sequence[str] = ()) -> GridTable:
    """Read a CSV of values against time, and optionally distance.

    A header row names the columns; ``#`` comment lines and blank lines are skipped; other
    columns are ignored.  Time is ``time_s`` or ``time_h`` (since the race start); an
    optional ``distance_m`` or ``distance_km`` column makes a 2-D table, which must hold
    every (distance, time) pair of its distances and times once, in any order.  Without a
    distance column, times must be strictly increasing.

    Parameters
    ----------
    path : the CSV file
    groups : value columns wanted; from each group of alternative names exactly one must
        be present
    non_negative : value columns that may not be negative

    Returns
    -------
    :class:`GridTable` in SI units ([m], [s]; value columns as read)

    Raises
    ------
    InputError : one sentence naming the file and, where there is one, the line
    """
    path = Path(path)
    label = path.name
    lines = read_lines(path)
    header_number, header = _header(lines, label)
    time_column = _one_of(header, _TIME_COLUMNS, label, header_number, required=True)
    distance_column = _one_of(header, _DISTANCE_COLUMNS, label, header_number, required=False)
    value_columns = [
        _one_of(header, dict.fromkeys(group, 1.0), label, header_number, required=True) for group in groups
    ]
    wanted = [c for c in (time_column, distance_column, *value_columns) if c is not None]
    records = _records(lines, header_number, header, wanted, label)
    for column in non_negative:
        if column in value_columns:
            for number, row in records:
                if row[column] < 0.0:
                    raise InputError(f"{label} line {number}: {column} {row[column]:g} is negative.")
    if len(records) < 2:
        raise InputError(f"{label}: the table needs at least 2 data rows, found {len(records)}.")
    if distance_column is None or len({row[distance_column] for _, row in records}) == 1:
        return _time_table(records, time_column, value_columns, label)
    return _grid_table(records, time_column, distance_column, value_columns, label)


def _is_content(line: str) -> bool:
    stripped = line.strip()
    return bool(stripped) and not stripped.startswith("#")


def _header(lines: list[str], label: str) -> tuple[int, list[str]]:
    for index, line in enumerate(lines):
        if _is_content(line):
            return index + 1, [name.strip() for name in next(csv.reader([line]))]
    raise InputError(f"{label}: the file has no header row.")


def _one_of(header, names: dict, label, line_number, required: bool):
    present = [name for name in names if name in header]
    if len(present) > 1:
        raise InputError(f"{label} line {line_number}: give only one of the columns {' or '.join(present)}.")
    if not present:
        if required:
            raise InputError(f"{label} line {line_number}: the header needs a column {' or '.join(names)}.")
        return None
    return present[0]


def _records(lines, header_number, header, wanted, label) -> list[tuple[int, dict[str, float]]]:
    """Data rows as (line number, {column: value in SI units})."""
    scales = {**_TIME_COLUMNS, **_DISTANCE_COLUMNS}
    records = []
    for index in range(header_number, len(lines)):
        if not _is_content(lines[index]):
            continue
        number = index + 1
        cells = [cell.strip() for cell in next(csv.reader([lines[index]]))]
        if len(cells) != len(header):
            raise InputError(f"{label} line {number}: expected {len(header)} fields, found {len(cells)}.")
        row = {}
        for column in wanted:
            row[column] = number_cell(cells[header.index(column)], label, number, column) * scales.get(column, 1.0)
        records.append((number, row))
    return records


def _time_table(records, time_column, value_columns, label) -> GridTable:
    times = np.array([row[time_column] for _, row in records])
    for (number, _), previous, current in zip(records[1:], times[:-1], times[1:]):
        if current <= previous:
            raise InputError(f"{label} line {number}: {time_column} must increase from row to row.")
    columns = {c: np.array([[row[c] for _, row in records]]) for c in value_columns}
    return GridTable(distance_m=None, time_s=times, columns=columns)


def _grid_table(records, time_column, distance_column, value_columns, label) -> GridTable:
    distances = np.unique([row[distance_column] for _, row in records])
    times = np.unique([row[time_column] for _, row in records])
    seen: dict[tuple[float, float], int] = {}
    columns = {c: np.full((distances.size, times.size), np.nan) for c in value_columns}
    for number, row in records:
        key = (row[distance_column], row[time_column])
        if key in seen:
            raise InputError(
                f"{label} line {number}: this {distance_column} and {time_column} repeat line {seen[key]}."
            )
        seen[key] = number
        i, j = np.searchsorted(distances, key[0]), np.searchsorted(times, key[1])
        for c in value_columns:
            columns[c][i, j] = row[c]
    if len(seen) != distances.size * times.size:
        i, j = np.argwhere(np.isnan(columns[value_columns[0]]))[0]
        raise InputError(
            f"{label}: no row for distance {distances[i] / 1000.0:g} km at time {times[j] / 3600.0:g} h; "
            "a table with distances needs every (distance, time) pair of its distances and times."
        )
    return GridTable(distance_m=distances, time_s=times, columns=columns)


# --------------------------------------------------------------------------------------
# From the scenario
# --------------------------------------------------------------------------------------
def _route_label(route) -> str:
    return getattr(route, "source", "") or getattr(route, "name", "") or "the route"


def make_solar_model(
    solar, route, race_start: _dt.datetime | None, horizon_s: float, stationary_tilt_deg: float = 0.0
) -> SolarModel:
    """The solar model a scenario asks for.

    Parameters
    ----------
    solar : :class:`planner.scenario.Solar`
    route : :class:`planner.route.Route` (clear-sky needs its coordinates)
    race_start : start of the race with a time zone (clear-sky), or None
    horizon_s : latest time since the start the race may need [s]
    stationary_tilt_deg : array tilt while parked, facing the sun [deg]

    Returns
    -------
    :class:`ConstantSolar`, :class:`ClearSkySolar` or :class:`TableSolar`

    Raises
    ------
    InputError : a key the model needs is missing or wrong
    """
    if solar.model == "constant":
        if not math.isfinite(solar.power_w) or solar.power_w < 0.0:
            raise InputError(f"solar.power_w must be a non-negative number of watts, not {solar.power_w!r}.")
        return ConstantSolar(solar.power_w)
    if solar.model == "clear-sky":
        _require_array(solar)
        if race_start is None:
            raise InputError(
                'race.start is required by solar.model = "clear-sky" (the sun needs the date and clock time).'
            )
        if race_start.tzinfo is None or race_start.utcoffset() is None:
            raise InputError(
                f"race.start '{race_start.isoformat()}' has no time zone; "
                "write it with an offset such as +09:30."
            )
        if not route.has_coordinates:
            raise InputError(
                f"{_route_label(route)}: solar.model = \"clear-sky\" needs a route with latitude_deg and "
                "longitude_deg, and this one has none."
            )
        return ClearSkySolar(
            route,
            race_start,
            horizon_s,
            solar.array_area_m2,
            solar.array_efficiency,
            array_tilt_deg=solar.array_tilt_deg,
            stationary_tilt_deg=stationary_tilt_deg,
        )
    if solar.model == "table":
        if solar.file is None:
            raise InputError(
                'solar.model = "table" needs solar.file, the irradiance table, which is not given.'
            )
        _require_array(solar)
        return TableSolar.from_csv(solar.file, solar.array_area_m2, solar.array_efficiency)
    if solar.model == "weather":
        _require_array(solar)
        if race_start is None or race_start.utcoffset() is None:
            raise InputError('race.start with a UTC offset is required by solar.model = "weather".')
        return WeatherSolar(
            route,
            race_start,
            horizon_s,
            solar.array_area_m2,
            solar.array_efficiency,
            read_weather(solar.file),
            member=getattr(solar, "member", None),
            array_tilt_deg=solar.array_tilt_deg,
            stationary_tilt_deg=stationary_tilt_deg,
        )
    raise InputError(
        f"solar.model '{solar.model}' is not one of \"constant\", \"clear-sky\", \"table\" or \"weather\"."
    )


def _require_array(solar) -> None:
    if not (math.isfinite(solar.array_area_m2) and solar.array_area_m2 > 0.0):
        raise InputError(f"solar.array_area_m2 must be a positive area in m^2, not {solar.array_area_m2!r}.")
    if not (math.isfinite(solar.array_efficiency) and 0.0 < solar.array_efficiency <= 1.0):
        raise InputError(f"solar.array_efficiency must be in (0, 1], not {solar.array_efficiency!r}.")
