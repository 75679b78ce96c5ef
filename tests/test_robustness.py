"""Bad input, infeasible races and solver failures: every run ends in a plan or a clear sentence.

1. A corpus of random small races (the generator of ``benchmarks/robustness.py``: roads of
   2 to 30 km with hills and speed-limit steps, cars weak to strong, constant sun of 0 to
   1500 W, batteries from comfortable to hopeless, regeneration on or off, standing, flying
   or free starts): each case ends in a plan that :func:`helpers.assert_consistent` accepts,
   or in an :class:`~planner.errors.InfeasibleError` whose message is one sentence; an
   infeasible race whose grades the motor can climb is short of energy, and says by how
   much (``shortfall_wh > 0``).  A :class:`~planner.errors.SolverFailure` fails the test
   unless the case is named in ``ALLOWED_FAILURES`` with its reason; plans that are known
   to miss the forward check are named too (strict xfail).  Two races in days from the
   same generator are checked phase by phase.
2. The command line on bad scenarios (exit 2, one line on standard error naming the key or
   the file and line, no traceback), on an infeasible race (exit 1, no ``profile.csv``) and
   on a failing run into a folder holding an earlier plan (left byte for byte as it was).
3. Regression tests of the failure classes the benchmark found and that are fixed (a lap
   from a standing start, a Hermite-Simpson finish at rest, energy-limited gentle hills,
   crawling up 7 % climbs); each states what a race strategist expects and what was wrong.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from types import SimpleNamespace

from helpers import CONSISTENCY_TOLERANCE, J_PER_WH, WORK_TOLERANCE, assert_consistent, drive_forward, make_scenario
from planner import physics
from planner.errors import InfeasibleError, SolverFailure
from planner.ocp.drive import refinement_stalls
from planner.route import Route
from planner.solver import SolveOptions, solve

ROOT = Path(__file__).resolve().parents[1]
#: Seed of the corpus (each case draws from numpy.random.default_rng([seed, index])).
CORPUS_SEED = 20240
#: Cases in the corpus, and the range of their road lengths [km].
CORPUS_CASES = 12
CORPUS_KM = (2.0, 30.0)
#: Collocation intervals per corpus case (coarser than the benchmark's, to stay quick) [-].
CORPUS_INTERVALS = 30
#: Creeping speed at which climbability is judged, as the planner's own check does [m s^-1].
CREEP_MPS = 1.0
#: Corpus cases that may end in a SolverFailure, each with the known limit it meets.  Any
#: other solver failure fails the test.  (None of the twelve fails today.)
ALLOWED_FAILURES: dict[int, str] = {}
#: Corpus cases whose plan the planner accepts (its re-simulation tracks the planned
#: speeds) but whose held interval forces, driven forward in time, arrive late: on these
#: coarse meshes (30 intervals of 680-780 m over hills, batteries at 5-32 % of the need)
#: the car slows inside an interval where the transcription takes v^2 linear.  They are
#: expected to fail the forward check (strict: a fix makes them pass and the mark must go).
KNOWN_FORWARD_DEVIATIONS = {
    2: "plan accepted, forces driven forward arrive 0.26 % late (energy 0.42 % of the throughput)",
    5: "plan accepted, forces driven forward arrive 0.13 % late",
    8: "plan accepted, forces driven forward arrive 0.33 % late (energy 0.29 %)",
}
#: Races in days drawn from the same corpus (the benchmark's generator with kind
#: "multi-day"): each ends in a plan whose phases pass the forward check, a diagnosis, or
#: a failure named in ALLOWED_MULTIDAY_FAILURES.
MULTIDAY_CASES = (0, 1, 2, 3, 6)
ALLOWED_MULTIDAY_FAILURES: dict[int, str] = {}
KNOWN_MULTIDAY_DEVIATIONS: dict[int, str] = {}


def assert_consistent_or_known(plan, scenario, route, known: str) -> None:
    """:func:`helpers.assert_consistent`, for a plan known to miss its forward check.

    Called last in a test: a plan that misses the check (as ``known`` says, with the
    measured numbers) marks the test as an expected failure, naming the deviation; a plan
    that passes fails the test, so that the note is removed once the planner is fixed
    (a strict expected failure).
    """
    try:
        assert_consistent(plan, scenario, route)
    except AssertionError as error:
        pytest.xfail(f"known: {known}: {error}")
    raise AssertionError(f"the known deviation ({known}) is gone: call assert_consistent instead")


def _cases(indices, known):
    return [
        pytest.param(i, marks=pytest.mark.xfail(strict=True, raises=AssertionError, reason=known[i])) if i in known else i
        for i in indices
    ]


def _load_generator():
    """``benchmarks/robustness.py`` as a module (the benchmarks folder is not a package)."""
    spec = importlib.util.spec_from_file_location("robustness_benchmark", ROOT / "benchmarks" / "robustness.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


generator = _load_generator()


def assert_one_sentence(message: str) -> None:
    """One line, not empty, ending as a sentence does."""
    assert message.strip(), "an empty message"
    assert "\n" not in message and "\r" not in message, f"several lines: {message!r}"
    assert message.rstrip().endswith((".", "?", "!")), f"not a sentence: {message!r}"
    assert "Traceback" not in message


def climbable(scenario, route) -> bool:
    """True when the motor can hold a creeping speed on every grade of the route.

    The wheel force needed at :data:`CREEP_MPS` (drag, rolling resistance and weight along
    the road, :func:`planner.physics.road_load`) against ``min(F_max, P_max / v)``, at every
    point of the route and at the midpoints of its segments.
    """
    car = scenario.car
    s = route.distance_m
    points = np.union1d(s, 0.5 * (s[1:] + s[:-1]))
    drag, rolling, along = physics.road_load(
        CREEP_MPS, physics.grade_angle(route.grade_at(points)), mass=car.mass_kg, drag_area=car.drag_area_m2,
        lift_area=car.lift_area_m2, mu1=car.mu1, mu2=car.mu2_s_per_m, density=scenario.environment.density,
    )
    available = min(car.max_drive_force_n, car.max_drive_power_w / CREEP_MPS)
    return bool(np.max(drag + rolling + along) < 0.99 * available)


# --------------------------------------------------------------------------------------
# 1. The corpus
# --------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("index", _cases(range(CORPUS_CASES), KNOWN_FORWARD_DEVIATIONS))
def test_random_race_ends_in_a_consistent_plan_or_a_clear_sentence(index):
    case = generator.random_case(
        generator.case_rng(CORPUS_SEED, index), *CORPUS_KM, label=f"seed {CORPUS_SEED} case {index}",
        intervals=CORPUS_INTERVALS,
    )
    scenario, route = case.scenario(), case.route()
    print("\n" + case.describe())
    try:
        plan = solve(scenario, route, SolveOptions(quiet=True))
    except InfeasibleError as error:
        print(f"infeasible: {error}")
        assert_one_sentence(str(error))
        if climbable(scenario, route):
            # the motor can climb everything, so the battery and the sun are what is missing
            assert error.shortfall_wh is not None and error.shortfall_wh > 0.0, str(error)
            assert "Wh" in str(error)
        return
    except SolverFailure as error:
        print(f"solver failure: {error}")
        assert_one_sentence(str(error))
        if index not in ALLOWED_FAILURES:
            # (pytest.fail, not assert: no expected-failure mark may absorb it)
            pytest.fail(f"case {index}: a solver failure outside the named list: {error}")
        return
    assert index not in ALLOWED_FAILURES, f"case {index} now gives a plan: remove it from ALLOWED_FAILURES"
    checked = assert_consistent(plan, scenario, route)
    print(f"plan: {plan.total_time_s:.1f} s, time error {checked['time_error']:.2e}, "
          f"energy error {checked['energy_error']:.2e}")


def phases_of(plan) -> list[slice]:
    """The driving phases of a plan in days: an event appears twice at one distance."""
    cuts = np.flatnonzero(np.diff(plan.distance_m) == 0.0) + 1
    edges = np.r_[0, cuts, plan.distance_m.size]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:]) if b - a >= 2]


@pytest.mark.slow
@pytest.mark.parametrize("index", _cases(MULTIDAY_CASES, KNOWN_MULTIDAY_DEVIATIONS))
def test_random_race_in_days_ends_in_a_consistent_plan_or_a_clear_sentence(index):
    case = generator.corpus_case(CORPUS_SEED, index, *CORPUS_KM, label=f"seed {CORPUS_SEED} case {index}",
                                 intervals=CORPUS_INTERVALS, kind="multi-day")
    scenario, route = case.scenario(), case.route()
    print("\n" + case.describe())
    try:
        plan = solve(scenario, route, SolveOptions(quiet=True))
    except InfeasibleError as error:
        print(f"infeasible: {error}")
        assert_one_sentence(str(error))
        return
    except SolverFailure as error:
        print(f"solver failure: {error}")
        assert_one_sentence(str(error))
        if index not in ALLOWED_MULTIDAY_FAILURES:
            pytest.fail(f"case {index}: a solver failure outside the named list: {error}")
        return
    assert index not in ALLOWED_MULTIDAY_FAILURES, f"case {index} now gives a plan: remove it from the list"
    assert_driven_forward_in_days(plan, scenario, route)


def assert_driven_forward_in_days(plan, scenario, route) -> None:
    """Each driving phase of a plan in days, driven forward from its planned speeds with
    its own forces (interval forces held) from the phase's planned battery, arrives on
    time, reaches its speeds and ends with its battery; the planner's own re-simulation
    agrees, and the battery stays at or below ``max_soc``.  The charge taken at the links
    is the planner's own check's business here."""
    for phase in phases_of(plan):
        part = SimpleNamespace(
            distance_m=plan.distance_m[phase], speed_mps=plan.speed_mps[phase], time_s=plan.time_s[phase],
            drive_force_n=plan.drive_force_n[phase], regen_force_n=plan.regen_force_n[phase],
            brake_force_n=plan.brake_force_n[phase], node_wheel_force_n=plan.wheel_force_n[phase],
        )
        run = drive_forward(part, scenario, route, initial_energy_j=float(plan.energy_j[phase][0]))
        duration = float(part.time_s[-1] - part.time_s[0])
        time_error = abs(run.total_time_s - duration) / duration
        energy_error = abs(run.final_energy_j - plan.energy_j[phase][-1]) / max(run.throughput_j, 1e-9)
        print(f"phase {part.distance_m[0] / 1000:.1f}-{part.distance_m[-1] / 1000:.1f} km: time {time_error:.2e}, "
              f"work {run.work_error:.2e}, energy {energy_error:.2e}")
        assert time_error <= CONSISTENCY_TOLERANCE and run.work_error <= WORK_TOLERANCE
        assert energy_error <= CONSISTENCY_TOLERANCE
    report = plan.summary()["resimulation"]
    assert max(report["resimulation_time_error"], report["resimulation_energy_error"]) <= CONSISTENCY_TOLERANCE
    top = scenario.battery.max_soc * scenario.battery.capacity_j
    assert np.max(plan.energy_j) <= top * (1.0 + 1e-6), "the plan's battery stays at or below max_soc"


def test_a_hopeless_battery_reports_the_energy_missing():
    # 10 km level road, no sun, 5 Wh: the default car needs ~100 Wh at any sensible speed
    route = Route.from_arrays([0.0, 10_000.0], [50.0, 50.0])
    scenario = make_scenario(battery={"capacity_wh": 5.0}, solar={"power_w": 0.0}, route={"builtin": "flat_track", "step_m": 1000})
    with pytest.raises(InfeasibleError) as caught:
        solve(scenario, route, SolveOptions(quiet=True))
    assert_one_sentence(str(caught.value))
    # the least energy to roll 10 km at all: rolling resistance alone at walking pace,
    # through the drive efficiency (drag only adds to it)
    car = scenario.car
    _, rolling, _ = physics.road_load(1.0, 0.0, mass=car.mass_kg, drag_area=car.drag_area_m2, lift_area=0.0,
                                      mu1=car.mu1, mu2=car.mu2_s_per_m, density=scenario.environment.density)
    least_wh = rolling * 10_000.0 / car.drive_efficiency / J_PER_WH
    assert caught.value.shortfall_wh >= least_wh - 5.0 - 1e-9


def finish_speed_race(capacity_wh: float, final_speed_kph: float):
    """A 6 km level road with a control stop at 3 km, a 600 W sun, a fixed finish speed."""
    route = Route.from_arrays([0.0, 6_000.0], [20.0, 20.0])
    scenario = make_scenario(
        car={"mass_kg": 250.0, "effective_mass_ratio": 1.05, "drag_area_m2": 0.12, "mu1": 0.005, "mu2_s_per_m": 0.0,
             "drive_efficiency": 0.9, "aux_power_w": 40.0, "max_drive_power_w": 5000.0},
        battery={"capacity_wh": capacity_wh, "initial_soc": 1.0, "min_soc": 0.0, "final_soc": 0.0},
        solar={"power_w": 600.0},
        environment={"air_density_kg_m3": 1.2},
        race={"initial_speed_kph": 0.0, "final_speed_kph": final_speed_kph, "max_speed_kph": 120.0,
              "control_stops": [{"distance_km": 3.0, "minutes": 10, "name": "Check"}]},
        route={"builtin": "flat_track", "step_m": 200},
    )
    return scenario, route


def test_a_finish_speed_beyond_the_battery_and_the_sun_is_diagnosed_by_how_much():
    # Out of the stop at rest, every km/h above the speed the sun alone holds on the level
    # must come from the pack; 5 Wh cannot lift this car to 90 km/h.  By hand: that speed
    # is the positive root of (rho C_D A / 2) v^3 + mu1 M g v = eta (P_sun - P_aux), and
    # the pack must give M_e (v_f^2 - v^2) / (2 eta).  Catches a bound that forgets the
    # efficiency, the effective mass, the aux load or the stop's rest.
    scenario, route = finish_speed_race(5.0, 90.0)
    with pytest.raises(InfeasibleError) as caught:
        solve(scenario, route, SolveOptions(quiet=True))
    message = str(caught.value)
    assert_one_sentence(message)
    assert "finish speed of 90 km/h" in message
    car = scenario.car
    roots = np.roots([0.5 * 1.2 * 0.12, 0.0, 0.005 * 250.0 * physics.STANDARD_GRAVITY, -0.9 * (600.0 - 40.0)])
    held = float(max(r.real for r in roots if abs(r.imag) < 1e-9))
    need_j = 0.5 * 1.05 * 250.0 * ((90.0 / 3.6) ** 2 - held**2) / car.drive_efficiency
    assert caught.value.shortfall_wh == pytest.approx((need_j - 5.0 * J_PER_WH) / J_PER_WH, rel=1e-6)


def test_a_finish_speed_the_pack_can_pay_for_is_not_refused():
    # The same race with twice the pack the bound asks for plans, and its phases are what
    # their forces give: the bound only refuses what no plan can do.
    scenario, route = finish_speed_race(5.0, 90.0)
    with pytest.raises(InfeasibleError) as caught:
        solve(scenario, route, SolveOptions(quiet=True))
    enough_wh = 2.0 * (5.0 + caught.value.shortfall_wh)
    scenario, route = finish_speed_race(enough_wh, 90.0)
    plan = solve(scenario, route, SolveOptions(quiet=True))
    assert plan.speed_mps[-1] == pytest.approx(90.0 / 3.6, abs=1e-6)
    assert_driven_forward_in_days(plan, scenario, route)


def test_an_unclimbable_grade_is_infeasible_and_says_where():
    # a 30 % ramp for a 300 N motor: no energy would help, so no shortfall is claimed
    route = Route.from_arrays([0.0, 1000.0, 1100.0, 2000.0], [0.0, 0.0, 30.0, 30.0])
    scenario = make_scenario(car={"max_drive_force_n": 300.0}, battery={"capacity_wh": 1e5},
                             route={"builtin": "flat_track", "step_m": 100})
    assert not climbable(scenario, route)
    with pytest.raises(InfeasibleError) as caught:
        solve(scenario, route, SolveOptions(quiet=True))
    message = str(caught.value)
    assert_one_sentence(message)
    assert "grade" in message and "km" in message
    assert not caught.value.shortfall_wh


# --------------------------------------------------------------------------------------
# 2. The command line
# --------------------------------------------------------------------------------------
GOOD_TOML = """\
[route]
file = "route.csv"
step_m = 500

[car]
mass_kg = 300.0
drag_area_m2 = 0.11
mu1 = 0.004
drive_efficiency = 0.95
max_drive_power_w = 5000

[battery]
capacity_wh = 500

[solar]
model = "constant"
power_w = 600

[race]
initial_speed_kph = 0
"""
#: A level 5 km road; a bad variant has a word for an elevation on line 4.
ROUTE_CSV = "distance_m,elevation_m\n0,100\n2500,100\n5000,100\n"
BAD_ROUTE_CSV = "distance_m,elevation_m\n0,100\n2500,100\n5000,abc\n"


def run_planner(*arguments, timeout=300):
    """``python -m planner ARGUMENTS`` from the repository root, as a user runs it."""
    environment = dict(os.environ)
    environment["PYTHONPATH"] = str(ROOT) + os.pathsep + environment.get("PYTHONPATH", "")
    environment["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, "-m", "planner", *map(str, arguments)], cwd=ROOT, env=environment,
                          capture_output=True, text=True, timeout=timeout)


def one_error_line(result) -> str:
    """The single line on standard error (and no traceback anywhere)."""
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout, result.stderr
    assert len(lines) == 1, f"expected one line on stderr, got {result.stderr!r}"
    return lines[0]


def scenario_folder(folder: Path, toml: str = GOOD_TOML, route_csv: str = ROUTE_CSV) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "route.csv").write_text(route_csv)
    path = folder / "race.toml"
    path.write_text(textwrap.dedent(toml))
    return path


@pytest.mark.parametrize(
    "change, expected",
    [
        (("[car]\nmass_kg = 300.0", "[car]\nmas_kg = 300.0"), ["car.mas_kg"]),
        (("mass_kg = 300.0", 'mass_kg = "heavy"'), ["car.mass_kg", "heavy"]),
        (("mass_kg = 300.0", "mass_kg = -300.0"), ["car.mass_kg", "-300"]),
        (("drive_efficiency = 0.95", "drive_efficiency = 1.3"), ["car.drive_efficiency", "1.3"]),
        (('file = "route.csv"', 'file = "nowhere.csv"'), ["route.file", "nowhere.csv"]),
        (("[battery]\n", "[battery\n"), ["race.toml", "line"]),
    ],
    ids=["unknown key", "wrong type", "negative mass", "efficiency 1.3", "missing route file", "TOML syntax"],
)
def test_bad_scenario_exits_2_with_one_line_naming_the_key(tmp_path, change, expected):
    old, new = change
    assert old in GOOD_TOML
    path = scenario_folder(tmp_path, GOOD_TOML.replace(old, new))
    out = tmp_path / "out"
    result = run_planner("solve", path, "--out", out, "--quiet", "--no-plot")
    line = one_error_line(result)
    assert result.returncode == 2, result.stderr
    for word in expected:
        assert word in line, line
    assert not out.exists() or not any(out.iterdir())


def test_bad_route_line_exits_2_naming_the_file_and_line(tmp_path):
    path = scenario_folder(tmp_path, route_csv=BAD_ROUTE_CSV)
    out = tmp_path / "out"
    result = run_planner("solve", path, "--out", out, "--quiet", "--no-plot")
    line = one_error_line(result)
    assert result.returncode == 2, result.stderr
    assert "route.csv" in line and "line 4" in line and "abc" in line, line
    assert not (out / "profile.csv").exists()


def test_infeasible_race_exits_1_and_writes_no_profile(tmp_path):
    path = scenario_folder(tmp_path)
    out = tmp_path / "out"
    result = run_planner("solve", path, "--out", out, "--quiet", "--no-plot",
                         "--set", "battery.capacity_wh=2", "--set", "solar.power_w=0")
    line = one_error_line(result)
    assert result.returncode == 1, result.stderr
    assert "Wh" in line and "missing" in line, line
    assert not (out / "profile.csv").exists() and not (out / "summary.json").exists()


def test_failing_run_leaves_an_earlier_plan_untouched(tmp_path):
    path = scenario_folder(tmp_path)
    out = tmp_path / "out"
    good = run_planner("solve", path, "--out", out, "--quiet", "--no-plot")
    assert good.returncode == 0, good.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"profile.csv", "summary.json"} <= set(before)

    failed = run_planner("solve", path, "--out", out, "--quiet", "--no-plot",
                         "--set", "battery.capacity_wh=2", "--set", "solar.power_w=0")
    one_error_line(failed)
    assert failed.returncode == 1, failed.stderr
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert after.keys() == before.keys(), "a failing run added or removed files"
    for name, content in before.items():
        assert after[name] == content, f"{name} changed"

    bad = run_planner("solve", path, "--out", out, "--quiet", "--no-plot", "--set", "car.mass_kg=-1")
    one_error_line(bad)
    assert bad.returncode == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# --------------------------------------------------------------------------------------
# 3. Reproducers of the failure classes found by benchmarks/robustness.py
# --------------------------------------------------------------------------------------
def test_a_full_battery_in_strong_sun_still_gives_a_plan():
    # 5 km level road limited to 40 km/h, 1500 W of sun, 100 Wh full: the car at 40 km/h
    # needs ~300 W, so the battery stays full and the surplus is simply not harvested
    route = Route.from_arrays([0.0, 5000.0], [100.0, 100.0], speed_limit_kph=[40.0, 40.0])
    scenario = make_scenario(battery={"capacity_wh": 100.0}, solar={"power_w": 1500.0},
                             race={"initial_speed_kph": 0.0}, route={"builtin": "flat_track", "step_m": 500})
    plan = solve(scenario, route, SolveOptions(quiet=True))
    assert_consistent(plan, scenario, route)


def test_crawling_over_hills_on_a_small_battery_gives_a_plan():
    """Crawling at 3-9 km/h up 7 % climbs with the battery at its floor.  It failed after
    every refinement round (46 -> 131 nodes, ~0.4 % in energy): the transcription's
    gravity was W sin(atan(dz/ds)), short of W dz by cos(alpha) (0.25 % at 7 %), which no
    refinement removes."""
    s = np.linspace(0.0, 7000.0, 141)
    route = Route.from_arrays(s, 100.0 + 40.0 * np.sin(2.0 * np.pi * s / 3500.0))  # grades up to 7.2 %
    scenario = make_scenario(battery={"capacity_wh": 40.0}, solar={"power_w": 200.0},
                             race={"initial_speed_kph": 0.0}, route={"builtin": "flat_track", "step_m": 200})
    plan = solve(scenario, route, SolveOptions(quiet=True))
    assert_consistent_or_known(
        plan, scenario, route,
        "crawling at 8.6 km/h, the interval's held force over a grade changing by 0.6 % inside it "
        "slows the car by up to 3 % within the interval, where the transcription's time takes "
        "constant acceleration: 0.46 % late",
    )


def test_an_energy_limited_race_on_gentle_hills_gives_a_plan():
    """An ordinary energy-limited race on gentle hills, the battery riding its floor for the
    last ~10 km.  It once failed after every refinement round (66 -> 305 nodes): the
    refinement split intervals by absolute deviation, and the long coasts whose small
    errors all had one sign were never split; the re-simulation's regeneration share was
    also interpolated between intervals."""
    s = np.linspace(0.0, 40_000.0, 801)
    route = Route.from_arrays(s, 200.0 + 10.0 * np.sin(2.0 * np.pi * s / 4000.0))  # grades up to 1.6 %
    scenario = make_scenario(battery={"capacity_wh": 300.0}, solar={"power_w": 100.0},
                             race={"initial_speed_kph": 0.0}, route={"builtin": "flat_track", "step_m": 800})
    plan = solve(scenario, route, SolveOptions(quiet=True))
    assert_consistent(plan, scenario, route)


# --------------------------------------------------------------------------------------
# Boundary conditions the benchmark found failing (fixed; kept as regression tests)
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("transcription", ["trapezoidal", "hermite-simpson"])
def test_a_lap_from_a_standing_start_ends_at_rest(transcription):
    # final_speed_kph = "initial" after a standing start once kept the creep-speed lower
    # bound (0.5 m/s) at the finish while imposing v[-1] = v[0] = 0: no plan from any start
    route = Route.from_arrays([0.0, 5000.0], [100.0, 100.0])
    scenario = make_scenario(battery={"capacity_wh": 1000.0}, solar={"power_w": 0.0},
                             race={"initial_speed_kph": 0.0, "final_speed_kph": "initial"},
                             solver={"transcription": transcription},
                             route={"builtin": "flat_track", "step_m": 250})
    plan = solve(scenario, route, SolveOptions(quiet=True))
    assert_consistent(plan, scenario, route)
    assert plan.speed_mps[-1] == pytest.approx(0.0, abs=1e-6)


def test_hermite_simpson_stop_at_the_finish_gives_a_plan():
    # the Hermite-Simpson midpoint clock divides by the node speeds (ds/8 (1/v_a - 1/v_b)):
    # a finish at rest once gave Inf in the constraints from every start
    route = Route.from_arrays([0.0, 5000.0], [100.0, 100.0])
    scenario = make_scenario(battery={"capacity_wh": 1000.0}, solar={"power_w": 0.0},
                             race={"initial_speed_kph": 30.0, "final_speed_kph": 0.0},
                             solver={"transcription": "hermite-simpson"},
                             route={"builtin": "flat_track", "step_m": 250})
    plan = solve(scenario, route, SolveOptions(quiet=True))
    assert_consistent(plan, scenario, route)
    assert plan.speed_mps[-1] == pytest.approx(0.0, abs=1e-9)


def benchmark_case(index: int):
    """Scenario and route of case ``index`` of the robustness benchmark's default run
    (seed 1, 5 to 100 km)."""
    case = generator.random_case(generator.case_rng(1, index), 5.0, 100.0, label=f"seed 1 case {index}")
    return case.scenario(), case.route()


def test_a_failed_hermite_simpson_solve_falls_back_to_the_trapezoidal_rule():
    # Benchmark case 15 of seed 1: 96 km, 141 Wh (a tenth of the need) under 1103 W, from
    # rest, Hermite-Simpson at 1.9 km steps.  IPOPT finds the Hermite-Simpson NLP
    # infeasible from both starts although a cruise finishes; the trapezoidal rule on the
    # same mesh gives a plan, and the plan says which rule made it and why.
    scenario, route = benchmark_case(15)
    assert scenario.solver.transcription == "hermite-simpson"
    plan = solve(scenario, route, SolveOptions(quiet=True))
    summary = plan.summary()
    assert summary["transcription"] == "trapezoidal"
    assert "Hermite-Simpson failed" in summary["transcription_fallback"]
    assert_consistent_or_known(
        plan, scenario, route,
        "the fallback plan's forces driven forward end with 1.5 Wh less, 0.22 % of the 674 Wh throughput",
    )


def test_a_hermite_simpson_plan_solved_again_with_a_floor_reserve_gives_a_plan():
    # Benchmark case 155 of seed 1 (500 cases): 24 km on 5 Wh under 784 W, from rest to
    # rest, Hermite-Simpson.  Its plan dipped below the floor between nodes after the
    # refinement, and the re-solve with a reserve started from the plan's speeds, which
    # list the Hermite-Simpson midpoints too: a traceback (arrays of 2n-1 speeds on n nodes).
    # The refinement ran out at 800 nodes and 10 rounds then; with those limits the case
    # still takes the reserve path (with today's it converges before).
    scenario, route = benchmark_case(155)
    assert scenario.solver.transcription == "hermite-simpson"
    plan = solve(scenario, route, SolveOptions(quiet=True, min_node_cap=800, max_refinements=10))
    assert_consistent(plan, scenario, route)
    summary = plan.summary()
    print(f"\nfloor reserve {summary['floor_reserve_wh']:.4f} Wh, transcription {summary['transcription']}")
    assert summary["floor_reserve_wh"] > 0.0, "the case no longer takes the reserve path it pins down"


def test_a_cruise_judged_with_its_fixed_start_speed_diagnoses_a_hopeless_battery():
    # Benchmark case 392: 56 km and 988 m of climbing on 87 Wh, from 59 km/h back to
    # 59 km/h.  The cruise that was to tell whether the race can be finished started at
    # 1 m/s, not 59 km/h, and seemed to finish; IPOPT's "infeasible" then came out as a
    # solver failure.  With the start and finish speeds kept (and ramps into them) no
    # cruise finishes and the race is diagnosed, with the Wh missing.
    scenario, route = benchmark_case(392)
    with pytest.raises(InfeasibleError) as caught:
        solve(scenario, route, SolveOptions(quiet=True))
    assert caught.value.shortfall_wh > 10.0
    assert "Wh missing" in str(caught.value)


def test_a_cruise_cannot_bank_sun_above_a_full_battery():
    # Benchmark case 303: 18.8 km on a 5 Wh battery under 859 W, with a 50 km/h limit
    # to slow for and 74 km/h to regain at the finish.  The cruise banked the midday
    # surplus above the full battery and spent it on the last acceleration; held to its
    # ceiling it cannot, and the race is diagnosed rather than reported as a failure.
    scenario, route = benchmark_case(303)
    with pytest.raises(InfeasibleError) as caught:
        solve(scenario, route, SolveOptions(quiet=True))
    assert caught.value.shortfall_wh > 0.0


def test_a_refined_mesh_that_fails_from_the_previous_plan_is_tried_from_other_starts():
    # Benchmark case 348: power-limited climbs at 1.6 km steps; the first refined mesh
    # (112 nodes) is infeasible for IPOPT from the previous plan's values and multipliers,
    # which left the coarse plan 1 % off in time.  From another start on the same mesh
    # (the previous plan's speeds alone, or the first guesses) it solves, and the
    # refinement goes on to a plan within the tolerance.
    scenario, route = benchmark_case(348)
    plan = solve(scenario, route, SolveOptions(quiet=True))
    attempts = plan.summary()["attempts"]
    failed = [a.split(" start, ")[1].split(":")[0] for a in attempts[1:] if a.startswith("previous mesh start") and "cannot all be met" in a]
    assert failed, attempts
    recovered = [a for a in attempts if not a.startswith("previous mesh start") and f"start, {failed[0]}:" in a and "optimal" in a]
    assert recovered, attempts
    assert_consistent_or_known(
        plan, scenario, route,
        'power-limited climbs: the held forces arrive 0.11 % late',
    )


def test_the_refinement_stops_splitting_at_a_shortest_interval():
    # Benchmark case 269: a 12.7 km solar crawl on 5 Wh from rest to rest.  The
    # refinement halved the start's 5 m intervals down to 4 cm, and IPOPT called the
    # 755-node problem infeasible.  Intervals under SolveOptions.shortest_split_m (1 m) are
    # no longer split.
    scenario, route = benchmark_case(269)
    options = SolveOptions(quiet=True)
    plan = solve(scenario, route, options)
    assert_consistent(plan, scenario, route)
    assert np.min(np.diff(plan.distance_m)) >= 0.5 * options.shortest_split_m - 1e-9


def test_refined_solves_stopped_by_their_time_bound_end_in_a_clear_failure():
    # Benchmark case 184: its first mesh is several per cent off in time and needs the
    # refinement.  With the refined solves' wall-time bound at 1 ms every refined solve
    # stops at once; the first mesh's plan then fails the check, and the failure says so,
    # with what was tried, instead of handing over the coarse plan.
    scenario, route = benchmark_case(184)
    with pytest.raises(SolverFailure) as caught:
        solve(scenario, route, SolveOptions(quiet=True, refined_min_wall_time_s=1e-3, refined_wall_time_factor=0.0))
    message = str(caught.value)
    assert "failed its independent check" in message
    assert "stopped at the time limit" in message
    assert "(tried: " in message and "\n" not in message
    assert message.count(". ") == 0, "one sentence (INTERFACE.md, exit code 1)"


def test_refinement_stops_where_it_stalls_far_outside_the_tolerance():
    """The driver's stall rule for Hermite-Simpson (``refinement_stalls``): a race in days
    at its battery's ceiling stayed 11-20 % off through eight rounds (157 s) before its
    trapezoidal fallback planned.  This catches a rule that stops a converging refinement
    (halving, or slow but steady), one that stops near the tolerance (where the
    refinement towards half of it belongs), or one that never stops a flat sequence."""
    options = SolveOptions()
    assert refinement_stalls([0.18, 0.20, 0.19], options)          # the case above, stopped after two rounds
    assert refinement_stalls([0.10, 0.08, 0.08], options)          # 20 % in two rounds is no convergence
    assert not refinement_stalls([0.18, 0.20], options)            # two errors are not a trend
    assert not refinement_stalls([0.18, 0.09, 0.05], options)      # halving: converging
    assert not refinement_stalls([0.15, 0.12, 0.10], options)      # a third less in two rounds: converging
    assert not refinement_stalls([0.036, 0.035, 0.035], options)   # below 5 %: such plans were seen to converge
