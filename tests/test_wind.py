"""Wind models: constant and tabled wind, through the chapter-2 relative-wind physics."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from planner import physics
from planner.errors import InputError
from planner.scenario import Environment
from planner.wind import ConstantWind, TableWind, make_wind_model, wind_velocity

KPH = 1.0 / 3.6  # [m s^-1 per km h^-1]
DRAG_AREA_M2 = 0.11
DENSITY = 1.184


def axial_drag(model, car_speed, heading_deg, distance_m=0.0, time_s=0.0, drag_factor=None):
    """Drag through the model's wind: relative_wind_from_velocity, then road_load's drag [N]."""
    east, north = model.velocity(distance_m, time_s)
    axial, lateral, yaw = physics.relative_wind_from_velocity(car_speed, heading_deg, east, north)
    factor = 1.0 if drag_factor is None else drag_factor(yaw)
    drag, _, _ = physics.road_load(
        car_speed,
        0.0,
        mass=338.0,
        drag_area=DRAG_AREA_M2,
        lift_area=0.0,
        mu1=0.004,
        mu2=0.0001,
        density=DENSITY,
        axial_air_speed=axial,
        lateral_air_speed=lateral,
        drag_factor=factor,
    )
    return drag, yaw


def test_headwind_of_8_kph_at_88_kph_adds_about_19_percent_drag():
    """Chapter 2, sec. 2.23: an 8 km/h headwind at 88 km/h raises the drag by about 19 %."""
    heading = 135.0
    still, _ = axial_drag(ConstantWind(0.0, 0.0), 88 * KPH, heading)
    headwind, yaw = axial_drag(ConstantWind(8 * KPH, heading), 88 * KPH, heading)
    assert 0.185 < headwind / still - 1.0 < 0.195
    assert abs(yaw) < 1e-12
    tailwind, _ = axial_drag(ConstantWind(8 * KPH, heading + 180.0), 88 * KPH, heading)
    assert tailwind < still


def test_crosswind_changes_drag_as_the_yaw_table_says():
    """A square crosswind scales the drag by c_D(beta)/c_D(0) times the dynamic pressure
    of the whole relative wind, (V^2 + w^2) / V^2 (eqs. 2.1-2.2).  Catches a factor at
    the wrong yaw, or the relative wind's axial component squared in place of q."""
    # A falling drag-yaw characteristic like the solar racer of fig. 2.14.
    factor = physics.YawDragFactor([0.0, 5.0, 10.0, 20.0], [1.0, 0.96, 0.90, 0.80])
    car, wind = 88 * KPH, 8 * KPH
    still, _ = axial_drag(ConstantWind(0.0, 0.0), car, 0.0, drag_factor=factor)
    # Northbound, wind from the east: it comes from the car's right, square to the road.
    crossed, yaw = axial_drag(ConstantWind(wind, 90.0), car, 0.0, drag_factor=factor)
    assert yaw == pytest.approx(math.atan2(wind, car), rel=1e-12)
    whole_q = (car**2 + wind**2) / car**2
    # same axial air speed in both, so the smoothed sign cancels in the ratio
    assert crossed / still == pytest.approx(float(factor(math.atan2(wind, car))) * whole_q, rel=1e-12)
    # yaw 5.2 deg: between the 5 and 10 deg rows, and q is 0.83 % above the car's own
    assert 0.90 * whole_q < crossed / still < 0.96 * whole_q
    # From the left the yaw is mirrored and, the factor being even, the drag the same.
    mirrored, yaw_left = axial_drag(ConstantWind(wind, 270.0), car, 0.0, drag_factor=factor)
    assert yaw_left == pytest.approx(-yaw, rel=1e-12)
    assert mirrored == pytest.approx(crossed, rel=1e-12)


def test_wind_velocity_points_where_the_wind_blows_to():
    east, north = wind_velocity(10.0, 0.0)  # a northerly blows south
    assert east == pytest.approx(0.0, abs=1e-12) and north == pytest.approx(-10.0)
    east, north = wind_velocity(10.0, 270.0)  # a westerly blows east
    assert east == pytest.approx(10.0) and north == pytest.approx(0.0, abs=1e-12)


def test_constant_wind_on_every_input_type():
    model = ConstantWind(5.0, 30.0)
    assert model.is_calm is False and ConstantWind(0.0, 30.0).is_calm is True
    east, north = model.velocity(np.zeros((2, 3)), 100.0)
    assert east.shape == north.shape == (2, 3)
    s, t = ca.SX.sym("s"), ca.SX.sym("t")
    symbolic = ca.Function("v", [s, t], list(model.velocity(s, t)))
    got = [float(v) for v in symbolic(1e5, 2e4)]
    assert got == pytest.approx([model.east_mps, model.north_mps], abs=1e-15)
    assert math.hypot(*got) == pytest.approx(5.0, rel=1e-14)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_table_wind_turning_through_north_interpolates_components(tmp_path):
    path = write(tmp_path, "veer.csv", "time_h,speed_mps,from_deg\n0,6,350\n1,6,350\n2,6,10\n3,6,10\n")
    model = TableWind.from_csv(path)
    assert model.is_calm is False
    east, north = model.velocity(0.0, 1.5 * 3600.0)
    from_deg = math.degrees(math.atan2(-east, -north)) % 360.0
    assert min(from_deg, 360.0 - from_deg) < 1.0  # from the north...
    assert north < -5.5  # ...blowing south, at nearly full speed (not through south: +6)
    at_rows = [model.velocity(0.0, h * 3600.0) for h in range(4)]
    for (e, n), direction in zip(at_rows, [350.0, 350.0, 10.0, 10.0]):
        expected = wind_velocity(6.0, direction)
        assert (e, n) == pytest.approx(expected, abs=1e-9)


def test_table_wind_symbolic_equals_numeric(tmp_path):
    rows = ["distance_km,time_h,speed_mps,from_deg"]
    rng = np.random.default_rng(5)
    for d in (0, 200, 500, 900):
        for h in range(6):
            rows.append(f"{d},{h},{rng.uniform(0, 10):.3f},{rng.uniform(0, 360):.1f}")
    model = TableWind.from_csv(write(tmp_path, "grid.csv", "\n".join(rows) + "\n"))
    s, t = ca.SX.sym("s"), ca.SX.sym("t")
    symbolic = ca.Function("v", [s, t], list(model.velocity(s, t)))
    distance = rng.uniform(0.0, 900e3, 100)
    time = rng.uniform(0.0, 5 * 3600.0, 100)
    east, north = model.velocity(distance, time)
    for k in range(distance.size):
        e, n = symbolic(distance[k], time[k])
        assert float(e) == pytest.approx(east[k], abs=1e-12)
        assert float(n) == pytest.approx(north[k], abs=1e-12)


def test_table_wind_errors_name_the_file_and_line(tmp_path):
    with pytest.raises(InputError, match=r"w\.csv line 3: speed_mps -1 is negative\."):
        TableWind.from_csv(write(tmp_path, "w.csv", "time_s,speed_mps,from_deg\n0,2,90\n60,-1,90\n"))
    with pytest.raises(InputError, match=r"w\.csv line 2: the header needs a column from_deg\."):
        TableWind.from_csv(write(tmp_path, "w.csv", "# wind\ntime_s,speed_mps\n0,2\n60,1\n"))
    with pytest.raises(InputError, match=r"w\.csv line 3: from_deg 'NE' is not a number\."):
        TableWind.from_csv(write(tmp_path, "w.csv", "time_s,speed_mps,from_deg\n0,2,90\n60,1,NE\n"))


def test_make_wind_model_from_the_environment(tmp_path):
    calm = make_wind_model(Environment())
    assert calm.is_calm
    assert make_wind_model(Environment(wind_speed_mps=4.0, wind_from_deg=200.0)).velocity(0.0, 0.0) == pytest.approx(
        wind_velocity(4.0, 200.0)
    )
    path = write(tmp_path, "wind.csv", "time_h,speed_mps,from_deg\n0,0,0\n5,0,0\n")
    tabled = make_wind_model(Environment(wind_file=path))
    assert isinstance(tabled, TableWind) and tabled.is_calm
    with pytest.raises(InputError, match=r"environment\.wind_file and environment\.wind_speed_mps"):
        make_wind_model(Environment(wind_file=path, wind_speed_mps=3.0))
    with pytest.raises(InputError, match=r"environment\.wind_speed_mps"):
        make_wind_model(Environment(wind_speed_mps=-2.0))


def test_figure_2_15_study_takes_the_whole_relative_wind():
    """Fig. 2.15's set-up (heading 270 deg, 8 km/h from 225 deg): the zero-yaw tractive
    force of the study is c_D A_D rho |V - w|^2 / 2 + (mu1 + mu2 V) W with the relative
    wind built by hand from the two vectors.  Catches the figure drawn on the axial
    component only (0.9 % low at 5 m/s, 0.3 % at 20 m/s)."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "notebooks" / "chapter_figures.py"
    spec = importlib.util.spec_from_file_location("chapter_figures_for_test", path)
    figures = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = figures  # its dataclasses look their module up there
    spec.loader.exec_module(figures)
    car = figures.CHAPTER_CAR
    speed = np.array([5.0, 20.0, 24.44])
    study = figures.yaw_study(speed, car)
    wind = figures.YAW_WIND_SPEED_MPS
    # car west at V; wind from the south-west blows north-east: relative = car - wind
    car_e, car_n = -speed, 0.0 * speed
    wind_e, wind_n = wind * math.sin(math.radians(45.0)), wind * math.cos(math.radians(45.0))
    relative_squared = (car_e - wind_e) ** 2 + (car_n - wind_n) ** 2
    drag = car.drag_area_m2 * car.density_kg_m3 * relative_squared / 2.0
    rolling = (car.mu1 + car.mu2_s_per_m * speed) * car.weight_n
    # 1e-6: the smoothed sign of the axial air speed errs by 1e-6 of the drag at 6.6 m/s
    np.testing.assert_allclose(study["tractive_zero_yaw_n"], drag + rolling, rtol=1e-6)
