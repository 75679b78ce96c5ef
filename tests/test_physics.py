"""Chapter-2 physics and the time-march of sec. 2.24 against the book's worked examples.

Source: E. F. Thacher, *A Solar Car Primer*, ch. 2 (shared/seed/solar-car-primer-ch2-
interactions.txt).  Every worked example is reproduced to its printed precision: the
tolerance is half the last printed digit (``abs=0.05`` for a value printed as 57.7).
Where the book's printed number does not follow from its own formula and data, the test
asserts what the formula gives, quotes the book's number, and documents the difference
in its docstring (and, where useful, asserts the difference so that the note stays true).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from planner import physics
from planner.errors import InputError
from planner.simulate import MARCH_COLUMNS, march_constant_force, march_to_speed

G = physics.STANDARD_GRAVITY
KMH = 1.0 / 3.6  # [m s^-1] per [km h^-1]

# Example 2.1 data: profile area [m^2], c_D, c_L, speed [m s^-1], book's q A_D [N].
EX21_AREA = 1.46
EX21_CD = 0.095
EX21_CL = 0.22
EX21_SPEED = 96.0 * KMH
EX21_QA_BOOK = 607.6
EX21_Q_BOOK = EX21_QA_BOOK / EX21_AREA  # [Pa]

# Examples 2.3-2.5: weight [N], 10 % grade, Moulton tyres (Table 2.1, Kyle 1990).
EX23_WEIGHT = 3558.4
MU1_MOULTON = 0.00252
MU2_MOULTON = 3.14e-5 * 3.6  # 3.14e-5 h/km -> s/m
EX24_SPEED = 40.0 * KMH

# Example 2.6 car: W = 3315 N, M_e/M = 1.05, c_D A_D = 0.11 m^2, rho = 1.18 kg/m^3,
# mu1 = 0.004, mu2 = 0.0001 s/m (the Chap. 8 specification quoted in sec. 2.22).
EX26_WEIGHT = 3315.0
EX26_CAR = dict(
    mass=EX26_WEIGHT / G,
    effective_mass=1.05 * EX26_WEIGHT / G,
    drag_area=0.11,
    density=1.18,
    mu1=0.004,
    mu2=1.0e-4,
)
EX26_V0 = 40.0 * KMH
EX26_V_TARGET = 88.5 * KMH
EX26_T_BOOK = 58.57  # [N], the book's tractive force for 88.5 km/h
EX26_ME_BOOK = 354.9  # [kg], printed in the book (W / 9.807 * 1.05)

# Table 2.2 as printed: t [s], V [m/s], D [N], R [N], a [m/s^2], P [W].
TABLE_2_2 = np.array(
    [
        [0.0, 11.11, 8.012, 16.943, 0.0947, 277.3],
        [1.0, 11.205, 8.160, 16.974, 0.0942, 656.3],
        [2.0, 11.299, 8.299, 17.006, 0.0937, 661.8],
        [3.0, 11.393, 8.437, 17.037, 0.0933, 667.3],
    ]
)
# Half of the last printed digit of each column (row 0 prints V with two decimals).
TABLE_2_2_HALF_DIGIT = {"V": 5e-4, "D": 5e-4, "R": 5e-4, "a": 5e-5, "P": 0.05}

# Secs. 2.21-2.23: drag speed and rolling coefficients of the Chap. 8 car.
V_D_BOOK = 237.8  # [m s^-1]
MU1_CH8 = 0.004
MU2_CH8 = 1.0e-4  # [s m^-1]
MU2_STAR_CH8 = MU2_CH8 * V_D_BOOK


def _road_load_ex26(speed, grade=0.0):
    """D, R, W_x of the Example 2.6 car, still air, no lift [N]."""
    car = {k: v for k, v in EX26_CAR.items() if k != "effective_mass"}
    return physics.road_load(speed, grade, lift_area=0.0, **car)


def _hand_euler(tractive, v0, dt, steps):
    """Example 2.6 by hand: the book's own printed formulas, in plain arithmetic.

    D = 0.5 cdA rho V^2, R = (mu1 + mu2 V) W, a = (T - D - R)/M_e, V += a dt.
    This is an oracle independent of planner.physics and planner.simulate.
    """
    weight, me = EX26_WEIGHT, EX26_CAR["effective_mass"]
    rows, v = [], v0
    for i in range(steps + 1):
        d = 0.5 * 0.11 * 1.18 * v * v
        r = (0.004 + 1.0e-4 * v) * weight
        a = (tractive - d - r) / me
        rows.append((i * dt, v, d, r, a, tractive * v))
        v = v + a * dt
    return np.array(rows)


# ======================================================================================
# The atmosphere (sec. 2.4, 2.5)
# ======================================================================================
def test_example_2_1_air_density():
    """Eq. (2.3) at 101.325 kPa and 298.15 K gives the book's 1.184 kg/m^3."""
    assert physics.air_density(101325.0, 298.15) == pytest.approx(1.184, abs=5e-4)
    assert physics.air_density(
        physics.STANDARD_PRESSURE, physics.STANDARD_TEMPERATURE
    ) == pytest.approx(1.184, abs=5e-4)


def test_sutherland_reference_point():
    """Sutherland's law returns its reference viscosity at its reference temperature."""
    assert physics.air_viscosity(273.15) == pytest.approx(1.716e-5, rel=1e-12)


def test_sutherland_at_standard_temperature():
    """Viscosity at 298.15 K.

    Hand value from Sutherland's law with mu_0 = 1.716e-5 Pa s, T_0 = 273.15 K,
    S = 110.4 K: 1.716e-5 * 1.091525^1.5 * 383.55 / 408.55 = 1.8371e-5 Pa s.

    Tabulated values at 25 degC differ between references: Cengel & Cimbala, *Fluid
    Mechanics*, Table A-9, give 1.849e-5 Pa s; interpolating Bird, Stewart & Lightfoot,
    *Transport Phenomena*, Table 1.1-2 (20 degC 1.813e-5, 40 degC 1.908e-5) gives
    1.8368e-5.  The law is 0.64 % below the first, so that comparison is made at 1 %,
    which is within the +-2 % White (*Viscous Fluid Flow*, Table 1-2) states for the law;
    the BSL values are matched to 0.1 % (their 4 printed digits give 0.03 %).
    """
    mu = physics.air_viscosity(298.15)
    assert mu == pytest.approx(1.8371e-5, abs=5e-10)
    assert mu == pytest.approx(1.849e-5, rel=0.01)
    bsl = {0.0: 1.716e-5, 20.0: 1.813e-5, 40.0: 1.908e-5, 60.0: 1.999e-5}
    for celsius, tabulated in bsl.items():
        assert physics.air_viscosity(273.15 + celsius) == pytest.approx(tabulated, rel=1e-3)


def test_viscosity_rises_with_temperature():
    """Sec. 2.5: air viscosity has 'a strong tendency to increase with temperature'."""
    temperatures = np.linspace(250.0, 330.0, 17)
    assert np.all(np.diff(physics.air_viscosity(temperatures)) > 0)


def test_reynolds_number_hand_case():
    """Eq. (2.5): rho V lambda / mu = 1.184 * 25 * 5 / 1.837e-5 = 8.0566e6."""
    assert physics.reynolds_number(1.184, 25.0, 5.0, 1.837e-5) == pytest.approx(
        8.0566e6, abs=50.0
    )
    # Local form (2.6) is the same expression with lambda = x: linear in x.
    assert physics.reynolds_number(1.184, 25.0, 2.5, 1.837e-5) == pytest.approx(
        0.5 * physics.reynolds_number(1.184, 25.0, 5.0, 1.837e-5), rel=1e-15
    )


# ======================================================================================
# Aerodynamic forces (sec. 2.4-2.12)
# ======================================================================================
def test_drag_coefficient_is_the_sum_of_its_parts():
    """Eq. (2.4): c_D = c_F + c_S + c_V."""
    assert physics.drag_coefficient(0.05, 0.035, 0.01) == pytest.approx(0.095, rel=1e-14)
    parts = np.array([[0.02, 0.03, 0.004], [0.1, 0.2, 0.0]])
    assert physics.drag_coefficient(*parts.T) == pytest.approx(parts.sum(axis=1), rel=1e-14)


def test_example_2_1_formulas_at_96_kmh():
    """Example 2.1: q A_D at 96 km/h, and the book's inconsistent 607.6 N.

    96 km/h is 26.67 m/s, but the book prints 26.39 m/s (that is 95.0 km/h), and
    neither speed gives its 607.6 N:
      0.5 * 1.1841 * 26.667^2 * 1.46 = 614.7 N   (96 km/h, as specified)
      0.5 * 1.1841 * 26.39^2  * 1.46 = 602.0 N   (the printed speed)
    607.6 N would need 26.51 m/s (95.4 km/h).  With the formulas at 96 km/h the drag
    and lift are 58.4 N and 135.2 N instead of the book's 57.7 N and 133.7 N (+1.2 %).
    """
    rho = physics.air_density(101325.0, 298.15)
    qa = physics.dynamic_pressure(rho, EX21_SPEED) * EX21_AREA
    assert qa == pytest.approx(614.7, abs=0.05)
    qa_printed_speed = physics.dynamic_pressure(rho, 26.39) * EX21_AREA
    assert qa_printed_speed == pytest.approx(602.0, abs=0.05)
    # The discrepancy itself: the book's q A is more than 5 N from either computation.
    assert abs(qa - EX21_QA_BOOK) > 5.0
    assert abs(qa_printed_speed - EX21_QA_BOOK) > 5.0
    q = qa / EX21_AREA
    assert physics.drag_force(EX21_CD, EX21_AREA, q) == pytest.approx(58.4, abs=0.05)
    assert physics.lift_force(EX21_CL, EX21_AREA, q) == pytest.approx(135.2, abs=0.05)


def test_example_2_1_drag_and_lift_from_the_books_qa():
    """Example 2.1 from the book's own q A_D = 607.6 N: D = 57.7 N, L = 133.7 N."""
    assert physics.drag_force(EX21_CD, EX21_AREA, EX21_Q_BOOK) == pytest.approx(57.7, abs=0.05)
    assert physics.lift_force(EX21_CL, EX21_AREA, EX21_Q_BOOK) == pytest.approx(133.7, abs=0.05)


def test_force_coefficients_invert_the_forces():
    """Eqs. (2.10), (2.11): a force referred to q A_D gives back its coefficient."""
    assert physics.force_coefficient(57.7, EX21_Q_BOOK, EX21_AREA) == pytest.approx(
        EX21_CD, abs=5e-4
    )
    # c_L from the printed lift (eq. 2.11).
    assert physics.force_coefficient(133.7, EX21_Q_BOOK, EX21_AREA) == pytest.approx(
        EX21_CL, abs=5e-3
    )
    for coefficient in (-0.3, 0.0, 0.22, 0.7):
        lift = physics.lift_force(coefficient, EX21_AREA, 321.0)
        assert physics.force_coefficient(lift, 321.0, EX21_AREA) == pytest.approx(
            coefficient, rel=1e-14, abs=1e-15
        )


def test_example_2_2_pitching_moment():
    """Example 2.2: P_M = (-0.196)(607.6 N)(3.073 m) = -366 N m; and eq. (2.12) inverted."""
    moment = physics.pitching_moment(-0.196, EX21_AREA, EX21_Q_BOOK, 3.073)
    assert moment == pytest.approx(-366.0, abs=0.5)
    assert physics.pitching_moment_coefficient(
        -366.0, EX21_Q_BOOK, EX21_AREA, 3.073
    ) == pytest.approx(-0.196, abs=5e-4)
    assert physics.pitching_moment_coefficient(
        moment, EX21_Q_BOOK, EX21_AREA, 3.073
    ) == pytest.approx(-0.196, rel=1e-14)


def test_ventilation_drag_hand_case():
    """Eq. (2.9) and (2.10) on a hand-computed duct.

    p_G1 = 40 Pa on A_1 = 0.005 m^2, p_G2 = -15 Pa on A_2 = 0.008 m^2, 0.06 kg/s slowed
    from 18 to 6 m/s (speeds along the through-flow, rearward):
    D_V = 40*0.005 + 15*0.008 + 0.06*(18 - 6) = 0.2 + 0.12 + 0.72 = 1.04 N.
    At 25 m/s in air of 1.184 kg/m^3, q = 370.0 Pa; with A_D = 1.46 m^2,
    c_V = 1.04 / 540.2 = 0.0019252.
    """
    drag = physics.ventilation_drag(40.0, 0.005, -15.0, 0.008, 0.06, 18.0, 6.0)
    assert drag == pytest.approx(1.04, rel=1e-12)
    q = physics.dynamic_pressure(1.184, 25.0)
    assert q == pytest.approx(370.0, rel=1e-12)
    assert physics.force_coefficient(drag, q, EX21_AREA) == pytest.approx(0.0019252, abs=5e-8)
    # Air leaving faster than it came in (a fan jet) with no pressure terms is a thrust.
    assert physics.ventilation_drag(0.0, 0.005, 0.0, 0.008, 0.06, 10.0, 15.0) == pytest.approx(
        -0.3, rel=1e-12
    )


def test_signed_drag_in_still_air_is_eq_2_1():
    """For V >= 1 m/s the smoothed signed drag is 0.5 rho c_D A_D V^2 within 1e-4 (its
    smoothed sign errs by eps^2 / (2 V^2) = 5e-5 at 1 m/s); zero at zero air speed.
    Catches a drag that is not quadratic in the air speed, or a sign smoothing too wide."""
    speeds = np.array([1.0, 5.0, 11.11, 26.67, 40.0])
    expected = 0.5 * 1.18 * 0.11 * speeds**2
    np.testing.assert_allclose(physics.signed_drag(0.11, 1.18, speeds), expected, rtol=1e-4)
    assert physics.signed_drag(0.11, 1.18, 0.0) == 0.0


def test_signed_drag_pushes_with_a_tailwind():
    """A tailwind faster than the car (negative axial air speed) gives negative drag of
    the same size.  Catches a drag that always retards (V^2 without its sign)."""
    axial = np.array([-20.0, -3.0, -1.0])
    drag = physics.signed_drag(0.11, 1.18, axial)
    assert np.all(drag < 0)
    np.testing.assert_allclose(drag, -physics.signed_drag(0.11, 1.18, -axial), rtol=1e-15)
    np.testing.assert_allclose(-drag, 0.5 * 1.18 * 0.11 * axial**2, rtol=1e-4)


#: Pure-crosswind cases: car speed [m s^-1], square crosswind [m s^-1].
CROSSWIND_CASES = [(5.0, 2.0), (16.67, 5.0), (24.44, 2.22), (30.0, 8.0)]


@pytest.mark.parametrize("speed, wind", CROSSWIND_CASES)
def test_drag_in_a_pure_crosswind_is_eq_2_1_on_the_whole_relative_wind(speed, wind):
    """Heading north with the wind from the east, square to the road: the relative wind
    is V from ahead and w from the right, beta = atan(w / V), and eqs. (2.1)-(2.2) give
    D = c_D(beta) A_D rho (V^2 + w^2) / 2 along the car's axis.

    Without a yaw table c_D(beta) = c_D(0).  Catches the axial-only reading
    (rho V^2 / 2: short by cos^2 beta, 8.3 % at 60 km/h in 5 m/s) and the projected
    form c_D A_D q cos(beta) (short by cos beta, 4.2 % there).  Agreement 1e-5: the
    smoothed sign of the axial air speed errs by eps^2 / (2 V^2) = 2e-6 at 5 m/s."""
    axial, lateral, yaw = physics.relative_wind(speed, 0.0, wind, 90.0)
    assert yaw == pytest.approx(math.atan(wind / speed), rel=1e-12)
    drag, _, _ = physics.road_load(
        speed, 0.0, mass=338.0, drag_area=0.11, lift_area=0.0, mu1=0.004, mu2=1e-4,
        density=1.18, axial_air_speed=axial, lateral_air_speed=lateral,
    )
    assert drag == pytest.approx(0.11 * 1.18 * (speed**2 + wind**2) / 2.0, rel=1e-5)


def test_crosswind_drag_with_a_yaw_table_at_a_table_angle():
    """At a yaw angle that is a table point the drag is the table's c_D(beta) / c_D(0)
    times c_D(0) A_D rho (V^2 + w^2) / 2.  w = V tan(10 deg) makes beta = 10 deg, where
    the table says 0.90.  Catches a factor taken at the wrong angle or applied to the
    axial dynamic pressure only (3 % short at 10 deg)."""
    factor = physics.YawDragFactor(YAW_TABLE_DEG, YAW_TABLE_FACTOR)
    speed = 22.0
    wind = speed * math.tan(math.radians(10.0))
    axial, lateral, yaw = physics.relative_wind(speed, 0.0, wind, 90.0)
    drag, _, _ = physics.road_load(
        speed, 0.0, mass=338.0, drag_area=0.11, lift_area=0.0, mu1=0.004, mu2=1e-4,
        density=1.18, axial_air_speed=axial, lateral_air_speed=lateral, drag_factor=factor(yaw),
    )
    assert drag == pytest.approx(0.90 * 0.11 * 1.18 * (speed**2 + wind**2) / 2.0, rel=1e-6)


def test_tailwind_faster_than_the_car_pushes_it_with_the_whole_dynamic_pressure():
    """Heading north at 5 m/s in a 12 m/s wind from 150 deg (south-south-east): the
    relative wind comes from behind and the right.  Axial -(12 cos 30 - 5) = -5.392 m/s,
    lateral 12 sin 30 = 6 m/s: the car is pushed by c_D A_D rho (5.392^2 + 6^2) / 2.
    Catches a drag whose sign or size ignores the lateral part behind the car."""
    axial, lateral, yaw = physics.relative_wind(5.0, 0.0, 12.0, 150.0)
    along = 12.0 * math.cos(math.radians(30.0)) - 5.0
    assert axial == pytest.approx(-along, rel=1e-12)
    assert lateral == pytest.approx(6.0, rel=1e-12)
    assert math.pi / 2 < yaw < math.pi
    drag = physics.signed_drag(0.11, 1.18, axial, lateral)
    # 1e-5: the smoothed sign errs by eps^2 / (2 V_x^2) = 1.7e-6 at 5.4 m/s
    assert drag == pytest.approx(-0.11 * 1.18 * (along**2 + 36.0) / 2.0, rel=1e-5)


def test_lift_takes_the_whole_relative_wind():
    """Eq. (2.11) with q of the whole relative wind: in a 6 m/s crosswind at 20 m/s a
    lift area of 0.05 m^2 lifts 0.05 * 1.18 * (400 + 36) / 2 = 12.86 N, and the rolling
    resistance is mu (W - L).  Catches a lift on the axial air speed only (1.08 N
    more normal force)."""
    axial, lateral, _ = physics.relative_wind(20.0, 0.0, 6.0, 90.0)
    weight = 300.0 * G
    _, rolling, _ = physics.road_load(
        20.0, 0.0, mass=300.0, drag_area=0.1, lift_area=0.05, mu1=0.004, mu2=1e-4,
        density=1.18, axial_air_speed=axial, lateral_air_speed=lateral,
    )
    lift = 0.05 * 1.18 * (20.0**2 + 6.0**2) / 2.0
    assert rolling == pytest.approx((0.004 + 1e-4 * 20.0) * (weight - lift), rel=1e-12)


def test_drag_is_smooth_where_the_relative_wind_turns_from_ahead_to_behind():
    """Where the axial air speed passes zero (car speed equal to the tailwind) the drag
    changes sign smoothly over +-0.01 m/s, with a finite slope, and is already within
    1e-4 of +-c_D A_D q at +-1 m/s.  Catches a sign() that IPOPT cannot differentiate."""
    lateral = 4.0
    q_area = 0.5 * 1.18 * 0.11 * lateral**2
    axial = np.linspace(-0.05, 0.05, 1001)
    drag = physics.signed_drag(0.11, 1.18, axial, lateral)
    assert np.all(np.diff(drag) > 0)
    slope = np.diff(drag) / np.diff(axial)
    assert np.max(slope) < 1.1 * q_area / physics.AIR_SPEED_SMOOTHING
    for sign in (1.0, -1.0):
        far = physics.signed_drag(0.11, 1.18, sign * 1.0, lateral)
        assert far == pytest.approx(sign * 0.5 * 1.18 * 0.11 * (1.0 + lateral**2), rel=1e-4)


# ======================================================================================
# Relative wind and yaw (fig. 2.1, sec. 2.23)
# ======================================================================================
def test_relative_wind_headwind_and_tailwind():
    """Car at 20 m/s heading east; 5 m/s wind from the east, then from the west."""
    axial, lateral, yaw = physics.relative_wind(20.0, 90.0, 5.0, 90.0)
    assert axial == pytest.approx(25.0, rel=1e-14)
    assert lateral == pytest.approx(0.0, abs=1e-14)
    assert yaw == pytest.approx(0.0, abs=1e-14)
    axial, _, yaw = physics.relative_wind(20.0, 90.0, 5.0, 270.0)
    assert axial == pytest.approx(15.0, rel=1e-14)
    assert yaw == pytest.approx(0.0, abs=1e-14)
    # A tailwind faster than the car: the relative wind comes from behind.
    axial, _, yaw = physics.relative_wind(20.0, 90.0, 25.0, 270.0)
    assert axial == pytest.approx(-5.0, rel=1e-13)
    assert abs(yaw) == pytest.approx(math.pi, abs=1e-12)


def test_relative_wind_crosswind_from_the_right_is_positive_yaw():
    """Heading east, the car's right is south: wind from 180 deg gives positive yaw."""
    axial, lateral, yaw = physics.relative_wind(20.0, 90.0, 5.0, 180.0)
    assert axial == pytest.approx(20.0, rel=1e-14)
    assert lateral == pytest.approx(5.0, rel=1e-14)
    assert yaw == pytest.approx(math.atan2(5.0, 20.0), rel=1e-13)
    _, lateral_left, yaw_left = physics.relative_wind(20.0, 90.0, 5.0, 0.0)
    assert lateral_left == pytest.approx(-5.0, rel=1e-14)
    assert yaw_left == pytest.approx(-math.atan2(5.0, 20.0), rel=1e-13)
    # Heading north, wind from the east (the right) is positive yaw as well.
    assert physics.relative_wind(20.0, 0.0, 5.0, 90.0)[2] > 0


def test_relative_wind_is_the_wind_minus_the_car_velocity_in_car_axes():
    """At random cars and winds, the relative wind of both forms is the ground-frame
    vector (car velocity - wind), which points to where the air comes from, projected
    on the car's forward and right axes, built here from the compass by hand; and the
    axial part is the car's speed plus headwind_component.  Catches a wrong direction
    convention (from/to, clockwise) or a swapped axis."""
    rng = np.random.default_rng(7)
    speed = rng.uniform(1, 35, 50)
    heading = rng.uniform(0, 360, 50)
    wind = rng.uniform(0, 12, 50)
    wind_from = rng.uniform(0, 360, 50)
    towards = np.radians(wind_from + 180.0)
    east, north = wind * np.sin(towards), wind * np.cos(towards)
    h = np.radians(heading)
    car_e, car_n = speed * np.sin(h), speed * np.cos(h)
    # car velocity - wind velocity points to where the relative wind comes from
    come_e, come_n = car_e - east, car_n - north
    forward = come_e * np.sin(h) + come_n * np.cos(h)
    right_e, right_n = np.cos(h), -np.sin(h)  # the car's right, clockwise of forward
    lateral_expected = come_e * right_e + come_n * right_n
    for axial, lateral, yaw in (
        physics.relative_wind(speed, heading, wind, wind_from),
        physics.relative_wind_from_velocity(speed, heading, east, north),
    ):
        np.testing.assert_allclose(axial, forward, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lateral, lateral_expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.hypot(axial, lateral), np.hypot(come_e, come_n), rtol=1e-12)
        np.testing.assert_allclose(yaw, np.arctan2(lateral_expected, forward), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        forward, speed + physics.headwind_component(heading, wind, wind_from), rtol=1e-12
    )


# A falling drag-yaw characteristic like the solar racer of fig. 2.14 (illustrative values,
# the figure itself is not available as numbers).
YAW_TABLE_DEG = [0.0, 5.0, 10.0, 15.0, 20.0]
YAW_TABLE_FACTOR = [1.0, 0.97, 0.90, 0.82, 0.76]


def test_yaw_drag_factor_passes_through_the_table():
    factor = physics.YawDragFactor(YAW_TABLE_DEG, YAW_TABLE_FACTOR)
    np.testing.assert_allclose(
        factor(np.radians(YAW_TABLE_DEG)), YAW_TABLE_FACTOR, rtol=1e-10
    )


def test_yaw_drag_factor_is_one_at_zero_yaw():
    """Exactly 1 at zero yaw, also for a table without a 0-deg point and for a long
    (least-squares) table."""
    full = physics.YawDragFactor(YAW_TABLE_DEG, YAW_TABLE_FACTOR)
    assert full(0.0) == pytest.approx(1.0, abs=1e-14)
    assert physics.YawDragFactor(YAW_TABLE_DEG[1:], YAW_TABLE_FACTOR[1:])(0.0) == pytest.approx(
        1.0, abs=1e-14
    )
    angles = np.linspace(0.0, 30.0, 12)
    long_table = physics.YawDragFactor(angles, 1.0 - 0.0002 * angles**2)
    assert long_table(0.0) == pytest.approx(1.0, abs=1e-14)


def test_yaw_drag_factor_is_symmetric_and_smooth():
    """Even in beta, zero slope at beta = 0, and between monotone table points it stays
    between the neighbouring values (no overshoot inside the table)."""
    factor = physics.YawDragFactor(YAW_TABLE_DEG, YAW_TABLE_FACTOR)
    beta = np.radians(np.linspace(0.0, 20.0, 201))
    np.testing.assert_allclose(factor(-beta), factor(beta), rtol=1e-14)
    h = 1e-6
    assert (factor(h) - factor(-h)) / (2 * h) == pytest.approx(0.0, abs=1e-9)
    values = factor(beta)
    assert np.all(np.diff(values) < 0), "a falling table must give a falling factor"
    # No kinks.  On a monotone cubic Hermite segment (Fritsch-Carlson slopes, |m| <= 3
    # |secant|; here 2 at most from the harmonic mean) the curvature is at most
    # (2 |m0| + 4 |m1| + 6 |secant|) / h; the bound asked, 10 max|secant| / h (105 here),
    # sits above what this table needs (28) and well below what a kink (a slope jump dm,
    # sampled every 0.1 deg, shows as dm / 0.1 deg: about 395 here) would give.  (The factor is C1 by design, so its curvature
    # may step at the table points: third differences are not asked to be small.)
    second = np.diff(values, 2) / np.diff(beta[:2]) ** 2
    secants = np.diff(YAW_TABLE_FACTOR) / np.diff(np.radians(YAW_TABLE_DEG))
    spacing = np.min(np.diff(np.radians(YAW_TABLE_DEG)))
    allowed = 10.0 * np.max(np.abs(secants)) / spacing
    assert np.max(np.abs(second)) < allowed


def test_yaw_drag_factor_stays_within_the_table_beyond_its_span():
    factor = physics.YawDragFactor(YAW_TABLE_DEG, YAW_TABLE_FACTOR)
    beyond = factor(np.radians(np.linspace(20.0, 90.0, 71)))
    assert np.all((beyond >= min(YAW_TABLE_FACTOR) - 1e-9) & (beyond <= 1.0 + 1e-9))


# ======================================================================================
# Gravity and the road (sec. 2.13-2.20)
# ======================================================================================
def test_example_2_3_weight_components_at_5_71_deg():
    """Example 2.3 with the printed angle 5.71 deg: W_x = 354.0 N, W_z = 3540.7 N."""
    alpha = math.radians(5.71)
    assert physics.weight_along_road(EX23_WEIGHT, alpha) == pytest.approx(354.0, abs=0.05)
    assert physics.weight_normal_to_road(EX23_WEIGHT, alpha) == pytest.approx(3540.7, abs=0.05)


def test_example_2_3_weight_components_from_the_grade():
    """Example 2.3 from the 10 % grade itself: alpha = atan(0.1) = 5.7106 deg.

    W_x = 3558.4 sin(5.7106 deg) = 354.07 N, i.e. 354.1 N, not the book's 354.0 N
    (which comes from the angle rounded to 5.71 deg); the book itself uses 354.1 N in
    Example 2.5.  W_z = 3540.7 N either way.
    """
    alpha = physics.grade_angle(0.1)
    assert math.degrees(alpha) == pytest.approx(5.71, abs=5e-3)
    w_x = physics.weight_along_road(EX23_WEIGHT, alpha)
    assert w_x == pytest.approx(354.1, abs=0.05)
    assert abs(w_x - 354.0) > 0.05  # the discrepancy with Example 2.3's 354.0 N
    assert physics.weight_normal_to_road(EX23_WEIGHT, alpha) == pytest.approx(3540.7, abs=0.05)


def test_climb_angle_makes_the_work_against_gravity_exact():
    """Over 23 m of road climbing 1.68 m (7.3 %), W sin(alpha) ds is W dz with the climb
    angle; the grade angle (tan alpha = dz/ds) gives 0.27 % less, the error once found in
    the transcription's gravity on steep random roads."""
    weight, ds, dz = 2943.0, 23.0, 1.679
    exact = weight * dz
    assert physics.weight_along_road(weight, physics.climb_angle(dz / ds)) * ds == pytest.approx(exact, rel=1e-12)
    short = physics.weight_along_road(weight, physics.grade_angle(dz / ds)) * ds
    assert 1.0 - short / exact == pytest.approx(1.0 - 1.0 / math.sqrt(1.0 + (dz / ds) ** 2), rel=1e-9)
    assert 1.0 - short / exact == pytest.approx(0.00266, abs=1e-5)


def test_grade_forces_in_dimensionless_form():
    """Sec. 2.22: a 10 % grade adds sin(5.71 deg) = 0.099 to T*, a 3 % grade 0.03.

    sin(atan(0.1)) = 0.09950 (which would print as 0.100 to three decimals); the book's
    0.099 is sin of the rounded 5.71 deg = 0.09950 - 7e-6.
    """
    assert physics.dimensionless_grade_force(math.radians(5.71)) == pytest.approx(0.099, abs=5e-4)
    assert physics.dimensionless_grade_force(physics.grade_angle(0.1)) == pytest.approx(
        0.0995, abs=5e-5
    )
    assert physics.dimensionless_grade_force(physics.grade_angle(0.03)) == pytest.approx(
        0.03, abs=5e-4
    )


def test_example_2_4_rolling_resistance():
    """Example 2.4: mu = 0.00252 + 3.14e-5 h/km * 40 km/h = 0.00378, R = 13.4 N.

    With mu2 in s/m: 3.14e-5 * 3.6 = 1.1304e-4 s/m times 11.111 m/s.  The exact mu is
    0.003776.  The book says the contact-patch (static) part is 66 % of R; it is
    0.00252 / 0.003776 = 66.7 % (67 % at the book's precision).
    """
    mu = physics.rolling_resistance_coefficient(MU1_MOULTON, MU2_MOULTON, EX24_SPEED)
    assert mu == pytest.approx(0.00378, abs=5e-6)
    assert physics.rolling_resistance(MU1_MOULTON, MU2_MOULTON, EX24_SPEED, 3540.7) == (
        pytest.approx(13.4, abs=0.05)
    )
    w_z = physics.weight_normal_to_road(EX23_WEIGHT, physics.grade_angle(0.1))
    assert physics.rolling_resistance(MU1_MOULTON, MU2_MOULTON, EX24_SPEED, w_z) == (
        pytest.approx(13.4, abs=0.05)
    )
    static_share = MU1_MOULTON / mu
    assert static_share == pytest.approx(0.667, abs=5e-4)
    assert abs(static_share - 0.66) > 0.005  # the book's "66 %"


def test_rolling_resistance_is_reduced_by_lift():
    """Eq. (2.14): the normal force is W_z minus the lift."""
    assert physics.rolling_resistance(0.004, 1e-4, 20.0, 3000.0, lift=200.0) == pytest.approx(
        (0.004 + 1e-4 * 20.0) * 2800.0, rel=1e-14
    )


def test_example_2_5_tractive_force_torque_and_power():
    """Example 2.5: D = 10.0 N by the ratio, T = 377.5 N, tau = 83.9 N m, P = 4194.4 W.

    T from the unrounded chain (10.017 + 354.074 + 13.370 = 377.46 N) prints as the
    book's 377.5 N.
    """
    rho = physics.air_density(101325.0, 298.15)
    ratio = physics.dynamic_pressure(rho, EX24_SPEED) / physics.dynamic_pressure(rho, EX21_SPEED)
    drag = 57.7 * ratio
    assert drag == pytest.approx(10.0, abs=0.05)
    alpha = physics.grade_angle(0.1)
    rolling = physics.rolling_resistance(
        MU1_MOULTON, MU2_MOULTON, EX24_SPEED, physics.weight_normal_to_road(EX23_WEIGHT, alpha)
    )
    tractive = physics.steady_tractive_force(
        drag, rolling, physics.weight_along_road(EX23_WEIGHT, alpha)
    )
    assert tractive == pytest.approx(377.5, abs=0.05)
    radius = 17.5 / 2.0 * 0.0254  # 17.5-in Moulton wheel [m]
    torque = physics.wheel_torque(377.5, radius)
    assert torque == pytest.approx(83.9, abs=0.05)
    assert physics.tractive_force_from_torque(torque, radius) == pytest.approx(377.5, rel=1e-14)
    power = physics.wheel_power(377.5, EX24_SPEED)
    assert power == pytest.approx(4194.4, abs=0.05)


def test_example_2_5_through_road_load():
    """Example 2.5 through road_load, with c_D A_D = 0.095 * 1.46 m^2 and rho = 1.1841.

    road_load computes the drag from the formula, not from the book's 607.6 N, so the
    Example 2.1 discrepancy carries over: D(40 km/h) = 10.14 N (not 10.0 N) and the sum
    is 10.138 + 13.370 + 354.074 = 377.58 N, i.e. 377.6 N against the book's 377.5 N.
    """
    rho = physics.air_density(101325.0, 298.15)
    drag, rolling, weight_along = physics.road_load(
        EX24_SPEED,
        physics.grade_angle(0.1),
        mass=EX23_WEIGHT / G,
        drag_area=EX21_CD * EX21_AREA,
        lift_area=0.0,
        mu1=MU1_MOULTON,
        mu2=MU2_MOULTON,
        density=rho,
    )
    assert drag == pytest.approx(10.14, abs=5e-3)
    assert rolling == pytest.approx(13.37, abs=5e-3)
    assert weight_along == pytest.approx(354.07, abs=5e-3)
    assert drag + rolling + weight_along == pytest.approx(377.58, abs=5e-3)


def test_tractive_force_and_acceleration_are_inverse():
    """Eq. (2.18) and its solution for a are inverse functions of each other."""
    rng = np.random.default_rng(3)
    me, a, d, r, w = (rng.uniform(lo, hi, 40) for lo, hi in
                      [(150, 500), (-2, 2), (0, 80), (5, 40), (-400, 400)])
    t = physics.tractive_force(me, a, d, r, w)
    np.testing.assert_allclose(physics.acceleration(me, t, d, r, w), a, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        physics.tractive_force(me, physics.acceleration(me, t, d, r, w), d, r, w), t, rtol=1e-12
    )
    # At zero acceleration eq. (2.18) reduces to eq. (2.17).
    np.testing.assert_allclose(
        physics.tractive_force(me, 0.0, d, r, w),
        physics.steady_tractive_force(d, r, w),
        rtol=1e-13,
        atol=1e-12,  # the two sum in different orders
    )


# ======================================================================================
# Example 2.6 and Table 2.2 (sec. 2.24-2.25): the time march
# ======================================================================================
def test_example_2_6_cruise_force_at_88_5_kmh():
    """The tractive force that holds 88.5 km/h: 60.63 N by the book's formula, not 58.57 N.

    (0.5)(0.11)(1.18)(24.583^2) + (0.004 + 0.0001 * 24.583)(3315) = 39.222 + 21.409
    = 60.63 N.  The book prints 58.57 N for this very expression (3.4 % low) and uses
    58.57 N throughout Table 2.2; no rounding of the inputs reproduces it (it would need
    c_D A_D = 0.104 m^2 or W = 2996 N).
    """
    assert EX26_V_TARGET == pytest.approx(24.58, abs=5e-3)
    tractive = sum(_road_load_ex26(EX26_V_TARGET))
    assert tractive == pytest.approx(60.63, abs=5e-3)
    assert tractive - EX26_T_BOOK == pytest.approx(2.06, abs=5e-3)


def test_example_2_6_first_step():
    """D_0 = 8.012 N, R_0 = 16.943 N, M_e = 354.9 kg, a_0 = 0.0947 m/s^2.

    a_0 uses the book's T = 58.57 N (with the formula's 60.63 N it would be 0.1005).
    V_1 is the march's (test_table_2_2_by_march_constant_force).
    """
    drag, rolling, _ = _road_load_ex26(EX26_V0)
    assert drag == pytest.approx(8.012, abs=5e-4)
    assert rolling == pytest.approx(16.943, abs=5e-4)
    me = EX26_CAR["effective_mass"]
    assert me == pytest.approx(EX26_ME_BOOK, abs=0.05)
    a0 = physics.acceleration(me, EX26_T_BOOK, drag, rolling, 0.0)
    assert a0 == pytest.approx(0.0947, abs=5e-5)
    assert physics.acceleration(me, sum(_road_load_ex26(EX26_V_TARGET)), drag, rolling, 0.0) == (
        pytest.approx(0.1005, abs=5e-5)
    )


def test_march_reproduces_a_hand_euler_table():
    """march_constant_force is exactly the Euler march of eqs. (2.18), (2.21).

    Compared with a plain-arithmetic march (the book's formulas) to 1e-6 relative; the
    only difference is the smoothed |V| in signed_drag (relative 4e-7 at 11 m/s).
    """
    for tractive in (EX26_T_BOOK, 4 * EX26_T_BOOK, 10.0):
        result = march_constant_force(tractive, EX26_V0, 0.5, 40, **EX26_CAR)
        hand = _hand_euler(tractive, EX26_V0, 0.5, 40)
        for column, key in enumerate(MARCH_COLUMNS):
            np.testing.assert_allclose(result[key], hand[:, column], rtol=1e-6, err_msg=key)


def test_table_2_2_by_march_constant_force():
    """Table 2.2 with the book's T = 58.57 N from 40 km/h, 1-s steps, M_e = 1.05 W/g.

    Cells that agree with the book to half its last digit are asserted against the
    book.  The others, with the computed value and why (book value in brackets):
      V(1..3) = 11.20582, 11.30005, 11.39380  [11.205, 11.299, 11.393]: the book steps
          from the rounded 11.11 m/s; from 11.11 the march gives the book's column
          (test_table_2_2_speed_column_from_the_rounded_start).
      D(1..3) = 8.14951, 8.28715, 8.42523  [8.160, 8.299, 8.437]: the book's D drifts
          0.011-0.013 N above 0.5 rho c_D A_D V^2 even at its own V (8.148 at
          11.205 m/s); its values fit 0.065 V^2, i.e. 0.5 rho c_D A_D = 0.0649 rounded.
      R(1) = 16.9747  [16.974]: follows V(1) (R at the book's 11.205 m/s is 16.974).
      a(2) = 0.09375  [0.0937]: the book's a follows its drifted D (0.0938 with 8.287).
      P(0) = T V_0 = 650.8 W  [277.3 W]: the book's first entry is (D_0 + R_0) V_0, the
          power to hold 40 km/h; rows 1-3 are T V as the text says.
    """
    result = march_constant_force(EX26_T_BOOK, EX26_V0, 1.0, 3, **EX26_CAR)
    assert result["time_s"] == pytest.approx(TABLE_2_2[:, 0], abs=1e-15)
    half = TABLE_2_2_HALF_DIGIT
    speed, drag = result["speed_mps"], result["drag_n"]
    rolling, accel = result["rolling_n"], result["acceleration_mps2"]
    power = result["wheel_power_w"]
    # Agreeing cells.
    assert speed[0] == pytest.approx(TABLE_2_2[0, 1], abs=5e-3)  # printed "11.11"
    assert drag[0] == pytest.approx(TABLE_2_2[0, 2], abs=half["D"])
    assert rolling[[0, 2, 3]] == pytest.approx(TABLE_2_2[[0, 2, 3], 3], abs=half["R"])
    assert accel[[0, 1, 3]] == pytest.approx(TABLE_2_2[[0, 1, 3], 4], abs=half["a"])
    assert power[1:] == pytest.approx(TABLE_2_2[1:, 5], abs=half["P"])
    # Disagreeing cells: what the formulas give ...
    assert speed[1:] == pytest.approx([11.20582, 11.30005, 11.39380], abs=5e-6)
    assert drag[1:] == pytest.approx([8.1495, 8.2871, 8.4252], abs=5e-5)
    # the march's drag is the book's formula at its own speeds (smoothed sign: 4e-7)
    np.testing.assert_allclose(drag, 0.5 * 1.18 * 0.11 * speed**2, rtol=1e-6)
    assert rolling[1] == pytest.approx(16.9747, abs=5e-5)
    assert accel[2] == pytest.approx(0.09375, abs=5e-6)
    assert power[0] == pytest.approx(650.8, abs=0.05)
    # ... and that they really differ from the printed table.
    assert np.all(np.abs(speed[1:] - TABLE_2_2[1:, 1]) > half["V"])
    assert np.all(np.abs(drag[1:] - TABLE_2_2[1:, 2]) > 0.01)
    assert abs(rolling[1] - TABLE_2_2[1, 3]) > half["R"]
    assert abs(accel[2] - TABLE_2_2[2, 4]) > half["a"]


def test_table_2_2_speed_column_from_the_rounded_start():
    """Started from the book's rounded 11.11 m/s, the march gives its V column."""
    result = march_constant_force(EX26_T_BOOK, 11.11, 1.0, 3, **EX26_CAR)
    assert result["speed_mps"] == pytest.approx(TABLE_2_2[:, 1], abs=TABLE_2_2_HALF_DIGIT["V"])


def test_table_2_2_columns_against_the_books_own_rows():
    """Each printed column from the book's own printed V (and D, R) by the chapter's formulas.

    R from the printed V and a from the printed T, D, R with the printed M_e = 354.9 kg
    reproduce the book; P(1..3) = T V and P(0) = (D_0 + R_0) V_0; but 0.5 rho c_D A_D V^2
    at the printed V is 8.148, 8.286, 8.424 N against the printed 8.160, 8.299, 8.437 N.
    """
    v, d_book, r_book, a_book, p_book = TABLE_2_2[:, 1:].T
    v = v.copy()
    v[0] = EX26_V0  # row 0 prints 11.11 for 40 km/h
    rolling = physics.rolling_resistance(0.004, 1e-4, v, EX26_WEIGHT)
    assert rolling == pytest.approx(r_book, abs=TABLE_2_2_HALF_DIGIT["R"])
    accel = physics.acceleration(EX26_ME_BOOK, EX26_T_BOOK, d_book, r_book, 0.0)
    assert accel == pytest.approx(a_book, abs=TABLE_2_2_HALF_DIGIT["a"])
    assert physics.wheel_power(EX26_T_BOOK, v[1:]) == pytest.approx(p_book[1:], abs=0.05)
    cruise_power = physics.wheel_power(sum(_road_load_ex26(EX26_V0)), EX26_V0)
    assert cruise_power == pytest.approx(p_book[0], abs=0.05)
    drag = physics.signed_drag(0.11, 1.18, v)
    assert drag[0] == pytest.approx(d_book[0], abs=5e-4)
    assert drag[1:] == pytest.approx([8.148, 8.286, 8.424], abs=5e-4)
    assert np.all(d_book[1:] - drag[1:] > 0.01)


def test_figure_2_16_four_times_the_cruise_force_reaches_88_5_kmh():
    """Fig. 2.16: from 40 km/h with 4x the cruise force (4 * 60.63 N) the car reaches
    88.5 km/h; with the book's 1-s steps at t = 24 s.

    Independent check: t = integral of M_e dV / (4T - D - R) from 11.11 to 24.58 m/s
    = 23.771 s.  Explicit Euler over-predicts the speed of this concave v(t), so it gets
    there slightly early (by ~1e-3 s at 0.01-s steps); the first row at or above the
    target is therefore within [t - 0.005, t + dt].
    """
    tractive = 4 * sum(_road_load_ex26(EX26_V_TARGET))
    coarse = march_to_speed(tractive, EX26_V0, EX26_V_TARGET, 1.0, 600.0, **EX26_CAR)
    assert coarse["speed_mps"][-1] >= EX26_V_TARGET
    assert coarse["speed_mps"][-2] < EX26_V_TARGET
    assert coarse["time_s"][-1] == pytest.approx(24.0, abs=1e-12)

    me = EX26_CAR["effective_mass"]

    def seconds_per_speed(v):
        return me / (tractive - 0.5 * 0.11 * 1.18 * v * v - (0.004 + 1e-4 * v) * EX26_WEIGHT)

    exact, _ = quad(seconds_per_speed, EX26_V0, EX26_V_TARGET)
    assert exact == pytest.approx(23.771, abs=5e-4)
    dt = 0.01
    fine = march_to_speed(tractive, EX26_V0, EX26_V_TARGET, dt, 600.0, **EX26_CAR)
    assert fine["speed_mps"][-1] >= EX26_V_TARGET
    assert exact - 0.005 <= fine["time_s"][-1] <= exact + dt


def test_figure_2_16_the_cruise_force_only_approaches_88_5_kmh():
    """With exactly the cruise force the car approaches 88.5 km/h asymptotically (time
    constant M_e / (dD/dV + dR/dV) = 101 s): after 600 s it is at 24.538 m/s, 99.8 %.

    With the book's 58.57 N the car would never get there: its equilibrium is
    23.99 m/s = 86.4 km/h.
    """
    tractive = sum(_road_load_ex26(EX26_V_TARGET))
    result = march_to_speed(tractive, EX26_V0, EX26_V_TARGET, 1.0, 600.0, **EX26_CAR)
    speed = result["speed_mps"]
    assert result["time_s"][-1] == pytest.approx(600.0, abs=1e-9)
    assert np.all(speed < EX26_V_TARGET)
    assert np.all(np.diff(speed) > 0)
    assert speed[-1] == pytest.approx(24.538, abs=5e-4)

    equilibrium = brentq(lambda v: sum(_road_load_ex26(v)) - EX26_T_BOOK, 1.0, 40.0)
    assert equilibrium / KMH == pytest.approx(86.4, abs=0.05)
    book = march_to_speed(EX26_T_BOOK, EX26_V0, EX26_V_TARGET, 1.0, 2000.0, **EX26_CAR)
    assert book["speed_mps"][-1] < EX26_V_TARGET
    assert book["speed_mps"][-1] == pytest.approx(equilibrium, abs=1e-3)


# ---- march API behaviour ------------------------------------------------------------
def test_march_result_shape_and_time_axis():
    result = march_constant_force(EX26_T_BOOK, EX26_V0, 0.25, 12, **EX26_CAR)
    assert set(result) == set(MARCH_COLUMNS)
    assert all(isinstance(v, np.ndarray) and v.shape == (13,) for v in result.values())
    assert result["time_s"] == pytest.approx(0.25 * np.arange(13), abs=1e-15)
    single = march_constant_force(EX26_T_BOOK, EX26_V0, 1.0, 0, **EX26_CAR)
    assert single["speed_mps"] == pytest.approx([EX26_V0], rel=1e-15)


def test_march_holds_speed_at_the_balancing_force_on_a_grade():
    """T = D + R + W_x at V_0 (eq. 2.17) keeps the speed, here on a 3 % climb."""
    grade = physics.grade_angle(0.03)
    tractive = sum(_road_load_ex26(15.0, grade))
    result = march_constant_force(
        tractive, 15.0, 1.0, 50, grade_angle=grade, **EX26_CAR
    )
    assert np.abs(result["acceleration_mps2"]).max() < 1e-12
    assert result["speed_mps"] == pytest.approx(np.full(51, 15.0), abs=1e-10)


def test_march_to_speed_slowing_down_and_time_limit():
    """Coasting (T = 0) from 88.5 km/h stops at the first row at or below 40 km/h."""
    result = march_to_speed(0.0, EX26_V_TARGET, EX26_V0, 1.0, 3600.0, **EX26_CAR)
    speed = result["speed_mps"]
    assert speed[-1] <= EX26_V0 < speed[-2]
    assert np.all(np.diff(speed) < 0)
    short = march_to_speed(0.0, EX26_V_TARGET, EX26_V0, 1.0, 10.0, **EX26_CAR)
    assert short["time_s"][-1] == pytest.approx(10.0, abs=1e-12)
    assert short["speed_mps"] == pytest.approx(speed[:11], rel=1e-15)


@pytest.mark.parametrize(
    "changes",
    [
        {"time_step": 0.0},
        {"time_step": -1.0},
        {"steps": -1},
        {"steps": 2.5},
        {"mass": 0.0},
        {"effective_mass": -3.0},
        {"drag_area": float("nan")},
        {"density": "1.2"},
        {"tractive_force": float("inf")},
    ],
)
def test_march_rejects_bad_arguments(changes):
    arguments = dict(tractive_force=58.57, initial_speed=EX26_V0, time_step=1.0, steps=3)
    arguments.update(EX26_CAR)
    arguments.update(changes)
    with pytest.raises(InputError, match=next(iter(changes))):
        march_constant_force(**arguments)


def test_march_to_speed_rejects_a_bad_time_limit():
    with pytest.raises(InputError, match="max_time"):
        march_to_speed(58.57, EX26_V0, EX26_V_TARGET, 1.0, 0.0, **EX26_CAR)


# ======================================================================================
# Drag speed and the dimensionless form (sec. 2.21-2.23)
# ======================================================================================
def test_dimensionless_form_equals_road_load_over_weight():
    """Eq. (2.20): T* = (M_e/M) a* + D* + R* + W_x* equals eq. (2.18) divided by W.

    Level road, still air and headwinds (D* = (V* - V_W*)^2 with V_W* < 0 from ahead),
    with and without acceleration.  Agreement to 1e-6 (smoothed |V_R| in signed_drag).
    """
    weight = EX26_WEIGHT
    car = EX26_CAR
    v_d = physics.drag_speed(weight, car["drag_area"], car["density"])
    mu2_star = physics.dimensionless_mu2(car["mu2"], v_d)
    for speed in (3.0, 11.11, 24.58, 35.0):
        for wind in (0.0, -2.22, -6.0):  # numerically negative = from ahead
            for accel in (0.0, 0.3, -0.5):
                drag, rolling, weight_along = _road_load_ex26_wind(speed, speed - wind)
                tractive = physics.tractive_force(
                    car["effective_mass"], accel, drag, rolling, weight_along
                )
                v_star = physics.dimensionless_speed(speed, v_d)
                t_star = physics.dimensionless_tractive_force(
                    car["effective_mass"] / car["mass"],
                    physics.dimensionless_acceleration(accel),
                    physics.dimensionless_drag(v_star, physics.dimensionless_speed(wind, v_d)),
                    physics.dimensionless_rolling(car["mu1"], mu2_star, v_star),
                    physics.dimensionless_grade_force(0.0),
                )
                assert t_star == pytest.approx(
                    physics.dimensionless_force(tractive, weight), rel=1e-6
                )


def _road_load_ex26_wind(speed, axial_air_speed, grade=0.0):
    car = {k: v for k, v in EX26_CAR.items() if k != "effective_mass"}
    return physics.road_load(
        speed, grade, lift_area=0.0, axial_air_speed=axial_air_speed, **car
    )


def test_dimensionless_rolling_neglects_cos_alpha_on_a_grade():
    """On a grade the book's R* = mu1 + mu2* V* omits the cos(alpha) of W_z: T* W
    exceeds road_load by exactly mu W (1 - cos alpha) (0.5 % of R on a 10 % grade)."""
    alpha = physics.grade_angle(0.1)
    speed = 20.0
    v_d = physics.drag_speed(EX26_WEIGHT, 0.11, 1.18)
    v_star = physics.dimensionless_speed(speed, v_d)
    t_star = physics.dimensionless_tractive_force(
        1.05, 0.0, physics.dimensionless_drag(v_star),
        physics.dimensionless_rolling(0.004, physics.dimensionless_mu2(1e-4, v_d), v_star),
        physics.dimensionless_grade_force(alpha),
    )
    load = sum(_road_load_ex26(speed, alpha))
    mu = physics.rolling_resistance_coefficient(0.004, 1e-4, speed)
    assert t_star * EX26_WEIGHT - load == pytest.approx(
        mu * EX26_WEIGHT * (1 - math.cos(alpha)), rel=1e-4
    )


def test_drag_speed_definition():
    """Eq. (2.19): at V = V_D the drag equals the weight (to the 1e-9 relative error of
    the smoothed |V| in signed_drag at 226 m/s)."""
    v_d = physics.drag_speed(EX26_WEIGHT, 0.11, 1.18)
    assert physics.signed_drag(0.11, 1.18, v_d) == pytest.approx(EX26_WEIGHT, rel=2e-9)
    assert physics.drag_force(1.0, 0.11, physics.dynamic_pressure(1.18, v_d)) == pytest.approx(
        EX26_WEIGHT, rel=1e-14
    )


def test_drag_speed_parameters_could_not_be_pinned_down():
    """Which Chap. 8 parameters give V_D = 237.8 m/s?  The chapter does not say.

    With W = 3315 N and rho = 1.184 kg/m^3 it needs c_D A_D = 0.0990 m^2 (c_D = 0.068
    with the A_D = 1.45 m^2 of footnote 17).  The car of Example 2.6 (c_D A_D = 0.11 m^2,
    rho = 1.18) has V_D = 226.0 m/s; Example 2.1's c_D A_D = 0.139 m^2 gives 200.9 m/s.
    No combination of the chapter's weights (3315, 3558.4 N), drag areas (0.11, 0.139,
    0.138 m^2) and densities (1.18, 1.184) gives 237.8 m/s, so the tests below use the
    book's V_D as given.
    """
    assert physics.drag_speed(EX26_WEIGHT, 0.0990, 1.184) == pytest.approx(V_D_BOOK, abs=0.05)
    assert physics.drag_speed(EX26_WEIGHT, 0.11, 1.18) == pytest.approx(226.0, abs=0.05)
    assert physics.drag_speed(EX26_WEIGHT, EX21_CD * EX21_AREA, 1.184) == pytest.approx(
        200.9, abs=0.05
    )
    for weight in (EX26_WEIGHT, EX23_WEIGHT):
        for area in (0.11, EX21_CD * EX21_AREA, EX21_CD * 1.45):
            for density in (1.18, 1.184):
                assert abs(physics.drag_speed(weight, area, density) - V_D_BOOK) > 1.0


def _crossover(mu1, mu2_star):
    """V* at which D* = R* on a level road in still air (brentq)."""
    return brentq(
        lambda v: physics.dimensionless_drag(v) - physics.dimensionless_rolling(mu1, mu2_star, v),
        1e-3,
        1.0,
    )


def test_drag_rolling_crossover():
    """Sec. 2.22: drag falls below rolling resistance until V* 'is approximately 0.075',
    'which corresponds to 64.2 kph'.

    V*^2 = mu1 + mu2* V* with mu1 = 0.004, mu2* = 0.0001 * 237.8 = 0.02378 has the root
    (mu2* + sqrt(mu2*^2 + 4 mu1)) / 2 = 0.07624, read off fig. 2.12 as 0.075 (so compared
    within 0.002, not half a digit).  0.07624 V_D is 65.3 km/h; the book's 64.2 km/h is
    its rounded 0.075 times 856 km/h.
    """
    root = _crossover(MU1_CH8, MU2_STAR_CH8)
    closed_form = (MU2_STAR_CH8 + math.sqrt(MU2_STAR_CH8**2 + 4 * MU1_CH8)) / 2
    assert root == pytest.approx(closed_form, rel=1e-10)
    assert root == pytest.approx(0.0762, abs=5e-5)
    assert root == pytest.approx(0.075, abs=0.002)
    assert root * V_D_BOOK / KMH == pytest.approx(65.3, abs=0.05)


def test_drag_is_twice_rolling_at_freeway_speed():
    """Sec. 2.22: 'at freeway speeds of 105 kph the drag is more than twice the rolling
    resistance' (D*/R* = 2.17)."""
    v_star = physics.dimensionless_speed(105.0 * KMH, V_D_BOOK)
    ratio = physics.dimensionless_drag(v_star) / physics.dimensionless_rolling(
        MU1_CH8, MU2_STAR_CH8, v_star
    )
    assert ratio > 2.0
    assert ratio == pytest.approx(2.17, abs=5e-3)


def test_headwind_of_8_kmh():
    """Sec. 2.23: an 8 km/h headwind raises V_R* by 0.0093 and, at 88 km/h, 'the drag,
    and therefore the tractive force' by about 19 %.

    The drag rises by ((24.444 + 2.222)/24.444)^2 - 1 = 19.0 %, but the tractive force
    only by 11.8 %: the rolling resistance (38 % of T* here) does not change with the
    wind.
    """
    wind_star = physics.dimensionless_speed(-8.0 * KMH, V_D_BOOK)
    assert -wind_star == pytest.approx(0.0093, abs=5e-5)
    v_star = physics.dimensionless_speed(88.0 * KMH, V_D_BOOK)
    still = physics.dimensionless_drag(v_star)
    windy = physics.dimensionless_drag(v_star, wind_star)
    assert windy / still - 1 == pytest.approx(0.19, abs=5e-3)
    rolling = physics.dimensionless_rolling(MU1_CH8, MU2_STAR_CH8, v_star)

    def t_star(drag_star):
        return physics.dimensionless_tractive_force(1.05, 0.0, drag_star, rolling, 0.0)

    increase = t_star(windy) / t_star(still) - 1
    assert increase == pytest.approx(0.118, abs=5e-4)
    assert abs(increase - 0.19) > 0.05


def _solar_zone_speed(power_star, grade):
    """V* at which T* V* = p* at steady speed in still air (brentq)."""
    grade_star = physics.dimensionless_grade_force(physics.grade_angle(grade))

    def residual(v_star):
        t_star = physics.dimensionless_tractive_force(
            1.05,
            0.0,
            physics.dimensionless_drag(v_star),
            physics.dimensionless_rolling(MU1_CH8, MU2_STAR_CH8, v_star),
            grade_star,
        )
        return physics.dimensionless_power(t_star, v_star) - power_star

    return brentq(residual, 1e-6, 1.0)


@pytest.mark.parametrize(
    "power_star, grade, book",
    [(0.001, 0.0, 0.08), (0.006, 0.0, 0.17), (0.001, 0.1, 0.01), (0.006, 0.1, 0.055)],
)
def test_solar_zone_speeds(power_star, grade, book):
    """Sec. 2.22: p* = 0.001-0.006 means V* of about 0.08-0.17 on a level road and
    0.01-0.055 on a 10 % grade (read off fig. 2.13: compared within 0.01).

    Solved: 0.0806, 0.1671 (level), 0.0096, 0.0556 (10 %).  The book's conversions to
    'about 60-146 kph' and '9-51 kph' do not follow: V_D = 856 km/h turns these into
    69.0-143.1 km/h and 8.2-47.6 km/h (even the book's own 0.08 is 68.5 km/h, not 60).
    """
    v_star = _solar_zone_speed(power_star, grade)
    assert v_star == pytest.approx(book, abs=0.01)


def test_solar_zone_speeds_in_kmh():
    """The km/h values of the solar zone (see test_solar_zone_speeds)."""
    kmh = {
        (p, g): _solar_zone_speed(p, g) * V_D_BOOK / KMH
        for p in (0.001, 0.006)
        for g in (0.0, 0.1)
    }
    assert kmh[(0.001, 0.0)] == pytest.approx(69.0, abs=0.05)
    assert kmh[(0.006, 0.0)] == pytest.approx(143.1, abs=0.05)
    assert kmh[(0.001, 0.1)] == pytest.approx(8.2, abs=0.05)
    assert kmh[(0.006, 0.1)] == pytest.approx(47.6, abs=0.05)
    assert abs(kmh[(0.001, 0.0)] - 60.0) > 5.0  # the book's lower level-road bound
