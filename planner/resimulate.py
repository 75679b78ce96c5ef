"""Independent re-simulation of a speed profile in numpy: is the plan true?

The optimiser's answer is checked by driving it again.  The node speeds are joined by a
smooth, shape-preserving curve of ``v^2`` over distance (monotone piecewise-cubic
Hermite interpolation, which never overshoots a speed limit between nodes, as a cruise
control tracking the profile would), each interval is cut into sub-steps, and at each
sub-step the wheel force that produces that motion is found from eq. (2.18),
``F = M_e d(v^2/2)/ds + D + R + W_x``, with the physics of :mod:`planner.physics` at the
sub-step's own speed, grade (from the route itself, not the mesh), clock and wind.  Time
is integrated exactly for constant acceleration over each sub-step, battery energy by
the trapezoidal rule in time of the battery power.  No CasADi is involved.

The deviation between this re-simulation and the plan (arrival time, final battery
energy) is the plan's discretisation error; a plan is accepted when both are within
0.1 % (time of the total, energy of the energy throughput).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import physics
from .interpolate import monotone_cubic
from .problem import BATTERY_LIMIT_MARGIN

#: Passes of the fixed point between the battery's energy and its open-circuit voltage.
RESISTANCE_PASSES = 4


@dataclass
class Resimulation:
    """Result of driving a speed profile again.

    Attributes
    ----------
    distance_m : sub-step distances [m]
    speed_mps : speed at the sub-steps [m s^-1]
    time_s : clock at the sub-steps [s]
    energy_j : battery energy at the sub-steps [J]
    wheel_force_n : net wheel force needed (drive positive, braking negative) [N]
    battery_power_w : battery power, positive = discharge [W]
    throughput_j : integral of |battery power| dt, the scale of energy errors [J]
    node_index : index of each plan node in the sub-step arrays
    battery_loss_j : heat in the pack's internal resistance, R I^2 integrated [J]
    motor_loss_j : motor and controller losses integrated [J]
    terminal_limit_excess : largest share by which the terminal power exceeds a limit of
        the pack (discharge, charge, ``V_oc^2 / 4R``; infinite where no current gives it) [-]
    """

    distance_m: np.ndarray
    speed_mps: np.ndarray
    time_s: np.ndarray
    energy_j: np.ndarray
    wheel_force_n: np.ndarray
    battery_power_w: np.ndarray
    throughput_j: float
    node_index: np.ndarray
    battery_loss_j: float = 0.0
    motor_loss_j: float = 0.0
    terminal_limit_excess: float = 0.0

    @property
    def final_time_s(self) -> float:
        return float(self.time_s[-1])

    @property
    def final_energy_j(self) -> float:
        return float(self.energy_j[-1])


def resimulate(
    model,
    distance_m,
    speed_mps,
    *,
    grade_rad_at,
    elevation_m_at=None,
    heading_deg_at=None,
    regen_share=None,
    start_time_s: float = 0.0,
    initial_energy_j: float = 0.0,
    max_energy_j: float | None = None,
    substeps: int = 8,
    hold_force: bool = True,
) -> Resimulation:
    """Drive a node speed profile and integrate time and battery energy.

    Parameters
    ----------
    model : :class:`planner.problem.VehicleModel` (forces, solar, wind)
    distance_m : node distances [m]
    speed_mps : node speeds [m s^-1]
    grade_rad_at : callable distance [m] -> road angle [rad]
    elevation_m_at : callable distance [m] -> elevation [m]; when given, the work against
        gravity over each sub-step is the weight times its elevation change (exact)
    heading_deg_at : callable distance [m] -> heading [deg], or None
    regen_share : the share of braking force the motor takes (0..1), per node (linear
        between nodes) or per interval (constant over each, as interval controls command
        it); by default as much as its force limit allows
    start_time_s : clock at the first node [s]
    initial_energy_j : battery energy at the first node [J]
    max_energy_j : the battery's ceiling [J]: a full battery takes no more (the array's
        surplus is curtailed); no ceiling when None
    substeps : sub-steps per interval [-]
    hold_force : True: the motor holds one force over each plan interval, the one that
        does the interval's wheel work (as the plan commands it), and the car's kinetic
        energy absorbs the variation of grade and load inside the interval; False: the
        wheel force follows the load at every sub-step (driving and regenerating
        alternately where the load changes sign inside an interval)

    Returns
    -------
    :class:`Resimulation`
    """
    car = model.car
    nodes = np.asarray(distance_m, dtype=float)
    speeds = np.asarray(speed_mps, dtype=float)
    fractions = np.linspace(0.0, 1.0, substeps + 1)[:-1]
    s = np.concatenate([a + (b - a) * fractions for a, b in zip(nodes[:-1], nodes[1:])] + [nodes[-1:]])
    node_index = np.arange(nodes.size) * substeps
    v_squared, slope = monotone_cubic(nodes, speeds**2, s)
    v = np.sqrt(np.maximum(v_squared, 0.0))
    ds = np.diff(s)
    dt = 2.0 * ds / np.maximum(v[1:] + v[:-1], 1e-12)
    t = start_time_s + np.concatenate([[0.0], np.cumsum(dt)])
    point_acceleration = 0.5 * slope  # d(v^2/2)/ds at each sub-step point [m s^-2]
    grade = grade_rad_at(s)
    heading = None if heading_deg_at is None else heading_deg_at(s)
    resisting = model.resisting_force(v, grade, s, t, heading)
    regen_limit = model.regen_force_limit
    if regen_share is None:
        share_left = share_right = None
    elif np.size(regen_share) == nodes.size - 1:
        share_left = share_right = np.repeat(np.clip(regen_share, 0.0, 1.0), substeps)
    else:
        share = np.interp(s, nodes, np.clip(regen_share, 0.0, 1.0))
        share_left, share_right = share[:-1], share[1:]

    wheel_needed = physics.tractive_force(model.effective_mass, point_acceleration, resisting, 0.0, 0.0)
    if hold_force:
        # The work each plan interval needs, delivered as one force over the interval:
        # kinetic energy gained, drag and rolling by the trapezoidal rule over the
        # sub-steps, and gravity from the elevation change where the route gives it.
        if elevation_m_at is None:
            work = 0.5 * (wheel_needed[1:] + wheel_needed[:-1]) * ds
        else:
            weight = car.mass_kg * physics.STANDARD_GRAVITY
            air_rolling = resisting - model.weight_along(grade)
            work = (
                model.effective_mass * 0.5 * np.diff(v_squared)
                + 0.5 * (air_rolling[1:] + air_rolling[:-1]) * ds
                + weight * np.diff(elevation_m_at(s))
            )
        interval_force = np.add.reduceat(work, node_index[:-1]) / np.diff(nodes)
        held = np.repeat(interval_force, substeps)

    left = np.arange(s.size - 1)

    def power_at(index, accel, share):
        """Battery power at the points ``index`` of the sub-steps ``left`` under ``accel``,
        the motor taking ``share`` of the braking (per sub-step)."""
        if hold_force:
            wheel = held[left]
        else:
            wheel = physics.tractive_force(model.effective_mass, accel, resisting[index], 0.0, 0.0)
        braking = np.maximum(-wheel, 0.0)
        taken = braking if share is None else braking * share
        regen = np.minimum(taken, regen_limit)
        drive = np.maximum(wheel, 0.0)
        if not model.has_losses:
            return wheel, model.battery_power(v[index], drive, regen, s[index], t[index]), None
        head = None if heading is None else heading[index]
        terminal = np.asarray(model.terminal_power(v[index], drive, regen, s[index], t[index], head), dtype=float)
        motor = np.asarray(model.motor_loss_power(v[index], drive, regen), dtype=float) * np.ones_like(terminal)
        return wheel, terminal, motor

    def accumulate(power_left, power_right):
        increments = 0.5 * (power_left + power_right) * dt
        energy = initial_energy_j - np.concatenate([[0.0], np.cumsum(increments)])
        if max_energy_j is not None:
            # reflected at the ceiling: what would overfill the battery is not taken
            overfill = np.maximum.accumulate(np.maximum(energy - max_energy_j, 0.0))
            energy = energy - overfill
        return energy

    wheel_left, power_left, motor_left = power_at(left, point_acceleration[left], share_left)
    wheel_right, power_right, motor_right = power_at(left + 1, point_acceleration[left + 1], share_right)
    battery_loss_j = motor_loss_j = 0.0
    limit_excess = 0.0
    if model.has_losses:
        motor_loss_j = float(np.sum(0.5 * (motor_left + motor_right) * dt))
        terminal_left, terminal_right = power_left, power_right
        energy = accumulate(terminal_left, terminal_right)
        if model.has_resistance:
            # the open-circuit voltage follows the energy the chemical power leaves: a
            # fixed point, a contraction by about R P / V_oc^2 per pass
            # (held finite beyond V_oc^2 / 4R, which the limit check below refuses)
            for _ in range(RESISTANCE_PASSES):
                power_left = np.asarray(model.chemical_power(terminal_left, energy[:-1], guarded=True), dtype=float)
                power_right = np.asarray(model.chemical_power(terminal_right, energy[1:], guarded=True), dtype=float)
                energy = accumulate(power_left, power_right)
            battery_loss_j = float(np.sum(0.5 * ((power_left - terminal_left) + (power_right - terminal_right)) * dt))
        terminal = np.r_[terminal_left, terminal_right[-1]]
        # how far the terminal power goes beyond what the pack allows, as a share of it
        shares = [np.max(terminal) / model.max_discharge_power_w, np.max(-terminal) / model.max_charge_power_w]
        if model.has_resistance:
            largest = np.asarray(model.terminal_power_limit(energy), dtype=float) / BATTERY_LIMIT_MARGIN
            shares.append(float(np.max(terminal / largest)))
        limit_excess = max(0.0, max(shares) - 1.0)
    else:
        energy = accumulate(power_left, power_right)
    throughput = float(np.sum(0.5 * (np.abs(power_left) + np.abs(power_right)) * dt))
    wheel = np.r_[wheel_left, wheel_right[-1]]
    power = np.r_[power_left, power_right[-1]]
    return Resimulation(
        distance_m=s,
        speed_mps=v,
        time_s=t,
        energy_j=energy,
        wheel_force_n=wheel,
        battery_power_w=power,
        throughput_j=throughput,
        node_index=node_index,
        battery_loss_j=battery_loss_j,
        motor_loss_j=motor_loss_j,
        terminal_limit_excess=limit_excess,
    )
