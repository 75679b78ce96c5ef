"""IPOPT's multipliers carried from one race NLP to another (:mod:`planner.ocp.multipliers`).

Built on small programs laid by hand, so that every multiplier's expected value is
arithmetic written here: kept and laid back into the same program they come back
exactly; into a program scaled otherwise they come back in its units; on a mesh that
splits an interval, each half gets the price of the road it stands for.  Catches a
multiplier laid back in the units of the program that made it (objective or variable
scale), a group read from the wrong phase, or a split interval handed the whole
interval's price.  (That the rest of a race starts at its plan's multipliers, and that
they are the rest's own optimum's, is tested in ``tests/test_replan.py``.)
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from planner.ocp.multipliers import RaceMultipliers
from planner.ocp.program import Program


def program(nodes_per_phase, speed_scale=20.0, row_scale=60.0):
    """Per phase: node speeds, interval forces, two rows per interval, a link row; and a day's end."""
    laid = Program()
    for index, n in enumerate(nodes_per_phase):
        speed = laid.variable(f"speed_{index}", n, speed_scale, 0.0, 30.0, 10.0)
        force = laid.variable(f"drive_{index}", n - 1, 3000.0, 0.0, 1e4, 0.0)
        laid.constrain(ca.vec(ca.repmat(force.T, 2, 1)), 1.0, name=f"motion_{index}")
        laid.constrain(speed[-1], row_scale, name=f"link_time_{index}")
    laid.variable("night_2", 1, 1e4, 0.0, 1e5, 5e4)
    return laid


def test_multipliers_come_back_into_the_same_program_exactly():
    nodes = [np.linspace(0.0, 4000.0, 5), np.linspace(4000.0, 9000.0, 6)]
    laid = program([5, 6])
    variables, rows = laid.sizes
    rng = np.random.default_rng(3)
    raw = {"lam_x": rng.normal(size=variables), "lam_g": rng.normal(size=rows)}
    kept = RaceMultipliers.of(laid, raw, nodes, objective_scale=1000.0)
    lam_x, lam_g = kept.warm(laid, nodes, objective_scale=1000.0)
    np.testing.assert_allclose(lam_x, raw["lam_x"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(lam_g, raw["lam_g"], rtol=1e-12, atol=1e-15)


def test_multipliers_come_back_in_the_units_of_the_new_program():
    """The speed scale halved and the objective's scale quartered: a speed bound's raw
    multiplier doubles (1000 * 10 / (20 * 250)); a row's scale 60 -> 30 halves it then
    quadruples it; the unscaled motion rows quadruple; the day's end quadruples."""
    nodes = [np.linspace(0.0, 4000.0, 5)]
    old, new = program([5]), program([5], speed_scale=10.0, row_scale=30.0)
    variables, rows = old.sizes
    rng = np.random.default_rng(4)
    raw = {"lam_x": rng.normal(size=variables), "lam_g": rng.normal(size=rows)}
    kept = RaceMultipliers.of(old, raw, nodes, objective_scale=1000.0)
    lam_x, lam_g = kept.warm(new, nodes, objective_scale=250.0)
    speeds, forces, night = slice(0, 5), slice(5, 9), slice(9, 10)
    np.testing.assert_allclose(lam_x[speeds], 2.0 * raw["lam_x"][speeds], rtol=1e-12)
    np.testing.assert_allclose(lam_x[forces], 4.0 * raw["lam_x"][forces], rtol=1e-12)
    np.testing.assert_allclose(lam_x[night], 4.0 * raw["lam_x"][night], rtol=1e-12)
    np.testing.assert_allclose(lam_g[:8], 4.0 * raw["lam_g"][:8], rtol=1e-12)
    np.testing.assert_allclose(lam_g[8], 2.0 * raw["lam_g"][8], rtol=1e-12)


def test_a_split_interval_takes_the_price_of_its_own_road():
    """Interval prices proportional to the intervals' lengths (one price per metre):
    on a mesh that splits the first 1 km interval in two and starts 3 km later on the
    whole route (a re-plan's rest), each half carries half the price, the rest theirs."""
    nodes = np.array([0.0, 1000.0, 3000.0, 6000.0])
    old = program([4])
    variables, rows = old.sizes
    per_metre = np.array([1.0, -2.0])  # the two motion rows' prices per metre [s per unit per m]
    lengths = np.diff(nodes)
    lam_g = np.zeros(rows)
    lam_g[:6] = (lengths[:, None] * per_metre[None, :]).ravel()
    kept = RaceMultipliers.of(old, {"lam_x": np.zeros(variables), "lam_g": lam_g}, [nodes], objective_scale=1.0)
    rest = kept.shifted(-3000.0)  # the whole route's 3 km is the rest's 0
    split = np.array([0.0, 500.0, 1000.0, 3000.0, 6000.0]) - 3000.0
    new = program([5])
    _, laid = rest.warm(new, [split], objective_scale=1.0)
    expected = (np.diff(split)[:, None] * per_metre[None, :]).ravel()
    np.testing.assert_allclose(laid[:8], expected, rtol=1e-12)


def test_a_phase_is_read_from_the_old_phase_that_holds_it():
    """Two old phases with different prices; a new one lying inside the second reads the second's."""
    nodes = [np.linspace(0.0, 4000.0, 5), np.linspace(4000.0, 9000.0, 6)]
    old = program([5, 6])
    variables, rows = old.sizes
    lam_x = np.zeros(variables)
    lam_x[0:5], lam_x[9:15] = 1.0, 7.0  # speed_0's and speed_1's bounds
    kept = RaceMultipliers.of(old, {"lam_x": lam_x, "lam_g": np.zeros(rows)}, nodes, objective_scale=1.0)
    inside = kept.read("speed", np.linspace(5000.0, 8000.0, 4), 4)
    # in seconds per m/s (the raw multiplier over the speed scale, 20 m/s), per metre of
    # road: the new nodes stand for 1 km (500 m at the ends), the old ones 1 km
    assert inside == pytest.approx(7.0 / 20.0 * np.array([0.5, 1.0, 1.0, 0.5]))
