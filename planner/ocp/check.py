"""The one check of every plan, and the refinement it feeds.

Each phase is driven again in numpy from its own start state on the route's own profile
(:mod:`planner.resimulate`), with the battery's ceiling.  The events reset nothing the
re-simulation could get wrong (the clock jumps and the charge are exact), so the race's
deviation is the sum of its phases': that sum, over the driving time and over the
energy throughput, must be within :data:`RESIMULATION_TOLERANCE`, and no limit of the car
or the battery may be broken.  Where it is not within half the tolerance, each failing
measure picks the intervals whose signed error adds to it (:func:`refine_nodes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import physics
from ..errors import SolverFailure
from ..plan import J_PER_WH, Plan
from ..problem import VehicleModel
from ..resimulate import resimulate
from .guesses import heading_interpolator

#: Largest accepted re-simulation deviation, time of the driving time and energy of the
#: energy throughput [-].
RESIMULATION_TOLERANCE = 1e-3
#: Share by which the re-simulated terminal power may exceed the pack's discharge or charge
#: limit [-]: its sub-step forces follow the load inside an interval, the plan's are held
#: (a plan at the limit reads a little above it between nodes).  Beyond ``V_oc^2 / 4R``
#: the plan keeps a 2 % margin, and no current at all gives more.
TERMINAL_LIMIT_TOLERANCE = 1e-2
#: Largest relative speed change over an interval where the motor's power limit binds [-]:
#: there a constant force over the interval under-uses the power (F <= P / max(v)).
POWER_LIMITED_SPEED_CHANGE = 0.02
#: Largest estimated time a plan loses to held forces at the power limit, as a share of
#: its driving time [-] (:func:`power_limited_time_loss_s`); beyond it the mesh is refined
#: there even when the re-simulation agrees (the same 0.1 % as the re-simulation's).
ACCELERATION_LOSS_TOLERANCE = RESIMULATION_TOLERANCE
#: An acceleration round is followed by another only if it gained this share of its
#: estimate [-].
ACCELERATION_GAIN_SHARE = 0.3
#: At most this many pieces of one interval in one refinement round [-].
MAX_ACCELERATION_PIECES = 8


def resimulate_plan(model: VehicleModel, plan: Plan, route=None, substeps: int = 8, max_energy_j=None):
    """Re-simulate one phase's speed profile (see :mod:`planner.resimulate`).

    With ``route`` the grade, elevation and heading come from the route itself at every
    sub-step; without it, from the plan's nodes.  ``max_energy_j`` is the ceiling [J].
    """
    braking = plan.regen_force_n + plan.brake_force_n
    share = np.where(braking > 1e-6, plan.regen_force_n / np.maximum(braking, 1e-12), 1.0)
    if plan.node_wheel_force_n is not None:
        share = share[:-1]  # interval controls: each node lists the forces of the interval it starts
    if route is not None:
        grade_at = lambda s: physics.grade_angle(route.grade_at(s))
        elevation_at = route.elevation_at
        heading = route.heading_at if route.has_coordinates else None
    else:
        grade_at = lambda s: np.interp(s, plan.distance_m, plan.grade_rad)
        elevation_at = lambda s: np.interp(s, plan.distance_m, plan.elevation_m)
        heading = None if plan.heading_deg is None else heading_interpolator(plan.distance_m, plan.heading_deg)
    return resimulate(
        model,
        plan.distance_m,
        plan.speed_mps,
        grade_rad_at=grade_at,
        elevation_m_at=elevation_at,
        heading_deg_at=heading,
        regen_share=share,
        start_time_s=float(plan.time_s[0]),
        initial_energy_j=float(plan.energy_j[0]),
        max_energy_j=max_energy_j,
        substeps=substeps,
    )


def bookkeeping_gap(plan: Plan) -> np.ndarray:
    """Per interval, battery power integrated by the trapezoidal rule minus the energy drawn [J]."""
    integrated = 0.5 * (plan.battery_power_w[1:] + plan.battery_power_w[:-1]) * np.diff(plan.time_s)
    return integrated + np.diff(plan.energy_j)


@dataclass
class RaceCheck:
    """Every phase driven again against its plan.

    Attributes
    ----------
    runs : the re-simulation of each phase
    time_error : the phases' absolute time deviations summed, over the driving time [-]
    energy_error : the absolute energy deviations summed, over the energy throughput [-]
    bookkeeping_error : the profiles' node-to-node bookkeeping (battery power integrated
        by the trapezoidal rule against the energy column), over the throughput [-]
    floor_dip : how far the re-simulated battery falls below its floor, over the throughput [-]
    driving_s, throughput_j : the normalisers [s], [J]
    lowest_energy_j : least re-simulated battery energy [J]
    phases : one summary row per phase
    """

    runs: list
    time_error: float
    energy_error: float
    bookkeeping_error: float
    floor_dip: float
    driving_s: float
    throughput_j: float
    lowest_energy_j: float
    phases: list

    def errors(self, bookkeeping: bool) -> tuple:
        """The measures the refinement works on (with the bookkeeping where it is refined)."""
        errors = (self.time_error, self.energy_error, self.floor_dip)
        return errors + (self.bookkeeping_error,) if bookkeeping else errors

    @property
    def within_tolerance(self) -> bool:
        """Time, energy and floor within the accepted tolerance."""
        return max(self.time_error, self.energy_error, self.floor_dip) <= RESIMULATION_TOLERANCE


def check_race(model: VehicleModel, plans, route, floor_j: float, ceiling_j: float) -> RaceCheck:
    """Re-simulate each phase's plan from its own start and measure the race's deviations.

    Parameters
    ----------
    model : the vehicle model
    plans : one :class:`Plan` per phase
    route : the route (its own elevation, grade and heading)
    floor_j, ceiling_j : the battery's floor and ceiling [J]
    """
    runs = [resimulate_plan(model, plan, route, max_energy_j=ceiling_j) for plan in plans]
    driving = max(sum(plan.total_time_s for plan in plans), 1e-9)
    throughput = max(sum(run.throughput_j for run in runs), 1e-9)
    rows = []
    for index, (plan, run) in enumerate(zip(plans, runs)):
        time_gap = run.final_time_s - float(plan.time_s[-1])
        energy_gap = run.final_energy_j - float(plan.energy_j[-1])
        rows.append(
            {
                "phase": index,
                "start_distance_m": float(plan.distance_m[0]),
                "end_distance_m": float(plan.distance_m[-1]),
                "time_deviation_s": time_gap,
                "energy_deviation_wh": energy_gap / J_PER_WH,
                "energy_throughput_wh": run.throughput_j / J_PER_WH,
                "min_resimulated_soc": float(np.min(run.energy_j) / plan.capacity_j),
            }
        )
    lowest = min(float(np.min(run.energy_j)) for run in runs)
    return RaceCheck(
        runs=runs,
        time_error=sum(abs(r["time_deviation_s"]) for r in rows) / driving,
        energy_error=sum(abs(r["energy_deviation_wh"]) for r in rows) * J_PER_WH / throughput,
        bookkeeping_error=sum(abs(float(np.sum(bookkeeping_gap(p)))) for p in plans) / throughput,
        floor_dip=max(0.0, floor_j - lowest) / throughput,
        driving_s=driving,
        throughput_j=throughput,
        lowest_energy_j=lowest,
        phases=rows,
    )


def report(plans, check: RaceCheck) -> dict:
    """The summary's ``resimulation`` entry."""
    final = plans[-1]
    return {
        "resimulated_time_s": float(final.time_s[-1]) + sum(r["time_deviation_s"] for r in check.phases),
        "resimulated_final_energy_wh": float(final.energy_j[-1]) / J_PER_WH + check.phases[-1]["energy_deviation_wh"],
        "resimulation_time_error": check.time_error,
        "resimulation_energy_error": check.energy_error,
        "energy_throughput_wh": check.throughput_j / J_PER_WH,
        "profile_bookkeeping_error": check.bookkeeping_error,
        "max_drive_force_n": max(float(np.max(p.drive_force_n)) for p in plans),
        "max_drive_power_w": max(float(np.max(p.drive_force_n * p.speed_mps)) for p in plans),
        "min_resimulated_soc": check.lowest_energy_j / plans[0].capacity_j,
        "battery_loss_wh": sum(run.battery_loss_j for run in check.runs) / J_PER_WH,
        "motor_loss_wh": sum(run.motor_loss_j for run in check.runs) / J_PER_WH,
        "phases": check.phases,
    }


def refuse_broken_limits(car, plans, check: RaceCheck, floor_j: float, accuracy: bool = True) -> None:
    """Raise SolverFailure when a plan breaks the tolerance or a limit of the car or battery.

    With ``accuracy`` a deviation beyond the tolerance is refused too; a fixed-mesh
    study (no refinement) only records it.
    """
    problems = []
    if accuracy and (check.time_error > RESIMULATION_TOLERANCE or check.energy_error > RESIMULATION_TOLERANCE):
        problems.append(f"re-simulation differs by {check.time_error:.2%} in time and {check.energy_error:.2%} in energy")
    speed = np.concatenate([p.speed_mps for p in plans])
    limit = np.concatenate([p.speed_limit_mps for p in plans])
    force = np.concatenate([p.drive_force_n for p in plans])
    energy = np.concatenate([p.energy_j for p in plans])
    capacity = plans[0].capacity_j
    if np.any(speed > limit + 1e-4):
        problems.append("the plan exceeds a speed limit")
    if np.any(force > car.max_drive_force_n * (1 + 1e-6) + 1e-3):
        problems.append("the plan exceeds the motor's force")
    if np.any(force * speed > car.max_drive_power_w * (1 + 1e-6) + 1e-3):
        problems.append("the plan exceeds the motor's power")
    if np.min(energy) < floor_j - 1e-6 * capacity:
        problems.append("the plan runs the battery below its floor")
    excess = max(run.terminal_limit_excess for run in check.runs)
    if excess > TERMINAL_LIMIT_TOLERANCE:
        problems.append(f"driven again, the plan asks the battery for a terminal power {excess:.2%} beyond its limit "
                        "(discharge, charge, or V_oc^2 / 4R, which no current exceeds)")
    if accuracy and check.floor_dip > RESIMULATION_TOLERANCE:
        problems.append("driven again, the plan runs the battery below its floor between nodes")
    if problems:
        raise SolverFailure("the optimiser's plan failed its independent check: " + "; ".join(problems) + ".")


def power_limited_intervals(plan: Plan, car) -> np.ndarray:
    """Intervals accelerating at the power limit with a speed change above the threshold."""
    speed = plan.speed_mps
    top = np.maximum(speed[1:], speed[:-1])
    at_limit = plan.drive_force_n[:-1] * top > 0.99 * car.max_drive_power_w
    change = np.abs(np.diff(speed)) / np.maximum(top, 1e-6)
    return np.flatnonzero(at_limit & (change > POWER_LIMITED_SPEED_CHANGE))


def power_limited_time_loss_s(plan: Plan, car) -> np.ndarray:
    """Per interval, the time a held force at the power limit loses [s] (0 elsewhere).

    Accelerating at the power limit, the motor could give ``P / v`` all along the
    interval; the plan's one force is ``P / v_b`` at its faster end, a power short by
    ``P (v_b - v) / v_b``, on average ``(v_b - v_a) / (2 v_b)`` of it.  Made up at full
    power, that work costs the same share of the interval's duration.  The estimate does
    not shrink on a re-simulation (which drives the held force too): only a finer mesh
    there removes it.
    """
    speed = plan.speed_mps
    top = np.maximum(speed[1:], speed[:-1])
    at_limit = plan.drive_force_n[:-1] * top > 0.99 * car.max_drive_power_w
    rise = np.maximum(np.diff(speed), 0.0)
    return np.where(at_limit, np.diff(plan.time_s) * rise / (2.0 * np.maximum(top, 1e-6)), 0.0)


def split_power_limited(plan: Plan, car, budget_s: float, shortest_m: float = 1.0) -> np.ndarray:
    """Node distances with each power-limited interval split into pieces [m] so that the
    estimated loss (:func:`power_limited_time_loss_s`, which falls as 1 / pieces) meets
    ``budget_s`` [s] spread evenly over the intervals that lose time."""
    loss = power_limited_time_loss_s(plan, car)
    flagged = np.flatnonzero(loss > 0.0)
    lengths = np.diff(plan.distance_m)
    pieces = np.ceil(loss[flagged] * flagged.size / max(budget_s, 1e-12)).astype(int)
    pieces = np.clip(np.minimum(pieces, np.floor(lengths[flagged] / shortest_m).astype(int)), 1, MAX_ACCELERATION_PIECES)
    inserted = [plan.distance_m[k] + lengths[k] * np.arange(1, n) / n for k, n in zip(flagged, pieces) if n > 1]
    return np.unique(np.concatenate([plan.distance_m] + inserted))


def refine_nodes(plan: Plan, run, check: RaceCheck, share: float, extra=(), bookkeeping=True, floor_j=None, shortest_m=1.0) -> np.ndarray:
    """Halve the intervals of one phase that carry each failing deviation of the race.

    Each measure of the race that exceeds half the tolerance picks, in this phase, the
    intervals whose signed contribution adds to it, largest first, up to ``share`` of
    the intervals (for the profile's bookkeeping, the largest of either sign: each is the
    profile's own error there); a dip below the floor picks the intervals before the
    lowest point that drew more than planned.  Intervals whose error has the opposite
    sign reduce the measure; splitting them first (ranking by absolute gap) can stall the
    refinement on a plan whose error is spread thinly over many intervals of one sign,
    such as long coasts on gentle hills.

    Parameters
    ----------
    plan : one phase's plan; run : its re-simulation; check : the race's check
    share : fraction of the phase's intervals each failing measure may split [-]
    extra : indices of further intervals to split
    bookkeeping : refine on the profile's node-to-node bookkeeping too
    floor_j : the battery floor [J]
    shortest_m : intervals shorter than this are not split [m]

    Returns
    -------
    the refined node distances [m] (every second point of a Hermite-Simpson plan is a midpoint)
    """
    throughput = check.throughput_j
    energy_gap = (np.diff(run.energy_j[run.node_index]) - np.diff(plan.energy_j)) / throughput
    time_gap = (np.diff(run.time_s[run.node_index]) - np.diff(plan.time_s)) / check.driving_s
    failing = lambda measure: measure > 0.5 * RESIMULATION_TOLERANCE
    contributions = []
    for measure, gap in ((check.time_error, time_gap), (check.energy_error, energy_gap)):
        if failing(measure):
            contributions.append(gap * np.sign(np.sum(gap)))
    if bookkeeping and failing(check.bookkeeping_error):
        contributions.append(np.abs(bookkeeping_gap(plan) / throughput))
    if floor_j is not None and failing(check.floor_dip) and float(np.min(run.energy_j)) < floor_j:
        lowest = int(np.argmin(run.energy_j))
        last = min(int(np.searchsorted(run.node_index, lowest, side="right")), energy_gap.size)
        dip = np.zeros_like(energy_gap)
        dip[:last] = -energy_gap[:last]
        contributions.append(dip)
    count = max(1, int(share * energy_gap.size))
    worst = []
    for contribution in contributions:
        order = np.argsort(contribution)[::-1][:count]
        worst.extend(order[contribution[order] > 0.0])
    worst = np.union1d(np.asarray(worst, dtype=int), np.asarray(extra, dtype=int))
    if plan.summary_extra.get("interleaved_midpoints"):
        # Hermite-Simpson plans list the interval midpoints too: split the mesh interval
        # that holds each flagged half-interval, at its midpoint (a plan point already).
        nodes = plan.distance_m[0::2]
        split = np.unique(worst // 2)
        split = split[np.diff(nodes)[split] >= shortest_m]
        return np.unique(np.concatenate([nodes, plan.distance_m[2 * split + 1]]))
    worst = worst[np.diff(plan.distance_m)[worst] >= shortest_m]
    midpoints = 0.5 * (plan.distance_m[worst] + plan.distance_m[worst + 1])
    return np.unique(np.concatenate([plan.distance_m, midpoints]))
