"""Forces of the atmosphere and the road on a car (Thacher, *A Solar Car Primer*, ch. 2).

Every relation of the chapter is one function here, in SI units.  The functions take
floats, numpy arrays or CasADi symbols alike (see :mod:`planner.mathops`): they never
branch on values, so the optimiser, the re-simulator, the plots and the notebooks all
evaluate the very same equations.

Equation numbers refer to the chapter.  Sign conventions follow its fig. 2.1: the
car's x axis points forward; drag, rolling resistance and the uphill weight component
oppose the motion; lift is positive up.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import mathops as m
from .interpolate import monotone_cubic

#: Gas constant of dry air [J kg^-1 K^-1] (chapter: 0.287 kJ/(kg K)).
GAS_CONSTANT_AIR = 287.0
#: Standard acceleration of gravity [m s^-2] (chapter rounds it to 9.807).
STANDARD_GRAVITY = 9.80665
#: Standard temperature used by the chapter [K] (25 degC).
STANDARD_TEMPERATURE = 298.15
#: Standard pressure [Pa].
STANDARD_PRESSURE = 101325.0
#: Sutherland's law for air: reference viscosity [Pa s], reference temperature [K] and
#: Sutherland constant [K] (White, *Viscous Fluid Flow*, table 1-2).
SUTHERLAND_VISCOSITY_REF = 1.716e-5
SUTHERLAND_TEMPERATURE_REF = 273.15
SUTHERLAND_CONSTANT = 110.4
#: Width of the smoothed sign of the axial air speed in :func:`signed_drag` [m s^-1].
AIR_SPEED_SMOOTHING = 1e-2


# --------------------------------------------------------------------------------------
# The atmosphere
# --------------------------------------------------------------------------------------
def air_density(pressure, temperature):
    """Air density from the ideal-gas law, eq. (2.3).

    Parameters
    ----------
    pressure : static pressure [Pa]
    temperature : absolute temperature [K]

    Returns
    -------
    density [kg m^-3]
    """
    return pressure / (GAS_CONSTANT_AIR * temperature)


def dynamic_pressure(density, air_speed):
    """Dynamic pressure q = rho V_R^2 / 2, eq. (2.2).

    Parameters
    ----------
    density : air density [kg m^-3]
    air_speed : speed of the air relative to the car [m s^-1]

    Returns
    -------
    q [Pa]
    """
    return 0.5 * density * air_speed * air_speed


def air_viscosity(temperature):
    """Dynamic viscosity of air by Sutherland's law.

    Parameters
    ----------
    temperature : absolute temperature [K]

    Returns
    -------
    viscosity [Pa s]
    """
    ratio = temperature / SUTHERLAND_TEMPERATURE_REF
    return (
        SUTHERLAND_VISCOSITY_REF
        * ratio**1.5
        * (SUTHERLAND_TEMPERATURE_REF + SUTHERLAND_CONSTANT)
        / (temperature + SUTHERLAND_CONSTANT)
    )


def reynolds_number(density, air_speed, length, viscosity):
    """Reynolds number rho V_R lambda / mu, eq. (2.5) (local form (2.6) with length = x).

    Parameters
    ----------
    density : air density [kg m^-3]
    air_speed : relative air speed [m s^-1]
    length : reference length [m]
    viscosity : dynamic viscosity [Pa s]

    Returns
    -------
    Re [-]
    """
    return density * air_speed * length / viscosity


# --------------------------------------------------------------------------------------
# Aerodynamic forces and moments
# --------------------------------------------------------------------------------------
def drag_coefficient(friction_coefficient, pressure_coefficient, ventilation_coefficient):
    """Total drag coefficient c_D = c_F + c_S + c_V, eq. (2.4) (all [-])."""
    return friction_coefficient + pressure_coefficient + ventilation_coefficient


def drag_force(drag_coefficient_value, frontal_area, dynamic_pressure_value):
    """Drag D = c_D A_D q, eq. (2.1).

    Parameters
    ----------
    drag_coefficient_value : c_D [-]
    frontal_area : profile area A_D [m^2]
    dynamic_pressure_value : q [Pa]

    Returns
    -------
    D [N], opposing the motion
    """
    return drag_coefficient_value * frontal_area * dynamic_pressure_value


def ventilation_drag(
    inlet_gauge_pressure,
    inlet_area,
    outlet_gauge_pressure,
    outlet_area,
    mass_flow,
    inlet_velocity_x,
    outlet_velocity_x,
):
    """Ventilation drag from the momentum balance of the duct, eq. (2.9).

    D_V = (p_G1 A_1 - p_G2 A_2)_x + mdot (V_1 - V_2)_x, with the pressure-area terms and
    the velocities taken as their components along the through-flow, i.e. *rearward*
    (the direction of the relative wind).  With the car's forward x axis the signs of
    the velocity term would flip: air slowed inside the duct (V_2 < V_1) must give drag.

    Parameters
    ----------
    inlet_gauge_pressure, outlet_gauge_pressure : mean gauge pressures p_G1, p_G2 [Pa]
    inlet_area, outlet_area : x-projected opening areas A_1, A_2 [m^2]
    mass_flow : mass flow rate through the duct [kg s^-1]
    inlet_velocity_x, outlet_velocity_x : speed of the air through the inlet and the
        outlet relative to the car, positive rearward (in at the front, out at the
        back) [m s^-1]

    Returns
    -------
    D_V [N], positive opposing the motion
    """
    return (
        inlet_gauge_pressure * inlet_area
        - outlet_gauge_pressure * outlet_area
        + mass_flow * (inlet_velocity_x - outlet_velocity_x)
    )


def force_coefficient(force, dynamic_pressure_value, frontal_area):
    """A force referred to q A_D: c_V of eq. (2.10), c_L of eq. (2.11) or c_D of (2.1).

    Parameters
    ----------
    force : the aerodynamic force [N]
    dynamic_pressure_value : q [Pa]
    frontal_area : A_D [m^2]

    Returns
    -------
    coefficient [-]
    """
    return force / (dynamic_pressure_value * frontal_area)


def lift_force(lift_coefficient, frontal_area, dynamic_pressure_value):
    """Lift L = c_L A_D q, from eq. (2.11); positive up.

    Parameters
    ----------
    lift_coefficient : c_L [-]
    frontal_area : A_D [m^2]
    dynamic_pressure_value : q [Pa]

    Returns
    -------
    L [N]
    """
    return lift_coefficient * frontal_area * dynamic_pressure_value


def pitching_moment(pitching_moment_coefficient_value, frontal_area, dynamic_pressure_value, length):
    """Pitching moment P_M = c_PM q A_D L_W, from eq. (2.12); positive nose up.

    Parameters
    ----------
    pitching_moment_coefficient_value : c_PM [-]
    frontal_area : A_D [m^2]
    dynamic_pressure_value : q [Pa]
    length : reference length, e.g. the wheelbase L_W [m]

    Returns
    -------
    P_M [N m]
    """
    return pitching_moment_coefficient_value * dynamic_pressure_value * frontal_area * length


def pitching_moment_coefficient(moment, dynamic_pressure_value, frontal_area, length):
    """Pitching-moment coefficient c_PM = P_M / (q A_D L_W), eq. (2.12).

    Parameters
    ----------
    moment : P_M [N m]
    dynamic_pressure_value : q [Pa]
    frontal_area : A_D [m^2]
    length : reference length [m]

    Returns
    -------
    c_PM [-]
    """
    return moment / (dynamic_pressure_value * frontal_area * length)


def signed_drag(drag_area, density, axial_air_speed, lateral_air_speed=0.0):
    """Drag along the car's axis, eqs. (2.1)-(2.2) on the whole relative wind.

    ``D = c_D A_D q s(V_x)`` with ``q = rho (V_x^2 + V_y^2) / 2`` the dynamic pressure of
    the whole relative wind and ``s`` the sign of its axial component ``V_x``.  Drag is
    the aerodynamic force along the car's x axis (fig. 2.1) and ``c_D(beta)`` is
    referred to the whole ``q`` at every yaw angle (as in a yawed wind-tunnel test), so
    its size is ``c_D A_D q``, not the axial component ``c_D A_D rho V_x^2 / 2``
    (``cos^2 beta`` smaller) nor ``c_D A_D q cos beta``.  Sign convention: ``D > 0``
    retards the car while the relative wind comes from ahead (``V_x > 0``); a tailwind
    faster than the car (``V_x < 0``) pushes it, ``D < 0``.  The sign is smoothed,
    ``s(V_x) = V_x / sqrt(V_x^2 + eps^2)`` with ``eps =`` :data:`AIR_SPEED_SMOOTHING`
    (0.01 m/s), so the expression is differentiable everywhere and needs no square root
    of the air speed: its relative error is ``eps^2 / (2 V_x^2)``, 5e-5 at 1 m/s of
    axial air speed and 1e-7 at 20 m/s.  Where the relative wind is square to the car
    (``V_x = 0``: the car as fast as the tailwind's component along the road) the drag
    passes through zero within +-eps, with the slope ``c_D A_D rho V_y^2 / (2 eps)``
    there (147 N per m/s for 5 m/s across a c_D A_D of 0.1 m^2).  The drag factor
    ``c_D(beta) / c_D(0)`` is the caller's (see :func:`road_load`).

    Parameters
    ----------
    drag_area : float or array or CasADi
        c_D A_D at zero yaw [m^2]
    density : float or array or CasADi
        air density [kg m^-3]
    axial_air_speed : float or array or CasADi
        relative wind along the car's axis, positive from ahead [m s^-1]
    lateral_air_speed : float or array or CasADi
        relative wind across the car's axis, positive from the right [m s^-1]; its sign
        does not matter

    Returns
    -------
    D : float or array or CasADi
        drag along the car's axis, positive opposing the motion [N]
    """
    direction = axial_air_speed / m.smooth_abs(axial_air_speed, AIR_SPEED_SMOOTHING)
    whole_squared = axial_air_speed * axial_air_speed + lateral_air_speed * lateral_air_speed
    return 0.5 * density * drag_area * whole_squared * direction


# --------------------------------------------------------------------------------------
# Wind relative to the car (fig. 2.1)
# --------------------------------------------------------------------------------------
def relative_wind(car_speed, car_heading_deg, wind_speed, wind_from_deg):
    """The relative wind in the car's axes and its yaw angle (fig. 2.1).

    The relative wind is the true wind minus the car's velocity.  Directions are compass
    bearings, clockwise from north; the wind blows *from* ``wind_from_deg``
    (meteorological convention).

    Parameters
    ----------
    car_speed : float or array or CasADi
        car speed over the ground [m s^-1]
    car_heading_deg : float or array or CasADi
        direction the car travels [deg]
    wind_speed : float or array or CasADi
        true wind speed [m s^-1]
    wind_from_deg : float or array or CasADi
        direction the wind blows from [deg]

    Returns
    -------
    axial_air_speed : float or array or CasADi
        component of the relative wind along the car's axis, positive when it comes from
        ahead [m s^-1]
    lateral_air_speed : float or array or CasADi
        component across the car's axis, positive when it comes from the car's right
        [m s^-1]; the whole relative wind speed is ``hypot(axial, lateral)``
    yaw_angle : float or array or CasADi
        angle of the relative wind from the car's x axis, positive when it comes from the
        car's right [rad]
    """
    towards = wind_from_deg * (np.pi / 180.0)
    return relative_wind_from_velocity(
        car_speed, car_heading_deg, -wind_speed * m.sin(towards), -wind_speed * m.cos(towards)
    )


def relative_wind_from_velocity(car_speed, car_heading_deg, wind_east, wind_north):
    """The relative wind from the true wind's velocity components (the form tables use).

    Parameters
    ----------
    car_speed : float or array or CasADi
        car speed over the ground [m s^-1]
    car_heading_deg : float or array or CasADi
        direction the car travels, clockwise from north [deg]
    wind_east, wind_north : float or array or CasADi
        velocity of the air over the ground, towards east and north [m s^-1]

    Returns
    -------
    axial_air_speed : float or array or CasADi
        relative wind along the car's axis, positive from ahead [m s^-1]
    lateral_air_speed : float or array or CasADi
        relative wind across the car's axis, positive from the right [m s^-1]
    yaw_angle : float or array or CasADi
        angle of the relative wind from the x axis, positive from the right [rad]
    """
    heading = car_heading_deg * (np.pi / 180.0)
    forward_east, forward_north = m.sin(heading), m.cos(heading)
    axial = car_speed - (wind_east * forward_east + wind_north * forward_north)
    lateral = wind_north * forward_east - wind_east * forward_north
    return axial, lateral, m.arctan2(lateral, axial)


def headwind_component(car_heading_deg, wind_speed, wind_from_deg):
    """Component of the true wind blowing against the car's heading [m s^-1].

    Parameters
    ----------
    car_heading_deg : direction the car travels [deg]
    wind_speed : true wind speed [m s^-1]
    wind_from_deg : direction the wind blows from [deg]
    """
    return wind_speed * m.cos((wind_from_deg - car_heading_deg) * (np.pi / 180.0))


class YawDragFactor:
    """c_D(beta)/c_D(0) as a smooth even function of the yaw angle (fig. 2.14).

    The table is mirrored to negative yaw and joined by a monotone piecewise-cubic curve
    (Fritsch-Carlson: no overshoot between points, zero slope at zero yaw by symmetry),
    held at its last value beyond the table's largest angle (which it reaches with zero
    slope, so there is no corner there), and sampled every half
    degree into a cubic B-spline (a CasADi interpolant).  The factor is continuously
    differentiable, passes through every table point, never leaves the range of the
    table, and evaluates on floats, numpy arrays and CasADi symbols through one function.
    The factor is 1 at zero yaw by definition: a table without a 0-deg point gets (0, 1)
    added; a table with one is divided by its value there.

    Parameters
    ----------
    yaw_deg : table yaw angles [deg]
    factor : c_D(beta)/c_D(0) at those angles [-]
    """

    #: Spacing of the B-spline's samples [deg].
    SAMPLE_STEP_DEG = 0.5

    def __init__(self, yaw_deg, factor):

        yaw = np.abs(np.asarray(yaw_deg, dtype=float))
        values = np.asarray(factor, dtype=float)
        if yaw.shape != values.shape or yaw.size < 1:
            raise ValueError("yaw table needs matching, non-empty angle and factor columns")
        at_zero = np.isclose(yaw, 0.0)
        if at_zero.any():
            values = values / values[at_zero][0]
        else:
            yaw, values = np.r_[0.0, yaw], np.r_[1.0, values]
        order = np.argsort(yaw)
        yaw, values = yaw[order], values[order]
        self.max_yaw_rad = float(np.radians(yaw[-1]))
        # held beyond the table: the curve arrives at its last point with zero slope
        if yaw[-1] < 180.0:
            yaw, values = np.r_[yaw, 180.0], np.r_[values, values[-1]]
        mirrored_yaw = np.r_[-yaw[:0:-1], yaw]
        mirrored_values = np.r_[values[:0:-1], values]
        grid = np.arange(-180.0, 180.0 + 0.5 * self.SAMPLE_STEP_DEG, self.SAMPLE_STEP_DEG)
        grid = np.union1d(grid, mirrored_yaw)
        if mirrored_yaw.size > 1:
            samples, _ = monotone_cubic(mirrored_yaw, mirrored_values, grid)
        else:
            samples = np.ones_like(grid)
        self._function = ca.interpolant("yaw_drag_factor", "bspline", [np.radians(grid)], samples)

    def __call__(self, yaw_angle):
        """Drag factor at ``yaw_angle`` [rad] -> [-]."""
        if m.is_symbolic(yaw_angle):
            out = self._function(ca.reshape(yaw_angle, 1, -1))
            return ca.reshape(out, yaw_angle.shape[0], yaw_angle.shape[1])
        angle = np.asarray(yaw_angle, dtype=float)
        flat = np.asarray(self._function(angle.reshape(1, -1))).reshape(angle.shape)
        return float(flat) if flat.ndim == 0 else flat


# --------------------------------------------------------------------------------------
# Gravity and the road
# --------------------------------------------------------------------------------------
def grade_angle(rise_over_run):
    """Road angle alpha from the grade (rise/run) [-] -> [rad]."""
    return m.arctan(rise_over_run)


def climb_angle(rise_per_distance):
    """Road angle alpha whose sine is the rise per distance driven [-] -> [rad].

    Over an interval of road the car drives ``ds`` while climbing ``dz``: with
    ``sin(alpha) = dz / ds`` the work against gravity, ``W sin(alpha) ds``, is exactly
    ``W dz`` (sec. 2.14).  :func:`grade_angle` (``tan(alpha) = dz / ds``) under-counts it
    by the factor ``cos(alpha)``: 0.27 % at a 7.3 % climb.
    """
    return m.arcsin(rise_per_distance)


def weight_along_road(weight, grade_angle_value):
    """W_x = W sin(alpha): the weight component opposing motion uphill (sec. 2.14).

    Parameters
    ----------
    weight : W = M g [N]
    grade_angle_value : alpha, positive uphill [rad]

    Returns
    -------
    W_x [N]
    """
    return weight * m.sin(grade_angle_value)


def weight_normal_to_road(weight, grade_angle_value):
    """W_z = W cos(alpha): the weight component pressing the car on the road [N].

    Parameters
    ----------
    weight : W = M g [N]
    grade_angle_value : alpha [rad]
    """
    return weight * m.cos(grade_angle_value)


def rolling_resistance_coefficient(mu1, mu2, speed):
    """mu = mu1 + mu2 V, eq. (2.15).

    Parameters
    ----------
    mu1 : static coefficient [-]
    mu2 : speed coefficient [s m^-1]
    speed : car speed [m s^-1]

    Returns
    -------
    mu [-]
    """
    return mu1 + mu2 * speed


def rolling_resistance(mu1, mu2, speed, normal_weight, lift=0.0):
    """Rolling resistance R = mu N with N = W cos(alpha) - L, eqs. (2.14) and (2.15).

    Parameters
    ----------
    mu1 : static coefficient [-]
    mu2 : speed coefficient [s m^-1]
    speed : car speed [m s^-1]
    normal_weight : W_z [N]
    lift : aerodynamic lift, positive up [N]

    Returns
    -------
    R [N]
    """
    return rolling_resistance_coefficient(mu1, mu2, speed) * (normal_weight - lift)


def tractive_force_from_torque(torque, wheel_radius):
    """T = tau / r_W, eq. (2.16): torque [N m], radius [m] -> force [N]."""
    return torque / wheel_radius


def wheel_torque(tractive_force, wheel_radius):
    """tau = T r_W, the inverse of eq. (2.16): force [N], radius [m] -> torque [N m]."""
    return tractive_force * wheel_radius


def steady_tractive_force(drag, rolling, weight_along):
    """T = D + W_x + R at steady speed, eq. (2.17); all forces [N]."""
    return drag + weight_along + rolling


def tractive_force(effective_mass, acceleration, drag, rolling, weight_along):
    """T = M_e a + D + R + W_x, eq. (2.18).

    Parameters
    ----------
    effective_mass : M_e, mass plus the rotating inertia [kg]
    acceleration : a [m s^-2]
    drag, rolling, weight_along : D, R, W_x [N]

    Returns
    -------
    T [N]
    """
    return effective_mass * acceleration + drag + rolling + weight_along


def acceleration(effective_mass, tractive, drag, rolling, weight_along):
    """a = (T - D - R - W_x) / M_e, eq. (2.18) solved for a.

    Parameters
    ----------
    effective_mass : M_e [kg]
    tractive, drag, rolling, weight_along : T, D, R, W_x [N]

    Returns
    -------
    a [m s^-2]
    """
    return (tractive - drag - rolling - weight_along) / effective_mass


def wheel_power(force, speed):
    """Power at the wheel P = T V (sec. 2.20): force [N], speed [m s^-1] -> [W]."""
    return force * speed


# --------------------------------------------------------------------------------------
# Drag speed and the dimensionless form (sec. 2.21-2.22)
# --------------------------------------------------------------------------------------
def drag_speed(weight, drag_area, density):
    """V_D = sqrt(2 W / (c_D A_D rho)), eq. (2.19): the speed at which drag equals weight.

    Parameters
    ----------
    weight : W [N]
    drag_area : c_D A_D [m^2]
    density : rho [kg m^-3]

    Returns
    -------
    V_D [m s^-1]
    """
    return m.sqrt(2.0 * weight / (drag_area * density))


def dimensionless_speed(speed, drag_speed_value):
    """V* = V / V_D: speed [m s^-1], drag speed [m s^-1] -> [-]."""
    return speed / drag_speed_value


def dimensionless_force(force, weight):
    """F* = F / W (T*, D*, R*, W_x*): force [N], weight [N] -> [-]."""
    return force / weight


def dimensionless_acceleration(acceleration_value):
    """a* = a / g_0: acceleration [m s^-2] -> [-]."""
    return acceleration_value / STANDARD_GRAVITY


def dimensionless_mu2(mu2, drag_speed_value):
    """mu2* = mu2 V_D: mu2 [s m^-1], V_D [m s^-1] -> [-]."""
    return mu2 * drag_speed_value


def dimensionless_drag(dimensionless_speed_value, dimensionless_wind=0.0):
    """D* = (V* - V_W*)^2, eq. (2.20); a headwind is a negative V_W* [-]."""
    relative = dimensionless_speed_value - dimensionless_wind
    return relative * relative


def dimensionless_rolling(mu1, dimensionless_mu2_value, dimensionless_speed_value):
    """R* = mu1 + mu2* V*, eq. (2.20), with lift neglected and a level road [-]."""
    return mu1 + dimensionless_mu2_value * dimensionless_speed_value


def dimensionless_grade_force(grade_angle_value):
    """W_x* = sin(alpha), eq. (2.20): angle [rad] -> [-]."""
    return m.sin(grade_angle_value)


def dimensionless_tractive_force(
    mass_ratio, dimensionless_acceleration_value, drag_star, rolling_star, grade_star
):
    """T* = (M_e/M) a* + D* + R* + W_x*, eq. (2.20); all [-]."""
    return mass_ratio * dimensionless_acceleration_value + drag_star + rolling_star + grade_star


def dimensionless_power(tractive_star, speed_star):
    """p* = T V / (W V_D) = T* V* (sec. 2.22); all [-]."""
    return tractive_star * speed_star


# --------------------------------------------------------------------------------------
# The car as a whole: one road-load function for the optimiser, re-simulation and plots
# --------------------------------------------------------------------------------------
def road_load(
    speed,
    grade_angle_value,
    *,
    mass,
    drag_area,
    lift_area,
    mu1,
    mu2,
    density,
    axial_air_speed=None,
    lateral_air_speed=0.0,
    drag_factor=1.0,
):
    """Resisting forces on the car at speed V on a grade: D + R + W_x of eq. (2.18).

    Drag and lift take the dynamic pressure of the whole relative wind, eqs. (2.1),
    (2.2) and (2.11): ``q = rho (V_x^2 + V_y^2) / 2``; drag acts along the car's axis
    with the sign of the axial component (:func:`signed_drag`), lift is positive up and
    lowers the normal force of the rolling resistance.

    Parameters
    ----------
    speed : car speed over the ground [m s^-1]
    grade_angle_value : road angle, positive uphill [rad]
    mass : total mass M (weight W = M g) [kg]
    drag_area : c_D A_D at zero yaw [m^2]
    lift_area : c_L A_D, positive up [m^2]
    mu1 : rolling coefficient [-]
    mu2 : rolling speed coefficient [s m^-1]
    density : air density [kg m^-3]
    axial_air_speed : relative wind along the car's axis, positive from ahead [m s^-1];
        the car's speed (still air) when omitted
    lateral_air_speed : relative wind across the car's axis [m s^-1]; 0 in still air
    drag_factor : c_D(beta)/c_D(0) for the current yaw [-]

    Returns
    -------
    (drag, rolling, weight_along) : D, R, W_x [N]
    """
    air_speed = speed if axial_air_speed is None else axial_air_speed
    weight = mass * STANDARD_GRAVITY
    drag = drag_factor * signed_drag(drag_area, density, air_speed, lateral_air_speed)
    # q of the whole relative wind, as a sum of squares (no square root at zero air speed)
    lift = lift_area * 0.5 * density * (air_speed * air_speed + lateral_air_speed * lateral_air_speed)
    rolling = rolling_resistance(
        mu1, mu2, speed, weight_normal_to_road(weight, grade_angle_value), lift
    )
    return drag, rolling, weight_along_road(weight, grade_angle_value)


# --------------------------------------------------------------------------------------
# The battery bus (INTERFACE.md energy bookkeeping; not part of chapter 2)
# --------------------------------------------------------------------------------------
def battery_power(
    drive_force,
    regen_force,
    speed,
    *,
    drive_efficiency,
    regen_efficiency,
    aux_power,
    solar_power,
):
    """Power drawn from the battery, positive = discharge.

    P = F_drive V / eta_drive - F_regen V eta_regen + P_aux - P_solar, with the drive and
    regeneration forces at the wheel both non-negative.

    Parameters
    ----------
    drive_force : tractive force at the wheel while driving, >= 0 [N]
    regen_force : braking force taken by the motor as a generator, >= 0 [N]
    speed : car speed [m s^-1]
    drive_efficiency : battery-to-wheel efficiency [-]
    regen_efficiency : wheel-to-battery efficiency [-]
    aux_power : constant electrical load [W]
    solar_power : array power into the bus [W]

    Returns
    -------
    battery power [W]
    """
    return (
        drive_force * speed / drive_efficiency
        - regen_force * speed * regen_efficiency
        + aux_power
        - solar_power
    )


def traction_energy_per_metre(drive_force, regen_force, *, drive_efficiency, regen_efficiency):
    """Electrical energy drawn per metre for traction, F_d / eta_d - F_r eta_r [J m^-1].

    Since P / V = F, the traction part of :func:`battery_power` per unit distance is
    independent of speed.

    Parameters
    ----------
    drive_force : >= 0 [N]
    regen_force : >= 0 [N]
    drive_efficiency, regen_efficiency : [-]
    """
    return drive_force / drive_efficiency - regen_force * regen_efficiency
