"""Weather files: the Solcast-style CSV read, put on the route and made the sun of a plan.

The files here are written by the tests themselves from pvlib's own clear sky
(``Location.get_clearsky``, Ineichen with the climatological Linke turbidity, the public
API rather than the planner's lower-level calls), averaged over each period on 1-minute
samples the way Solcast reports a period's mean.  The route runs 204 km east along
-23.7 deg through Alice Springs; the car is a Challenger-class car with a 300 Wh battery,
so from mid-morning on the sun sets its pace.

Every solve is followed by the re-simulation and the node checks of
``test_solve_environment.check_plan`` (0.1 % in time and energy).
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib
import pytest

from planner.cli import main
from planner.errors import InputError
from planner.route import Route
from planner.scenario import scenario_from_dict
from planner.solar import WeatherSolar
from planner.solver import SolveOptions, solve
from planner.weather import read_weather
from test_solve_environment import CHALLENGER_CAR, check_plan

ACST = dt.timezone(dt.timedelta(hours=9, minutes=30))
START = dt.datetime(2023, 10, 22, 9, 0, tzinfo=ACST)
LATITUDE_DEG, LONGITUDE_DEG = -23.7, 133.9
ELEVATION_M = 600.0
AREA_M2, EFFICIENCY = 4.0, 0.24
TILT_DEG = 20.0
#: The file's locations along the route, every ~10 km [-] (as a share of the length).
LOCATIONS = 21
#: The cloud band, as distances along the route [m], and what it leaves of the clear sky.
BAND_M = (60_000.0, 100_000.0)
BAND_GHI_SHARE, BAND_DNI_SHARE = 0.35, 0.10
STEP_M = 10_000.0
ROWS_PER_LOCATION = 28  # 06:30 to 20:00, every 30 min


def east_route(points: int = 201, degrees: float = 2.0, latitude: float = LATITUDE_DEG) -> Route:
    longitude = np.linspace(LONGITUDE_DEG - degrees / 2, LONGITUDE_DEG + degrees / 2, points)
    return Route.from_arrays(
        None, np.full_like(longitude, ELEVATION_M), latitude_deg=np.full_like(longitude, latitude),
        longitude_deg=longitude, name="east",
    )


ROUTE = east_route()
LOCATION_DISTANCES_M = np.linspace(0.0, ROUTE.length_m, LOCATIONS)


def period_means(latitude, longitude, ends: pd.DatetimeIndex, period_min: int = 30) -> pd.DataFrame:
    """pvlib's clear sky averaged over each period ending at ``ends``, on 1-minute samples."""
    location = pvlib.location.Location(latitude, longitude, altitude=ELEVATION_M)
    minutes = pd.date_range(ends[0] - pd.Timedelta(minutes=period_min), ends[-1], freq="1min")[1:]
    sky = location.get_clearsky(minutes - pd.Timedelta(seconds=30))  # each minute's middle
    sky.index = minutes
    return sky.resample(f"{period_min}min", closed="right", label="right").mean().reindex(ends)


def write_weather(path: Path, band: bool = False, first_end="2023-10-22T06:30:00+09:30",
                  last_end="2023-10-22T20:00:00+09:30", utc: bool = False, route: Route = ROUTE,
                  locations: int = LOCATIONS) -> Path:
    """A weather file of the clear sky (or with the cloud band) at the route's locations."""
    ends = pd.date_range(first_end, last_end, freq="30min")
    rows = []
    for distance in np.linspace(0.0, route.length_m, locations):
        latitude, longitude = (float(v) for v in route.position_at(distance))
        sky = period_means(latitude, longitude, ends)
        zenith_cos = (sky["ghi"] - sky["dhi"]) / sky["dni"].where(sky["dni"] > 0)
        inside = BAND_M[0] <= distance <= BAND_M[1]
        ghi, dni = sky["ghi"], sky["dni"]
        if band and inside:
            ghi, dni = BAND_GHI_SHARE * ghi, BAND_DNI_SHARE * dni
        dhi = np.maximum(ghi - dni * zenith_cos.fillna(0.0), 0.0) if band and inside else sky["dhi"]
        for end in ends:
            stamp = end.tz_convert("UTC").strftime("%Y-%m-%dT%H:%M:%SZ") if utc else end.isoformat()
            rows.append({"period_end": stamp, "period": "PT30M", "latitude": latitude, "longitude": longitude,
                         "ghi": ghi[end], "dni": dni[end], "dhi": dhi[end]})
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def race(solar: dict) -> dict:
    return {
        "route": {"builtin": "flat_track"},  # the tests pass ROUTE
        "car": dict(CHALLENGER_CAR),
        "battery": {"capacity_wh": 300.0, "initial_soc": 1.0, "final_soc": 0.0},
        "solar": {"array_area_m2": AREA_M2, "array_efficiency": EFFICIENCY, "array_tilt_deg": TILT_DEG, **solar},
        "race": {"start": START.isoformat(), "initial_speed_kph": 40.0, "final_speed_kph": "initial"},
    }


def plan_of(solar: dict):
    plan = solve(scenario_from_dict(race(solar)), ROUTE, SolveOptions(quiet=True, step_m=STEP_M))
    check_plan(plan)
    return plan


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("weather")
    return {"clear": write_weather(folder / "clear.csv"), "band": write_weather(folder / "band.csv", band=True)}


@pytest.fixture(scope="module")
def plans(files):
    return {
        "clear-sky": plan_of({"model": "clear-sky"}),
        "clear": plan_of({"model": "weather", "file": str(files["clear"])}),
        "band": plan_of({"model": "weather", "file": str(files["band"])}),
    }


def solar_energy_j(plan, power_w=None, stretch_m=(-np.inf, np.inf)) -> float:
    """The trapezoid over the plan's clock of its (or the given) node solar power, on a stretch [J]."""
    power = np.asarray(plan.solar_power_w if power_w is None else power_w)
    on = (plan.distance_m >= stretch_m[0]) & (plan.distance_m <= stretch_m[1])
    return float(np.trapezoid(power[on], np.asarray(plan.time_s)[on]))


def pvlib_power_w(plan, path: Path) -> np.ndarray:
    """The array's power at the plan's nodes, from the file's data and pvlib alone [W].

    The file's period means are interpolated linearly between the locations (placed at
    their distances, as written) and between the periods' midpoints; the sun's position
    is pvlib's SPA at the plan's place and clock; the transposition is
    ``get_total_irradiance`` (isotropic, albedo 0.25) on an array tilted by TILT_DEG
    towards the route's heading.
    """
    table = pd.read_csv(path)
    ends = pd.DatetimeIndex(pd.to_datetime(table["period_end"].unique()))
    midpoints_s = np.array([(end - pd.Timedelta(minutes=15) - pd.Timestamp(START)).total_seconds() for end in ends])
    grids = {name: table[name].to_numpy().reshape(LOCATIONS, ends.size) for name in ("ghi", "dni", "dhi")}
    distance, clock = np.asarray(plan.distance_m), np.asarray(plan.time_s)
    power = np.empty(distance.size)
    for k, (s, t) in enumerate(zip(distance, clock)):
        values = {}
        for name, grid in grids.items():
            in_time = np.array([np.interp(t, midpoints_s, row) for row in grid])
            values[name] = float(np.interp(s, LOCATION_DISTANCES_M, in_time))
        latitude, longitude = (float(v) for v in ROUTE.position_at(s))
        moment = pd.DatetimeIndex([pd.Timestamp(START) + pd.Timedelta(seconds=float(t))])
        sun = pvlib.solarposition.get_solarposition(moment, latitude, longitude, altitude=ELEVATION_M)
        total = pvlib.irradiance.get_total_irradiance(
            TILT_DEG, float(ROUTE.heading_at(s)), sun["apparent_zenith"].iloc[0], sun["azimuth"].iloc[0],
            values["dni"], values["ghi"], values["dhi"], albedo=0.25, model="isotropic",
        )
        power[k] = float(total["poa_global"]) * AREA_M2 * EFFICIENCY
    return power


def test_a_weather_file_of_the_clear_sky_gives_the_clear_sky_plan(plans):
    """Catches a file mapped onto the wrong clock (an offset read as UTC, a period's end
    taken for its middle) or the wrong places, an index that is not 1 where the file is
    the clear sky, and a transposition that differs from the clear-sky model's."""
    reference, weather = plans["clear-sky"], plans["clear"]
    time_gap = abs(weather.time_s[-1] - reference.time_s[-1]) / reference.time_s[-1]
    energy_gap = abs(solar_energy_j(weather) - solar_energy_j(reference)) / solar_energy_j(reference)
    print(f"\narrival {reference.time_s[-1]:.1f} s vs {weather.time_s[-1]:.1f} s ({time_gap:.2e}); "
          f"solar energy {energy_gap:.2e}")
    assert time_gap <= 1e-3
    assert energy_gap <= 1e-3


@pytest.mark.parametrize("name", ["clear", "band"])
def test_the_plans_solar_energy_is_pvlib_on_the_files_data(plans, files, name):
    """Independent of the planner's splines and clear-sky index: the file's numbers and
    pvlib along the planned (distance, time), the whole race within 1 % and the band's
    stretch within 3 % (the splines' overshoot at the band's edges).  Catches a clock
    shifted by the file's offset, a tilted array facing anything but the heading, a
    mis-scaled index and (the stretch) locations put in the wrong place: the route's
    locations mirrored put the band at km 104-144 and miss the total by only 0.35 %."""
    plan = plans[name]
    direct_w = pvlib_power_w(plan, files[name])
    for stretch in ((-np.inf, np.inf), BAND_M):
        planned, direct = solar_energy_j(plan, stretch_m=stretch), solar_energy_j(plan, direct_w, stretch)
        print(f"\n{name}, km {stretch[0] / 1000:g} to {stretch[1] / 1000:g}: plan {planned / 3.6e6:.4f} kWh, "
              f"pvlib on the file {direct / 3.6e6:.4f} kWh ({(planned - direct) / direct:+.2e})")
        assert abs(planned - direct) <= (0.01 if np.isinf(stretch[0]) else 0.03) * direct


def test_a_cloud_band_slows_the_plan_there(plans):
    """The band takes 65 % of the GHI (90 % of the DNI) between km 60 and 100.  The car
    spreads some of the loss over the whole race (its 300 Wh battery carries energy into
    the band), but it must be clearly slower in the band than before or after it, and
    arrive later.  Both plans re-simulate within 0.1 % (fixture).  Catches a band put
    elsewhere on the route or in time, or an index that does not reach the NLP."""
    clear, band = plans["clear"], plans["band"]
    distance = np.asarray(band.distance_m)
    clear_speed = np.interp(distance, clear.distance_m, clear.speed_mps)
    slowdown = 1.0 - np.asarray(band.speed_mps) / clear_speed
    inside = np.mean(slowdown[(distance > BAND_M[0] + STEP_M) & (distance < BAND_M[1] - STEP_M)])
    before = np.mean(slowdown[distance < BAND_M[0] - 2 * STEP_M])
    after = np.mean(slowdown[distance > BAND_M[1] + 2 * STEP_M])
    print(f"\nslower by {inside:.1%} in the band, {before:.1%} before it, {after:.1%} after it; "
          f"arrival {clear.time_s[-1] / 3600:.3f} h -> {band.time_s[-1] / 3600:.3f} h")
    assert inside > 0.05
    assert inside > 1.5 * max(before, after)
    assert band.time_s[-1] > clear.time_s[-1]


def test_a_flat_array_sees_the_files_ghi(files):
    """At a location and a period's midpoint, with the file equal to the clear sky, a flat
    array's power is the file's GHI times area and efficiency (the splines' own error
    aside: 1 %).  Catches a flat array transposed with a DHI that does not close."""
    weather = read_weather(files["band"])
    model = WeatherSolar(ROUTE, START, 8 * 3600.0, AREA_M2, EFFICIENCY, weather)
    table = pd.read_csv(files["band"])
    in_band = 8  # at 81.6 km
    row = table.iloc[in_band * ROWS_PER_LOCATION + 11]  # 11:30-12:00
    end = pd.Timestamp(row["period_end"])
    midpoint_s = (end - pd.Timedelta(minutes=15) - pd.Timestamp(START)).total_seconds()
    distance = LOCATION_DISTANCES_M[in_band]
    power = model.power_w(distance, midpoint_s)
    print(f"\nflat array {power:.1f} W, file GHI x area x efficiency {row['ghi'] * AREA_M2 * EFFICIENCY:.1f} W")
    assert power == pytest.approx(row["ghi"] * AREA_M2 * EFFICIENCY, rel=0.01)


def test_utc_and_offset_times_read_the_same(tmp_path):
    """The same periods written with Z and with +09:30 give the same model."""
    local = read_weather(write_weather(tmp_path / "local.csv"))
    utc = read_weather(write_weather(tmp_path / "utc.csv", utc=True))
    assert local.span == utc.span
    assert np.allclose(local.midpoints_s(START), utc.midpoints_s(START))


def test_cloud_cover_alone_scales_the_clear_sky(tmp_path):
    """cloud_opacity without ghi: Larson et al.'s linear model, 35 % of the clear sky under
    full cover, 100 % under none, 67.5 % at 50 %."""
    path = write_weather(tmp_path / "clear.csv")
    table = pd.read_csv(path)
    shares = {}
    for cover in (0.0, 50.0, 100.0):
        cloudy = table.drop(columns=["ghi", "dni", "dhi"]).assign(cloud_opacity=cover)
        cloudy.to_csv(tmp_path / "cloud.csv", index=False)
        model = WeatherSolar(ROUTE, START, 4 * 3600.0, AREA_M2, EFFICIENCY, read_weather(tmp_path / "cloud.csv"))
        shares[cover] = model.power_w(50_000.0, 3 * 3600.0)
    assert shares[50.0] / shares[0.0] == pytest.approx(0.675, rel=1e-3)
    assert shares[100.0] / shares[0.0] == pytest.approx(0.35, rel=1e-3)


# --------------------------------------------------------------------------------------
# Bad files: exit 2, one sentence naming the file and the row or column
# --------------------------------------------------------------------------------------
SHORT_ROUTE = east_route(points=41, degrees=0.2)


def write_short(path: Path, **options) -> Path:
    """A weather file at 3 locations of the short route of :func:`write_case`."""
    return write_weather(path, route=SHORT_ROUTE, locations=3, **options)


def write_case(tmp_path: Path, weather: Path, start: str = START.isoformat()) -> Path:
    short = SHORT_ROUTE
    route = tmp_path / "route.csv"
    pd.DataFrame({"latitude_deg": short.latitude_deg, "longitude_deg": short.longitude_deg,
                  "elevation_m": short.elevation_m}).to_csv(route, index=False)
    scenario = tmp_path / "race.toml"
    scenario.write_text(
        f'[route]\nfile = "route.csv"\nstep_m = 2000\n'
        "[car]\n" + "".join(f"{key} = {value}\n" for key, value in CHALLENGER_CAR.items())
        + "[battery]\ncapacity_wh = 1000\n"
        f'[solar]\nmodel = "weather"\nfile = "{weather.name}"\narray_area_m2 = 4.0\narray_efficiency = 0.24\n'
        f'[race]\nstart = "{start}"\n'
    )
    return scenario


def run_cli(capsys, *args) -> tuple[int, str]:
    code = main(list(args))
    return code, capsys.readouterr().err.strip()


@pytest.mark.parametrize(
    "breakage, expected",
    [
        (lambda t: t.drop(columns=["period"]), "no column 'period'"),
        (lambda t: t.assign(period_end=t["period_end"].where(t.index != 4, "2023-10-22T08:30:00")), "line 6: period_end"),
        (lambda t: t.assign(latitude=t["latitude"].where(t.index < ROWS_PER_LOCATION * 2, t["latitude"] + 1.0)),
         "line 58: the location"),
        (lambda t: t.assign(ghi=t["ghi"].astype(object).where(t.index != 7, "cloudy")), "line 9: ghi 'cloudy'"),
        (lambda t: t[t.index != 30], "gap"),
    ],
    ids=["missing-column", "bad-timestamp", "far-location", "not-a-number", "gap"],
)
def test_bad_weather_files_exit_2_naming_file_and_row(tmp_path, capsys, breakage, expected):
    weather = write_short(tmp_path / "forecast.csv")
    breakage(pd.read_csv(weather)).to_csv(weather, index=False)
    code, message = run_cli(capsys, "check", str(write_case(tmp_path, weather)))
    print(message)
    assert code == 2
    assert "forecast.csv" in message and expected in message
    assert "Traceback" not in message and message.count("\n") == 0


def test_a_race_that_starts_outside_the_files_periods_exits_2(tmp_path, capsys):
    weather = write_short(tmp_path / "forecast.csv")
    code, message = run_cli(capsys, "check", str(write_case(tmp_path, weather, "2023-10-22T05:00:00+09:30")))
    assert code == 2 and "forecast.csv" in message and "outside the file's periods" in message


def test_a_plan_that_outlasts_the_file_exits_2(tmp_path, capsys):
    """The file's one period ends 5 minutes after the start of a 20 km race (which needs
    more than 5 minutes at 130 km/h): refused after the solve, nothing written."""
    weather = write_short(tmp_path / "forecast.csv", first_end="2023-10-22T09:00:00+09:30",
                          last_end="2023-10-22T09:00:00+09:30")
    code, message = run_cli(capsys, "solve", str(write_case(tmp_path, weather, "2023-10-22T08:55:00+09:30")),
                            "--out", str(tmp_path / "out"), "--quiet", "--no-plot")
    print(message)
    assert code == 2 and "forecast.csv" in message and "plan's clock reaches" in message
    assert not (tmp_path / "out" / "profile.csv").exists()


# --------------------------------------------------------------------------------------
# Wind and air from the file
# --------------------------------------------------------------------------------------
def test_wind_and_air_from_the_file_are_the_constant_wind_at_the_cars_height(tmp_path):
    """A file with a steady 6 m/s east wind at 10 m and 35 degC gives the plan of a
    constant 6 (0.5 / 10)^(1/7) m/s wind from 90 deg in air of 101,325 Pa / (287 J/kg/K x
    308.15 K) (the power law of Peterson and Hennessey 1978, written out here).  Catches a
    wind taken at 10 m, a direction read as "towards", a temperature in the wrong unit."""
    weather = write_short(tmp_path / "forecast.csv")
    pd.read_csv(weather).assign(wind_speed_10m=6.0, wind_direction_10m=90.0, air_temp=35.0).to_csv(weather, index=False)
    base = race({"model": "constant", "power_w": 800.0})
    base["solar"] = {"model": "constant", "power_w": 800.0}
    from_file = scenario_from_dict({**base, "environment": {"weather_file": str(weather)}})
    written = scenario_from_dict({**base, "environment": {
        "wind_speed_mps": 6.0 * (0.5 / 10.0) ** (1.0 / 7.0), "wind_from_deg": 90.0,
        "air_pressure_pa": 101_325.0, "air_temperature_k": 308.15}})
    assert from_file.environment.density == pytest.approx(101_325.0 / (287.0 * 308.15), rel=1e-3)
    options = SolveOptions(quiet=True, step_m=2_000.0)
    plans = [solve(scenario, SHORT_ROUTE, options) for scenario in (from_file, written)]
    for plan in plans:
        check_plan(plan)
    gap = abs(plans[0].time_s[-1] - plans[1].time_s[-1]) / plans[1].time_s[-1]
    print(f"\narrival {plans[0].time_s[-1]:.3f} s from the file, {plans[1].time_s[-1]:.3f} s written out ({gap:.1e})")
    assert gap <= 1e-5
    calm = solve(scenario_from_dict(base), SHORT_ROUTE, options)
    assert calm.time_s[-1] < plans[0].time_s[-1], "an east wind on an eastward route is a headwind"


def test_a_weather_file_and_a_constant_wind_are_not_both_given(tmp_path):
    weather = write_short(tmp_path / "forecast.csv")
    pd.read_csv(weather).assign(wind_speed_10m=6.0, wind_direction_10m=90.0).to_csv(weather, index=False)
    data = race({})
    data["solar"] = {"model": "constant", "power_w": 800.0}
    data["environment"] = {"weather_file": str(weather), "wind_speed_mps": 3.0}
    with pytest.raises(InputError, match="environment.wind_speed_mps = 3.0 and environment.weather_file are both given"):
        scenario_from_dict(data)
    data["environment"] = {"weather_file": str(write_short(tmp_path / "sunny.csv"))}
    with pytest.raises(InputError, match="has neither wind_speed_10m"):
        scenario_from_dict(data)


# --------------------------------------------------------------------------------------
# Routes as teams receive them
# --------------------------------------------------------------------------------------
def test_a_gpx_whose_first_points_lack_elevation_is_repaired_and_reported(tmp_path, capsys):
    """Five first track points without <ele> take the first elevation given and
    `planner check` says so; the route's start is then level at that height."""
    import gpxpy.gpx

    gpx = gpxpy.gpx.GPX()
    track = gpxpy.gpx.GPXTrack()
    segment = gpxpy.gpx.GPXTrackSegment()
    for i in range(40):
        segment.points.append(gpxpy.gpx.GPXTrackPoint(-23.7, 133.8 + 0.001 * i, elevation=None if i < 5 else 500.0 + i))
    track.segments.append(segment)
    gpx.tracks.append(track)
    (tmp_path / "track.gpx").write_text(gpx.to_xml())
    scenario = tmp_path / "race.toml"
    scenario.write_text(
        '[route]\nfile = "track.gpx"\n'
        "[car]\n" + "".join(f"{key} = {value}\n" for key, value in CHALLENGER_CAR.items())
        + '[battery]\ncapacity_wh = 1000\n[solar]\nmodel = "constant"\npower_w = 800\n'
    )
    assert main(["check", str(scenario)]) == 0
    printed = capsys.readouterr().out
    assert "Repaired the first 5 track point(s), which have no <ele> elevation, over 0.510 km: held at the first elevation given, 505 m." in printed
    from planner.route import load_route

    route = load_route(tmp_path / "track.gpx", smoothing_m=0.0)
    assert np.allclose(route.elevation_m[:6], 505.0)


def test_open_meteo_json_reads_as_the_same_csv(tmp_path):
    """Open-Meteo's hourly JSON (two locations, times local to +09:30, wind in km/h, each
    radiation value the mean of the preceding hour) gives the same table as the CSV of
    the same numbers written with period_end and PT1H."""
    import json

    ends = pd.date_range("2023-10-22T07:00", "2023-10-22T12:00", freq="1h")
    objects, rows = [], []
    for k, distance in enumerate((0.0, SHORT_ROUTE.length_m)):
        latitude, longitude = (float(v) for v in SHORT_ROUTE.position_at(distance))
        ghi = [100.0 * (h + 1) + k for h in range(ends.size)]
        objects.append({
            "latitude": latitude, "longitude": longitude, "utc_offset_seconds": 34200, "timezone": "Australia/Darwin",
            "hourly_units": {"wind_speed_10m": "km/h", "temperature_2m": "°C"},
            "hourly": {"time": [end.strftime("%Y-%m-%dT%H:%M") for end in ends], "shortwave_radiation": ghi,
                       "temperature_2m": [30.0] * ends.size, "wind_speed_10m": [36.0] * ends.size,
                       "wind_direction_10m": [90.0] * ends.size},
        })
        rows += [{"period_end": end.strftime("%Y-%m-%dT%H:%M:00+09:30"), "period": "PT1H", "latitude": latitude,
                  "longitude": longitude, "ghi": value, "air_temp": 30.0, "wind_speed_10m": 10.0,
                  "wind_direction_10m": 90.0} for end, value in zip(ends, ghi)]
    (tmp_path / "forecast.json").write_text(json.dumps(objects))
    pd.DataFrame(rows).to_csv(tmp_path / "forecast.csv", index=False)
    from_json, from_csv = read_weather(tmp_path / "forecast.json"), read_weather(tmp_path / "forecast.csv")
    assert from_json.span == from_csv.span and np.allclose(from_json.period_s, 3600.0)
    for column in ("ghi", "air_temp", "wind_speed_10m", "wind_direction_10m"):
        assert np.allclose(from_json.columns[column], from_csv.columns[column]), column
    objects[1]["hourly"]["shortwave_radiation"][2] = None
    (tmp_path / "forecast.json").write_text(json.dumps(objects))
    with pytest.raises(InputError, match=r"forecast.json location 2: hourly.shortwave_radiation\[2\]"):
        read_weather(tmp_path / "forecast.json")


def test_the_sample_weather_scenario_is_understood(capsys):
    """routes/wsc_weather.toml with its sample file (routes/make_weather_samples.py):
    `planner check` reads the file, places its 11 towns on the route and accepts the start."""
    from planner.route import load_builtin_route

    root = Path(__file__).resolve().parents[1] / "routes"
    assert main(["check", str(root / "wsc_weather.toml")]) == 0
    assert "solar: weather file" in capsys.readouterr().out
    weather = read_weather(root / "weather" / "wsc_weather.csv")
    weather.on_route(load_builtin_route("wsc_stuart_highway"))
    assert weather.latitude_deg.size == 11 and float(np.max(weather.offset_m)) < 5_000.0


def test_a_weather_suns_tables_are_never_read_back_as_another_suns(files, tmp_path, monkeypatch):
    """The clear sky's tables are cached on disk by their inputs; a weather sun on the same
    route, start and grid must not read them back (nor one file's tables another's).
    Catches a cache key without the file: in a shared cache the band's sun was the clear
    sky's (a plan 13 % off pvlib on the file's data, no slowdown in the band)."""
    monkeypatch.setenv("SOLAR_PLANNER_CACHE", str(tmp_path / "cache"))
    clear, band = (WeatherSolar(ROUTE, START, 8 * 3600.0, AREA_M2, EFFICIENCY, read_weather(files[name])) for name in ("clear", "band"))
    again = WeatherSolar(ROUTE, START, 8 * 3600.0, AREA_M2, EFFICIENCY, read_weather(files["band"]))
    place, noon = np.array([80_000.0]), np.array([4.0 * 3600.0])
    power = {name: float(np.asarray(model.power_w(place, noon)).ravel()[0]) for name, model in
             (("clear", clear), ("band", band), ("again", again))}
    print(f"\npower at 80 km, 4 h in: {power}")
    assert power["band"] < 0.6 * power["clear"], "the band's tables are its own"
    assert power["again"] == pytest.approx(power["band"], rel=1e-12), "read back as written"
