"""The compiled interval functions (:mod:`planner.ocp.compiled`) against CasADi's interpreter.

Every test points the cache at its own temporary folder (``SOLAR_PLANNER_CACHE``), so no
test sees another's libraries.  The compiler is named through ``SOLAR_PLANNER_CC`` as a
small script that logs each call and then runs the machine's compiler: whether a build
compiled anything is read from that log, not from the cache's own bookkeeping.  No test
times anything; a machine without a C compiler skips the tests that need one.
"""

from __future__ import annotations

import shutil
import stat
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from helpers import assert_consistent
from planner.ocp import compiled as compiled_module
from planner.ocp.compiled import compiled, evaluation
from planner.scenario import load_scenario
from planner.solver import SolveOptions, load_route_for, solve

ROUTES_DIR = Path(__file__).resolve().parents[1] / "routes"
REAL_COMPILER = next((shutil.which(name) for name in compiled_module.COMPILERS if shutil.which(name)), None)
needs_compiler = pytest.mark.skipif(REAL_COMPILER is None, reason="no C compiler on this machine")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder and a compiler that logs its calls to ``calls.log``."""
    log = tmp_path / "calls.log"
    logging_compiler = tmp_path / "logging-cc"
    logging_compiler.write_text(f'#!/bin/sh\necho "$@" >> "{log}"\nexec "{REAL_COMPILER}" "$@"\n')
    logging_compiler.chmod(logging_compiler.stat().st_mode | stat.S_IXUSR)
    folder = tmp_path / "cache"
    monkeypatch.setenv("SOLAR_PLANNER_CACHE", str(folder))
    monkeypatch.setenv("SOLAR_PLANNER_CC", str(logging_compiler))
    monkeypatch.setenv("SOLAR_PLANNER_COMPILED", "always")  # the test cases are small
    compiled_module.reset()
    yield folder, log
    compiled_module.reset()


def _calls(log: Path) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


def _libraries(folder: Path) -> int:
    return len(list(folder.glob("compiled/*/*.so")))


def _small_function() -> ca.Function:
    """Inputs of several shapes, one a parameter vector: the wrapper must not care."""
    x, y, p = ca.SX.sym("x", 3), ca.SX.sym("y", 2, 2), ca.SX.sym("parameters", 4)
    first = ca.sin(x[0] * p[0]) * y[0, 1] + ca.exp(p[1] * x[1]) / (1.0 + x[2] ** 2) + p[3] * ca.sqrt(1.0 + y[1, 0] ** 2)
    second = ca.vertcat(x[0] * x[1] * p[2], ca.log(1.0 + y[0, 0] ** 2) + x[2] * y[1, 1])
    return ca.Function("small", [x, y, p], [first, second], ["x", "y", "parameters"], ["first", "second"])


def _derivatives(function: ca.Function, point) -> tuple:
    """Value, Jacobian and Hessian of a weighted sum of the outputs at ``point``, through an
    MX graph that calls ``function`` (as the NLP does: its derivatives come from AD over the call)."""
    inputs = [ca.MX.sym(function.name_in(i), function.sparsity_in(i)) for i in range(function.n_in())]
    outputs = function.call(inputs)
    flat = ca.vertcat(*(ca.vec(value) for value in inputs))
    rows = ca.vertcat(*(ca.vec(value) for value in outputs))
    weighted = ca.dot(ca.DM(np.linspace(0.7, -1.3, rows.numel())), rows) + rows[0] ** 2
    hessian, gradient = ca.hessian(weighted, flat)
    evaluate = ca.Function("derivatives", inputs, [rows, ca.jacobian(rows, flat), hessian, gradient])
    return tuple(np.asarray(value) for value in evaluate(*point))


@needs_compiler
def test_a_compiled_function_and_its_derivatives_equal_the_interpreted(cache):
    """The compiled function, its Jacobian (forward sweeps) and the Hessian of a weighted
    sum of its outputs (forward over reverse) equal the interpreter's to rounding, and the
    derivatives are compiled too (new libraries appear as they are made).

    Catches: inputs or outputs rebuilt in the wrong order, a function that is not
    compiled at all (no library), derivatives left to the interpreter (no new library when
    they are made), a compiled function that computes something else."""
    folder, log = cache
    function = _small_function()
    fast = compiled(function)
    assert fast is not function and evaluation() == "compiled"
    assert _libraries(folder) == 1
    point = [np.array([0.3, -0.8, 1.7]), np.array([[0.5, -1.1], [2.0, 0.25]]), np.array([1.4, 0.6, -0.9, 2.2])]
    reference = _derivatives(function, point)
    measured = _derivatives(fast, point)
    for want, got in zip(reference, measured):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert _libraries(folder) > 2, "the derivative functions were compiled as well"


@needs_compiler
def test_compiled_and_interpreted_plans_agree_and_the_cache_is_reused(cache, monkeypatch):
    """The flat track solved compiled, interpreted, and compiled again from the cache.

    Each plan passes the independent forward re-simulation and the car's limits; the
    compiled plan's arrival and profile equal the interpreted one's (1e-9 relative, 1e-7
    m/s), ``summary.json``'s ``evaluation`` says which path ran, and the second compiled
    build, in a fresh in-memory state, calls the compiler not once.

    Catches: compiled code that differs from the interpreter (a different plan), a cache
    that misses on the same model (the compiler called again), a summary that names the
    wrong path."""
    folder, log = cache
    scenario = load_scenario(ROUTES_DIR / "flat_track.toml")
    route = load_route_for(scenario)
    options = SolveOptions(quiet=True, global_guess=False)

    fast = solve(scenario, route, options)
    assert fast.summary()["evaluation"] == "compiled"
    first_calls = _calls(log)
    assert first_calls > 0 and _libraries(folder) >= first_calls
    assert_consistent(fast, scenario, route)

    monkeypatch.setenv("SOLAR_PLANNER_COMPILED", "0")
    slow = solve(scenario, route, options)
    assert slow.summary()["evaluation"] == "interpreted"
    assert_consistent(slow, scenario, route)
    assert fast.total_time_s == pytest.approx(slow.total_time_s, rel=1e-9)
    np.testing.assert_allclose(fast.speed_mps, slow.speed_mps, rtol=0.0, atol=1e-7)
    np.testing.assert_allclose(fast.energy_j, slow.energy_j, rtol=1e-9, atol=1e-3)

    monkeypatch.setenv("SOLAR_PLANNER_COMPILED", "always")
    compiled_module.reset()  # as a new process would start: nothing compiled in memory
    again = solve(scenario, route, options)
    assert again.summary()["evaluation"] == "compiled"
    assert _calls(log) == first_calls, "the second build loaded every library from the cache"
    assert again.total_time_s == fast.total_time_s
    assert_consistent(again, scenario, route)


def test_a_failing_compiler_falls_back_to_the_interpreter_and_says_so_once(cache, monkeypatch, capfd):
    """A compiler that cannot run: the plan is made by the interpreter, ``evaluation`` says
    ``"interpreted"``, and standard error has one line about it over two solves, with no
    traceback.  Catches: a compile failure that stops the solve, a message per function
    or per solve, a summary that claims compiled code ran."""
    monkeypatch.setenv("SOLAR_PLANNER_CC", str(cache[0].parent / "no-such-compiler"))
    scenario = load_scenario(ROUTES_DIR / "flat_track.toml")
    route = load_route_for(scenario)
    options = SolveOptions(quiet=True, global_guess=False)
    plans = [solve(scenario, route, options) for _ in range(2)]
    error = capfd.readouterr().err
    assert [plan.summary()["evaluation"] for plan in plans] == ["interpreted", "interpreted"]
    lines = [line for line in error.splitlines() if line.startswith("planner:")]
    assert len(lines) == 1 and "C compiler failed" in lines[0] and "interpreter" in lines[0]
    assert "Traceback" not in error
    assert_consistent(plans[0], scenario, route)


def test_no_compiler_found_leaves_the_function_alone(cache, monkeypatch, capfd):
    """No compiler on the PATH (and none named): the function comes back unchanged, one
    line says why.  Catches: a wrapper that fails without a compiler instead of falling back."""
    monkeypatch.delenv("SOLAR_PLANNER_CC")
    monkeypatch.setattr(compiled_module, "COMPILERS", ("no-such-compiler-anywhere",))
    function = _small_function()
    assert compiled(function) is function and compiled(function) is function
    assert evaluation() == "interpreted"
    lines = [line for line in capfd.readouterr().err.splitlines() if line.startswith("planner:")]
    assert len(lines) == 1 and "no C compiler found" in lines[0]


def test_turned_off_by_the_environment(cache, monkeypatch, capfd):
    """``SOLAR_PLANNER_COMPILED=0``: nothing compiled, nothing said.  Catches: the switch ignored."""
    monkeypatch.setenv("SOLAR_PLANNER_COMPILED", "0")
    function = _small_function()
    assert compiled(function) is function and evaluation() == "interpreted"
    assert _calls(cache[1]) == 0 and "planner:" not in capfd.readouterr().err


def test_an_interpreted_function_built_again_is_the_same_object(cache, monkeypatch):
    """Interpreted, a function built again with the same structure (the next mesh, ordering,
    sweep case or re-plan) is the process's one object of that structure, so CasADi's
    derivatives of it are made once; a function of another structure is its own.
    Catches: every NLP build making the interval functions' derivatives anew."""
    monkeypatch.setenv("SOLAR_PLANNER_COMPILED", "0")
    first = compiled(_small_function())
    assert compiled(_small_function()) is first
    x = ca.SX.sym("x", 3)
    other = ca.Function("small", [x, ca.SX.sym("y", 2, 2), ca.SX.sym("parameters", 4)], [x[0], x[1:]])
    assert compiled(other) is other


@needs_compiler
def test_by_default_a_function_is_compiled_once_it_is_called_often(cache, monkeypatch):
    """Unset ``SOLAR_PLANNER_COMPILED``: a function asked for with fewer than ``MIN_USES``
    uses in all stays interpreted (and compiles nothing); the uses add up over calls (the
    phases of a race, its later builds) until it is compiled; ``evaluation`` counts them.
    Catches: a cold compile paid on every small race, a race of many short phases (or
    many builds) left to the interpreter, a summary that misreports a mix."""
    monkeypatch.delenv("SOLAR_PLANNER_COMPILED")
    folder, log = cache
    start = compiled_module.marker()
    function = _small_function()
    half = compiled_module.MIN_USES // 2 + 1
    assert compiled(function, uses=half - 2) is function
    assert _calls(log) == 0 and compiled_module.evaluation(start) == "interpreted"
    assert compiled(_small_function(), uses=half) is not function, "the same function, built again, adds its uses"
    assert _calls(log) == 1 and compiled_module.evaluation(start) == "partly compiled"


@needs_compiler
def test_by_default_a_function_the_cache_holds_is_compiled_at_once(cache, monkeypatch):
    """Unset ``SOLAR_PLANNER_COMPILED``: a function with few uses that no process compiled
    stays interpreted and compiles nothing; once compiled into the cache, a new process
    asking for it with as few uses loads it, compiled, without calling the compiler.
    Catches: the short phases of a race in days left to the interpreter although this
    machine compiled their function before (the WSC in days solved in 10.1 s against
    7.2 s), and a cold compile paid at once on a small race."""
    monkeypatch.delenv("SOLAR_PLANNER_COMPILED")
    folder, log = cache
    function = _small_function()
    assert compiled(function, uses=10) is function
    assert _calls(log) == 0
    compiled_module.reset()
    monkeypatch.setenv("SOLAR_PLANNER_COMPILED", "always")
    assert compiled(_small_function()) is not function
    assert _calls(log) == 1
    compiled_module.reset()  # as a new process would start: nothing compiled in memory
    monkeypatch.delenv("SOLAR_PLANNER_COMPILED")
    start = compiled_module.marker()
    loaded = compiled(_small_function(), uses=10)
    assert compiled_module.is_compiled(loaded) and compiled_module.evaluation(start) == "compiled"
    assert _calls(log) == 1, "loaded from the cache, not compiled again"
    point = [np.array([0.3, -0.2, 0.5]), np.array([[0.1, 0.7], [-0.4, 0.2]]), np.array([1.1, 0.6, -0.3, 0.8])]
    for ours, theirs in zip(loaded(*point), function(*point)):
        np.testing.assert_allclose(np.asarray(ours), np.asarray(theirs), rtol=1e-12, atol=1e-12)


@needs_compiler
def test_a_compiled_spline_and_its_derivatives_equal_the_interpreted(cache):
    """The sun's and wind's B-spline wrapper (an MX function) compiled: value, Jacobian and
    Hessian equal the interpreter's, and the derivatives are compiled too.  Catches: an MX
    function rebuilt wrongly (inputs, outputs), a spline whose compiled derivatives differ."""
    from planner.solar import GridSpline

    folder, _ = cache
    distance, time_s = np.linspace(0.0, 50_000.0, 6), np.linspace(0.0, 36_000.0, 5)
    values = np.outer(np.cos(distance / 20_000.0), np.sin(time_s / 20_000.0 + 0.3)) * 800.0
    spline = GridSpline("test_spline", distance, time_s, values)
    fast = compiled(spline.function)
    assert fast is not spline.function and _libraries(folder) == 1
    point = [np.array([12_345.0, 20_001.0])]
    for want, got in zip(_derivatives(spline.function, point), _derivatives(fast, point)):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    assert _libraries(folder) > 2


# --------------------------------------------------------------------------------------
# The clear sky's tables on disk (planner.cache)
# --------------------------------------------------------------------------------------
def _clear_sky(route, tilt_deg=0.0):
    from test_solar import RACE_START

    from planner.solar import ClearSkySolar

    return ClearSkySolar(route, RACE_START, 86400.0, array_area_m2=4.0, array_efficiency=0.24, array_tilt_deg=tilt_deg)


@pytest.mark.parametrize("tilt_deg", [0.0, 20.0])
def test_the_clear_sky_tables_are_read_back_and_give_the_same_sun(tmp_path, monkeypatch, tilt_deg):
    """The second model of the same route and day reads its tables from the cache (pvlib's
    sun is not computed again) and gives the same power to the last bit, driving and
    parked; another route, or a corrupt entry, is computed afresh.  Catches: a cache
    that is not used, one that returns other numbers than pvlib's, a key that mixes two
    routes, a broken entry that breaks the solve."""
    from test_solar import ALICE_SPRINGS, LineRoute

    from planner import solar

    monkeypatch.setenv("SOLAR_PLANNER_CACHE", str(tmp_path))
    route = LineRoute(ALICE_SPRINGS, ALICE_SPRINGS, 50_000.0, 580.0)
    first = _clear_sky(route, tilt_deg)
    entries = list((tmp_path / "clear-sky").glob("*.npz"))
    assert len(entries) == 1

    computed = []
    original = solar.ClearSkySolar._sun_and_sky
    monkeypatch.setattr(solar.ClearSkySolar, "_sun_and_sky", lambda self, d, t: computed.append(1) or original(self, d, t))
    second = _clear_sky(route, tilt_deg)
    assert not computed, "the second model read its tables"
    distance = np.linspace(0.0, 50_000.0, 37)
    time_s = np.linspace(0.0, 86400.0, 37)
    np.testing.assert_array_equal(second.power_w(distance, time_s), first.power_w(distance, time_s))
    np.testing.assert_array_equal(second.stationary_power_w(distance, time_s), first.stationary_power_w(distance, time_s))
    assert float(np.max(first.power_w(distance, time_s))) > 100.0, "a real midday sun, not zeros"

    elsewhere = _clear_sky(LineRoute((-12.46, 130.84), (-12.90, 131.0), 50_000.0, 100.0), tilt_deg)
    assert computed, "another route is computed"
    assert not np.array_equal(elsewhere.power_w(distance, time_s), first.power_w(distance, time_s))

    entries[0].write_bytes(b"not a table")
    computed.clear()
    again = _clear_sky(route, tilt_deg)
    assert computed
    np.testing.assert_array_equal(again.power_w(distance, time_s), first.power_w(distance, time_s))
