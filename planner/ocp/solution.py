"""From the NLP's values to plans: each phase's plan, the links between them, the race's plan.

Interior-point slack: IPOPT leaves about ``mu / price`` in every inequality row, so a
battery row that may spill, or a link that may refuse charge, takes a little less than
it is offered even where the battery has room.  The plans give that slack back: each
phase's battery is accumulated again from the NLP's own steps, spilling only what would
overfill it, and each phase starts from the previous one's arrival plus the charge the
array gave while parked, capped by the ceiling.  The result is never below the NLP's
battery, which keeps to the floor.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..plan import J_PER_WH, Plan
from ..problem import Stretch, VehicleModel
from .phases import RaceContext, link_charge
from .transcriptions import launch_ceiling_j


def _interleave(nodes, mids):
    out = np.empty(nodes.size + mids.size)
    out[0::2], out[1::2] = nodes, mids
    return out


def with_midpoints(model: VehicleModel, stretch: Stretch, values: dict):
    """Hermite-Simpson values at nodes and interval midpoints, interleaved.

    The midpoint speed and controls are decision variables; the midpoint clock and battery
    energy follow from the Hermite interpolation the transcription imposes (over the two
    halves in an interval that starts or ends at rest).
    """
    s, v, t, energy = stretch.distance_m, values["speed"], values["time"], values["energy"]
    ds = np.diff(s)
    s_m = 0.5 * (s[1:] + s[:-1])
    v_m = values["speed_mid"]
    with np.errstate(divide="ignore"):
        inverse = np.where(v > 0.0, 1.0 / np.maximum(v, 1e-300), 0.0)
    t_m = 0.5 * (t[1:] + t[:-1]) + ds / 8.0 * (inverse[:-1] - inverse[1:])
    at_rest = [k for k, ends in ((0, v[0] <= 0.0), (ds.size - 1, v.size > 2 and v[-1] <= 0.0)) if ends]
    if model.has_losses:
        heading = stretch.heading_deg
        chemical = np.asarray(model.battery_power(v, values["drive"], values["regen"], s, t, energy, heading), dtype=float)
        energy_rate = -chemical * inverse
        e_m = 0.5 * (energy[1:] + energy[:-1]) + ds / 8.0 * (energy_rate[:-1] - energy_rate[1:])
        for k in at_rest:
            first_half = ds[k] / (v[k] + v_m[k])
            t_m[k] = t[k] + first_half
            head_m = None if heading is None else stretch.midpoint_heading_deg[k]
            chemical_m = float(np.asarray(model.battery_power(
                v_m[k], values["drive_mid"][k], values["regen_mid"][k], s_m[k], t_m[k],
                0.5 * (energy[k] + energy[k + 1]), head_m), dtype=float))
            e_m[k] = energy[k] - first_half * 0.5 * (chemical[k] + chemical_m)
    else:
        traction = model.traction_energy_rate(values["drive"], values["regen"])
        bus = np.asarray(model.bus_power(s, t), dtype=float) * np.ones_like(s)
        energy_rate = -traction - bus * inverse
        e_m = 0.5 * (energy[1:] + energy[:-1]) + ds / 8.0 * (energy_rate[:-1] - energy_rate[1:])
    for k in ([] if model.has_losses else at_rest):
        # the interval's halves at constant acceleration, from its first node
        first_half = ds[k] / (v[k] + v_m[k])
        t_m[k] = t[k] + first_half
        traction_m = model.traction_energy_rate(values["drive_mid"][k], values["regen_mid"][k])
        bus_m = float(np.asarray(model.bus_power(s_m[k], t_m[k]), dtype=float))
        e_m[k] = energy[k] - 0.25 * ds[k] * (traction[k] + traction_m) - first_half * 0.5 * (bus[k] + bus_m)
    limit = np.asarray(stretch.speed_limit_mps, dtype=float)
    heading = None
    if stretch.heading_deg is not None:
        heading = _interleave(np.asarray(stretch.heading_deg, dtype=float), stretch.midpoint_heading_deg)
    fine = Stretch(
        distance_m=_interleave(s, s_m),
        grade_rad=_interleave(stretch.grade_rad, stretch.midpoint_grade_rad),
        speed_limit_mps=_interleave(limit, np.minimum(limit[1:], limit[:-1])),
        heading_deg=heading,
        elevation_m=_interleave(stretch.elevation_m, 0.5 * (stretch.elevation_m[1:] + stretch.elevation_m[:-1])),
    )
    fine_values = {"speed": _interleave(v, v_m), "time": _interleave(t, t_m), "energy": _interleave(energy, e_m)}
    for name in ("drive", "regen", "brake"):
        fine_values[name] = _interleave(values[name], values[name + "_mid"])
    return fine, fine_values


def build_plan(model: VehicleModel, stretch: Stretch, values: dict, max_energy_j: float, capacity_j: float) -> Plan:
    """A :class:`Plan` of one phase from the NLP's physical values.

    Parameters
    ----------
    model : the vehicle model
    stretch : the route at the phase's nodes
    values : node values (and midpoints for Hermite-Simpson); ``energy[0]`` may be raised
        above the NLP's by the caller (charge given back at a link)
    max_energy_j : the battery's ceiling [J]
    capacity_j : the battery's capacity [J]
    """
    if "speed_mid" in values:
        stretch, values = with_midpoints(model, stretch, values)
    speed, clock = values["speed"], values["time"]
    s = stretch.distance_m
    values = dict(values)
    node_mean, per_interval = {}, {}
    interval_controls = values["drive"].size == s.size - 1
    for name in ("drive", "regen", "brake"):
        if interval_controls:
            per_interval[name] = interval = values[name]
            # Each node carries the force of the interval it starts ("from this node
            # on"); the node's instantaneous force is the mean of its two intervals', so
            # battery power integrated node to node by the trapezoidal rule keeps to the
            # plan's energy to second order.
            values[name] = np.r_[interval, interval[-1]]
            node_mean[name] = np.r_[interval[0], 0.5 * (interval[1:] + interval[:-1]), interval[-1]]
        else:
            node_mean[name] = values[name]
    car = model.car
    drag, rolling, along = model.road_load(speed, stretch.grade_rad, s, clock, stretch.heading_deg)
    heading = stretch.heading_deg
    if model.has_losses:
        solar = np.broadcast_to(np.asarray(model.sun_power(s, clock, speed, heading), dtype=float), s.shape).copy()
        battery = np.asarray(model.battery_power(
            speed, node_mean["drive"], node_mean["regen"], s, clock, np.asarray(values["energy"], dtype=float), heading
        ), dtype=float) * np.ones_like(s)
    else:
        solar = np.broadcast_to(np.asarray(model.solar_model.power_w(s, clock), dtype=float), s.shape).copy()
        battery = np.asarray(model.battery_power(speed, node_mean["drive"], node_mean["regen"], s, clock), dtype=float)
    energy = np.array(values["energy"], dtype=float)
    if interval_controls:
        # Solar energy spilled where the battery was full, shown as array power not taken
        # (the columns still balance); the battery accumulated again (module docstring).
        dt = np.diff(clock)
        bus = car.aux_power_w - solar
        if model.has_losses:
            # the NLP's row: chemical power at both ends of each interval under its held force
            nlp_energy = np.asarray(values["energy"], dtype=float)
            ends = [
                np.asarray(model.battery_power(speed[side], per_interval["drive"], per_interval["regen"], s[side],
                                               clock[side], nlp_energy[side], None if heading is None else heading[side]),
                           dtype=float)
                for side in (slice(None, -1), slice(1, None))
            ]
            offered = -dt * 0.5 * (ends[0] + ends[1])
        else:
            offered = -np.diff(s) * model.traction_energy_rate(per_interval["drive"], per_interval["regen"]) - dt * 0.5 * (
                bus[1:] + bus[:-1]
            )
        steps = np.maximum(offered, np.diff(values["energy"]))
        launch_top = math.inf
        if speed[0] <= 0.0:
            # a launch from rest spills what a full battery is offered until the drive
            # draws more than the sun gives (the NLP's row): not credited when a link's
            # charge is given back
            if model.has_losses:
                at_rest, launched = ends[0][0], ends[1][0]
            else:
                at_rest = bus[0]
                launched = model.traction_energy_rate(per_interval["drive"][0], per_interval["regen"][0]) * speed[1] + bus[1]
            launch_top = max(launch_ceiling_j(max_energy_j, dt[0], at_rest, launched), float(values["energy"][1]))
        for k, step in enumerate(steps):
            energy[k + 1] = min(energy[k] + step, max(max_energy_j, energy[k]), launch_top if k == 0 else math.inf)
        spill = np.maximum(energy[:-1] + offered - energy[1:], 0.0)
        curtailed = spill / np.maximum(dt, 1e-9)
        node_curtailed = np.r_[curtailed[0], 0.5 * (curtailed[1:] + curtailed[:-1]), curtailed[-1]]
        node_curtailed = np.minimum(node_curtailed, np.maximum(solar, 0.0))
        solar = solar - node_curtailed
        battery = battery + node_curtailed
    else:
        # node controls keep the battery an equality: a raised start lifts every node
        energy = np.minimum(energy + (energy[0] - values["energy"][0]), np.maximum(max_energy_j, values["energy"]))
    return Plan(
        distance_m=s.copy(),
        speed_mps=np.maximum(speed, 0.0),
        time_s=clock,
        energy_j=energy,
        drive_force_n=np.maximum(values["drive"], 0.0),
        regen_force_n=np.maximum(values["regen"], 0.0),
        brake_force_n=np.maximum(values["brake"], 0.0),
        elevation_m=stretch.elevation_m,
        grade_rad=stretch.grade_rad,
        speed_limit_mps=stretch.speed_limit_mps,
        solar_power_w=solar,
        battery_power_w=battery,
        drag_n=np.asarray(drag, dtype=float),
        rolling_n=np.asarray(rolling, dtype=float),
        grade_force_n=np.asarray(along, dtype=float) * np.ones_like(s),
        capacity_j=capacity_j,
        heading_deg=None if stretch.heading_deg is None else np.asarray(stretch.heading_deg, dtype=float),
        node_wheel_force_n=(node_mean["drive"] - node_mean["regen"] - node_mean["brake"]) if interval_controls else None,
    )


def phase_plans(ctx: RaceContext, phases, nodes, phase_values) -> list[Plan]:
    """The plan of every phase, each starting from the previous arrival plus the charge
    the array gave at the event between them (capped by the ceiling)."""
    plans = []
    for index, (phase, at, values) in enumerate(zip(phases, nodes, phase_values)):
        values = dict(values)
        if plans:
            before, event = plans[-1], phases[index - 1].end
            charge = float(link_charge(ctx, event, float(before.time_s[-1]), float(before.distance_m[-1])))
            taken = min(float(before.energy_j[-1]) + charge, max(ctx.max_energy_j, float(values["energy"][0])))
            values["energy"] = np.array(values["energy"], dtype=float)
            values["energy"][0] = max(taken, float(values["energy"][0]))
        plans.append(build_plan(ctx.model, ctx.stretch(at), values, ctx.max_energy_j, ctx.capacity_j))
    return plans


@dataclasses.dataclass
class MultiDayPlan(Plan):
    """A :class:`planner.plan.Plan` of a race in days, with the local clock per node.

    Attributes
    ----------
    clock_local_h : local clock at each node, hours after midnight [h], or None
    """

    clock_local_h: np.ndarray | None = None

    PROFILE_COLUMNS = Plan.PROFILE_COLUMNS + (("clock_local_h", "clock_local_h", "{:.5f}"),)

    def profile_columns(self) -> dict[str, np.ndarray]:
        """The columns of ``profile.csv``; ``clock_local_h`` [h] and ``day`` [-] last."""
        columns = super().profile_columns()
        if columns.get("clock_local_h") is None:
            columns.pop("clock_local_h", None)
        return columns


def _day_number(ctx: RaceContext, day: int) -> int:
    return day - ctx.clock.first_day + 1


def assemble(ctx: RaceContext, phases, plans) -> Plan:
    """One plan of all phases; an event appears twice, as arrival and departure.  A race
    of one phase without a window is that phase's plan."""
    if len(plans) == 1 and not ctx.has_events:
        return plans[0]
    arrays = {}
    for item in dataclasses.fields(Plan):
        # every per-node array the phases' plans all have
        values = [getattr(p, item.name) for p in plans]
        if all(isinstance(v, np.ndarray) and v.shape == p.distance_m.shape for v, p in zip(values, plans)):
            arrays[item.name] = np.concatenate([np.asarray(v, dtype=float) for v in values])
    # an event's arrival and departure are one place: a movable end's rounding (1e-9 m)
    # would otherwise hide the event from whoever splits the plan at repeated distances
    starts = np.cumsum([p.distance_m.size for p in plans])[:-1]
    distance = arrays["distance_m"]
    close = np.abs(distance[starts] - distance[starts - 1]) <= 1e-6
    distance[starts[close]] = distance[starts[close] - 1]
    day_index = np.concatenate([np.full(p.distance_m.size, _day_number(ctx, f.day), dtype=int) for p, f in zip(plans, phases)])
    return MultiDayPlan(
        **arrays,
        capacity_j=ctx.capacity_j,
        driving_time_s=sum(p.total_time_s for p in plans),
        day_index=day_index,
        clock_local_h=ctx.clock.local_hours(arrays["time_s"]),
    )


def _solar_energy_j(plan: Plan) -> float:
    """Solar energy into the bus while driving a phase, trapezoidal in time [J]."""
    return float(np.sum(0.5 * (plan.solar_power_w[1:] + plan.solar_power_w[:-1]) * np.diff(plan.time_s)))


def summaries(ctx: RaceContext, phases, plans) -> tuple[list, list]:
    """The ``days`` and ``stops`` summary entries of a race in days."""
    clock = ctx.clock
    stops, days = [], []
    for index, phase in enumerate(phases[:-1]):
        event = phase.end
        if event.kind == "night":
            continue
        stop = ctx.stops[event.stop]
        arrival, departure = float(plans[index].time_s[-1]), float(plans[index + 1].time_s[0])
        collected = float(plans[index + 1].energy_j[0] - plans[index].energy_j[-1])
        available = float(link_charge(ctx, event, arrival, stop.distance_m))
        stops.append(
            {
                "name": stop.name,
                "distance_m": stop.distance_m,
                "minutes": stop.duration_s / 60.0,
                "day": _day_number(ctx, event.day),
                "arrival_time_s": arrival,
                "departure_time_s": departure,
                "arrival_clock": clock.iso(arrival),
                "departure_clock": clock.iso(departure),
                "overnight": event.kind == "night_at_stop",
                "charge_wh": collected / J_PER_WH,
                "charge_available_wh": available / J_PER_WH,
            }
        )
    by_day: dict[int, list[int]] = {}
    for index, phase in enumerate(phases):
        by_day.setdefault(phase.day, []).append(index)
    for day, members in sorted(by_day.items()):
        first, last = members[0], members[-1]
        end_event = phases[last].end
        solar = sum(_solar_energy_j(plans[i]) for i in members)
        drawn = sum(float(plans[i].energy_j[0] - plans[i].energy_j[-1]) + _solar_energy_j(plans[i]) for i in members)
        stop_charge = sum(float(plans[i + 1].energy_j[0] - plans[i].energy_j[-1]) for i in members[:-1])
        overnight = available = 0.0
        if end_event.kind not in ("finish", "deadline"):
            overnight = float(plans[last + 1].energy_j[0] - plans[last].energy_j[-1])
            available = float(link_charge(ctx, end_event, float(plans[last].time_s[-1]), float(plans[last].distance_m[-1])))
        where = {"finish": "finish", "deadline": "deadline", "night": "roadside"}.get(end_event.kind)
        if where is None:
            where = ctx.stops[end_event.stop].name
        start_s, end_s = float(plans[first].time_s[0]), float(plans[last].time_s[-1])
        days.append(
            {
                "day": _day_number(ctx, day),
                "start_time_s": start_s,
                "end_time_s": end_s,
                "start_clock": clock.iso(start_s),
                "end_clock": clock.iso(end_s),
                "start_distance_m": float(plans[first].distance_m[0]),
                "end_distance_m": float(plans[last].distance_m[-1]),
                "driving_time_s": sum(plans[i].total_time_s for i in members),
                "stopped_at": where,
                "start_energy_wh": float(plans[first].energy_j[0]) / J_PER_WH,
                "end_energy_wh": float(plans[last].energy_j[-1]) / J_PER_WH,
                "solar_driving_wh": solar / J_PER_WH,
                "stop_charge_wh": stop_charge / J_PER_WH,
                "overnight_charge_wh": overnight / J_PER_WH,
                "overnight_charge_available_wh": available / J_PER_WH,
                "energy_in_wh": (solar + stop_charge + overnight) / J_PER_WH,
                "energy_out_wh": drawn / J_PER_WH,
            }
        )
    return days, stops


def split_phases(plan: Plan) -> list[Plan]:
    """A race's plan cut back into its phases, at the events (a distance listed twice)."""
    cuts = list(np.flatnonzero(np.diff(plan.distance_m) == 0.0) + 1)
    edges = [0] + cuts + [plan.distance_m.size]
    parts = []
    for a, b in zip(edges[:-1], edges[1:]):
        cut = {}
        for item in dataclasses.fields(Plan):
            value = getattr(plan, item.name)
            if isinstance(value, np.ndarray) and value.shape == plan.distance_m.shape:
                cut[item.name] = value[a:b]
        part = Plan(**cut, capacity_j=plan.capacity_j)
        part.summary_extra["interleaved_midpoints"] = plan.summary_extra.get("interleaved_midpoints", False)
        parts.append(part)
    return parts
