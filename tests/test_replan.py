"""Re-planning the rest of a race from where the car is (``planner replan``, ``Race.replan``).

The acceptance test is the principle of optimality: the rest of an optimal plan is
optimal, so a re-plan from a point of an optimal plan, with that plan's state there
(distance, battery as SOC, clock, speed), must arrive when the plan does, within 0.05 %
of the remaining time.  It would catch a re-plan that loses or double-counts the charge
of a stop being served, restarts the race clock (the window or the sun read at the wrong
time), reads the route, the stops or the sun from the wrong distance, or serves a stop's
minutes outside the window.  Every re-plan is driven forward independently
(``tests/helpers.py``'s ``drive_forward``, phase by phase, on the whole route) and its
events are checked against the rules with this file's own arithmetic.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pytest

from helpers import CONSISTENCY_TOLERANCE, SPEED_TOLERANCE, WORK_TOLERANCE, drive_forward, node_speed_caps
from planner import Race
from planner.cli import main
from planner.ocp.phases import RaceClock
from planner.replan import NODE_MERGE_M, serve
from planner.route import Route

HILLY = Path(__file__).resolve().parents[1] / "routes" / "hilly_road.toml"
START = "2024-05-01T09:00:00+02:00"
#: The principle of optimality's tolerance on the remaining time [-].
OPTIMALITY_TOLERANCE = 5e-4
#: Constant sun of the test races (hilly_road.toml's) [W].
SUN_W = 800.0


def clock_at(race, time_s: float) -> dt.datetime:
    return race.scenario.race.start + dt.timedelta(seconds=float(time_s))


def phase_slices(plan) -> list[slice]:
    """The plan's phases: an event appears twice (arrival, departure) at one distance."""
    cuts = np.flatnonzero(np.diff(plan.distance_m) == 0.0) + 1
    edges = np.r_[0, cuts, plan.distance_m.size]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


def forward_check(plan, race) -> None:
    """Each phase of a (re-)plan driven forward on the whole route from its own start state
    (scipy, independent of the planner): its time and battery agree with the plan's; the
    plan keeps the speed limits and the battery floor."""
    scenario, route = race.scenario, race.route
    for part in phase_slices(plan):
        piece = _Piece(plan, part)
        run = drive_forward(piece, scenario, route, initial_energy_j=float(piece.energy_j[0]))
        planned = float(piece.time_s[-1] - piece.time_s[0])
        assert abs(run.total_time_s - planned) <= CONSISTENCY_TOLERANCE * planned
        assert abs(run.final_energy_j - piece.energy_j[-1]) <= CONSISTENCY_TOLERANCE * max(run.throughput_j, 1.0)
        assert run.work_error <= WORK_TOLERANCE
    caps = node_speed_caps(route, plan.distance_m, scenario.race.max_speed_kph)
    assert np.all(plan.speed_mps <= caps + SPEED_TOLERANCE)
    assert np.min(plan.soc) >= scenario.battery.min_soc - 1e-6
    assert plan.soc[-1] >= scenario.battery.final_soc - 1e-6


class _Piece:
    """One phase of a plan, with the arrays the forward check reads."""

    NAMES = ("distance_m", "speed_mps", "time_s", "energy_j", "drive_force_n", "regen_force_n", "brake_force_n")

    def __init__(self, plan, part):
        for name in self.NAMES:
            setattr(self, name, np.asarray(getattr(plan, name))[part])
        self.node_wheel_force_n = None if plan.node_wheel_force_n is None else plan.node_wheel_force_n[part]


def assert_same_arrival(plan, replan, from_time_s: float) -> float:
    remaining = float(plan.time_s[-1]) - from_time_s
    deviation = (float(replan.time_s[-1]) - float(plan.time_s[-1])) / remaining
    print(f"\nre-plan from t = {from_time_s:.0f} s: arrival {replan.time_s[-1]:.2f} s against {plan.time_s[-1]:.2f} s ({deviation:.2e})")
    assert abs(deviation) <= OPTIMALITY_TOLERANCE
    return deviation


# ---- one stretch -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def hilly():
    # the scenario's own 250 m step: at 500 m the forward check's work error exceeds its tolerance
    race = Race.from_toml(HILLY, {"race.start": START})
    return race, race.solve()


@pytest.mark.parametrize("share", [0.3, 0.6])
def test_replan_one_stretch_keeps_the_optimal_arrival(hilly, share):
    """The hilly road re-planned from 30 % and 60 % of the optimal plan's nodes, with the
    plan's distance, SOC, clock and speed there: the same arrival; the rest starts at that
    state, distances on the whole route."""
    race, plan = hilly
    k = int(share * plan.distance_m.size)
    rest = race.replan(plan.distance_m[k] / 1000.0, plan.soc[k], clock_at(race, plan.time_s[k]), speed_kph=plan.speed_mps[k] * 3.6)
    assert rest.distance_m[0] == pytest.approx(plan.distance_m[k], abs=1e-6)
    assert rest.distance_m[-1] == pytest.approx(race.route.length_m)
    assert rest.time_s[0] == pytest.approx(plan.time_s[k], abs=1e-6)
    assert rest.speed_mps[0] == pytest.approx(plan.speed_mps[k], abs=1e-6)
    assert rest.soc[0] == pytest.approx(plan.soc[k], abs=1e-9)
    assert_same_arrival(plan, rest, float(plan.time_s[k]))
    forward_check(rest, race)
    summary = rest.summary()
    assert summary["remaining_time_s"] == pytest.approx(rest.time_s[-1] - plan.time_s[k])


def test_replan_warm_start_from_a_plan_folder(hilly, tmp_path):
    """Warm-started from the plan's folder: the same arrival, and the first start tried is
    the previous plan (catches a ``--from`` read but not used)."""
    race, plan = hilly
    plan.write(tmp_path / "plan", plot=False)
    k = int(0.5 * plan.distance_m.size)
    rest = race.replan(plan.distance_m[k] / 1000.0, plan.soc[k], clock_at(race, plan.time_s[k]), speed_kph=plan.speed_mps[k] * 3.6, previous=tmp_path / "plan")
    assert rest.summary()["attempts"][0].startswith("previous plan start")
    assert rest.summary()["replan"]["warm_start"] is True
    assert_same_arrival(plan, rest, float(plan.time_s[k]))
    forward_check(rest, race)


# ---- races in days -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_days():
    """A 40 km road raced in 20-minute windows with a 5-minute stop at km 10: two days, a
    stop and a night, under a constant sun (which also charges while parked)."""
    changes = {
        "race.start": START,
        "route.step_m": 1000,
        "battery.capacity_wh": 600,
        "race.driving_window": ["09:00", "09:20"],
        "race.control_stops": [{"distance_km": 10, "minutes": 5, "name": "Town"}],
    }
    base = Race.from_toml(HILLY, changes)
    race = Race(base.scenario, Route.from_arrays([0.0, 40_000.0], [100.0, 100.0], name="flat 40 km"))
    plan = race.solve()
    assert len(plan.days) == 2 and len(plan.stops) == 1
    assert {"days.png", "profile.png", "sheet.csv"} <= set(plan.output_files(plot=True))
    return race, plan


@pytest.mark.slow
def test_replan_in_days_keeps_the_optimal_arrival(two_days):
    """From the first day's driving, half-way through the stop (the minutes served given),
    the second day's driving, and at the roadside overnight: the same arrival.  The stop
    served half: the car leaves at the plan's departure with the plan's energy there."""
    race, plan = two_days
    n = plan.distance_m.size
    stop = plan.stops[0]
    capacity = plan.capacity_j
    for k in (n // 6, int(0.8 * n)):
        rest = race.replan(plan.distance_m[k] / 1000.0, plan.soc[k], clock_at(race, plan.time_s[k]), speed_kph=plan.speed_mps[k] * 3.6)
        assert_same_arrival(plan, rest, float(plan.time_s[k]))
        forward_check(rest, race)
    # half-way through the stop: the charge of the served half added by hand (constant sun)
    arrival = int(np.flatnonzero(np.isclose(plan.distance_m, stop.distance_m))[0])
    half = 0.5 * (stop.arrival_time_s + stop.departure_time_s)
    energy = min(plan.energy_j[arrival] + SUN_W * (half - stop.arrival_time_s), capacity)
    rest = race.replan(stop.distance_m / 1000.0, energy / capacity, clock_at(race, half), served_minutes=(half - stop.arrival_time_s) / 60.0)
    assert rest.time_s[0] == pytest.approx(stop.departure_time_s, abs=1e-3)
    assert rest.energy_j[0] == pytest.approx(plan.energy_j[arrival + 1], rel=1e-9)
    assert_same_arrival(plan, rest, half)
    forward_check(rest, race)
    # three hours into the night at the day's end: waits for the morning's window, charging
    night = plan.days[0]
    end = int(np.flatnonzero(np.isclose(plan.distance_m, night.end_distance_m))[0])
    energy = min(plan.energy_j[end] + SUN_W * 3 * 3600.0, capacity)
    rest = race.replan(night.end_distance_m / 1000.0, energy / capacity, clock_at(race, night.end_time_s + 3 * 3600.0))
    assert rest.time_s[0] == pytest.approx(plan.days[1].start_time_s, abs=1e-6)
    assert rest.speed_mps[0] == 0.0
    assert_same_arrival(plan, rest, night.end_time_s + 3 * 3600.0)
    forward_check(rest, race)


def test_a_stop_is_served_inside_the_driving_windows():
    """The rest of a stop's minutes count only while the window is open (the rule of a
    stop reached in a day's last minutes), and a car outside the window waits for it:
    checked against clock arithmetic written out here."""
    clock = RaceClock(dt.datetime.fromisoformat("2023-10-22T08:30:00+09:30"), (8 * 3600.0, 17 * 3600.0))
    at = lambda hours: (hours - 8.5) * 3600.0  # the race started at 08:30
    assert serve(clock, at(10.0), 1800.0) == pytest.approx(at(10.5))  # inside the day
    assert serve(clock, at(16.75), 1800.0) == pytest.approx(at(24 + 8.25))  # 15 min today, 15 tomorrow
    assert serve(clock, at(19.0), 0.0) == pytest.approx(at(24 + 8.0))  # night: the next opening
    assert serve(clock, at(19.0), 600.0) == pytest.approx(at(24 + 8 + 1 / 6))
    assert serve(clock, at(10.0), 0.0) == pytest.approx(at(10.0))
    free = RaceClock(clock.start, None)
    assert serve(free, 100.0, 600.0) == pytest.approx(700.0)


# ---- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "arguments, words",
    [
        (["--at-km", "70", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00"], "--at-km 70"),
        (["--at-km", "30", "--soc", "1.5", "--clock", "2024-05-01T09:20:00+02:00"], "--soc 1.5"),
        (["--at-km", "30", "--soc", "0.01", "--clock", "2024-05-01T09:20:00+02:00"], "--soc 0.01"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T08:20:00+02:00"], "before race.start"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "noon"], "not an ISO 8601 time"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00", "--from", "EMPTY"], "no profile.csv"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00", "--speed-kph", "nan"], "--speed-kph nan is not a speed"),
        # hilly_road.toml caps the race at 100 km/h: a plan cannot start above the limit it keeps
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00", "--speed-kph", "140"], "above the speed limit at km 30"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00", "--served-min", "-3"], "--served-min -3"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00", "--served-min", "5"], "not at a control stop"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00", "--from", "GARBLED"], "line 3: distance_m 'abc' is not a number"),
        (["--at-km", "30", "--soc", "0.5", "--clock", "2024-05-01T09:20:00+02:00", "--from", "ONE_ROW"], "fewer than two rows"),
    ],
)
def test_replan_bad_input_is_exit_2_with_one_sentence(arguments, words, tmp_path, capsys):
    """Each bad state or previous plan is refused before any solve: exit 2, one line naming
    the argument (or the file and line).  Catches: a traceback, a speed above the limit or a
    wait at no stop silently dropped, a garbled previous plan read as a plan."""
    previous = {"EMPTY": "", "GARBLED": "distance_m,speed_mps,time_s\n0,1,0\nabc,2,3\n", "ONE_ROW": "distance_m,speed_mps,time_s\n0,1,0\n"}
    for name, text in previous.items():
        if name in arguments and text:
            (tmp_path / "profile.csv").write_text(text)
    arguments = [str(tmp_path) if a in previous else a for a in arguments]
    code = main(["replan", str(HILLY), "--set", f"race.start={START}", *arguments, "--out", str(tmp_path / "out")])
    error = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(error) == 1 and words in error[0] and "Traceback" not in error[0]
    assert not (tmp_path / "out" / "profile.csv").exists()


# ---- warm-started from a previous plan -------------------------------------------------------
def _warm_facts(rest):
    replanned = rest.summary()["replan"]
    return replanned["warm_start"], replanned["previous_layout"]


@pytest.mark.slow
def test_warm_replan_in_days_keeps_the_optimal_arrival(two_days):
    """Warm-started from the plan itself (its mesh, its stops and nights still ahead, its
    own values): from the first day's driving, half-way through the stop and from the
    second day, the same arrival as the plan within 0.05 % of the remaining time, on the
    plan's own nodes from the car's place on (split further where the rest's check asks).  Catches a warm start that drops or shifts
    an event still ahead (a stop on the wrong day, a night at the wrong distance), lays
    the rest on nodes other than the plan's, or hands back a plan the optimum would move."""
    race, plan = two_days
    n = plan.distance_m.size
    stop = plan.stops[0]
    capacity = plan.capacity_j
    for k in (n // 6, int(0.8 * n)):
        rest = race.replan(plan.distance_m[k] / 1000.0, plan.soc[k], clock_at(race, plan.time_s[k]), speed_kph=plan.speed_mps[k] * 3.6, previous=plan)
        assert _warm_facts(rest) == (True, "used")
        # the plan's nodes from the car's place on (the check may split some further; a
        # day's end solved again moves its phase's nodes by up to 11 mm, IPOPT's
        # tolerance on its clock; a node off the plan's mesh is half an interval, at
        # least 0.5 m, away); the layout drops a node closer than NODE_MERGE_M to an event
        nodes, planned = np.unique(rest.distance_m), np.unique(plan.distance_m[k:])
        kept = planned[np.r_[True, np.diff(planned) >= NODE_MERGE_M]]
        assert np.all(np.min(np.abs(kept[:, None] - nodes[None, :]), axis=1) <= 0.1)
        assert_same_arrival(plan, rest, float(plan.time_s[k]))
        forward_check(rest, race)
    arrival = int(np.flatnonzero(np.isclose(plan.distance_m, stop.distance_m))[0])
    half = 0.5 * (stop.arrival_time_s + stop.departure_time_s)
    energy = min(plan.energy_j[arrival] + SUN_W * (half - stop.arrival_time_s), capacity)
    rest = race.replan(stop.distance_m / 1000.0, energy / capacity, clock_at(race, half), served_minutes=(half - stop.arrival_time_s) / 60.0, previous=plan)
    assert _warm_facts(rest) == (True, "used")
    assert rest.time_s[0] == pytest.approx(stop.departure_time_s, abs=1e-3)
    assert_same_arrival(plan, rest, half)
    forward_check(rest, race)


def test_warm_replan_on_the_plan_starts_at_its_multipliers(two_days):
    """From the plan's own state the rest's optimum is the plan's, and so are its
    multipliers, the price of each row in seconds of arrival per unit: the rest's own,
    from an NLP scaled otherwise (its objective is the rest's driving time over its own
    scale), match the plan's read at the same places within 1e-3 of their size (the
    motion rows, the stops' clocks, the speed and clock bounds inside each phase), and the
    re-plan says it started from them.  A car off the plan (5 points short) starts from
    the values alone.  Catches multipliers carried in the raw units of the NLP that made
    them (a factor of the two objective scales, 1.2 here), a sign turned, rows read from
    the wrong phase or interval, or prices of a state the car is not in handed to IPOPT.
    (The battery rows and force bounds are left out: the rest prices spilled sun and
    overlapping forces per its own length and driving time, 1.5 to 2 % apart, and guesses
    its spill zone anew.)"""
    race, plan = two_days
    k = plan.distance_m.size // 6
    at = dict(at_km=plan.distance_m[k] / 1000.0, clock=clock_at(race, plan.time_s[k]), speed_kph=plan.speed_mps[k] * 3.6, previous=plan)
    rest = race.replan(soc=plan.soc[k], **at)
    assert rest.summary()["replan"]["warm_multipliers"] is True
    assert_same_arrival(plan, rest, float(plan.time_s[k]))
    forward_check(rest, race)
    compared = 0
    for nodes, groups in rest.multipliers.phases:
        places = nodes + rest.multipliers.offset_m
        for kind in ("motion", "link_time", "speed", "time"):
            if kind not in groups:
                continue
            size = groups[kind][1].size
            own, read = (m.read(kind, places, size) for m in (rest.multipliers, plan.multipliers))
            assert read is not None, kind
            if kind in ("speed", "time"):
                # a phase's end nodes are fixed or linked: point prices, not the bounds'
                # densities; and the node beside an end may not be the plan's (the layout
                # drops a plan node within NODE_MERGE_M of an event, whose clock bound binds)
                own, read = own[2:-2], read[2:-2]
            # (plus 1e-5: inactive bounds keep the barrier's remainder, 1e-7 here, which no solve fixes)
            assert np.max(np.abs(own - read)) <= 1e-3 * float(np.max(np.abs(own))) + 1e-5, kind
            compared += 1
    assert compared >= 8
    alone = race.replan(soc=plan.soc[k], **dict(at, previous=(plan.profile_columns(), plan.summary())))
    assert alone.summary()["replan"]["warm_multipliers"] is False  # a plan's columns hold no multipliers
    off = race.replan(soc=plan.soc[k] - 0.05, **at)
    assert off.summary()["replan"]["warm_multipliers"] is False
    forward_check(off, race)


@pytest.mark.slow
def test_perturbed_warm_replan_arrives_as_the_cold_one(two_days, tmp_path):
    """From the first day's driving with the battery 5 points lower and the clock two
    minutes later than planned: the re-plan warm-started from the plan (in the process
    and from its folder) arrives when the cold re-plan does, within 0.5 % of the
    remaining driving time (the two solve on different meshes), while the stale plan
    arrives two minutes earlier than both.  Catches a warm path that returns the
    previous plan (or its guess) instead of the optimum from the car's actual state."""
    race, plan = two_days
    plan.write(tmp_path / "plan", plot=False)
    k = plan.distance_m.size // 5
    at = dict(
        at_km=plan.distance_m[k] / 1000.0, soc=plan.soc[k] - 0.05, clock=clock_at(race, plan.time_s[k] + 120.0), speed_kph=plan.speed_mps[k] * 3.6
    )
    cold = race.replan(**at)
    forward_check(cold, race)
    tolerance = 5e-3 * cold.summary()["driving_time_s"]
    for previous in (plan, tmp_path / "plan"):
        warm = race.replan(**at, previous=previous)
        assert _warm_facts(warm)[0] is True
        forward_check(warm, race)
        print(f"\nperturbed: warm {warm.time_s[-1]:.2f} s, cold {cold.time_s[-1]:.2f} s, plan {plan.time_s[-1]:.2f} s, tolerance {tolerance:.2f} s")
        assert abs(float(warm.time_s[-1]) - float(cold.time_s[-1])) <= tolerance
        assert warm.soc[0] == pytest.approx(at["soc"], abs=1e-9)
        assert float(warm.time_s[-1]) - float(plan.time_s[-1]) > max(60.0, 2.0 * tolerance)


def test_warm_replan_without_a_summary_lays_its_own_mesh(two_days, tmp_path):
    """A previous plan's folder without summary.json (its events unknown): the re-plan
    still starts from its speeds but lays its own mesh and ordering, and says so; the
    rest of the race keeps the plan's arrival.  Catches a layout guessed from the
    profile alone (a stop or night missed)."""
    race, plan = two_days
    plan.write(tmp_path / "plan", plot=False)
    (tmp_path / "plan" / "summary.json").unlink()
    k = int(0.8 * plan.distance_m.size)
    rest = race.replan(plan.distance_m[k] / 1000.0, plan.soc[k], clock_at(race, plan.time_s[k]), speed_kph=plan.speed_mps[k] * 3.6, previous=tmp_path / "plan")
    assert _warm_facts(rest) == (True, "none")
    assert_same_arrival(plan, rest, float(plan.time_s[k]))
    forward_check(rest, race)


@pytest.mark.slow
def test_warm_replan_a_day_late_lays_its_own_ordering(two_days):
    """A car whose clock is past the day's window (it waits for the next morning): the
    previous plan's stop and night fall on the day before, so its layout is refused (not
    laid a day off, where the solve cannot meet the clock) and the rest, laid by the
    driver, arrives as the cold re-plan does within 0.05 % of the remaining time."""
    race, plan = two_days
    k = 20
    at = dict(at_km=plan.distance_m[k] / 1000.0, soc=plan.soc[k], clock=clock_at(race, plan.time_s[k] + 1500.0))
    cold = race.replan(**at)
    warm = race.replan(**at, previous=plan)
    assert _warm_facts(warm)[1].startswith("not used: its events do not fit")
    remaining = float(cold.time_s[-1]) - float(plan.time_s[k] + 1500.0)
    assert abs(float(warm.time_s[-1]) - float(cold.time_s[-1])) <= OPTIMALITY_TOLERANCE * remaining
    forward_check(cold, race)
    forward_check(warm, race)
