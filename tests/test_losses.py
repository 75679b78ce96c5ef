"""The car's losses (planner.losses), each alone, against values derived by hand.

Battery: ``V_oc I - R I^2 = P`` solved by the quadratic formula on paper; motor: the loss
polynomial evaluated term by term; array: pvlib's own ``faiman`` and the linear temperature
coefficient.  Every function is also evaluated on CasADi SX and MX symbols and compared
with numpy (the NLP and the re-simulation must see one expression).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from pvlib.temperature import faiman

from planner import losses
from planner.interpolate import monotone_cubic

KPH = 1.0 / 3.6  # [m s^-1 per km h^-1]
#: A pack of the contract's example: 120 V open-circuit, 0.12 Ohm [V], [Ohm].
V_OC, R_PACK = 120.0, 0.12
#: A hub motor's loss coefficients (c0 [W], c1 [W s/m], c2 [W s^2/m^2], k [W/N^2]); c2 is
#: non-zero so that every term is exercised.
MOTOR = (12.0, 0.4, 0.002, 0.0005)
#: An open-circuit voltage table over SOC [-], [V] (a Li-ion pack's rising curve).
OCV_SOC = [0.0, 0.2, 0.8, 1.0]
OCV_VOLTS = [100.0, 118.0, 128.0, 134.0]


def hand_current(power, voltage, resistance):
    """The smaller root of V I - R I^2 = P by the schoolbook formula [A]."""
    return (voltage - math.sqrt(voltage**2 - 4.0 * resistance * power)) / (2.0 * resistance)


def symbolic_equals_numeric(function, samples, rtol=1e-12):
    """Build ``function`` on SX and MX scalars, evaluate it at ``samples`` (dict of equal-
    length arrays), and compare with the numpy evaluation and with float evaluation."""
    names = list(samples)
    numeric = np.asarray(function(**samples), dtype=float)
    for symbol in (ca.SX, ca.MX):
        symbols = [symbol.sym(n) for n in names]
        built = ca.Function("f", symbols, [function(**dict(zip(names, symbols)))])
        for i in range(numeric.size):
            point = [float(samples[n][i]) for n in names]
            assert float(built(*point)) == pytest.approx(numeric[i], rel=rtol, abs=1e-300)
            assert float(function(**dict(zip(names, point)))) == pytest.approx(numeric[i], rel=rtol, abs=1e-300)


# --------------------------------------------------------------------------------------
# Battery
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "power, current, chemical, loss",
    [
        # 1 kW: 4 R P / V^2 = 1/30; V I = 2000 / (1 + 0.9831921) = 1008.475 W, I = 8.40396 A
        (1000.0, 8.40396, 1008.475, 8.475),
        # 3 kW: 4 R P / V^2 = 0.1; V I = 6000 / (1 + 0.9486833) = 3079.002 W, I = 25.65835 A
        (3000.0, 25.65835, 3079.002, 79.002),
        # charging 3 kW: V I = -6000 / (1 + 1.0488088) = -2928.531 W stored, I = -24.40442 A
        (-3000.0, -24.40442, -2928.531, 71.469),
    ],
)
def test_battery_at_one_and_three_kilowatts(power, current, chemical, loss):
    """Current, chemical power and heat against the quadratic formula and the values
    worked on paper (printed digits: half of the last one).  Catches the wrong root
    (the large one, 991.6 A at 1 kW), a chemical power that forgets the loss, or charging
    counted as if it were discharging."""
    i = losses.battery_current(power, V_OC, R_PACK)
    assert i == pytest.approx(hand_current(power, V_OC, R_PACK), rel=1e-12)
    assert i == pytest.approx(current, abs=5e-6)
    assert losses.battery_chemical_power(power, V_OC, R_PACK) == pytest.approx(V_OC * i, rel=1e-12)
    assert losses.battery_chemical_power(power, V_OC, R_PACK) == pytest.approx(chemical, abs=5e-4)
    heat = losses.battery_loss(power, V_OC, R_PACK)
    assert heat == pytest.approx(R_PACK * i * i, rel=1e-12)
    assert heat == pytest.approx(loss, abs=5e-4)
    # energy balance: chemistry = terminals + heat, whichever way the power flows
    assert losses.battery_chemical_power(power, V_OC, R_PACK) == pytest.approx(power + heat, rel=1e-12)


def test_battery_at_its_power_limit():
    """At P = V_oc^2 / (4 R) = 30 kW the current is V_oc / (2 R) = 500 A and the
    chemistry gives twice the terminal power; beyond it there is no current (NaN).
    Catches a limit off by a factor, or a root that silently continues past it."""
    limit = losses.battery_power_limit(V_OC, R_PACK)
    assert limit == pytest.approx(30_000.0, rel=1e-15)
    assert losses.battery_current(limit, V_OC, R_PACK) == pytest.approx(500.0, rel=1e-12)
    assert losses.battery_chemical_power(limit, V_OC, R_PACK) == pytest.approx(60_000.0, rel=1e-12)
    with np.errstate(invalid="ignore"):
        assert np.isnan(losses.battery_chemical_power(np.array([1.01 * limit]), V_OC, R_PACK)).all()


def test_battery_without_resistance_gives_the_terminal_power_back():
    """R -> 0: V_oc I = P + R P^2 / V_oc^2 + 2 R^2 P^3 / V_oc^4 + ..., and exactly P at
    R = 0.  Catches the schoolbook root, which is 0/0 at R = 0 and, at R = 1e-9 Ohm,
    loses ten digits to cancellation (relative error 1e-6 here)."""
    power = np.array([-3000.0, 1000.0, 5000.0])
    assert np.all(losses.battery_chemical_power(power, V_OC, 0.0) == power)
    small = 1e-9
    x = small * power / V_OC**2
    series = power * (1.0 + x + 2.0 * x * x)
    np.testing.assert_allclose(losses.battery_chemical_power(power, V_OC, small), series, rtol=1e-14)
    schoolbook = V_OC * hand_current(1000.0, V_OC, small)
    assert abs(schoolbook - series[1]) / series[1] > 1e-9  # why the other form is used


def test_battery_functions_are_one_expression_on_casadi_and_numpy():
    rng = np.random.default_rng(11)
    samples = {
        "terminal_power": rng.uniform(-5000.0, 8000.0, 20),
        "open_circuit_voltage": rng.uniform(90.0, 140.0, 20),
        "internal_resistance": rng.uniform(0.0, 0.3, 20),
    }
    for function in (losses.battery_current, losses.battery_chemical_power, losses.battery_loss):
        symbolic_equals_numeric(function, samples)
    symbolic_equals_numeric(
        losses.battery_power_limit,
        {"open_circuit_voltage": samples["open_circuit_voltage"], "internal_resistance": samples["internal_resistance"] + 0.01},
    )


def test_open_circuit_voltage_table_is_monotone_c1_and_through_its_points():
    """Through every row, rising between rows (no overshoot), the same curve as
    planner.interpolate.monotone_cubic inside the table, continuous slope at the rows,
    and straight along the end slopes outside.  Catches a linear interpolant (slope
    jumps at the rows), an overshooting spline, or a table that stops at its ends."""
    ocv = losses.OpenCircuitVoltage(OCV_SOC, OCV_VOLTS)
    np.testing.assert_allclose(ocv(np.array(OCV_SOC)), OCV_VOLTS, rtol=1e-14)
    soc = np.linspace(0.0, 1.0, 2001)
    values = ocv(soc)
    assert np.all(np.diff(values) > 0.0)
    reference, slope = monotone_cubic(OCV_SOC, OCV_VOLTS, soc)
    np.testing.assert_allclose(values, reference, rtol=1e-13)
    h = 1e-7
    for knot in OCV_SOC[1:-1]:
        left = (ocv(knot) - ocv(knot - h)) / h
        right = (ocv(knot + h) - ocv(knot)) / h
        assert left == pytest.approx(right, rel=1e-4)
    # outside: the end slopes (first and last secant: 90 V and 30 V per unit SOC)
    assert ocv(-0.05) == pytest.approx(100.0 - 0.05 * 90.0, rel=1e-13)
    assert ocv(1.05) == pytest.approx(134.0 + 0.05 * 30.0, rel=1e-13)


def test_open_circuit_voltage_symbolic_and_constant():
    ocv = losses.OpenCircuitVoltage(OCV_SOC, OCV_VOLTS)
    rng = np.random.default_rng(5)
    symbolic_equals_numeric(lambda soc: ocv(soc), {"soc": rng.uniform(-0.1, 1.1, 30)}, rtol=1e-13)
    constant = losses.OpenCircuitVoltage(120.0)
    np.testing.assert_allclose(constant(np.linspace(-0.1, 1.1, 13)), 120.0, rtol=1e-15)
    with pytest.raises(ValueError):
        losses.OpenCircuitVoltage([0.0, 0.5, 0.5], [100.0, 110.0, 120.0])


# --------------------------------------------------------------------------------------
# Motor and controller
# --------------------------------------------------------------------------------------
def test_motor_loss_and_powers_at_60_and_80_kph():
    """By hand, with c0 = 12 W, c1 = 0.4 W s/m, c2 = 0.002 W s^2/m^2, k = 5e-4 W/N^2:
    60 km/h and 20 N: 12 + 6.6667 + 0.5556 + 0.2 = 19.4222 W; the bus gives
    333.333 + 19.422 = 352.756 W (efficiency 0.94494).  80 km/h and 60 N: 12 + 8.8889
    + 0.9877 + 1.8 = 23.6765 W, efficiency 1333.333 / 1357.010 = 0.98255.  Regenerating
    1000 W at 60 km/h (60 N): 1000 - 21.0222 = 978.978 W back, efficiency 0.97898.
    Catches a missing term, the loss subtracted while driving, or k applied to F V."""
    v60, v80 = 60.0 * KPH, 80.0 * KPH
    assert losses.motor_loss(v60, 20.0, *MOTOR) == pytest.approx(19.4222, abs=5e-5)
    assert losses.motor_drive_power(v60, 20.0, *MOTOR) == pytest.approx(352.756, abs=5e-4)
    assert losses.motor_efficiency(v60, 20.0, *MOTOR) == pytest.approx(0.94494, abs=5e-6)
    assert losses.motor_loss(v80, 60.0, *MOTOR) == pytest.approx(23.6765, abs=5e-5)
    assert losses.motor_efficiency(v80, 60.0, *MOTOR) == pytest.approx(0.98255, abs=5e-6)
    # the smoothed floor adds 1 / (4 * 978.98) W here
    assert losses.motor_regen_power(v60, 60.0, *MOTOR) == pytest.approx(978.978, abs=5e-4)
    assert losses.motor_efficiency(v60, -60.0, *MOTOR) == pytest.approx(0.97898, abs=5e-6)
    # copper losses grow with the square of the force: 4x at twice the force
    extra = losses.motor_loss(v60, 40.0, *MOTOR) - losses.motor_loss(v60, 0.0, *MOTOR)
    assert extra == pytest.approx(4.0 * (losses.motor_loss(v60, 20.0, *MOTOR) - losses.motor_loss(v60, 0.0, *MOTOR)), rel=1e-12)


def test_regeneration_never_drains_the_bus():
    """Braking gently at speed, the losses exceed the wheel power: the motor gives
    nothing back (not a negative power).  The smoothed floor stays within its documented
    bound: above 0, at most w/2 = 0.5 W where the two cross, 0.094 W at 2.56 W short.
    Catches F V - P_loss without its floor (it would charge the brakes to the battery)."""
    v = 60.0 * KPH
    force = np.linspace(0.0, 1.1, 45)  # F V < P_loss up to 1.15 N here
    assert np.all(force * v < losses.motor_loss(v, force, *MOTOR))
    regen = losses.motor_regen_power(v, force, *MOTOR)
    assert np.all(regen > 0.0) and np.all(regen <= 0.5 * losses.REGEN_FLOOR_SMOOTHING_W)
    short = 1.0  # 1 N: 16.667 W against a 19.2227 W loss, 2.556 W short
    gap = losses.motor_loss(v, short, *MOTOR) - short * v
    assert gap == pytest.approx(2.556, abs=5e-4)
    assert losses.motor_regen_power(v, short, *MOTOR) == pytest.approx(
        0.5 * (-gap + math.sqrt(gap**2 + losses.REGEN_FLOOR_SMOOTHING_W**2)), rel=1e-12
    )
    assert losses.motor_efficiency(v, -short, *MOTOR) == 0.0
    assert losses.motor_efficiency(v, 0.0, *MOTOR) == 0.0


def test_motor_functions_are_one_expression_on_casadi_and_numpy():
    rng = np.random.default_rng(3)
    speed = rng.uniform(0.5, 35.0, 20)
    force = rng.uniform(0.0, 600.0, 20)
    for function in (losses.motor_loss, losses.motor_drive_power, losses.motor_regen_power):
        symbolic_equals_numeric(lambda speed, force: function(speed, force, *MOTOR), {"speed": speed, "force": force})
    signed = force * np.where(rng.uniform(size=20) > 0.5, 1.0, -1.0)
    symbolic_equals_numeric(
        lambda speed, force: losses.motor_efficiency(speed, force, *MOTOR), {"speed": speed, "force": signed}
    )


# --------------------------------------------------------------------------------------
# Array
# --------------------------------------------------------------------------------------
def test_faiman_cell_temperature_is_pvlibs():
    """The symbolic formula in kelvin against pvlib.temperature.faiman in degC, at random
    irradiance, air temperature and air speed, with default and chosen coefficients; by
    hand, 1000 W/m^2 in 30 degC still air is 30 + 1000 / 25 = 70 degC, and at 20 m/s
    30 + 1000 / 161.8 = 36.18 degC.  Catches u1 on the wrong term, or a degC/K slip."""
    rng = np.random.default_rng(17)
    irradiance = rng.uniform(0.0, 1200.0, 50)
    air_c = rng.uniform(-5.0, 45.0, 50)
    air_speed = rng.uniform(0.0, 35.0, 50)
    mine = losses.cell_temperature_faiman(irradiance, air_c + 273.15, air_speed)
    np.testing.assert_allclose(mine - 273.15, faiman(irradiance, air_c, air_speed), rtol=1e-12)
    chosen = losses.cell_temperature_faiman(irradiance, air_c + 273.15, air_speed, u0=20.0, u1=4.0)
    np.testing.assert_allclose(chosen - 273.15, faiman(irradiance, air_c, air_speed, u0=20.0, u1=4.0), rtol=1e-12)
    assert losses.cell_temperature_faiman(1000.0, 303.15, 0.0) == pytest.approx(343.15, rel=1e-15)
    assert losses.cell_temperature_faiman(1000.0, 303.15, 20.0) - 273.15 == pytest.approx(36.18, abs=5e-3)
    symbolic_equals_numeric(
        losses.cell_temperature_faiman,
        {"irradiance": irradiance[:10], "air_temperature": air_c[:10] + 273.15, "air_speed": air_speed[:10]},
    )


def test_array_efficiency_falls_with_cell_temperature():
    """24 % at 25 degC with -0.35 %/K is 0.24 (1 - 0.0035 * 45) = 20.22 % at 70 degC and
    24 % at 25 degC.  Catches the coefficient on the wrong reference (0 degC, or kelvin)."""
    assert losses.array_efficiency_at_temperature(0.24, -0.0035, 343.15) == pytest.approx(0.2022, abs=5e-5)
    assert losses.array_efficiency_at_temperature(0.24, -0.0035, 298.15) == pytest.approx(0.24, rel=1e-15)
    rng = np.random.default_rng(2)
    symbolic_equals_numeric(
        losses.array_efficiency_at_temperature,
        {
            "reference_efficiency": rng.uniform(0.15, 0.3, 10),
            "temperature_coefficient": rng.uniform(-0.005, -0.002, 10),
            "cell_temperature": rng.uniform(280.0, 360.0, 10),
        },
    )


def test_air_speed_over_the_array_is_the_whole_relative_wind():
    """hypot(V_x, V_y) within its 0.01 m/s smoothing: 13 m/s for (12, 5), 0.01 m/s at
    rest in still air (finite slope there).  Catches the axial component alone."""
    assert losses.air_speed_over_array(12.0, 5.0) == pytest.approx(13.0, abs=1e-5)
    assert losses.air_speed_over_array(0.0, 0.0) == pytest.approx(losses.AIR_SPEED_SMOOTHING, rel=1e-15)
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    gradient = ca.Function("g", [x, y], [ca.gradient(losses.air_speed_over_array(x, y), ca.vertcat(x, y))])
    assert np.all(np.isfinite(np.asarray(gradient(0.0, 0.0))))
    rng = np.random.default_rng(9)
    symbolic_equals_numeric(
        losses.air_speed_over_array,
        {"axial_air_speed": rng.uniform(-10.0, 40.0, 10), "lateral_air_speed": rng.uniform(-10.0, 10.0, 10)},
    )


def test_the_nlp_terms_have_the_derivatives_ipopt_needs():
    """CasADi's derivatives of the terms an NLP would use, against the analytic ones:
    d(V_oc I)/dP = 1 / sqrt(1 - 4 R P / V_oc^2) (1 at R = 0), the open-circuit voltage's
    slope equal to monotone_cubic's derivative, d P_drive / dF = V + 2 k F.  Catches a
    term that evaluates right but differentiates wrong (a stale slope table, a floor
    written with fmax)."""
    p, v, r = ca.SX.sym("p"), ca.SX.sym("v"), ca.SX.sym("r")
    slope = ca.Function("d", [p, v, r], [ca.jacobian(losses.battery_chemical_power(p, v, r), p)])
    for power, resistance in ((1000.0, R_PACK), (-3000.0, R_PACK), (3000.0, 0.0)):
        expected = 1.0 / math.sqrt(1.0 - 4.0 * resistance * power / V_OC**2)
        assert float(slope(power, V_OC, resistance)) == pytest.approx(expected, rel=1e-12)
    ocv = losses.OpenCircuitVoltage(OCV_SOC, OCV_VOLTS)
    soc = ca.SX.sym("soc")
    d_ocv = ca.Function("d_ocv", [soc], [ca.jacobian(ocv(soc), soc)])
    points = np.linspace(0.01, 0.99, 50)
    _, reference = monotone_cubic(OCV_SOC, OCV_VOLTS, points)
    np.testing.assert_allclose([float(d_ocv(x)) for x in points], reference, rtol=1e-10)
    f = ca.SX.sym("f")
    d_drive = ca.Function("d_drive", [v, f], [ca.jacobian(losses.motor_drive_power(v, f, *MOTOR), f)])
    assert float(d_drive(20.0, 100.0)) == pytest.approx(20.0 + 2.0 * MOTOR[3] * 100.0, rel=1e-14)
    d_regen = ca.Function("d_regen", [v, f], [ca.jacobian(losses.motor_regen_power(v, f, *MOTOR), f)])
    crossing = (MOTOR[0] + MOTOR[1] * 20.0 + MOTOR[2] * 400.0) / 20.0  # F V = P_loss, nearly
    assert np.isfinite(float(d_regen(20.0, crossing)))
