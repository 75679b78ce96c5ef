"""First guesses for the optimiser: feasible speed profiles that respect the car's limits.

The cheapest is a cruise at one speed, cut down by the speed limits and by what the motor
can accelerate and the brakes can stop (a forward-backward pass over distance, in
``v^2``), held up near fixed start and finish speeds by the ramps that join them, with
the cruise speed chosen by bisection so the battery just meets its budget.
The dynamic-programming plan (:mod:`planner.dp`) is the better, near-global guess where
it applies.
"""

from __future__ import annotations

import math

import numpy as np

from .problem import CREEP_SPEED, Boundary, Stretch, VehicleModel


def speed_envelope(model: VehicleModel, stretch: Stretch, boundary: Boundary) -> np.ndarray:
    """The fastest node speeds the car can hold: limits, motor and brakes [m s^-1].

    A forward pass accelerates at full force and power from the start (and wherever a
    limit rises), a backward pass brakes at full force into every limit drop and the
    finish speed.  A cruise at speed ``c`` within these limits is then simply
    ``min(c, envelope)``: accelerating from a speed needs the same force whatever the
    cruise it is heading for.

    Parameters
    ----------
    model : vehicle model
    stretch : route at the nodes
    boundary : boundary conditions (start and finish speeds)
    """
    s = stretch.distance_m
    v = np.asarray(stretch.speed_limit_mps, dtype=float).copy()
    if boundary.initial_speed_mps is not None:
        v[0] = min(boundary.initial_speed_mps, v[0])
    finish = _fixed_finish_speed(boundary)
    if finish is not None:
        v[-1] = min(finish, v[-1])
    ds = np.diff(s)
    mass = model.effective_mass
    brakes = model.full_braking_force
    grid, loads = _road_loads(model, stretch, float(np.max(v)))
    load = _road_load_table(grid, loads)
    # where the load outgrows the motor, the car slows towards the speed the motor holds
    # on that grade, never below it, however long the interval
    held = _held_speeds(model, grid, loads).tolist()
    # the passes are sequential: Python floats and lists are several times faster here
    v, ds = v.tolist(), ds.tolist()
    for k in range(len(ds)):
        reachable = v[k] ** 2 + 2.0 * ds[k] * (model.full_drive_force(v[k]) - load(k, v[k])) / mass
        v[k + 1] = min(v[k + 1], max(math.sqrt(max(reachable, CREEP_SPEED**2)), min(v[k], held[k])))
    first_free = 0 if boundary.initial_speed_mps is None else 1
    for k in range(len(ds) - 1, first_free - 1, -1):
        stoppable = v[k + 1] ** 2 + 2.0 * ds[k] * (brakes + load(k + 1, v[k + 1])) / mass
        v[k] = min(v[k], math.sqrt(max(stoppable, 0.0)))
    return np.asarray(v)


#: Speeds of the road-load table, from rest to the stretch's top speed [-].
LOAD_TABLE_SPEEDS = 64


def _road_loads(model: VehicleModel, stretch: Stretch, top_speed_mps: float):
    """The road load D + R + W_x [N] at every node over :data:`LOAD_TABLE_SPEEDS` speeds
    from rest to ``top_speed_mps`` [m s^-1]: (the speeds [m s^-1], the loads, one row per
    node [N])."""
    grid = np.linspace(0.0, max(top_speed_mps, 1.0), LOAD_TABLE_SPEEDS)
    loads = np.asarray(model.resisting_force(grid[None, :], stretch.grade_rad[:, None], stretch.distance_m[:, None]), dtype=float)
    return grid, loads * np.ones((stretch.distance_m.size, 1))


def _road_load_table(grid: np.ndarray, loads: np.ndarray):
    """Road load [N] at node ``k`` and speed ``v`` [m s^-1], interpolated in the table of
    :func:`_road_loads`, so that the node-by-node passes need no physics calls."""
    rows = loads.tolist()
    per_step = (grid.size - 1) / grid[-1]

    def load(k: int, v: float) -> float:
        # linear in the uniform speed grid, held at its ends (as np.interp)
        x = min(max(v * per_step, 0.0), grid.size - 1.0)
        i = min(int(x), grid.size - 2)
        row = rows[k]
        return row[i] + (x - i) * (row[i + 1] - row[i])

    return load


def _held_speeds(model: VehicleModel, grid: np.ndarray, loads: np.ndarray) -> np.ndarray:
    """Per node, the highest table speed up to which full drive force and power meet the
    load, the crossing interpolated (:func:`sustainable_speeds`) [m s^-1]."""
    net = model.full_drive_force(grid)[None, :] - loads
    short = net < 0.0
    first = np.where(short.any(axis=1), np.argmax(short, axis=1), grid.size)
    speeds = np.full(first.size, grid[-1])
    rows = np.flatnonzero((first > 0) & (first < grid.size))
    below, above = net[rows, first[rows] - 1], net[rows, first[rows]]
    speeds[rows] = grid[first[rows] - 1] + (grid[1] - grid[0]) * below / (below - above)
    speeds[first == 0] = 0.0
    return speeds


def sustainable_speeds(model: VehicleModel, stretch: Stretch, top_speed_mps: float) -> np.ndarray:
    """At each node, the highest speed up to which full drive force and power meet the
    road load on the node's grade (``top_speed_mps`` where they always do, 0 where they
    never do) [m s^-1]; between the table's speeds the crossing is interpolated."""
    return _held_speeds(model, *_road_loads(model, stretch, top_speed_mps))


def _fixed_finish_speed(boundary: Boundary):
    """The finish speed the stretch must reach [m s^-1], or None where it is free."""
    if isinstance(boundary.final_speed, float):
        return boundary.final_speed
    if boundary.final_speed == "initial" and boundary.initial_speed_mps is not None:
        return float(boundary.initial_speed_mps)
    return None


def boundary_ramps(model: VehicleModel, stretch: Stretch, boundary: Boundary) -> np.ndarray:
    """Least node speeds that join a slow cruise to fixed start and finish speeds [m s^-1].

    From a fixed start speed the car coasts down (the road load alone slows it, so its
    kinetic energy is spent on the road, not the brakes); into a fixed finish speed it
    must be going at least as fast as full motor force and power can bring up to it
    (a backward pass in ``v^2``).  Where neither applies the ramp is zero.

    Parameters
    ----------
    model : vehicle model
    stretch : route at the nodes
    boundary : boundary conditions (start and finish speeds)
    """
    s = stretch.distance_m
    ds = np.diff(s)
    mass = model.effective_mass
    finish = _fixed_finish_speed(boundary)
    known = [speed for speed in (boundary.initial_speed_mps, finish) if speed is not None]
    if not known:
        return np.zeros(s.size)
    # (a climb into the finish may need more than the finish speed: up to the limits)
    load = _road_load_table(*_road_loads(model, stretch, max(known + [float(np.max(stretch.speed_limit_mps))])))
    ramp = np.zeros(s.size)
    if boundary.initial_speed_mps is not None:
        ramp[0] = boundary.initial_speed_mps
        for k in range(s.size - 1):
            ramp[k + 1] = min(ramp[k], np.sqrt(max(ramp[k] ** 2 - 2.0 * ds[k] * load(k, ramp[k]) / mass, 0.0)))
            if ramp[k + 1] <= 0.0:
                break
    if finish is not None:
        rising = np.zeros(s.size)
        rising[-1] = finish
        for k in range(s.size - 2, -1, -1):
            gain = model.full_drive_force(rising[k + 1]) - load(k + 1, rising[k + 1])
            rising[k] = np.sqrt(max(rising[k + 1] ** 2 - 2.0 * ds[k] * gain / mass, 0.0))
            if rising[k] <= 0.0:
                break
        ramp = np.maximum(ramp, rising)
    return ramp


def limited_profile(envelope: np.ndarray, cruise_mps, boundary: Boundary, ramps: np.ndarray | None = None) -> np.ndarray:
    """Node speeds of a cruise at ``cruise_mps`` under the speed envelope [m s^-1].

    Parameters
    ----------
    envelope : :func:`speed_envelope` of the stretch [m s^-1]
    cruise_mps : wished speed, one or per node [m s^-1]
    boundary : boundary conditions: fixed start and finish speeds are kept, a free
        "initial" finish speed is matched to the start
    ramps : :func:`boundary_ramps`, the least speeds joining a cruise below the start or
        finish speed to it [m s^-1]
    """
    v = np.minimum(envelope, cruise_mps)
    if ramps is not None:
        v = np.minimum(envelope, np.maximum(v, ramps))
    v[1:-1] = np.maximum(v[1:-1], np.minimum(CREEP_SPEED, envelope[1:-1]))
    if boundary.initial_speed_mps is not None:
        v[0] = envelope[0]
    finish = _fixed_finish_speed(boundary)
    if finish is not None:
        v[-1] = envelope[-1]
    elif boundary.final_speed == "initial":
        v[0] = v[-1] = min(v[0], v[-1])
    return v


def node_controls(model: VehicleModel, stretch: Stretch, speed: np.ndarray, time: np.ndarray) -> dict:
    """Drive, regen and brake forces [N] at the nodes that produce a node speed profile.

    The net force of each interval follows the trapezoidal kinetic-energy balance; node
    forces are the mean of the adjoining intervals, split by sign.
    """
    car = model.car
    s = stretch.distance_m
    ds = np.diff(s)
    resisting = model.resisting_force(speed, stretch.grade_rad, s, time, stretch.heading_deg)
    interval = model.effective_mass * np.diff(speed**2) / (2.0 * ds) + 0.5 * (resisting[1:] + resisting[:-1])
    net = np.r_[interval[0], 0.5 * (interval[1:] + interval[:-1]), interval[-1]]
    drive = np.minimum(np.maximum(net, 0.0), model.full_drive_force(speed, creep_mps=1e-3))
    braking = np.maximum(-net, 0.0)
    regen = np.minimum(braking, model.regen_force_limit)
    brake = np.minimum(braking - regen, car.max_brake_force_n)
    return {"drive": drive, "regen": regen, "brake": brake}


def interval_controls(model: VehicleModel, stretch: Stretch, speed: np.ndarray, time: np.ndarray) -> dict:
    """Drive, regen and brake forces [N], one per interval, producing a node speed profile.

    Each interval's net force follows the trapezoidal kinetic-energy balance.
    """
    car = model.car
    s = stretch.distance_m
    resisting = model.resisting_force(speed, stretch.grade_rad, s, time, stretch.heading_deg)
    net = model.effective_mass * np.diff(speed**2) / (2.0 * np.diff(s)) + 0.5 * (resisting[1:] + resisting[:-1])
    drive = np.minimum(np.maximum(net, 0.0), model.full_drive_force(np.maximum(speed[1:], speed[:-1]), creep_mps=1e-3))
    braking = np.maximum(-net, 0.0)
    regen = np.minimum(braking, model.regen_force_limit)
    brake = np.minimum(braking - regen, car.max_brake_force_n)
    return {"drive": drive, "regen": regen, "brake": brake}
