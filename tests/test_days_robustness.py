"""Races in days that the robustness corpus (``benchmarks/robustness.py``) once failed,
each cut down to a short route and a coarse mesh.

Every plan is driven again by the tests' own re-integration (``tests/helpers.py``:
scipy, the route's own elevation, the battery's ceiling) phase by phase from its start
state, and must agree within 0.1 % in time and in energy.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.api import first_cruise
from planner.route import Route
from planner.scenario import scenario_from_dict
from planner.solver import SolveOptions, solve
from required_keys import with_required_keys
from test_multiday import phases_of, reintegrated_deviation

#: Race start and the day's window: one hour of driving a day [local time].
START = "2023-10-22T08:00:00+09:30"
WINDOW = ["08:00", "09:00"]


def tight_window_race():
    """10 km on the flat at up to 100 km/h with two stops of 20 and 33.6 minutes in a
    one-hour window: a cruise that never slows reaches the finish 24 s before the close,
    a car that brakes into each stop and launches again (300 N on 338 kg) cannot."""
    scenario = scenario_from_dict(
        with_required_keys(
            {
                "route": {"builtin": "flat_track", "step_m": 500.0},
                "car": {"max_drive_force_n": 300.0, "max_brake_force_n": 2000.0},
                "race": {
                    "start": START,
                    "driving_window": WINDOW,
                    "max_speed_kph": 100.0,
                    "initial_speed_kph": 0.0,
                    "final_speed_kph": 0.0,
                    "control_stops": [
                        {"distance_km": 3.0, "minutes": 20.0, "name": "A"},
                        {"distance_km": 6.5, "minutes": 33.6, "name": "B"},
                    ],
                },
            }
        )
    )
    route = Route.from_arrays([0.0, 10_000.0], [100.0, 100.0], name="flat 10 km")
    return scenario, route


def test_a_window_the_fastest_cruise_fills_to_the_second_still_plans():
    """Catches an ordering search that gives up when no plan keeps the fastest cruise's
    order of events: here that order serves both stops and finishes on day 0, which the
    launches and stops make impossible ("the constraints cannot all be met"), while a
    night before the finish (or at a stop) is a plan."""
    scenario, route = tight_window_race()
    cruise = first_cruise(scenario, route)
    assert [e.kind for e in cruise.ordering] == ["stop", "stop"], "the fastest cruise finishes on day 0"
    plan = solve(scenario, route, SolveOptions())
    summary = plan.summary()
    assert len(summary["days"]) >= 2, "no plan finishes on day 0"
    assert summary["orderings"][0]["arrival_time_s"] == np.inf
    assert [s["name"] for s in summary["stops"]] == ["A", "B"]
    for stop in summary["stops"]:
        if not stop["overnight"]:
            assert stop["departure_time_s"] - stop["arrival_time_s"] == pytest.approx(60.0 * next(
                c.minutes for c in scenario.race.control_stops if c.name == stop["name"]), abs=1e-6)
    assert np.max(plan.speed_mps) <= 100.0 / 3.6 + 1e-6
    assert np.max(plan.drive_force_n) <= 300.0 * (1 + 1e-6)
    for part in phases_of(plan):
        assert plan.speed_mps[part][0] == pytest.approx(0.0, abs=1e-6)
        assert plan.speed_mps[part][-1] == pytest.approx(0.0, abs=1e-6)
    time_error, energy_error = reintegrated_deviation(plan, scenario, route)
    assert time_error <= 1e-3 and energy_error <= 1e-3


# --------------------------------------------------------------------------------------
# A full battery launched from rest in strong sun
# --------------------------------------------------------------------------------------
def reflected_end_energy_j(ceiling_j, start_j, dt_s, rest_w, launched_w, steps=200_000):
    """The battery after ``dt_s`` under a power rising linearly in time from ``rest_w`` to
    ``launched_w`` [W], full at ``ceiling_j`` (what would overfill it is not taken), by
    small explicit steps [J]: the tests' own integration, not the planner's formula."""
    energy = start_j
    times = (np.arange(steps) + 0.5) / steps
    for power in rest_w + (launched_w - rest_w) * times:
        energy = min(energy - power * dt_s / steps, ceiling_j)
    return energy


@pytest.mark.parametrize("rest_w, launched_w", [(-1000.0, 2000.0), (-300.0, 5000.0), (200.0, 3000.0), (-500.0, -100.0)])
def test_the_launch_ceiling_is_the_reflected_battery_of_a_full_start(rest_w, launched_w):
    """Catches a wrong ceiling row for a launch from rest: from a full battery charged at
    rest the bound must be the battery that spills the sun until the drive draws more
    than it; from any start it must hold every battery the physics allows (a bound
    below one would cut feasible plans)."""
    from planner.ocp.transcriptions import launch_ceiling_j

    ceiling, dt = 18_000.0, 0.8
    bound = launch_ceiling_j(ceiling, dt, rest_w, launched_w)
    if rest_w < 0.0:
        assert bound == pytest.approx(reflected_end_energy_j(ceiling, ceiling, dt, rest_w, launched_w), abs=0.5)
    for start in np.linspace(ceiling - 3000.0, ceiling, 7):
        assert reflected_end_energy_j(ceiling, start, dt, rest_w, launched_w, steps=20_000) <= bound + 0.5


def full_battery_sun_race():
    """A 3 km flat race in days with a 5 Wh battery under a 1,000 W sun: it starts full,
    refills at its one stop (charging while parked) and launches from rest twice."""
    scenario = scenario_from_dict(
        with_required_keys(
            {
                "route": {"builtin": "flat_track", "step_m": 300.0},
                "car": {"mass_kg": 300.0, "max_drive_force_n": 1000.0, "drive_efficiency": 0.85},
                "battery": {"capacity_wh": 5.0, "initial_soc": 1.0, "min_soc": 0.1, "final_soc": 0.1},
                "solar": {"model": "constant", "power_w": 1000.0},
                "race": {
                    "start": START,
                    "driving_window": ["08:00", "17:00"],
                    "max_speed_kph": 90.0,
                    "initial_speed_kph": 0.0,
                    "final_speed_kph": 0.0,
                    "charge_while_stopped": True,
                    "control_stops": [{"distance_km": 1.5, "minutes": 20.0, "name": "A"}],
                },
            }
        )
    )
    return scenario, Route.from_arrays([0.0, 3000.0], [100.0, 100.0], name="flat 3 km")


def test_a_full_battery_launched_in_strong_sun_keeps_its_books():
    """Catches the battery row and the plan's given-back charge crediting, at a launch
    from rest with a full battery, the sun the battery spills before the drive draws more
    than it: the same charge however fine the mesh (the corpus's 5 Wh races stayed 0.4 %
    off in energy through every refinement and were refused)."""
    scenario, route = full_battery_sun_race()
    plan = solve(scenario, route, SolveOptions())
    assert [s["name"] for s in plan.summary()["stops"]] == ["A"]
    capacity = scenario.battery.capacity_j
    assert np.max(plan.energy_j) <= capacity * (1 + 1e-9)
    assert np.min(plan.energy_j) >= scenario.battery.min_soc * capacity - 1e-6 * capacity
    for part in phases_of(plan):
        assert plan.energy_j[part][0] == pytest.approx(capacity, rel=1e-6), "each launch starts full"
    time_error, energy_error = reintegrated_deviation(plan, scenario, route)
    assert time_error <= 1e-3 and energy_error <= 1e-3


# --------------------------------------------------------------------------------------
# Gravity where a day's end moves the nodes
# --------------------------------------------------------------------------------------
def test_a_movable_phase_climbs_the_route_the_check_drives():
    """Catches the movable phases' gravity taken from an elevation B-spline: it rounds
    every grade change of the route (here up to 1.9 m off the route's polyline between
    400 m points), so a plan that coasts through them is charged nothing where the route
    climbs more and drives where it climbs less, an energy error no refinement removes
    (the corpus's 133 Wh race in days on hills stayed 0.9 % off with the spline alone,
    and case 44 0.14-0.26 % with the guess's nodes moved by the spline's change).  At the
    guessed nodes the interval grades must be the route's own, and moved, the route's
    own wherever the nodes stay on their segments."""
    import casadi as ca

    from planner import physics
    from planner.ocp.phases import RouteSplines

    s = np.arange(0.0, 8001.0, 400.0)
    route = Route.from_arrays(s, 500.0 + 20.0 * np.sin(2 * np.pi * s / 3000.0), name="kinked hills")
    splines = RouteSplines(route, with_heading=False)
    nodes = np.linspace(130.0, 7870.0, 120)
    row = ca.DM(nodes).T
    own = physics.climb_angle(route.mean_grade_between(nodes[:-1], nodes[1:]))
    laid = np.asarray(splines.interval_grade_rad(row, nodes), dtype=float).ravel()
    assert np.max(np.abs(laid - own)) < 1e-9
    # moved by some metres (a day's end the solve shifts), the grades stay the route's own
    # wherever neither node crosses one of the route's points; across one they are off by
    # at most the grade change there times the move over the interval
    shift = 20.0
    moved = np.sin(np.asarray(splines.interval_grade_rad(ca.DM(nodes + shift).T, nodes), dtype=float).ravel())
    truth = route.mean_grade_between(nodes[:-1] + shift, nodes[1:] + shift)
    crosses = np.floor((nodes + shift) / 400.0) != np.floor(nodes / 400.0)
    kept = ~(crosses[:-1] | crosses[1:])
    assert kept.sum() > 0.8 * kept.size and (~kept).any(), "the move must keep most intervals and cross some"
    assert np.max(np.abs(moved - truth)[kept]) < 1e-9
    grade_change = np.max(np.abs(np.diff(np.diff(route.elevation_m) / 400.0)))
    assert np.max(np.abs(moved - truth)) <= grade_change * shift / np.min(np.diff(nodes)) + 1e-12


def test_a_squeezed_interval_of_a_movable_phase_has_a_finite_grade():
    """A movable phase's interval grades take the route's own elevation at the guessed
    nodes, moved along the route's segment there.  At IPOPT's trial points an interval can be far
    shorter than that correction (seen: robustness case 231, whose first ordering ended at
    iteration 0 on "invalid number", arcsin of a rise per distance above 1).  At the guess
    the grade is the route's own; squeezed to 0.3 m, it stays a number, at most
    ``MAX_CLIMB`` in sine.  Catches: a NaN in the NLP where a movable end moves."""
    import casadi as ca

    from planner import physics
    from planner.ocp.phases import MAX_CLIMB, RouteSplines

    route = Route.from_arrays([0.0, 300.0, 600.0, 900.0, 1200.0], [0.0, 30.0, 0.0, 30.0, 0.0], name="zigzag")
    splines = RouteSplines(route, with_heading=False)
    guess = np.array([150.0, 250.0, 310.0])
    nodes = ca.MX.sym("s", 1, 3)
    grades = ca.Function("grades", [nodes], [splines.interval_grade_rad(nodes, guess)])
    at_guess = np.asarray(grades(guess.reshape(1, 3))).ravel()
    own = np.diff(route.elevation_at(guess)) / np.diff(guess)
    assert np.allclose(np.sin(at_guess), own, atol=1e-9)
    # the third node carried back across the crest at 300 m on its own segment's slope
    squeezed = np.asarray(grades(np.array([[150.0, 279.7, 280.0]]))).ravel()
    assert np.all(np.isfinite(squeezed)) and np.max(np.abs(np.sin(squeezed))) <= MAX_CLIMB + 1e-12
    assert abs(np.sin(squeezed[1])) == pytest.approx(MAX_CLIMB), "the squeeze must reach the clamp, or the test tests nothing"
    assert physics.climb_angle(0.5) == pytest.approx(np.arcsin(0.5))


# --------------------------------------------------------------------------------------
# A first mesh too coarse for the terrain
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_race_whose_first_mesh_finds_no_plan_plans_on_half_the_step():
    """Catches a race given up when its first mesh leaves IPOPT no feasible point: the
    robustness benchmark's case 348 of seed 1 (79 km of hills 1.9 km long on a 1,585 m
    step, seven stops, a battery at 1.77 times the need) ended after one solve in "the
    constraints cannot all be met" from the fastest cruise and from the cautious one.  On
    half the step (or a quarter) it plans, and each phase driven forward with its held forces (scipy,
    the route's own elevation) arrives on time with its battery."""
    from test_robustness import assert_driven_forward_in_days, generator

    case = generator.corpus_case(1, 348, 5.0, 100.0, label="seed 1 case 348")
    assert case.multiday and case.step_m > 1500.0, "the benchmark's generator no longer draws this race"
    scenario, route = case.scenario(), case.route()
    plan = solve(scenario, route, SolveOptions(quiet=True))
    coarser = plan.summary_extra["coarser_first_meshes"]
    # which finer step IPOPT first succeeds on varies with the evaluation path (compiled
    # or interpreted): half the step, or a quarter
    steps = [c["step_m"] for c in coarser]
    assert steps[0] == pytest.approx(case.step_m) and np.allclose(np.diff(steps), -0.5 * np.asarray(steps[:-1]))
    assert_driven_forward_in_days(plan, scenario, route)


def test_a_movable_phases_node_keeps_the_lowest_limit_within_its_reach():
    """By hand: limits 80 km/h to 1,000 m and 50 km/h after it.  A node 50 m short of the
    change, free to move 75 m with its day's end, keeps 50 km/h; one 200 m short with a
    reach of 100 m keeps 80; the nodes' own limits are unchanged without a reach.
    Catches the limits of a movable phase laid at its guessed nodes only (corpus case
    323: a node carried 41 m across a drop from 77 to 50 km/h planned 27 km/h above the
    limit, refused after 15 meshes)."""
    from planner.api import SolveOptions, race_context

    s = np.arange(0.0, 2001.0, 100.0)
    route = Route.from_arrays(s, np.zeros_like(s), speed_limit_kph=np.where(s < 1000.0, 80.0, 50.0), name="limit drop")
    scenario = scenario_from_dict(with_required_keys({"route": {"builtin": "flat_track"}, "race": {"max_speed_kph": 120.0}}))
    ctx = race_context(scenario, route, SolveOptions(), 86400.0)
    nodes = np.array([800.0, 950.0, 1100.0])
    assert np.allclose(ctx.speed_limits(nodes) * 3.6, [80.0, 80.0, 50.0])
    assert np.allclose(ctx.speed_limits(nodes, np.array([100.0, 75.0, 75.0])) * 3.6, [80.0, 50.0, 50.0])
