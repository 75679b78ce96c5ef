"""Exchange rates: the arrival's sensitivity to the scenario's numbers, from IPOPT's
multipliers at the optimum (``summary.json``'s ``exchange_rates``), against central finite
differences of full re-solves of the changed scenario.

A rate is right only if the NLP's parameters enter every row they act on: a parameter
that is laid into a row as a number, a bound that moves with a parameter but is not
written through it (the battery's capacity, its initial charge), a link's parked charge
that does not scale with the array, or a wrong sign or objective scale, each makes the
rate disagree with the re-solves.  The re-solves are of the same mesh (a finite
difference across a mesh refinement measures the mesh, not the parameter), each with
its own NLP, built from the changed scenario's numbers as numbers (a re-solve by the
same built solver through ``p`` would share any fault of the plumbing: tried, the parked
charge left unscaled moved the WSC's array-efficiency rate and such re-solves together
to -163,133 s per unit, while re-solves built anew give -216,720), each followed by a
check of its plan.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planner.api import Race
from planner.cli import main
from planner.ocp.drive import SolverCache
from planner.ocp.parameters import scenario_value

from helpers import assert_consistent

ROUTES = Path(__file__).resolve().parents[1] / "routes"
#: The rates agree with central differences to this share (issue 16) [-].
RATE_TOLERANCE = 0.02
#: Finite-difference step, a share of each key's value [-]: ~1 s of arrival on the
#: hilly road, far outside IPOPT's tolerance (1e-8 of the objective), small enough that
#: the active set stays.
STEP_SHARE = 0.01
#: The keys of the acceptance test (the array's efficiency for a clear sky, its power for
#: a constant sun).
ACCEPTANCE_KEYS = ("car.mass_kg", "car.drag_area_m2", "car.mu1", "battery.capacity_wh", "car.aux_power_w")
#: The keys every summary has (INTERFACE.md "Race-day commands").
INTERFACE_KEYS = (
    "car.mass_kg", "car.drag_area_m2", "car.mu1", "car.mu2_s_per_m", "car.drive_efficiency", "car.aux_power_w",
    "battery.capacity_wh", "battery.initial_soc",
)


def central_differences(race: Race, keys, check, cache=None, **options) -> dict:
    """d(arrival)/d(key) [s per unit] by central differences of re-solves, each plan checked."""
    slopes = {}
    for key in keys:
        value = scenario_value(race.scenario, key)
        step = STEP_SHARE * abs(value)
        times = []
        for sign in (1.0, -1.0):
            changed = race.with_changes({key: value + sign * step})
            plan = changed.solve(solvers=cache, **options)
            check(changed, plan)
            times.append(plan.summary()["total_time_s"])
        slopes[key] = (times[0] - times[1]) / (2.0 * step)
    return slopes


def assert_rates_agree(rates: dict, slopes: dict) -> None:
    for key, slope in slopes.items():
        rate = rates[key]["seconds_per_unit"]
        print(f"{key:24s} rate {rate:14.6g}  differences {slope:14.6g}  ratio {rate / slope:.5f}")
    for key, slope in slopes.items():
        assert slope != 0.0, key
        assert rates[key]["seconds_per_unit"] == pytest.approx(slope, rel=RATE_TOLERANCE), key


def forward_check(race: Race, plan) -> None:
    assert plan.summary()["status"] == "optimal"
    assert_consistent(plan, race.scenario, race.route)


def test_flat_track_rates_match_fresh_re_solves():
    """Every rate of a constant-sun stretch that empties its battery against re-solves
    built from nothing (new scenario, new NLP, the default driver); also the rates' form:
    every interface key, per 1 % = per unit x value / 100."""
    race = Race.from_toml(ROUTES / "flat_track.toml")
    plan = race.solve()
    forward_check(race, plan)
    rates = plan.summary()["exchange_rates"]
    for key in INTERFACE_KEYS + ("solar.power_w",):
        rate = rates[key]
        assert set(rate) == {"seconds_per_unit", "seconds_per_percent"}, key
        assert rate["seconds_per_percent"] == pytest.approx(rate["seconds_per_unit"] * scenario_value(race.scenario, key) / 100.0)
    # its aux load is 0 and its battery starts full (no room for a central difference)
    keys = tuple(k for k in ACCEPTANCE_KEYS if k != "car.aux_power_w") + ("solar.power_w", "car.drive_efficiency", "car.mu2_s_per_m")
    slopes = central_differences(race, keys, forward_check)
    assert_rates_agree(rates, slopes)
    # signs a strategist knows: mass, drag and rolling cost time; battery and sun save it
    assert rates["car.mass_kg"]["seconds_per_unit"] > 0 and rates["battery.capacity_wh"]["seconds_per_unit"] < 0


def test_a_battery_that_never_binds_is_worth_exactly_nothing():
    """A battery far larger than the race needs: the rates of what acts only through it
    (capacity, initial charge, efficiency, aux, sun) are exactly 0 and the summary says
    so; re-solves with 10 % more or less capacity arrive at the same time."""
    race = Race.from_toml(ROUTES / "flat_track.toml").with_changes({"battery.capacity_wh": 100_000.0, "battery.initial_soc": 0.5})
    plan = race.solve()
    forward_check(race, plan)
    summary = plan.summary()
    rates = summary["exchange_rates"]
    for key in ("battery.capacity_wh", "battery.initial_soc", "car.drive_efficiency", "car.aux_power_w", "solar.power_w"):
        assert rates[key]["seconds_per_unit"] == 0.0, key
    assert any("never bind" in note for note in summary["exchange_rate_notes"])
    assert rates["car.mass_kg"]["seconds_per_unit"] > 0.0  # the car still has to accelerate
    times = [race.with_changes({"battery.capacity_wh": c}).solve().summary()["total_time_s"] for c in (90_000.0, 110_000.0)]
    assert times[0] == pytest.approx(summary["total_time_s"], rel=1e-9)
    assert times[1] == pytest.approx(summary["total_time_s"], rel=1e-9)


def test_a_built_solver_re_solves_another_parameter_value_as_a_fresh_build_does():
    """One built solver serves another value of a parameter (warm-started from the
    previous optimum on the same mesh): the same plan as a solver built anew for it.
    Catches a parameter laid into the built NLP as a number (the re-solve would keep the
    old value) and a warm start that stops short of the optimum."""
    race = Race.from_toml(ROUTES / "hilly_road.toml")
    cache = SolverCache()
    race.solve(solvers=cache, refine=False)
    heavier = race.with_changes({"car.mass_kg": 345.0, "battery.capacity_wh": 980.0})
    reused = heavier.solve(solvers=cache, refine=False)
    fresh = heavier.solve(refine=False)
    assert reused.summary()["attempts"][0].startswith("neighbouring plan")
    # both stop within IPOPT's tolerance (1e-8 of the scaled KKT error), from different
    # starts: measured 1.1e-8 of the arrival apart
    assert reused.summary()["total_time_s"] == pytest.approx(fresh.summary()["total_time_s"], rel=1e-7)
    assert reused.summary()["total_time_s"] > race.solve(refine=False).summary()["total_time_s"] + 1.0
    # node speeds alike but for the last (a free finish speed weighs little: 2.3e-4 m/s apart)
    assert np.max(np.abs(reused.speed_mps - fresh.speed_mps)) < 1e-3


@pytest.mark.slow
def test_hilly_road_rates_match_re_solves_on_its_mesh():
    """The hilly road (regeneration, a town's limit, a tight battery): the rates of its
    accepted plan against re-solves on that plan's mesh, each by its own NLP (warm-started
    from the neighbouring optimum)."""
    race = Race.from_toml(ROUTES / "hilly_road.toml")
    cache = SolverCache(rebuild=True)
    plan = race.solve(solvers=cache)
    forward_check(race, plan)
    keys = ACCEPTANCE_KEYS + ("solar.power_w", "battery.initial_soc")
    slopes = central_differences(race, keys, forward_check, cache, refine=False)
    assert_rates_agree(plan.summary()["exchange_rates"], slopes)


@pytest.mark.slow
def test_world_solar_challenge_rates_match_re_solves():
    """The WSC in days (clear sky, nine stops, nights charging): the rates, with the
    parked charge's share of the array's, against re-solves on a coarse mesh."""
    race = Race.from_toml(ROUTES / "wsc.toml").with_changes({"route.step_m": 20_000.0})
    cache = SolverCache(rebuild=True)

    def check(changed, plan):
        summary = plan.summary()
        assert summary["status"] == "optimal" and len(summary["stops"]) == 9
        # the planner's own re-simulation of the coarse mesh
        assert summary["resimulation"]["resimulation_time_error"] <= 5e-3
        assert summary["resimulation"]["resimulation_energy_error"] <= 5e-3

    plan = race.solve(solvers=cache, refine=False)
    check(race, plan)
    slopes = central_differences(race, ACCEPTANCE_KEYS + ("solar.array_efficiency",), check, cache, refine=False)
    assert_rates_agree(plan.summary()["exchange_rates"], slopes)


def test_rates_command_prints_the_table(capsys, tmp_path):
    """``planner rates`` prints one row per key with its value, seconds per unit and per
    1 %, the numbers of ``summary.json``; bad input is exit 2."""
    assert main(["rates", str(ROUTES / "flat_track.toml"), "--set", "car.mass_kg=300"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line.startswith(("car.", "battery.", "solar."))}
    for key in INTERFACE_KEYS + ("solar.power_w",):
        assert key in rows, key
    assert float(rows["car.mass_kg"][0]) == 300.0
    assert main(["solve", str(ROUTES / "flat_track.toml"), "--set", "car.mass_kg=300", "--out", str(tmp_path / "o"), "--no-plot", "--quiet"]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert float(rows["car.mass_kg"][1]) == pytest.approx(summary["exchange_rates"]["car.mass_kg"]["seconds_per_unit"], rel=1e-5)
    assert main(["rates", str(ROUTES / "flat_track.toml"), "--set", "car.mass_kg=-1"]) == 2


def test_a_race_for_distance_has_its_rates_in_metres():
    """A race for distance by a deadline (objective "distance"): the rates are of the
    distance, in metres per unit (its objective is minus the distance over the route
    length: a wrong sign or scale shows against the re-solves)."""
    from required_keys import with_required_keys
    from test_fixed_time import CAR, ONE_HOUR, START

    def race(mass_kg):
        return Race.from_dict(with_required_keys({
            "route": {"builtin": "flat_track", "step_m": 500.0, "loop": True},
            "car": dict(CAR, mass_kg=mass_kg),
            "battery": {"capacity_wh": 300.0, "initial_soc": 1.0, "min_soc": 0.0, "final_soc": 0.0},
            "solar": {"model": "constant", "power_w": 300.0},
            "environment": {"air_density_kg_m3": 1.2},
            "race": {"start": START, "end": ONE_HOUR, "objective": "distance", "initial_speed_kph": "free",
                     "final_speed_kph": "initial"},
        }))

    mass = CAR["mass_kg"]
    summaries = []
    for m in (mass, mass * (1 + STEP_SHARE), mass * (1 - STEP_SHARE)):
        summary = race(m).solve(refine=False).summary()
        assert summary["resimulation"]["resimulation_time_error"] <= 1e-3
        assert summary["resimulation"]["resimulation_energy_error"] <= 1e-3
        summaries.append(summary)
    rate = summaries[0]["exchange_rates"]["car.mass_kg"]
    assert set(rate) == {"metres_per_unit", "metres_per_percent"}
    slope = (summaries[1]["distance_m"] - summaries[2]["distance_m"]) / (2 * STEP_SHARE * mass)
    print(f"distance per kg: rate {rate['metres_per_unit']:.6g} m, differences {slope:.6g} m")
    assert slope < 0.0
    assert rate["metres_per_unit"] == pytest.approx(slope, rel=RATE_TOLERANCE)
