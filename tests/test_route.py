"""Tests of planner.route: the Route object, the CSV/GPX importer, cleaning and built-ins."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import re
import time
from pathlib import Path

import gpxpy
import gpxpy.gpx
import numpy as np
import pyproj
import pytest
from scipy.integrate import quad

from planner.errors import InputError
from planner.route import (
    DEFAULT_SMOOTHING_M,
    ELEVATION_RMS_TOLERANCE_M,
    ELEVATION_TOLERANCE_M,
    Route,
    builtin_routes_dir,
    gaussian_smooth,
    list_builtin_routes,
    load_builtin_route,
    load_route,
    node_slopes,
)

SHARED_ROUTES = Path(__file__).resolve().parents[2] / "shared" / "routes"
WSC_PUBLISHED_KM = 3022.0  # Darwin -> Adelaide, as published by the World Solar Challenge
GEOD = pyproj.Geod(ellps="WGS84")


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def raises_input_error(path, *fragments, **kwargs):
    """Load ``path`` and return the InputError message, checking it names the file."""
    with pytest.raises(InputError) as info:
        load_route(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message
    assert "\n" not in message
    return message


# --------------------------------------------------------------------------------------
# Geodesy
# --------------------------------------------------------------------------------------
def meridian_arc_m(phi0_deg, phi1_deg):
    """Meridian arc on WGS84 by quadrature of M = a (1 - e^2) / (1 - e^2 sin^2 phi)^1.5."""
    a = 6378137.0
    f = 1.0 / 298.257223563
    e2 = f * (2.0 - f)
    radius = lambda phi: a * (1.0 - e2) / (1.0 - e2 * math.sin(phi) ** 2) ** 1.5
    value, _ = quad(radius, math.radians(phi0_deg), math.radians(phi1_deg), epsabs=1e-9)
    return value


def test_distance_from_coordinates_is_the_wgs84_meridian_arc(tmp_path):
    latitudes = np.linspace(0.0, 1.0, 101)
    rows = "\n".join(f"{lat:.6f},0.0,10.0" for lat in latitudes)
    path = write(tmp_path, "meridian.csv", "latitude_deg,longitude_deg,elevation_m\n" + rows + "\n")
    route = load_route(path, smoothing_m=0)
    expected = meridian_arc_m(0.0, 1.0)
    assert abs(expected - 110_574.0) < 1.0          # one degree of latitude at the equator
    assert abs(route.length_m - expected) < 1e-3     # a meridian is a geodesic
    assert route.distance_m.size == 101
    assert any("WGS84" in line for line in route.import_report)


def test_heading_of_due_east_north_and_west_segments():
    longitudes = np.linspace(0.0, 0.1, 11)
    east = Route.from_arrays(None, np.zeros(11), latitude_deg=np.zeros(11), longitude_deg=longitudes)
    assert np.allclose(east.heading_deg, 90.0, atol=1e-9)
    assert np.allclose(east.heading_at([0.0, 1234.5, east.length_m]), 90.0, atol=1e-9)
    _, _, expected = GEOD.inv(0.0, 0.0, 0.1, 0.0)
    assert east.length_m == pytest.approx(expected, abs=1e-6)
    north = Route.from_arrays(None, np.zeros(11), latitude_deg=longitudes, longitude_deg=np.zeros(11))
    assert np.all(north.heading_at(np.linspace(0, north.length_m, 7)) < 1e-9)   # 0, not 360
    west = Route.from_arrays(None, np.zeros(11), latitude_deg=np.zeros(11), longitude_deg=-longitudes)
    assert np.allclose(west.heading_at(500.0), 270.0, atol=1e-9)


def test_heading_is_interpolated_on_the_circle():
    route = Route("r", np.array([0.0, 1000.0]), np.zeros(2), np.full(2, np.inf),
                  latitude_deg=np.array([0.0, 0.009]), longitude_deg=np.array([0.0, 0.0]),
                  heading_deg=np.array([350.0, 10.0]))
    middle = route.heading_at(500.0)
    assert 0.0 <= middle < 360.0
    assert min(middle, 360.0 - middle) < 1e-9          # north, not south (180)
    assert route.heading_at(250.0) == pytest.approx(355.0, abs=0.05)


def test_position_is_interpolated_across_the_antimeridian():
    route = Route.from_arrays(None, np.zeros(2), latitude_deg=[10.0, 10.0], longitude_deg=[179.9, -179.9])
    lat, lon = route.position_at(route.length_m / 2)
    assert lat == pytest.approx(10.0, abs=1e-3)
    assert abs(abs(lon) - 180.0) < 1e-9
    assert route.heading_at(route.length_m / 2) == pytest.approx(90.0, abs=0.1)
    lat, lon = route.position_at(route.length_m)
    assert lon == pytest.approx(-179.9)


def test_heading_and_position_need_coordinates():
    route = Route.from_arrays([0.0, 100.0], [0.0, 1.0], name="nocoords")
    assert not route.has_coordinates and route.heading_deg is None
    with pytest.raises(InputError, match="nocoords"):
        route.heading_at(10.0)
    with pytest.raises(InputError, match="latitude_deg"):
        route.position_at(10.0)


# --------------------------------------------------------------------------------------
# Route evaluations
# --------------------------------------------------------------------------------------
def test_elevation_grade_and_mean_grade():
    d = np.arange(0.0, 1001.0, 100.0)
    z = 1e-4 * d ** 2                      # grade 2e-4 s, exactly captured by central differences
    route = Route.from_arrays(d, z)
    assert route.elevation_at(150.0) == pytest.approx(0.5 * (z[1] + z[2]))
    inner = d[1:-1]
    assert np.allclose(route.grade_at(inner), 2e-4 * inner)
    assert route.grade_at(450.0) == pytest.approx(0.5 * (route.grade_at(400.0) + route.grade_at(500.0)))
    assert route.mean_grade_between(200.0, 700.0) == pytest.approx((z[7] - z[2]) / 500.0)
    assert route.mean_grade_between(300.0, 300.0) == pytest.approx(route.grade_at(300.0))
    assert route.total_climb_m() == pytest.approx(z[-1] - z[0])
    assert route.grade_at(0.0) == pytest.approx(0.0, abs=1e-12)     # second order at the ends
    assert route.grade_at(1000.0) == pytest.approx(0.2)
    assert route.max_abs_grade() == pytest.approx(0.2)
    shape = route.grade_at(np.zeros((2, 3))).shape
    assert shape == (2, 3)


def test_grade_is_continuous_on_a_kinked_profile():
    route = Route.from_arrays([0.0, 100.0, 200.0, 300.0], [0.0, 0.0, 10.0, 10.0])
    s = np.linspace(0.0, 300.0, 30001)
    jumps = np.abs(np.diff(route.grade_at(s)))
    assert jumps.max() < 1e-3              # no step: linear between node slopes
    assert route.total_climb_m() == pytest.approx(10.0)


def test_node_slopes_match_numpy_second_order_gradient():
    rng = np.random.default_rng(3)
    d = np.cumsum(rng.uniform(1.0, 50.0, 200))
    z = rng.normal(0.0, 5.0, d.size)
    assert np.allclose(node_slopes(d, z), np.gradient(z, d, edge_order=2), rtol=0, atol=1e-12)
    assert np.array_equal(node_slopes(d, np.full(d.size, 7.0)), np.zeros(d.size))   # exactly level
    assert np.array_equal(node_slopes([0.0, 10.0], [1.0, 2.0]), [0.1, 0.1])


def test_speed_limit_is_a_right_continuous_step():
    d = np.array([0.0, 1000.0, 2000.0, 3000.0, 4000.0])
    route = Route.from_arrays(d, np.zeros(5), speed_limit_kph=[100, 100, 60, 60, np.inf])
    assert route.speed_limit_at(2000.0) == 60.0
    assert route.speed_limit_at(1999.999) == 100.0
    assert route.speed_limit_at(4000.0) == np.inf
    assert np.array_equal(route.speed_limit_changes(), [2000.0, 4000.0])
    assert np.array_equal(route.speed_limit_at([0.0, 2500.0, 3999.0]), [100.0, 60.0, 60.0])


def test_route_is_immutable():
    route = Route.from_arrays([0.0, 10.0], [1.0, 2.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        route.name = "other"
    with pytest.raises(ValueError):
        route.elevation_m[0] = 5.0
    assert route.length_m == 10.0 and route.speed_limit_kph.tolist() == [np.inf, np.inf]


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(distance_m=[0.0, 10.0, 10.0], elevation_m=[0, 1, 2]), "distance_m[2]"),
        (dict(distance_m=[0.0, 10.0], elevation_m=[0.0, np.nan]), "elevation_m[1]"),
        (dict(distance_m=[0.0, 10.0], elevation_m=[0.0, 1.0, 2.0]), "values"),
        (dict(distance_m=[0.0], elevation_m=[0.0]), "at least 2"),
        (dict(distance_m=[0.0, 10.0], elevation_m=[0, 0], latitude_deg=[0, 91], longitude_deg=[0, 0]), "latitude_deg"),
        (dict(distance_m=[0.0, 10.0], elevation_m=[0, 0], speed_limit_kph=[50, -5]), "positive"),
    ],
)
def test_from_arrays_validation(kwargs, fragment):
    with pytest.raises(InputError) as info:
        Route.from_arrays(name="arrays", **kwargs)
    assert fragment in str(info.value) and "arrays" in str(info.value)


def test_from_arrays_shifts_to_zero_and_keeps_points_without_smoothing():
    route = Route.from_arrays([500.0, 500.2, 700.0], [1.0, 2.0, 3.0])
    assert np.allclose(route.distance_m, [0.0, 0.2, 200.0], rtol=0, atol=1e-9)  # no duplicate removal
    assert np.array_equal(route.elevation_m, [1.0, 2.0, 3.0])


# --------------------------------------------------------------------------------------
# Validation of files: one sentence naming the file and the line
# --------------------------------------------------------------------------------------
GOOD_HEADER = "distance_m,elevation_m,speed_limit_kph\n"


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("0,1\n10,2\n", ["line 1", "no header"]),
        ("distance_m,height\n0,1\n10,2\n", ["line 1", "elevation_m"]),
        ("elevation_m\n1\n2\n", ["line 1", "distance_m or distance_km"]),
        ("# comment\n" + GOOD_HEADER + "0,1,\n10,abc,\n", ["line 4", "'abc' is not a number"]),
        (GOOD_HEADER + "0,1,\n10,nan,\n", ["line 3", "not a finite number"]),
        (GOOD_HEADER + "0,1,\n10,,\n", ["line 3", "elevation_m is empty"]),
        (GOOD_HEADER + "0,1,\n10,2,\n5,3,\n20,4,\n", ["line 4", "less than"]),
        (GOOD_HEADER + "0,1,\n", ["at least 2"]),
        (GOOD_HEADER + "0,1,50\n10,2,-30\n", ["line 3", "speed_limit_kph", "positive"]),
        (GOOD_HEADER + "0,1,50\n10,2\n", ["line 3", "fields"]),
        ("latitude_deg,longitude_deg,elevation_m\n0,0,1\n95,0,2\n", ["line 3", "latitude_deg 95"]),
        ("latitude_deg,longitude_deg,elevation_m\n0,0,1\n0,-181,2\n", ["line 3", "longitude_deg -181"]),
        ("distance_m,distance_km,elevation_m\n0,0,1\n", ["line 1", "both"]),
        ("latitude_deg,elevation_m\n0,1\n1,2\n", ["line 1", "longitude_deg"]),
        ("# only a comment\n", ["no header"]),
        ("", ["empty"]),
        ("  \n\n", ["empty"]),
    ],
)
def test_csv_validation_errors_name_file_and_line(tmp_path, text, fragments):
    path = write(tmp_path, "bad.csv", text)
    raises_input_error(path, *fragments)


def test_missing_file_is_an_input_error(tmp_path):
    raises_input_error(tmp_path / "nowhere.csv", "not found")


def test_unreadable_gpx_is_an_input_error(tmp_path):
    path = write(tmp_path, "broken.gpx", "<?xml version='1.0'?><gpx><trk><trkseg><trkpt lat='1'")
    raises_input_error(path, "GPX")


def test_gpx_point_without_elevation_names_the_point(tmp_path):
    gpx = gpxpy.gpx.GPX()
    track = gpxpy.gpx.GPXTrack()
    segment = gpxpy.gpx.GPXTrackSegment()
    for i in range(4):
        elevation = None if i == 2 else 10.0
        segment.points.append(gpxpy.gpx.GPXTrackPoint(0.0, 0.001 * i, elevation=elevation))
    track.segments.append(segment)
    gpx.tracks.append(track)
    path = write(tmp_path, "noele.gpx", gpx.to_xml())
    raises_input_error(path, "point 3", "<ele>")


# --------------------------------------------------------------------------------------
# Cleaning
# --------------------------------------------------------------------------------------
def test_duplicates_are_dropped_and_reported(tmp_path):
    rows = [
        "0.0,0.0,10,100",
        "0.0,0.0,10,",          # exact duplicate
        "0.0,0.001,11,",
        "0.0,0.0010001,11,60",  # 1.1 cm further: near duplicate carrying a limit change
        "0.0,0.002,12,",
        "0.0,0.003,13,",
        "0.0,0.003,13,",        # exact duplicate at the end
    ]
    text = "latitude_deg,longitude_deg,elevation_m,speed_limit_kph\n" + "\n".join(rows) + "\n"
    route = load_route(write(tmp_path, "dups.csv", text), smoothing_m=0)
    assert route.distance_m.size == 4
    assert np.all(np.diff(route.distance_m) > 100.0)
    assert any("Dropped 3 duplicate" in line for line in route.import_report)
    # the change carried by the dropped point moves to the kept one (1.1 cm earlier)
    assert route.speed_limit_kph.tolist() == [100.0, 60.0, 60.0, 60.0]
    _, _, expected = GEOD.inv(0.0, 0.0, 0.003, 0.0)
    assert route.length_m == pytest.approx(expected, abs=0.02)


def test_resampling_keeps_speed_limit_change_points_exactly(tmp_path):
    d = np.arange(0.0, 10_001.0, 50.0)
    limits = {0.0: "100", 1250.0: "60", 1300.0: "80", 7777.0: "100"}
    d = np.union1d(d, [7777.0])
    lines = [f"{x:g},{100 + 0.01 * x:.4f},{limits.get(x, '')}" for x in d]
    path = write(tmp_path, "limits.csv", GOOD_HEADER + "\n".join(lines) + "\n")
    route = load_route(path, smoothing_m=200.0)
    assert np.array_equal(route.speed_limit_changes(), [1250.0, 1300.0, 7777.0])
    assert route.speed_limit_at(1250.0) == 60.0 and route.speed_limit_at(1249.99) == 100.0
    assert route.speed_limit_at(7777.0) == 100.0 and route.speed_limit_at(7776.99) == 80.0
    spacing = np.diff(route.distance_m)
    assert spacing.max() <= 1.25 * 50.0 + 1e-9     # uniform nodes near a change give way
    assert np.allclose(route.elevation_m, 100 + 0.01 * route.distance_m)  # a constant grade survives


def test_speed_limit_cells_empty_keeps_and_none_lifts(tmp_path):
    text = GOOD_HEADER + "0,1,\n100,1,80\n200,1,\n300,1,none\n400,1,\n"
    route = load_route(write(tmp_path, "cells.csv", text), smoothing_m=0)
    assert route.speed_limit_kph.tolist() == [np.inf, 80.0, 80.0, np.inf, np.inf]
    assert np.array_equal(route.speed_limit_changes(), [100.0, 300.0])


def test_resampling_spacing_is_the_clamped_median(tmp_path):
    for step, expected in ((5.0, 20.0), (97.0, 97.0), (1000.0, 200.0)):
        d = np.arange(0.0, 100 * step + 1, step)
        route = Route.from_arrays(d, np.zeros(d.size), smoothing_m=100.0)
        assert np.allclose(np.diff(route.distance_m), expected)


def test_smoothing_keeps_endpoints_mean_and_a_linear_trend():
    rng = np.random.default_rng(7)
    d = np.arange(0.0, 20_001.0, 50.0)
    raw = 100.0 + 0.01 * d + rng.normal(0.0, 2.0, d.size)
    route = Route.from_arrays(d, raw, smoothing_m=200.0)
    assert np.array_equal(route.distance_m, d)          # median spacing 50 m: same grid
    assert route.elevation_m[0] == pytest.approx(raw[0], abs=1e-9)
    assert route.elevation_m[-1] == pytest.approx(raw[-1], abs=1e-9)
    # only the 4-sigma (16-node) ends can change the sum; the noise there is 2 m RMS,
    # so the mean moves by ~2 * 2 m * sqrt(16) / 401 = 0.04 m at most (typically less)
    assert abs(route.elevation_m.mean() - raw.mean()) < 0.04
    assert route.max_abs_grade() < 0.5 * np.max(np.abs(np.diff(raw) / np.diff(d)))
    linear = Route.from_arrays(d, 50.0 - 0.03 * d, smoothing_m=500.0)
    assert np.allclose(linear.elevation_m, 50.0 - 0.03 * d, atol=1e-9)


def test_gaussian_smoothing_attenuates_a_sine_as_its_transfer_function():
    x = np.arange(0.0, 60_001.0, 50.0)
    wavelength, sigma = 5000.0, 200.0
    smoothed = gaussian_smooth(np.sin(2 * np.pi * x / wavelength), 50.0, sigma)
    expected = math.exp(-0.5 * (2 * math.pi * sigma / wavelength) ** 2)
    assert np.max(np.abs(smoothed[20:-20])) == pytest.approx(expected, rel=1e-4)


def test_heading_smoothing_on_a_corner():
    # east for 5 km, then north for 5 km, near the equator: the smoothed heading turns
    # gradually (on the circle, never through south) and is exact far from the corner
    lon = np.concatenate((np.linspace(0.0, 0.045, 51), np.full(50, 0.045)))
    lat = np.concatenate((np.zeros(51), np.linspace(0.0, 0.045, 51)[1:]))
    route = Route.from_arrays(None, np.zeros(lat.size), latitude_deg=lat, longitude_deg=lon,
                              smoothing_m=200.0)
    corner = route.distance_m[np.argmin(np.abs(route.position_at(route.distance_m)[1] - 0.045)
                                        + np.abs(route.position_at(route.distance_m)[0]))]
    far_east = route.heading_at(corner - 2000.0)
    far_north = route.heading_at(corner + 2000.0)
    assert far_east == pytest.approx(90.0, abs=0.01)
    assert min(far_north, 360.0 - far_north) < 0.01
    turning = route.heading_at(np.linspace(corner - 2000.0, corner + 2000.0, 401))
    assert np.all((turning <= 90.0 + 1e-6) | (turning >= 360.0 - 1e-6))
    assert np.all(np.diff(turning) <= 1e-9)            # monotone left turn
    assert any("smoothed on the circle" in line for line in route.import_report)


def test_import_report_states_grades_climb_and_deviation(tmp_path):
    d = np.arange(0.0, 5001.0, 25.0)
    z = 100.0 + 3.0 * np.sin(d / 7.0)        # jitter with absurd grades
    path = write(tmp_path, "jitter.csv", "distance_m,elevation_m\n"
                 + "\n".join(f"{x:g},{y:.4f}" for x, y in zip(d, z)) + "\n")
    route = load_route(path)
    report = " ".join(route.import_report)
    assert f"sigma {DEFAULT_SMOOTHING_M:g} m" in report
    assert "before" in report and "after" in report and "RMS" in report
    # the ends keep their raw (jittered) elevation, so only the interior is flat
    interior = route.grade_at(np.linspace(4 * DEFAULT_SMOOTHING_M, 5000.0 - 4 * DEFAULT_SMOOTHING_M, 500))
    assert np.max(np.abs(interior)) < 1e-3 and route.max_abs_grade() < 0.02
    assert route.total_climb_m() < 6.0
    assert route.import_report == tuple(route.import_report)


# --------------------------------------------------------------------------------------
# Formats
# --------------------------------------------------------------------------------------
def test_gpx_round_trip_tracks_and_routes(tmp_path):
    gpx = gpxpy.gpx.GPX()
    track = gpxpy.gpx.GPXTrack()
    points = [(-12.0 - 0.001 * i, 131.0 + 0.0005 * i, 20.0 + 0.1 * i) for i in range(30)]
    for chunk in (points[:12], points[12:]):
        segment = gpxpy.gpx.GPXTrackSegment()
        segment.points.extend(gpxpy.gpx.GPXTrackPoint(lat, lon, elevation=ele) for lat, lon, ele in chunk)
        track.segments.append(segment)
    gpx.tracks.append(track)
    path = write(tmp_path, "ride.gpx", gpx.to_xml())
    route = load_route(path, smoothing_m=0)
    lat, lon, ele = (np.array(column) for column in zip(*points))
    _, _, steps = GEOD.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
    assert route.distance_m.size == 30
    assert route.length_m == pytest.approx(steps.sum(), abs=1e-6)
    assert np.allclose(route.elevation_m, ele)
    assert np.allclose(route.latitude_deg, lat) and np.allclose(route.longitude_deg, lon)
    assert route.name == "ride" and route.source == str(path)

    only_route = gpxpy.gpx.GPX()
    rte = gpxpy.gpx.GPXRoute()
    rte.points.extend(gpxpy.gpx.GPXRoutePoint(la, lo, elevation=el) for la, lo, el in points)
    only_route.routes.append(rte)
    xml_path = write(tmp_path, "planned.xml", only_route.to_xml())   # detected by content
    again = load_route(xml_path, smoothing_m=0)
    assert np.allclose(again.distance_m, route.distance_m)


def test_headerless_three_column_file_is_latitude_longitude_elevation(tmp_path):
    path = write(tmp_path, "baseroute.csv", "-12.0,131.0,20\n-12.01,131.0,21\n-12.02,131.0,22\n")
    route = load_route(path, smoothing_m=0)
    assert np.allclose(route.latitude_deg, [-12.0, -12.01, -12.02])
    assert np.allclose(route.elevation_m, [20, 21, 22])
    assert any("no header" in line for line in route.import_report)


def test_semicolon_file_with_survey_aliases(tmp_path):
    text = ("Latitude;Longitude;Elevation (metres);Distance (KMs);sin_A\n"
            "-12.0;131.0;20;0;0.1\n-12.01;131.0;21;1.5;\n-12.02;131.0;22;3.0;0.2\n")
    route = load_route(write(tmp_path, "track.csv", text), smoothing_m=0)
    assert np.array_equal(route.distance_m, [0.0, 1500.0, 3000.0])   # distance column wins
    report = " ".join(route.import_report)
    assert "sin_A" in report and "authoritative" in report and "';'" in report


def test_file_smoothing_directive_and_explicit_override(tmp_path):
    d = np.arange(0.0, 3001.0, 10.0)
    body = "\n".join(f"{x:g},{5 * np.sin(x / 20):.3f}" for x in d)
    path = write(tmp_path, "raw.csv", "# raw\n# planner: smoothing_m = 0\ndistance_m,elevation_m\n" + body + "\n")
    as_file = load_route(path)
    assert as_file.distance_m.size == d.size and any("asked for" in r for r in as_file.import_report)
    smoothed = load_route(path, smoothing_m=100.0)
    assert smoothed.distance_m.size < d.size and smoothed.max_abs_grade() < as_file.max_abs_grade()


# --------------------------------------------------------------------------------------
# Built-in routes
# --------------------------------------------------------------------------------------
def _generator():
    spec = importlib.util.spec_from_file_location("make_synthetic_routes",
                                                  builtin_routes_dir() / "make_synthetic_routes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_builtin_routes_are_listed_with_descriptions():
    listed = dict(list_builtin_routes())
    assert set(listed) >= {"flat_track", "hilly_road", "wsc_stuart_highway"}
    assert all(description for description in listed.values())
    for name in listed:
        route = load_builtin_route(name)
        assert route.source == f"builtin:{name}" and route.name == name
        assert route.length_m > 0.0


def test_unknown_builtin_names_the_available_ones():
    with pytest.raises(InputError) as info:
        load_builtin_route("nurburgring")
    assert "nurburgring" in str(info.value) and "hilly_road" in str(info.value)
    assert str(info.value).startswith(f"{builtin_routes_dir()}: there is no built-in route named 'nurburgring'")


def test_flat_track():
    route = load_builtin_route("flat_track")
    assert route.length_m == 20_000.0
    assert route.max_abs_grade() == 0.0 and np.all(route.elevation_m == 100.0)
    assert route.speed_limit_changes().size == 0 and np.all(np.isinf(route.speed_limit_kph))


def test_hilly_road_follows_its_formula_and_town_limits():
    generator = _generator()
    route = load_builtin_route("hilly_road")
    assert route.length_m == 60_000.0
    formula = np.array([generator.hilly_elevation(x) for x in route.distance_m])
    assert np.max(np.abs(route.elevation_m - formula)) <= 5e-4     # written to 1 mm
    exact = np.array([generator.hilly_grade(x) for x in route.distance_m])
    assert np.max(np.abs(route.grade_at(route.distance_m) - exact)) < 5e-4
    assert 0.05 < route.max_abs_grade() < 0.065
    assert np.array_equal(route.speed_limit_changes(), [20_000.0, 23_000.0])
    assert route.speed_limit_at(21_500.0) == 60.0 and route.speed_limit_at(30_000.0) == 100.0


def test_wsc_builtin_has_the_published_control_stops():
    generator = _generator()
    route = load_builtin_route("wsc_stuart_highway")
    assert route.length_m == pytest.approx(WSC_PUBLISHED_KM * 1000.0)
    towns = {name: (lat, lon) for name, lat, lon, _ in generator.TOWNS}
    for name, km in generator.CONTROL_STOPS_KM.items():
        lat, lon = route.position_at(km * 1000.0)
        assert (lat, lon) == pytest.approx(towns[name], abs=1e-4), name
    assert route.speed_limit_at(1000e3) == 130.0 and route.speed_limit_at(2500e3) == 110.0
    assert route.speed_limit_changes().size == 1
    border_km = route.speed_limit_changes()[0] / 1000.0
    assert 1769.0 < border_km < 1800.0            # the border lies ~21 km south of Kulgera
    assert route.position_at(border_km * 1000.0)[0] == pytest.approx(-26.0, abs=1e-6)
    # heading leaving Darwin is roughly south-east, arriving in Adelaide roughly south
    assert 90.0 < route.heading_at(50e3) < 180.0 and 135.0 < route.heading_at(2950e3) < 225.0


def test_builtin_files_are_what_the_generator_writes(tmp_path, monkeypatch):
    generator = _generator()
    monkeypatch.setattr(generator, "HERE", tmp_path)
    generator.main()
    for name in ("flat_track.csv", "hilly_road.csv", "wsc_stuart_highway.csv"):
        assert (tmp_path / name).read_text() == (builtin_routes_dir() / name).read_text(), name


# --------------------------------------------------------------------------------------
# Real survey data (../shared/routes), skipped where absent
# --------------------------------------------------------------------------------------
def _shared(name):
    path = SHARED_ROUTES / name
    if not path.is_file():
        pytest.skip(f"shared survey file {path} not present (it is never part of the project)")
    return path


def _raw_survey(name):
    """Raw points of a shared survey file, read here independently of the importer [m]."""
    path = _shared(name)
    if name.startswith("wsc2023"):
        lat, lon, ele = np.loadtxt(path, delimiter=",", unpack=True)
        _, _, steps = GEOD.inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
        return path, np.concatenate(([0.0], np.cumsum(steps))), ele
    table = np.genfromtxt(path, delimiter=";", skip_header=1, usecols=(2, 3))
    return path, 1000.0 * table[:, 1], table[:, 0]


@pytest.mark.shared_data
@pytest.mark.parametrize("name", ["wsc2023_baseroute_lat_lon_elev.csv", "wsc2019_track.csv"])
def test_shared_wsc_surveys_load_clean(name):
    path, raw_distance, raw_elevation = _raw_survey(name)
    start = time.perf_counter()
    route = load_route(path)
    load_time = time.perf_counter() - start
    assert route.has_coordinates
    assert abs(route.length_m / 1000.0 / WSC_PUBLISHED_KM - 1.0) < 0.005
    assert route.max_abs_grade() < 0.06
    raw_grade = np.abs(np.diff(raw_elevation)) / np.maximum(np.diff(raw_distance), 0.5)
    assert raw_grade.max() > 0.10                     # the survey's jitter really is there
    deviation = route.elevation_at(raw_distance) - raw_elevation
    assert np.max(np.abs(deviation)) <= ELEVATION_TOLERANCE_M
    assert np.sqrt(np.mean(deviation ** 2)) <= ELEVATION_RMS_TOLERANCE_M
    assert route.elevation_m[0] == pytest.approx(raw_elevation[0], abs=1e-9)
    assert route.elevation_m[-1] == pytest.approx(raw_elevation[-1], abs=1e-9)
    assert route.total_climb_m() < np.sum(np.clip(np.diff(raw_elevation), 0.0, None))
    headings = route.heading_at(np.linspace(0.0, route.length_m, 1001))
    assert np.all((headings >= 0.0) & (headings < 360.0))
    assert load_time < 5.0
    print(f"\n{name}: load {load_time:.2f} s; " + " | ".join(route.import_report))


@pytest.mark.shared_data
def test_shared_2023_survey_duplicate_is_reported():
    path = _shared("wsc2023_baseroute_lat_lon_elev.csv")
    report = " ".join(load_route(path).import_report)
    assert "no header" in report and "Dropped 1 duplicate" in report


# ---- KML ------------------------------------------------------------------------------
KML_TRACK = [(131.0 + 0.001 * i, -12.0 - 0.002 * i, 100.0 + 3.0 * np.sin(i / 5.0)) for i in range(40)]


def kml_document(body: str) -> str:
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2" '
            'xmlns:gx="http://www.google.com/kml/ext/2.2"><Document><Placemark>' + body + "</Placemark></Document></kml>")


@pytest.mark.parametrize("form", ["LineString", "gx:Track"])
def test_a_kml_track_reads_as_the_same_points_in_gpx(tmp_path, form):
    # catches: KML's longitude-latitude order read as GPX's latitude-longitude (the route
    # would be somewhere else and of another length), altitudes dropped, points lost
    if form == "LineString":
        body = "<LineString><coordinates>" + " ".join(f"{lo},{la},{el}" for lo, la, el in KML_TRACK) + "</coordinates></LineString>"
    else:
        body = "<gx:Track>" + "".join(f"<gx:coord>{lo} {la} {el}</gx:coord>" for lo, la, el in KML_TRACK) + "</gx:Track>"
    kml = write(tmp_path, "track.kml", kml_document(body))
    gpx = gpxpy.gpx.GPX()
    track = gpxpy.gpx.GPXTrack()
    gpx.tracks.append(track)
    segment = gpxpy.gpx.GPXTrackSegment()
    track.segments.append(segment)
    segment.points.extend(gpxpy.gpx.GPXTrackPoint(la, lo, elevation=el) for lo, la, el in KML_TRACK)
    reference = load_route(write(tmp_path, "track.gpx", gpx.to_xml()), smoothing_m=0.0)
    route = load_route(kml, smoothing_m=0.0)
    assert route.length_m == pytest.approx(reference.length_m, rel=1e-12)
    assert np.allclose(route.elevation_m, reference.elevation_m) and np.allclose(route.latitude_deg, reference.latitude_deg)
    assert route.length_m == pytest.approx(
        sum(pyproj.Geod(ellps="WGS84").inv(a[0], a[1], b[0], b[1])[2] for a, b in zip(KML_TRACK[:-1], KML_TRACK[1:])), rel=1e-9)


@pytest.mark.parametrize("body, expected", [
    ("<LineString><coordinates>131,-12,5</coordinates></LineString>", r"at least 2 LineString or gx:Track points, found 1"),
    ("<LineString><coordinates>131,-12,5 131.1,x,5</coordinates></LineString>", r"KML point 2: latitude 'x' is not a number"),
    ("<LineString><coordinates>131,-12,5 131.1</coordinates></LineString>", r"KML point 2: '131.1' is not longitude, latitude"),
    ("<LineString><coordinates>131,-12 131.1,-12.1,5 131.2,-12.2,6 131.3,-12.3</coordinates></LineString>", None),
], ids=["one point", "not a number", "one value", "ends without altitude"])
def test_kml_faults_are_one_sentence_and_missing_end_altitudes_are_repaired(tmp_path, body, expected):
    path = write(tmp_path, "bad.kml", kml_document(body))
    if expected is None:
        route = load_route(path, smoothing_m=0.0)
        assert route.elevation_m[0] == 5.0 and route.elevation_m[-1] == 6.0
        assert any("Repaired the first 1 KML point(s), which have no altitude" in line for line in route.import_report)
        return
    with pytest.raises(InputError) as caught:
        load_route(path)
    assert re.search(expected, str(caught.value)) and str(path) in str(caught.value), str(caught.value)


def test_a_broken_kml_file_is_one_sentence(tmp_path):
    path = write(tmp_path, "broken.kml", "<kml><Document><Placemark>")
    with pytest.raises(InputError, match=r"is not a readable KML file"):
        load_route(path)


def test_the_segment_grade_is_the_chord_of_the_segment_holding_each_distance():
    """By hand on a 100 m rise of 10 m and a 200 m fall of 10 m: the rising segment's 0.1
    before 100 m, the falling one's -0.05 from the point at 100 m on (the segment ahead),
    and the end segments beyond the ends.  Catches an off-by-one segment at the points
    (a movable phase's nodes on a route point would climb the wrong segment)."""
    route = Route.from_arrays([0.0, 100.0, 300.0], [0.0, 10.0, 0.0], name="crest")
    grades = route.segment_grade_at([-5.0, 0.0, 50.0, 99.9, 100.0, 250.0, 300.0, 400.0])
    assert np.allclose(grades, [0.1, 0.1, 0.1, 0.1, -0.05, -0.05, -0.05, -0.05], atol=1e-15)
