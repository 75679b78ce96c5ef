"""Solar models: constant, clear sky (pvlib) and tables, on numpy and CasADi inputs."""

from __future__ import annotations

import datetime as dt
import math

import casadi as ca
import numpy as np
import pytest

from planner.errors import InputError
from planner.scenario import Solar
from planner.solar import (
    CLEAR_SKY_TIME_STEP_S,
    ClearSkySolar,
    ConstantSolar,
    GridSpline,
    SolarModel,
    TableSolar,
    make_solar_model,
)

ACST = dt.timezone(dt.timedelta(hours=9, minutes=30))
RACE_START = dt.datetime(2023, 10, 22, 8, 30, tzinfo=ACST)
ALICE_SPRINGS = (-23.70, 133.88)  # [deg]
ALICE_SPRINGS_ELEVATION_M = 580.0  # approximate height of the town above sea level [m]


class LineRoute:
    """Stand-in for planner.route.Route: a straight line between two coordinates."""

    def __init__(self, start, end, length_m, elevation_m=200.0, heading_deg=None, coordinates=True):
        self.start, self.end = np.asarray(start, float), np.asarray(end, float)
        self.length_m = float(length_m)
        self.has_coordinates = coordinates
        self.elevation = float(elevation_m)
        if heading_deg is None:
            mid = math.radians(0.5 * (self.start[0] + self.end[0]))
            d_north = self.end[0] - self.start[0]
            d_east = (self.end[1] - self.start[1]) * math.cos(mid)
            heading_deg = math.degrees(math.atan2(d_east, d_north)) % 360.0
        self.heading = float(heading_deg)
        self.name = "line"
        self.source = "line.csv"

    def _fraction(self, s):
        return np.clip(np.asarray(s, dtype=float) / self.length_m, 0.0, 1.0)

    def position_at(self, s):
        f = self._fraction(s)
        return self.start[0] + f * (self.end[0] - self.start[0]), self.start[1] + f * (self.end[1] - self.start[1])

    def heading_at(self, s):
        return np.full(np.shape(s), self.heading)

    def elevation_at(self, s):
        return np.full(np.shape(s), self.elevation)


def trapezoid(values, times):
    """Trapezoidal integral (numpy.trapezoid exists only from numpy 2)."""
    values, times = np.asarray(values), np.asarray(times)
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(times)))


def alice_route(heading_deg=0.0):
    return LineRoute(ALICE_SPRINGS, ALICE_SPRINGS, 10_000.0, ALICE_SPRINGS_ELEVATION_M, heading_deg=heading_deg)


def clock_seconds(hour, minute=0, day=0):
    """Seconds since RACE_START of a local clock time on race day ``day``."""
    moment = RACE_START.replace(hour=hour, minute=minute) + dt.timedelta(days=day)
    return (moment - RACE_START).total_seconds()


@pytest.fixture(scope="module")
def alice_unit_array():
    """Clear sky over Alice Springs with a 1 m^2, 100 % array: power [W] = irradiance [W/m^2]."""
    return ClearSkySolar(alice_route(), RACE_START, 2 * 86400.0, array_area_m2=1.0, array_efficiency=1.0)


@pytest.fixture(scope="module")
def stuart_highway():
    """300 km south from Darwin, a real car's array (4 m^2 at 24 %), one day."""
    route = LineRoute((-12.46, 130.84), (-15.10, 131.60), 300_000.0, elevation_m=100.0)
    return ClearSkySolar(route, RACE_START, 86400.0, array_area_m2=4.0, array_efficiency=0.24)


# --------------------------------------------------------------------------------------
# Constant
# --------------------------------------------------------------------------------------
def test_constant_solar_is_the_same_day_and_night_on_every_input_type():
    model = ConstantSolar(800.0)
    assert model.time_dependent is False
    assert model.power_w(0.0, 0.0) == 800.0
    assert isinstance(model.power_w(0.0, 0.0), float)
    night = model.power_w(np.array([0.0, 1e5, 2e6]), np.array([0.0, 14 * 3600.0, 40 * 3600.0]))
    np.testing.assert_array_equal(night, [800.0, 800.0, 800.0])
    s, t = ca.SX.sym("s"), ca.SX.sym("t")
    symbolic = ca.Function("p", [s, t], [model.power_w(s, t)])
    assert float(symbolic(123.0, 4.0e4)) == 800.0
    assert model.stationary_energy_j(5.0e4, 3600.0, 5 * 3600.0) == pytest.approx(800.0 * 4 * 3600.0, rel=1e-15)


# --------------------------------------------------------------------------------------
# Clear sky
# --------------------------------------------------------------------------------------
def test_clear_sky_noon_at_alice_springs_is_about_a_kilowatt_per_square_metre(alice_unit_array):
    noon = clock_seconds(12, 30)
    ghi = alice_unit_array.power_w(5_000.0, noon)
    assert 1000.0 < ghi < 1100.0
    assert 1000.0 < float(alice_unit_array.reference_power_w(5_000.0, noon)) < 1100.0


def test_clear_sky_is_zero_at_night(alice_unit_array):
    nights = np.array([clock_seconds(0, 30, day=1), clock_seconds(3, 0, day=1), clock_seconds(22, 0)])
    np.testing.assert_array_equal(alice_unit_array.reference_power_w(5_000.0, nights), 0.0)
    assert np.max(np.abs(alice_unit_array.power_w(5_000.0, nights))) < 1e-6


def test_sun_up_window_in_late_october_matches_the_sunrise_equation(alice_unit_array):
    import pvlib

    minutes = np.arange(0, 24 * 60) * 60.0 + clock_seconds(0, 0, day=1)
    ghi = alice_unit_array.reference_power_w(5_000.0, minutes)
    sun_up_h = np.count_nonzero(ghi > 0.0) / 60.0
    # Sunrise equation cos(H0) = -tan(lat) tan(decl); the apparent horizon (refraction,
    # about 0.57 deg) adds a few minutes at each end.
    declination = pvlib.solarposition.declination_spencer71(296)  # day of year of 23 Oct
    hour_angle = math.degrees(math.acos(-math.tan(math.radians(ALICE_SPRINGS[0])) * math.tan(declination)))
    geometric_h = 2.0 * hour_angle / 15.0
    assert 12.3 < sun_up_h < 13.2
    assert geometric_h < sun_up_h < geometric_h + 0.25


def test_symbolic_and_numeric_power_agree(stuart_highway):
    s, t = ca.SX.sym("s"), ca.SX.sym("t")
    symbolic = ca.Function("power", [s, t], [stuart_highway.power_w(s, t)])
    rng = np.random.default_rng(7)
    distance = rng.uniform(0.0, 300_000.0, 300)
    time = rng.uniform(0.0, 86400.0, 300)
    numeric = stuart_highway.power_w(distance, time)
    from_symbols = np.array([float(symbolic(a, b)) for a, b in zip(distance, time)])
    assert np.max(np.abs(numeric)) > 500.0
    np.testing.assert_allclose(from_symbols, numeric, rtol=0.0, atol=1e-12 * np.max(np.abs(numeric)))
    # Column vectors of symbols keep their shape; MX goes the same way.
    column = ca.SX.sym("column", 5)
    assert stuart_highway.power_w(column, 3600.0).shape == (5, 1)
    s_mx, t_mx = ca.MX.sym("s"), ca.MX.sym("t")
    mx = ca.Function("power_mx", [s_mx, t_mx], [stuart_highway.power_w(s_mx, t_mx)])
    assert float(mx(distance[0], time[0])) == pytest.approx(numeric[0], abs=1e-12 * abs(numeric[0]))


def test_power_is_smooth_enough_for_ipopt(stuart_highway):
    """The NLP needs first and second derivatives of the power in distance and time."""
    x = ca.SX.sym("x", 2)
    power = stuart_highway.power_w(x[0], x[1])
    hessian = ca.Function("h", [x], [ca.hessian(power, x)[0]])
    gradient = ca.Function("g", [x], [ca.gradient(power, x)])
    morning = [150_000.0, clock_seconds(9, 0) + 137.0]
    slope_w_per_s = float(gradient(morning)[1])
    step = 1.0
    finite = (
        stuart_highway.power_w(morning[0], morning[1] + step) - stuart_highway.power_w(morning[0], morning[1] - step)
    ) / (2 * step)
    assert slope_w_per_s > 0.0  # the morning sun rises
    assert slope_w_per_s == pytest.approx(finite, rel=1e-6)
    assert np.all(np.isfinite(np.asarray(hessian(morning))))


def test_spline_error_against_pvlib_off_the_grid(stuart_highway):
    """Measured: max |spline - pvlib| below 0.5 % of the peak power at random points.

    Most of that is the Linke-turbidity climatology, which is constant on 5-arcminute
    cells (a step every ~9 km); the spline smooths those steps.  Along time alone, at a
    grid distance, the error stays below 0.1 % of the peak.
    """
    rng = np.random.default_rng(11)
    places = rng.uniform(0.0, 300_000.0, 25)
    distance = np.repeat(places, 40)
    time = rng.uniform(0.0, 86400.0, distance.size)
    spline = stuart_highway.power_w(distance, time)
    direct = stuart_highway.reference_power_w(distance, time)
    peak = np.max(direct)
    worst = np.max(np.abs(spline - direct))
    print(f"clear-sky spline vs pvlib, random points: max abs error {worst:.3f} W of peak {peak:.1f} W")
    assert peak > 900.0
    assert worst < 0.005 * peak

    at_grid = np.full(3000, stuart_highway.distance_grid_m[5])
    times = np.linspace(0.0, 86400.0, at_grid.size) + 0.37 * CLEAR_SKY_TIME_STEP_S
    spline_along_time = stuart_highway.power_w(at_grid, times)
    along_time = np.max(np.abs(spline_along_time - stuart_highway.reference_power_w(at_grid, times)))
    print(f"clear-sky spline vs pvlib, along time at a grid distance: max abs error {along_time:.3f} W")
    assert along_time < 0.001 * peak


@pytest.mark.filterwarnings("ignore:.*dayofyear is deprecated")
def test_clear_sky_chain_equals_pvlib_location(alice_unit_array):
    """The vectorised irradiance chain is pvlib's own Location.get_clearsky."""
    import pandas as pd
    import pvlib

    time = np.arange(0.0, 86400.0, 900.0)
    ours = alice_unit_array.reference_power_w(5_000.0, time)
    location = pvlib.location.Location(*ALICE_SPRINGS, altitude=ALICE_SPRINGS_ELEVATION_M)
    stamps = pd.Timestamp(RACE_START) + pd.to_timedelta(time, unit="s")
    theirs = location.get_clearsky(stamps, model="ineichen")["ghi"].to_numpy()
    assert np.max(theirs) > 1000.0
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9)


def test_tilted_array_faces_the_heading():
    """Southern-hemisphere spring noon: the sun is to the north, so a north-facing tilt gains."""
    noon = clock_seconds(12, 20)

    def noon_power(tilt, heading):
        model = ClearSkySolar(alice_route(heading), RACE_START, 86400.0, 1.0, 1.0, array_tilt_deg=tilt)
        direct = float(model.reference_power_w(5_000.0, noon))
        # The heading-split splines (smoothed clipping of the beam) agree with pvlib.
        day = np.linspace(0.0, clock_seconds(20, 0), 400)
        error = np.max(np.abs(model.power_w(5_000.0, day) - model.reference_power_w(5_000.0, day)))
        assert error < 0.005 * 1000.0
        return direct

    flat = noon_power(0.0, 0.0)
    northbound, southbound = noon_power(10.0, 0.0), noon_power(10.0, 180.0)
    assert northbound > flat > southbound
    # The tilt is felt through cos(aoi) = cos(z - 10 deg) against cos(z + 10 deg).
    assert northbound - southbound > 0.05 * flat


def test_parked_array_tilted_to_the_sun_collects_more_than_flat():
    flat = ClearSkySolar(alice_route(), RACE_START, 2 * 86400.0, 4.0, 0.24, stationary_tilt_deg=0.0)
    tilted = ClearSkySolar(alice_route(), RACE_START, 2 * 86400.0, 4.0, 0.24, stationary_tilt_deg=30.0)
    day = (clock_seconds(6, 0, day=1), clock_seconds(20, 0, day=1))
    flat_j = flat.stationary_energy_j(5_000.0, *day)
    tilted_j = tilted.stationary_energy_j(5_000.0, *day)
    assert tilted_j > 1.05 * flat_j
    # The flat parked array is the driving array; its integral is the pvlib energy.
    minutes = np.arange(day[0], day[1] + 1.0, 60.0)
    direct_j = trapezoid(flat.reference_power_w(5_000.0, minutes), minutes)
    assert flat_j == pytest.approx(direct_j, rel=1e-3)
    assert flat.stationary_energy_j(5_000.0, *day) == pytest.approx(
        trapezoid(flat.power_w(5_000.0, minutes), minutes), rel=1e-4
    )


def test_clear_sky_needs_a_zoned_start_and_coordinates():
    solar = Solar(model="clear-sky", array_area_m2=4.0, array_efficiency=0.24)
    with pytest.raises(InputError, match=r"race\.start"):
        make_solar_model(solar, alice_route(), None, 86400.0)
    with pytest.raises(InputError, match=r"race\.start .*time zone"):
        make_solar_model(solar, alice_route(), RACE_START.replace(tzinfo=None), 86400.0)
    flat_route = LineRoute((0, 0), (0, 0), 1000.0, coordinates=False)
    with pytest.raises(InputError, match=r"line\.csv: .*latitude_deg"):
        make_solar_model(solar, flat_route, RACE_START, 86400.0)
    with pytest.raises(InputError, match=r"solar\.array_efficiency"):
        make_solar_model(Solar(model="clear-sky", array_efficiency=1.5), alice_route(), RACE_START, 86400.0)
    with pytest.raises(InputError, match=r"solar\.model 'cloudy'"):
        make_solar_model(Solar(model="cloudy"), alice_route(), RACE_START, 86400.0)


def test_make_solar_model_builds_each_kind(tmp_path):
    constant = make_solar_model(Solar(model="constant", power_w=650.0), alice_route(), None, 3600.0)
    assert isinstance(constant, ConstantSolar) and constant.power_w(0.0, 0.0) == 650.0
    clear = make_solar_model(
        Solar(model="clear-sky"), alice_route(), RACE_START, 3600.0, stationary_tilt_deg=20.0
    )
    assert isinstance(clear, ClearSkySolar) and clear.stationary_tilt_deg == 20.0
    assert clear.time_grid_s[-1] >= 3600.0 + 2 * 3600.0 and clear.time_grid_s[0] <= -3600.0
    path = tmp_path / "sun.csv"
    path.write_text("time_h,power_w\n0,100\n1,200\n2,300\n3,200\n")
    table = make_solar_model(Solar(model="table", file=path), alice_route(), None, 3600.0)
    assert isinstance(table, TableSolar) and table.power_w(0.0, 3600.0) == pytest.approx(200.0, abs=1e-9)


# --------------------------------------------------------------------------------------
# The spline itself
# --------------------------------------------------------------------------------------
def test_grid_spline_is_casadi_bspline_interpolant():
    rng = np.random.default_rng(3)
    distance = np.cumsum(rng.uniform(1.0, 3.0, 9))
    time = np.cumsum(rng.uniform(0.5, 2.0, 13))
    values = rng.normal(size=(distance.size, time.size))
    ours = GridSpline("ours", distance, time, values)
    casadi_own = ca.interpolant("theirs", "bspline", [distance, time], values.ravel(order="F"))
    points = np.vstack(
        [rng.uniform(distance[0], distance[-1], 500), rng.uniform(time[0], time[-1], 500)]
    )
    np.testing.assert_allclose(ours(points[0], points[1]), np.asarray(casadi_own(points)).ravel(), atol=1e-10)
    grid_d, grid_t = np.meshgrid(distance, time, indexing="ij")
    np.testing.assert_allclose(ours(grid_d, grid_t), values, atol=1e-10)


def test_grid_spline_broadcasts_like_numpy():
    values = np.add.outer(np.arange(4.0), 10 * np.arange(5.0))
    spline = GridSpline("plane", [0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0, 4.0], values)
    assert spline(1.5, 2.5) == pytest.approx(26.5, abs=1e-12)
    assert spline(np.array([0.5, 1.5]), 1.0).shape == (2,)
    assert spline(np.ones((2, 3)), np.ones((2, 3))).shape == (2, 3)
    assert spline(np.array([]), np.array([])).shape == (0,)


# --------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------
def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_table_in_time_passes_through_its_rows_and_holds_beyond(tmp_path):
    path = write(
        tmp_path,
        "forecast.csv",
        "# hourly forecast\ntime_h,irradiance_w_m2,cloud\n0,200,x\n1,500,x\n\n2,800,x\n3,900,x\n4,700,x\n",
    )
    model = TableSolar.from_csv(path, array_area_m2=4.0, array_efficiency=0.25)
    assert model.time_dependent is True
    hours = np.arange(5) * 3600.0
    np.testing.assert_allclose(model.power_w(1234.0, hours), [200.0, 500.0, 800.0, 900.0, 700.0], atol=1e-9)
    between = model.power_w(0.0, 2.5 * 3600.0)
    assert 800.0 < between < 900.0 * 1.05
    assert model.power_w(1.5e6, 3 * 86400.0) == pytest.approx(700.0, rel=1e-6)
    s, t = ca.SX.sym("s"), ca.SX.sym("t")
    symbolic = ca.Function("p", [s, t], [model.power_w(s, t)])
    assert float(symbolic(0.0, 9000.0)) == pytest.approx(model.power_w(0.0, 9000.0), abs=1e-12)


def test_table_over_distance_and_time(tmp_path):
    rows = ["distance_km,time_s,power_w"]
    distances, times = [0, 100, 250, 400], [0, 1800, 3600, 5400, 7200]
    for t in times:  # any row order
        for d in reversed(distances):
            rows.append(f"{d},{t},{d + t / 100}")
    model = TableSolar.from_csv(write(tmp_path, "grid.csv", "\n".join(rows) + "\n"), 4.0, 0.24)
    grid_d, grid_t = np.meshgrid(np.array(distances) * 1000.0, times, indexing="ij")
    expected = np.add.outer(distances, np.array(times) / 100)
    np.testing.assert_allclose(model.power_w(grid_d, grid_t), expected, atol=1e-9)
    # Between the rows: inside the range of the four surrounding rows, rising with distance.
    between = model.power_w(np.array([100_000.0, 175_000.0, 250_000.0]), 4000.0)
    assert 100.0 + 36.0 < between[1] < 250.0 + 54.0
    assert between[0] < between[1] < between[2]
    s, t = ca.SX.sym("s"), ca.SX.sym("t")
    symbolic = ca.Function("p", [s, t], [model.power_w(s, t)])
    assert float(symbolic(175_000.0, 4000.0)) == pytest.approx(between[1], abs=1e-12 * between[1])


@pytest.mark.parametrize(
    "text, message",
    [
        ("time_s,power_w\n0,100\n60,abc\n", r"bad\.csv line 3: power_w 'abc' is not a number\."),
        ("time_s,power_w\n0,100\n60,nan\n", r"bad\.csv line 3: power_w 'nan' is not a finite number\."),
        ("time_s,power_w\n0,100\n0,200\n", r"bad\.csv line 3: time_s must increase"),
        ("time_s,power_w\n0,100\n60,-5\n", r"bad\.csv line 3: power_w -5 is negative\."),
        ("time_s,power_w\n0,100\n60\n", r"bad\.csv line 3: expected 2 fields, found 1\."),
        ("time_s,watts\n0,100\n60,200\n", r"bad\.csv line 1: the header needs a column irradiance_w_m2 or power_w\."),
        ("# only\n\n", r"bad\.csv: the file has no header row\."),
        ("power_w\n100\n200\n", r"bad\.csv line 1: the header needs a column time_s or time_h\."),
        ("time_s,time_h,power_w\n0,0,100\n", r"bad\.csv line 1: give only one of the columns time_s or time_h\."),
        ("time_s,power_w\n0,100\n", r"bad\.csv: the table needs at least 2 data rows, found 1\."),
        (
            "distance_km,time_s,power_w\n0,0,1\n0,60,1\n10,0,1\n",
            r"bad\.csv: no row for distance 10 km at time 0\.0166667 h",
        ),
        (
            "distance_km,time_s,power_w\n0,0,1\n0,60,1\n10,0,1\n0,60,2\n",
            r"bad\.csv line 5: this distance_km and time_s repeat line 3\.",
        ),
    ],
)
def test_table_errors_name_the_file_and_line(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        TableSolar.from_csv(write(tmp_path, "bad.csv", text), 4.0, 0.24)


def test_missing_table_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match=r"nowhere\.csv: file not found\."):
        TableSolar.from_csv(tmp_path / "nowhere.csv", 4.0, 0.24)


class _WavySun(SolarModel):
    """A sun that changes with the clock and the place, pointwise (as every tabled sun is)."""

    time_dependent = True

    def power_w(self, distance_m, time_s):
        return 500.0 + 300.0 * np.sin(np.asarray(time_s) / 5000.0) + 1e-4 * np.asarray(distance_m)


class _ExactSun(_WavySun):
    """Its own single-stop integral, exact, and no many-stops one (as the tests' daylight sun)."""

    def stationary_energy_j(self, distance_m, t0_s, t1_s):
        wave = -300.0 * 5000.0 * (np.cos(t1_s / 5000.0) - np.cos(t0_s / 5000.0))
        return (500.0 + 1e-4 * distance_m) * (t1_s - t0_s) + wave


def test_many_parked_charges_at_once_equal_one_at_a_time():
    """The charge of many stops in one call of the sun (what the stop and night tables are
    built from) equals the single-stop integral stop by stop, for a sun model, for one with
    its own integral (whose own must be kept), for the rest of a route read further along,
    and for the parked array of a car with a charge limit.  Catches: a table of charges
    built in the wrong place (the offset lost through the wrapper's forwarding), with the
    trapezoid where a model has its own integral, or without the car's charge limit."""
    from planner.problem import VehicleModel
    from planner.replan import OffsetSolar
    from helpers import make_scenario

    rng = np.random.default_rng(3)
    places, starts = rng.uniform(0.0, 3e6, 40), rng.uniform(0.0, 4e5, 40)
    ends = starts + rng.uniform(-600.0, 50_000.0, 40)
    limited = VehicleModel(make_scenario(battery={"max_charge_power_w": 550.0}), _WavySun()).solar_model
    assert type(limited).__name__ == "ParkedArray"
    for model in (_WavySun(), _ExactSun(), OffsetSolar(_WavySun(), 1.2e6), OffsetSolar(_ExactSun(), 7e5), limited):
        one_by_one = [model.stationary_energy_j(*stop) for stop in zip(places, starts, ends)]
        assert np.array_equal(model.stationary_energies_j(places, starts, ends), one_by_one), model
    exact = _ExactSun()
    assert exact.stationary_energies_j(places[:1], starts[:1], ends[:1])[0] == exact.stationary_energy_j(places[0], starts[0], ends[0])
    offset = OffsetSolar(_WavySun(), 1.2e6)
    assert offset.stationary_energies_j(places, starts, ends)[0] == _WavySun().stationary_energy_j(places[0] + 1.2e6, starts[0], ends[0])
    # the wave reaches 800 W: the 550 W charge limit must take its share off
    capped, free = limited.stationary_energies_j(places, starts, ends), _WavySun().stationary_energies_j(places, starts, ends)
    assert np.all(capped <= free + 1e-9) and np.sum(free - capped) > 0.05 * np.sum(free)


def test_a_spline_on_a_tensor_grid_is_the_spline_point_by_point(stuart_highway):
    """:meth:`GridSpline.on_grid` (the basis matrices of both axes around the
    coefficients) against the spline's own CasADi function point by point, inside, on the
    edges and outside its grid (zero there); and the parked charges that use it against
    the trapezoid of point-by-point powers, for the sun and for a car's charge-limited
    parked array around it.  Catches a basis function shifted by one knot span, the last
    point of the grid dropped, values outside the grid not zero, the places and times of
    a table crossed, or a wrapper's limit bypassed by the base's fast path."""
    sun = stuart_highway
    spline = sun._parked
    distance, time = spline.distance_grid_m, spline.time_grid_s
    places = np.r_[distance[0] - 10.0, distance[0], np.linspace(distance[0], distance[-1], 17)[1:-1] + 3.7, distance[-1], distance[-1] + 10.0]
    times = np.r_[time[0] - 5.0, time[0], np.linspace(time[0], time[-1], 41)[1:-1] + 11.0, time[-1], time[-1] + 5.0]
    on_grid = spline.on_grid(places, times)
    point_by_point = spline(np.repeat(places, times.size), np.tile(times, places.size)).reshape(places.size, times.size)
    assert on_grid.shape == (places.size, times.size)
    assert np.max(np.abs(on_grid - point_by_point)) <= 1e-12 * np.max(np.abs(point_by_point))
    assert np.all(on_grid[[0, -1], :] == 0.0) and np.all(on_grid[:, [0, -1]] == 0.0)
    assert np.max(np.abs(on_grid)) > 100.0  # the test reaches the day
    # a night's table: many places, one span; and stops of their own spans
    starts = np.r_[np.full(6, 30_000.0), 20_000.0, 60_000.0]
    ends = np.r_[np.full(6, 30_000.0 + 15 * 3600.0), 21_800.0, 65_000.0]
    where = np.r_[np.linspace(1e4, 2.8e5, 6), 1.5e5, 2.5e5]
    from planner.problem import VehicleModel
    from helpers import make_scenario

    # and through the parked array of a car with a 300 W charge limit, which forwards
    # what it does not give itself to the sun: its limit must hold in a night's table too
    limited = VehicleModel(make_scenario(battery={"max_charge_power_w": 300.0}), sun).solar_model
    for model in (sun, limited):
        charges = model.stationary_energies_j(where, starts, ends)
        for place, a, b, charge in zip(where, starts, ends, charges):
            grid = np.linspace(a, b, max(2, int(np.ceil((b - a) / 60.0))) + 1)
            power = model.stationary_power_w(np.full(grid.size, place), grid)
            assert charge == pytest.approx(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(grid)), rel=1e-12)
    capped, free = limited.stationary_energies_j(where, starts, ends), sun.stationary_energies_j(where, starts, ends)
    assert np.all(capped <= free + 1e-6) and capped[6] < 0.5 * free[6]  # the midday stop: the cap bites
