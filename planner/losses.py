"""The car's electrical losses: battery internal resistance, motor and controller, array heat.

Pure functions in SI units that take floats, numpy arrays or CasADi symbols alike (as
:mod:`planner.physics` does): they never branch on values, so the optimiser and the
re-simulation can evaluate the very same expressions.  Nothing here reads a scenario; the
keys that feed these functions are in the contract's "Car losses" section.

Battery
    A pack of open-circuit voltage ``V_oc`` behind an internal resistance ``R``: the
    terminal power is ``P = V_oc I - R I^2``, the chemistry gives ``V_oc I`` and the
    resistance turns ``R I^2`` into heat (``P < 0`` is charging).
Motor and controller
    ``P_loss = c0 + c1 V + c2 V^2 + k F^2`` at wheel speed ``V`` and wheel force ``F``:
    the battery bus gives ``F V + P_loss`` while driving and takes back
    ``F V - P_loss`` (never below 0) while regenerating.
Array
    Cell temperature by Faiman's model (as ``pvlib.temperature.faiman``) and a linear
    temperature coefficient on the array's efficiency.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import mathops as m
from .interpolate import monotone_cubic

#: Reference cell temperature of array efficiencies, 25 degC (standard test conditions) [K].
REFERENCE_CELL_TEMPERATURE = 298.15
#: Faiman's heat-loss coefficients as pvlib's defaults: u0 [W m^-2 K^-1] and
#: u1 [W m^-2 K^-1 per m s^-1] (Faiman 2008, seven silicon modules on an open rack).
FAIMAN_U0 = 25.0
FAIMAN_U1 = 6.84
#: Width of the smoothed floor at 0 of the regenerated power [W]: it adds at most half of
#: it (at zero net power) and width^2 / (4 x) far from zero, 2.5e-3 W at 100 W.
REGEN_FLOOR_SMOOTHING_W = 1.0
#: Width of the smoothed air speed over the array [m s^-1] (no square root at zero air speed).
AIR_SPEED_SMOOTHING = 1e-2


def _where(condition, if_true, if_false):
    """``numpy.where`` for floats and arrays, ``casadi.if_else`` for CasADi values."""
    if m.is_symbolic(condition, if_true, if_false):
        return ca.if_else(condition, if_true, if_false)
    return np.where(condition, if_true, if_false)


# --------------------------------------------------------------------------------------
# Battery: open-circuit voltage behind an internal resistance
# --------------------------------------------------------------------------------------
def battery_power_limit(open_circuit_voltage, internal_resistance):
    """Largest terminal power the pack can give, ``V_oc^2 / (4 R)`` [W].

    ``V_oc I - R I^2`` is largest at ``I = V_oc / (2 R)``, where half the chemical power
    is lost in the resistance.  Beyond it no current gives the asked power: the square
    root in :func:`battery_current` turns imaginary (NaN on numpy and CasADi alike), so a
    caller must bound the terminal power below it; a plan may never ask for more.

    Parameters
    ----------
    open_circuit_voltage : float or array or CasADi
        V_oc [V]
    internal_resistance : float or array or CasADi
        R, positive [Ohm]

    Returns
    -------
    P_max : float or array or CasADi
        [W]
    """
    return open_circuit_voltage * open_circuit_voltage / (4.0 * internal_resistance)


def _resistive_share(terminal_power, open_circuit_voltage, internal_resistance):
    """``1 + sqrt(1 - 4 R P / V_oc^2)`` [-], the denominator of the well-conditioned roots."""
    discriminant = 1.0 - 4.0 * internal_resistance * terminal_power / (open_circuit_voltage * open_circuit_voltage)
    return 1.0 + m.sqrt(discriminant)


def battery_current(terminal_power, open_circuit_voltage, internal_resistance):
    """Pack current for a terminal power, the smaller root of ``V_oc I - R I^2 = P``.

    ``I = (V_oc - sqrt(V_oc^2 - 4 R P)) / (2 R)`` cancels badly for small ``R P``;
    multiplied above and below by ``V_oc + sqrt(V_oc^2 - 4 R P)`` it is
    ``I = 2 P / (V_oc (1 + sqrt(1 - 4 R P / V_oc^2)))``, exact in exact arithmetic, with no
    cancellation, and ``P / V_oc`` at ``R = 0``.  Charging (``P < 0``) gives ``I < 0``.

    Parameters
    ----------
    terminal_power : float or array or CasADi
        P at the terminals, positive = discharge [W]; at most
        :func:`battery_power_limit`
    open_circuit_voltage : float or array or CasADi
        V_oc [V]
    internal_resistance : float or array or CasADi
        R, non-negative [Ohm]

    Returns
    -------
    I : float or array or CasADi
        positive = discharge [A]
    """
    share = _resistive_share(terminal_power, open_circuit_voltage, internal_resistance)
    return 2.0 * terminal_power / (open_circuit_voltage * share)


def battery_chemical_power(terminal_power, open_circuit_voltage, internal_resistance):
    """Power the chemistry gives (takes, when negative) for a terminal power, ``V_oc I`` [W].

    ``V_oc I = 2 P / (1 + sqrt(1 - 4 R P / V_oc^2))`` (see :func:`battery_current`): ``P``
    itself at ``R = 0``, ``P + R P^2 / V_oc^2`` to first order in ``R``, twice ``P`` at the
    limit ``P = V_oc^2 / (4 R)``.  While charging the chemistry stores less than the
    terminals take.  The battery's energy state falls at this rate.

    Parameters
    ----------
    terminal_power : float or array or CasADi
        P, positive = discharge [W]
    open_circuit_voltage : float or array or CasADi
        V_oc [V]
    internal_resistance : float or array or CasADi
        R, non-negative [Ohm]

    Returns
    -------
    P_chem : float or array or CasADi
        [W]
    """
    return 2.0 * terminal_power / _resistive_share(terminal_power, open_circuit_voltage, internal_resistance)


def battery_loss(terminal_power, open_circuit_voltage, internal_resistance):
    """Heat in the internal resistance, ``R I^2 = V_oc I - P`` [W] (never negative).

    Parameters
    ----------
    terminal_power : float or array or CasADi
        P, positive = discharge [W]
    open_circuit_voltage : float or array or CasADi
        V_oc [V]
    internal_resistance : float or array or CasADi
        R, non-negative [Ohm]

    Returns
    -------
    R I^2 : float or array or CasADi
        [W]
    """
    current = battery_current(terminal_power, open_circuit_voltage, internal_resistance)
    return internal_resistance * current * current


class OpenCircuitVoltage:
    """Open-circuit voltage of the pack over its state of charge, from a table.

    A monotone piecewise-cubic Hermite curve through the table (Fritsch-Carlson slopes, as
    :func:`planner.interpolate.monotone_cubic`): no overshoot between points, so a rising
    table gives a rising voltage; continuously differentiable; beyond the table it goes on
    along its end slopes (C1 there too).  One expression for floats, numpy arrays and
    CasADi symbols (segments chosen by ``where``/``if_else``), so the NLP and the
    re-simulation see the same curve.  A single number is a constant voltage.

    Parameters
    ----------
    soc : sequence of float
        states of charge, strictly increasing [-]; or one number: the constant voltage
        [V] (then ``voltage`` is None)
    voltage : sequence of float or None
        V_oc at those states of charge [V]
    """

    def __init__(self, soc, voltage=None):
        if voltage is None:
            self.soc = np.array([0.0, 1.0])
            self.voltage = np.full(2, float(soc))
        else:
            self.soc = np.asarray(soc, dtype=float)
            self.voltage = np.asarray(voltage, dtype=float)
        if self.soc.shape != self.voltage.shape or self.soc.size < 2:
            raise ValueError("an open-circuit voltage table needs at least two (soc, voltage) rows")
        if np.any(np.diff(self.soc) <= 0.0):
            raise ValueError("the states of charge of an open-circuit voltage table must increase strictly")
        if np.any(self.voltage <= 0.0):
            raise ValueError("open-circuit voltages must be positive")
        # the slopes at the table points are the interpolant's own derivatives there
        _, self.slope = monotone_cubic(self.soc, self.voltage, self.soc)

    def __call__(self, soc):
        """V_oc [V] at ``soc`` [-] (float, numpy array or CasADi)."""
        x, y, d = self.soc, self.voltage, self.slope
        # below the table: along the first slope; each segment takes over from its start
        value = y[0] + d[0] * (soc - x[0])
        for k in range(x.size - 1):
            h = x[k + 1] - x[k]
            t = (soc - x[k]) / h
            t2, t3 = t * t, t * t * t
            cubic = (
                (2 * t3 - 3 * t2 + 1) * y[k]
                + (t3 - 2 * t2 + t) * h * d[k]
                + (-2 * t3 + 3 * t2) * y[k + 1]
                + (t3 - t2) * h * d[k + 1]
            )
            value = _where(soc >= x[k], cubic, value)
        return _where(soc > x[-1], y[-1] + d[-1] * (soc - x[-1]), value)


# --------------------------------------------------------------------------------------
# Motor and controller
# --------------------------------------------------------------------------------------
def motor_loss(speed, force, constant_loss, speed_loss, speed2_loss, force2_loss, force_loss=0.0):
    """Motor and controller loss ``P_loss = c0 + c1 V + c2 V^2 + k F^2 + c_F |F|`` [W], while moving.

    ``c0`` covers the controller's own draw and the motor's idle losses, ``c1 V`` and
    ``c2 V^2`` the iron (hysteresis, eddy-current) and windage losses, ``k F^2`` the copper
    losses (the current, hence its square, follows the torque, hence the wheel force).

    Parameters
    ----------
    speed : float or array or CasADi
        wheel (car) speed V [m s^-1]
    force : float or array or CasADi
        wheel force F, either sign [N]
    constant_loss : float
        c0 [W]
    speed_loss : float
        c1 [W per m s^-1]
    speed2_loss : float
        c2 [W per (m s^-1)^2]
    force2_loss : float
        k [W N^-2]
    force_loss : float
        c_F, the power stage's conduction losses [W N^-1]; only a fitted map gives it
        (``force`` must then be of one sign: the NLP's drive and regeneration forces are)

    Returns
    -------
    P_loss : float or array or CasADi
        [W]
    """
    # a number 0 leaves the expression as it was without the term
    conduction = 0.0 if isinstance(force_loss, (int, float)) and force_loss == 0.0 else force_loss * m.fabs(force)
    return constant_loss + speed_loss * speed + speed2_loss * speed * speed + force2_loss * force * force + conduction


def motor_drive_power(speed, force, constant_loss, speed_loss, speed2_loss, force2_loss, force_loss=0.0):
    """Electrical power the motor draws from the bus while driving, ``F V + P_loss`` [W].

    Parameters
    ----------
    speed : float or array or CasADi
        V [m s^-1]
    force : float or array or CasADi
        drive force at the wheel, >= 0 [N]
    constant_loss, speed_loss, speed2_loss, force2_loss, force_loss : float
        c0 [W], c1 [W per m s^-1], c2 [W per (m s^-1)^2], k [W N^-2], c_F [W N^-1]
        (:func:`motor_loss`)

    Returns
    -------
    P_drive : float or array or CasADi
        [W]
    """
    return force * speed + motor_loss(speed, force, constant_loss, speed_loss, speed2_loss, force2_loss, force_loss)


def motor_regen_power(speed, force, constant_loss, speed_loss, speed2_loss, force2_loss, force_loss=0.0):
    """Electrical power the motor gives the bus while regenerating, ``F V - P_loss``,
    never below 0 [W].

    The floor is smoothed, ``(x + sqrt(x^2 + w^2)) / 2`` with ``w =``
    :data:`REGEN_FLOOR_SMOOTHING_W` (1 W), so the expression is differentiable: it is
    above the exact ``max(x, 0)`` by at most ``w / 2`` (where ``F V = P_loss``) and by
    ``w^2 / (4 |x|)`` away from it (2.5e-3 W at 100 W either side).

    Parameters
    ----------
    speed : float or array or CasADi
        V [m s^-1]
    force : float or array or CasADi
        braking force the motor takes at the wheel, >= 0 [N]
    constant_loss, speed_loss, speed2_loss, force2_loss, force_loss : float
        c0 [W], c1 [W per m s^-1], c2 [W per (m s^-1)^2], k [W N^-2], c_F [W N^-1]
        (:func:`motor_loss`)

    Returns
    -------
    P_regen : float or array or CasADi
        [W], > 0
    """
    net = force * speed - motor_loss(speed, force, constant_loss, speed_loss, speed2_loss, force2_loss, force_loss)
    return 0.5 * (net + m.sqrt(net * net + REGEN_FLOOR_SMOOTHING_W**2))


def motor_efficiency(speed, force, constant_loss, speed_loss, speed2_loss, force2_loss, force_loss=0.0):
    """Efficiency the loss model implies at wheel speed V and signed wheel force F [-].

    Driving (``F > 0``): ``F V / (F V + P_loss)``; regenerating (``F < 0``):
    ``max(|F| V - P_loss, 0) / (|F| V)`` (exact floor, a figure to print, not an NLP
    term); 0 where ``F V = 0`` (nothing delivered).

    Parameters
    ----------
    speed : float or array or CasADi
        V, > 0 [m s^-1]
    force : float or array or CasADi
        F, positive driving, negative braking with the motor [N]
    constant_loss, speed_loss, speed2_loss, force2_loss, force_loss : float
        c0 [W], c1 [W per m s^-1], c2 [W per (m s^-1)^2], k [W N^-2], c_F [W N^-1]
        (:func:`motor_loss`)

    Returns
    -------
    eta : float or array or CasADi
        [-]
    """
    loss = motor_loss(speed, force, constant_loss, speed_loss, speed2_loss, force2_loss, force_loss)
    wheel = force * speed
    delivered = _where(wheel > 0.0, wheel, -wheel - loss)
    delivered = _where(delivered > 0.0, delivered, 0.0 * delivered)
    taken = _where(wheel > 0.0, wheel + loss, -wheel)
    # 1 in place of a zero denominator: nothing delivered there, so the ratio is 0 anyway
    return delivered / _where(taken > 0.0, taken, 1.0 + 0.0 * taken)


# --------------------------------------------------------------------------------------
# Array: cell temperature and efficiency
# --------------------------------------------------------------------------------------
def air_speed_over_array(axial_air_speed, lateral_air_speed=0.0):
    """Speed of the air over the car, ``sqrt(V_x^2 + V_y^2 + eps^2)`` [m s^-1].

    The whole relative wind (see :func:`planner.physics.relative_wind`), smoothed by
    ``eps =`` :data:`AIR_SPEED_SMOOTHING` (0.01 m/s) so it is differentiable in still
    air at rest; parked, pass the true wind (or 0 for still air).

    Parameters
    ----------
    axial_air_speed : float or array or CasADi
        relative wind along the car's axis [m s^-1]
    lateral_air_speed : float or array or CasADi
        relative wind across it [m s^-1]

    Returns
    -------
    air speed : float or array or CasADi
        [m s^-1]
    """
    return m.sqrt(
        axial_air_speed * axial_air_speed + lateral_air_speed * lateral_air_speed + AIR_SPEED_SMOOTHING**2
    )


def cell_temperature_faiman(irradiance, air_temperature, air_speed, u0=FAIMAN_U0, u1=FAIMAN_U1):
    """Cell temperature by Faiman's model, ``T_air + E / (u0 + u1 v)`` [K].

    The formula of ``pvlib.temperature.faiman`` (Faiman 2008; IEC 61853-2), written out
    so it also takes CasADi symbols.  It adds a temperature difference, so kelvin in
    gives kelvin out.  pvlib's wind speed is taken at the module; on a moving car that
    is the air speed over the array (:func:`air_speed_over_array`); parked in still
    air, 0 (the still-air cell temperature ``T_air + E / u0``).

    Parameters
    ----------
    irradiance : float or array or CasADi
        irradiance on the array's plane E [W m^-2]
    air_temperature : float or array or CasADi
        T_air [K]
    air_speed : float or array or CasADi
        air speed over the array v [m s^-1]
    u0 : float
        constant heat-loss coefficient [W m^-2 K^-1]
    u1 : float
        wind heat-loss coefficient [W m^-2 K^-1 per m s^-1]

    Returns
    -------
    T_cell : float or array or CasADi
        [K]
    """
    return air_temperature + irradiance / (u0 + u1 * air_speed)


def array_efficiency_at_temperature(
    reference_efficiency, temperature_coefficient, cell_temperature, reference_temperature=REFERENCE_CELL_TEMPERATURE
):
    """Array efficiency at a cell temperature, ``eta_ref (1 + gamma (T_cell - T_ref))`` [-].

    Parameters
    ----------
    reference_efficiency : float or array or CasADi
        eta_ref, the efficiency at ``reference_temperature`` [-]
    temperature_coefficient : float or array or CasADi
        gamma, relative change per kelvin, negative for silicon (about -0.0035) [K^-1]
    cell_temperature : float or array or CasADi
        T_cell [K]
    reference_temperature : float
        T_ref, 25 degC by default [K]

    Returns
    -------
    eta : float or array or CasADi
        [-]
    """
    return reference_efficiency * (1.0 + temperature_coefficient * (cell_temperature - reference_temperature))


# --------------------------------------------------------------------------------------
# Motor efficiency map: reduced to the loss model by least squares
# --------------------------------------------------------------------------------------
def map_loss_power(speed, force, efficiency):
    """Loss power [W] an efficiency map states at a point.

    Driving (``F > 0``) the bus gives ``F V / eta``, so the loss is ``F V (1 / eta - 1)``;
    regenerating (``F < 0``) the bus gets ``eta |F| V``, so the loss is ``|F| V (1 - eta)``.

    Parameters
    ----------
    speed : array
        V, > 0 [m s^-1]
    force : array
        F at the wheel, non-zero, negative regenerating [N]
    efficiency : array
        eta in (0, 1] [-]

    Returns
    -------
    P_loss : array
        [W]
    """
    speed, force, efficiency = (np.asarray(x, dtype=float) for x in (speed, force, efficiency))
    wheel = np.abs(force) * speed
    return np.where(force > 0.0, wheel * (1.0 / efficiency - 1.0), wheel * (1.0 - efficiency))


def fit_motor_losses(speed, force, efficiency):
    """The loss model's coefficients closest to an efficiency map, and how close they are.

    The map's loss powers (:func:`map_loss_power`) are fitted by non-negative least squares
    with ``c0 + c1 V + c2 V^2 + k F^2 + c_F |F|`` (:func:`motor_loss`): the controller's
    draw, iron and windage, copper losses, and the power stage's conduction losses (its
    voltage drop times a current that follows the torque).  Each point's residual is
    weighed by the bus power there, so the fit minimises the error in efficiency rather
    than in watts, which would favour the map's high-power corner over the cruise.  The
    fit is the map made smooth for the optimiser: a polynomial has derivatives
    everywhere, extrapolates to no load (where a map's efficiency is undefined) by its
    physics, and never oscillates between the map's points as an interpolating spline may.

    Parameters
    ----------
    speed, force, efficiency : array
        the map's points: V [m s^-1], F [N] (negative = regenerating), eta [-]

    Returns
    -------
    coefficients : tuple of float
        c0 [W], c1 [W per m s^-1], c2 [W per (m s^-1)^2], k [W N^-2], c_F [W N^-1]
    rms_loss_error : float
        root-mean-square of the fitted minus the map's loss power [W]
    worst_efficiency_error : float
        largest |fitted - map| efficiency over the points [-]
    """
    from scipy.optimize import nnls

    speed, force, efficiency = (np.asarray(x, dtype=float).ravel() for x in (speed, force, efficiency))
    target = map_loss_power(speed, force, efficiency)
    wheel = np.abs(force) * speed
    bus = np.where(force > 0.0, wheel + target, wheel)
    design = np.column_stack([np.ones_like(speed), speed, speed * speed, force * force, np.abs(force)])
    weighted = design / bus[:, None]
    # columns scaled to unit norm so that the solver weighs W and W/N^2 alike
    norms = np.linalg.norm(weighted, axis=0)
    scaled, _ = nnls(weighted / norms, target / bus)
    coefficients = tuple(float(c) for c in scaled / norms)
    fitted = design @ np.asarray(coefficients)
    fitted_efficiency = np.where(force > 0.0, wheel / (wheel + fitted), 1.0 - fitted / wheel)
    rms = float(np.sqrt(np.mean((fitted - target) ** 2)))
    worst = float(np.max(np.abs(fitted_efficiency - efficiency)))
    return coefficients, rms, worst
