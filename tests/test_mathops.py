"""The physics is one set of equations for floats, numpy arrays and CasADi symbols.

For every public function of :mod:`planner.physics` (and ``YawDragFactor.__call__``) a
CasADi Function is built from SX symbols and from MX symbols, evaluated at random points,
and compared with the same physics evaluated on Python floats and on numpy arrays
(rtol 1e-12).  Sampling ranges are looked up by parameter name in ``RANGES``; adding a
function to the check is one line in ``CASES``.  ``test_every_physics_function_is_checked``
fails when a public physics function is in neither ``CASES`` nor ``NOT_SYMBOLIC``.
"""

from __future__ import annotations

import inspect
import re
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pytest

from planner import mathops, physics

RTOL = 1e-12
POINTS = 25

#: Sampling interval of each parameter, by name: physically sensible, signs included.
RANGES = {
    # speeds [m s^-1] and angles
    "speed": (0.5, 40.0),
    "car_speed": (0.5, 40.0),
    "air_speed": (-40.0, 40.0),
    "axial_air_speed": (-15.0, 45.0),
    "lateral_air_speed": (-15.0, 15.0),
    "speed_star": (0.0, 0.3),
    "dimensionless_speed_value": (0.0, 0.3),
    "dimensionless_wind": (-0.05, 0.05),
    "drag_speed_value": (150.0, 300.0),
    "wind_speed": (0.0, 15.0),
    "wind_east": (-10.0, 10.0),
    "wind_north": (-10.0, 10.0),
    "car_heading_deg": (0.0, 360.0),
    "wind_from_deg": (0.0, 360.0),
    "yaw_angle": (-0.6, 0.6),
    "grade_angle_value": (-0.15, 0.15),
    "rise_over_run": (-0.15, 0.15),
    "rise_per_distance": (-0.15, 0.15),
    # the car
    "mass": (150.0, 450.0),
    "effective_mass": (150.0, 480.0),
    "weight": (1500.0, 4500.0),
    "normal_weight": (1500.0, 4500.0),
    "drag_area": (0.05, 0.3),
    "lift_area": (-0.1, 0.1),
    "frontal_area": (0.8, 2.0),
    "inlet_area": (0.001, 0.02),
    "outlet_area": (0.001, 0.02),
    "length": (1.0, 6.0),
    "wheel_radius": (0.2, 0.3),
    "mu1": (0.002, 0.01),
    "mu2": (0.0, 3e-4),
    "drag_factor": (0.5, 1.5),
    "mass_ratio": (1.0, 1.1),
    # coefficients [-]
    "drag_coefficient_value": (0.05, 0.3),
    "friction_coefficient": (0.0, 0.1),
    "pressure_coefficient": (0.0, 0.2),
    "ventilation_coefficient": (0.0, 0.02),
    "lift_coefficient": (-0.3, 0.3),
    "pitching_moment_coefficient_value": (-0.3, 0.3),
    "dimensionless_mu2_value": (0.0, 0.05),
    "dimensionless_acceleration_value": (-0.1, 0.1),
    "drag_star": (0.0, 0.05),
    "rolling_star": (0.002, 0.01),
    "grade_star": (-0.1, 0.1),
    "tractive_star": (-0.1, 0.2),
    # the air
    "density": (0.9, 1.3),
    "pressure": (8.0e4, 1.05e5),
    "temperature": (250.0, 320.0),
    "viscosity": (1.6e-5, 2.0e-5),
    "dynamic_pressure_value": (1.0, 1000.0),
    "inlet_gauge_pressure": (-50.0, 100.0),
    "outlet_gauge_pressure": (-50.0, 100.0),
    "mass_flow": (0.0, 0.1),
    "inlet_velocity_x": (0.0, 30.0),
    "outlet_velocity_x": (0.0, 30.0),
    # forces [N], moments, accelerations, powers
    "force": (-500.0, 1000.0),
    "tractive": (-500.0, 1000.0),
    "tractive_force": (-500.0, 1000.0),
    "drag": (-20.0, 100.0),
    "rolling": (0.0, 50.0),
    "weight_along": (-400.0, 400.0),
    "lift": (-200.0, 200.0),
    "moment": (-500.0, 500.0),
    "torque": (-200.0, 200.0),
    "acceleration": (-2.0, 2.0),
    "acceleration_value": (-2.0, 2.0),
    "drive_force": (0.0, 1000.0),
    "regen_force": (0.0, 500.0),
    "drive_efficiency": (0.7, 0.98),
    "regen_efficiency": (0.0, 0.9),
    "aux_power": (0.0, 100.0),
    "solar_power": (0.0, 1500.0),
}

#: A drag-yaw table like the falling solar-racer curve of fig. 2.14 (illustrative).
YAW_FACTOR = physics.YawDragFactor([0.0, 5.0, 10.0, 15.0, 20.0], [1.0, 0.97, 0.9, 0.82, 0.76])


@dataclass(frozen=True)
class Case:
    """One physics function to evaluate symbolically and numerically.

    ``omit`` names parameters left at their defaults (e.g. road_load's still-air path).
    """

    function: object
    name: str = ""
    omit: tuple = field(default=())

    @property
    def id(self):
        return self.name or self.function.__name__

    def parameters(self):
        """Names of the parameters to sample, in signature order."""
        signature = inspect.signature(self.function)
        return [n for n in signature.parameters if n not in self.omit]


#: Every physics function the optimiser, the re-simulator and the plots evaluate.
CASES = [
    Case(physics.road_load),
    Case(physics.road_load, name="road_load-still-air", omit=("axial_air_speed",)),
    Case(physics.signed_drag),
    Case(physics.relative_wind),
    Case(physics.relative_wind_from_velocity),
    Case(YAW_FACTOR.__call__, name="YawDragFactor.__call__"),
    Case(physics.rolling_resistance),
    Case(physics.rolling_resistance, name="rolling_resistance-no-lift", omit=("lift",)),
    Case(physics.rolling_resistance_coefficient),
    Case(physics.weight_along_road),
    Case(physics.weight_normal_to_road),
    Case(physics.dynamic_pressure),
    Case(physics.lift_force),
    Case(physics.acceleration),
    Case(physics.wheel_power),
    Case(physics.drag_speed),
    Case(physics.air_density),
    Case(physics.battery_power),
    Case(physics.traction_energy_per_metre),
    Case(physics.grade_angle),
    Case(physics.climb_angle),
    Case(physics.headwind_component),
    Case(physics.air_viscosity),
    Case(physics.reynolds_number),
    Case(physics.drag_coefficient),
    Case(physics.drag_force),
    Case(physics.ventilation_drag),
    Case(physics.force_coefficient),
    Case(physics.pitching_moment),
    Case(physics.pitching_moment_coefficient),
    Case(physics.tractive_force_from_torque),
    Case(physics.wheel_torque),
    Case(physics.steady_tractive_force),
    Case(physics.tractive_force),
    Case(physics.dimensionless_speed),
    Case(physics.dimensionless_force),
    Case(physics.dimensionless_acceleration),
    Case(physics.dimensionless_mu2),
    Case(physics.dimensionless_drag),
    Case(physics.dimensionless_rolling),
    Case(physics.dimensionless_grade_force),
    Case(physics.dimensionless_tractive_force),
    Case(physics.dimensionless_power),
]

#: Public callables of planner.physics that are deliberately not symbolic, and why.
NOT_SYMBOLIC = {
    "YawDragFactor": "its constructor fits a table with numpy; __call__ is checked above",
}


def _outputs(result):
    """A physics result as a list of outputs (some functions return tuples)."""
    return list(result) if isinstance(result, tuple) else [result]


def _samples(case):
    """Random points for each sampled parameter, reproducible per case."""
    rng = np.random.default_rng(_seed(case.id))
    names = case.parameters()
    missing = [n for n in names if n not in RANGES]
    assert not missing, f"{case.id}: add a sampling range to RANGES for {missing}"
    return {n: rng.uniform(*RANGES[n], POINTS) for n in names}


def _seed(text):
    """A stable seed from a case id (Python's hash() is salted per process)."""
    return sum((i + 1) * ord(c) for i, c in enumerate(text))


def _casadi_function(case, symbol_type):
    """The physics of ``case`` as a CasADi Function of scalar SX or MX symbols."""
    names = case.parameters()
    symbols = [symbol_type.sym(n) for n in names]
    outputs = [symbol_type(o) for o in _outputs(case.function(**dict(zip(names, symbols))))]
    name = "_".join(part for part in re.split(r"[^A-Za-z0-9]+", case.id) if part)
    return ca.Function(name, symbols, outputs)


@pytest.mark.parametrize("symbol_type", [ca.SX, ca.MX], ids=["SX", "MX"])
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_symbolic_equals_numeric(case, symbol_type):
    """CasADi (SX/MX) == numpy arrays == Python floats, at random points."""
    samples = _samples(case)
    names = case.parameters()
    function = _casadi_function(case, symbol_type)
    assert function.n_in() == len(names)

    # The whole sample at once through map(), one column per point.
    mapped = function.map(POINTS)
    symbolic = mapped(*[samples[n].reshape(1, -1) for n in names])
    symbolic = symbolic if isinstance(symbolic, tuple) else (symbolic,)
    symbolic = [np.asarray(s).ravel() for s in symbolic]

    arrays = [np.broadcast_to(np.asarray(o, dtype=float), (POINTS,))
              for o in _outputs(case.function(**samples))]
    assert len(arrays) == len(symbolic)
    for k, (sym, arr) in enumerate(zip(symbolic, arrays)):
        np.testing.assert_allclose(sym, arr, rtol=RTOL, atol=0, err_msg=f"{case.id} output {k}")

    for i in range(POINTS):
        point = {n: float(samples[n][i]) for n in names}
        floats = _outputs(case.function(**point))
        single = function(*point.values())
        single = single if isinstance(single, tuple) else (single,)
        for k, (value, sym) in enumerate(zip(floats, single)):
            assert isinstance(float(value), float)
            assert float(sym) == pytest.approx(float(value), rel=RTOL, abs=0), (
                f"{case.id} output {k} at {point}"
            )


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_symbolic_derivatives_are_finite(case):
    """IPOPT needs derivatives: the SX Jacobian exists and is finite at the sample."""
    samples = _samples(case)
    names = case.parameters()
    symbols = [ca.SX.sym(n) for n in names]
    inputs = ca.vertcat(*symbols)
    outputs = ca.vertcat(*[ca.SX(o) for o in _outputs(case.function(**dict(zip(names, symbols))))])
    jacobian = ca.Function("jacobian_of_case", [inputs], [ca.jacobian(outputs, inputs)])
    for i in range(POINTS):
        value = np.asarray(jacobian(np.array([samples[n][i] for n in names])))
        assert np.all(np.isfinite(value)), f"{case.id}: non-finite Jacobian at point {i}"


def test_every_physics_function_is_checked():
    """A new public function in planner.physics must be added to CASES (one line)."""
    public = {
        name
        for name, member in inspect.getmembers(physics)
        if not name.startswith("_")
        and (inspect.isfunction(member) or inspect.isclass(member))
        and member.__module__ == physics.__name__
    }
    checked = {c.function.__name__ for c in CASES if inspect.isfunction(c.function)}
    unchecked = sorted(public - checked - set(NOT_SYMBOLIC))
    assert not unchecked, f"add a Case line for {unchecked} to tests/test_mathops.py"


# ---- mathops itself ------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, reference",
    [("sin", np.sin), ("cos", np.cos), ("tan", np.tan), ("arctan", np.arctan),
     ("arcsin", np.arcsin), ("sqrt", np.sqrt), ("exp", np.exp)],
)
def test_mathops_unary_dispatch(name, reference):
    """On SX, MX and DM each elementary function gives numpy's answer (on floats and arrays
    it is numpy's function itself, so only its type is checked there)."""
    function = getattr(mathops, name)
    assert isinstance(function(np.linspace(0.1, 0.9, 5)), np.ndarray)
    for symbol_type in (ca.SX, ca.MX):
        s = symbol_type.sym("x")
        f = ca.Function("f", [s], [function(s)])
        assert float(f(0.7)) == pytest.approx(reference(0.7), rel=RTOL)
    assert float(function(ca.DM(0.7))) == pytest.approx(reference(0.7), rel=RTOL)


def test_mathops_arctan2_and_smooth_abs():
    y, x = np.array([1.0, -1.0, 1.0, -1.0]), np.array([1.0, 1.0, -1.0, -1.0])
    sy, sx = ca.SX.sym("y"), ca.SX.sym("x")
    f = ca.Function("f", [sy, sx], [mathops.arctan2(sy, sx)])
    for yi, xi in zip(y, x):
        assert float(f(yi, xi)) == pytest.approx(np.arctan2(yi, xi), rel=RTOL)
    assert mathops.is_symbolic(sy) and mathops.is_symbolic(1.0, ca.DM(2.0))
    assert not mathops.is_symbolic(1.0, np.ones(3))
    # smooth_abs: exact width at 0, error width^2/(2|x|) away from it.
    assert mathops.smooth_abs(0.0, 0.01) == pytest.approx(0.01, rel=1e-15)
    assert mathops.smooth_abs(-3.0, 0.01) - 3.0 == pytest.approx(0.01**2 / 6.0, rel=1e-4)
