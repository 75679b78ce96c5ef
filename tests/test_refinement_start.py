"""A refinement round starts IPOPT at the last round's solution read on the finer mesh
(:class:`planner.ocp.guesses.SolvedValues`), with its multipliers
(:mod:`planner.ocp.multipliers`, tested in ``tests/test_multipliers.py``).

The values expected here are arithmetic on small hand-made solutions: states linear in
distance between the old nodes, an interval-constant force kept by both halves of a
split interval, Hermite-Simpson's node and midpoint values back exactly on the old mesh,
each phase read from its own.  Catches a force shifted by one interval, midpoints and
nodes interleaved in the wrong order, or a phase read from its neighbour.  (That the
refined plans are the same optimum is the built-in scenarios' regression tests' work.)
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.ocp.guesses import SolvedValues


def trapezoidal_phase(offset_m=0.0, scale=1.0):
    nodes = offset_m + np.array([0.0, 100.0, 300.0])
    values = {
        "speed": scale * np.array([10.0, 12.0, 11.0]),
        "time": np.array([0.0, 9.0, 26.0]),
        "energy": np.array([1000.0, 990.0, 970.0]),
        "drive": scale * np.array([50.0, 70.0]),
        "regen": np.array([0.0, 5.0]),
        "brake": np.array([1.0, 0.0]),
    }
    return nodes, values


def test_a_split_mesh_interpolates_the_states_and_keeps_each_interval_force():
    nodes, values = trapezoidal_phase()
    read = SolvedValues([nodes], [values])(np.array([0.0, 50.0, 100.0, 200.0, 300.0]), 0.0, 1000.0)
    assert read["speed"] == pytest.approx([10.0, 11.0, 12.0, 11.5, 11.0])
    assert read["time"] == pytest.approx([0.0, 4.5, 9.0, 17.5, 26.0])
    assert read["energy"] == pytest.approx([1000.0, 995.0, 990.0, 980.0, 970.0])
    assert read["controls"]["drive"] == pytest.approx([50.0, 50.0, 70.0, 70.0])
    assert read["controls"]["regen"] == pytest.approx([0.0, 0.0, 5.0, 5.0])
    assert read["controls"]["brake"] == pytest.approx([1.0, 1.0, 0.0, 0.0])


def test_hermite_simpson_values_come_back_on_their_own_mesh():
    nodes = np.array([0.0, 100.0, 300.0])
    values = {
        "speed": np.array([10.0, 12.0, 11.0]), "speed_mid": np.array([11.5, 11.8]),
        "time": np.array([0.0, 9.0, 26.0]), "energy": np.array([1000.0, 990.0, 970.0]),
    }
    for k, name in enumerate(("drive", "regen", "brake")):
        values[name] = np.array([10.0, 20.0, 30.0]) + k
        values[name + "_mid"] = np.array([15.0, 27.0]) + k
    read = SolvedValues([nodes], [values])(nodes, 0.0, 1000.0)
    assert read["controls"]["speed_mid"] == pytest.approx(values["speed_mid"])
    for name in ("drive", "regen", "brake"):
        assert read["controls"][name] == pytest.approx(values[name])
        assert read["controls"][name + "_mid"] == pytest.approx(values[name + "_mid"])
    # an interval split at its midpoint: the new node is the old midpoint, the new
    # midpoints lie half-way between it and the old nodes
    split = SolvedValues([nodes], [values])(np.array([0.0, 50.0, 100.0, 300.0]), 0.0, 1000.0)
    assert split["controls"]["drive"] == pytest.approx([10.0, 15.0, 20.0, 30.0])
    assert split["controls"]["drive_mid"] == pytest.approx([12.5, 17.5, 27.0])
    assert split["controls"]["speed_mid"] == pytest.approx([10.75, 11.75, 11.8])


def test_each_phase_is_read_from_its_own():
    first, second = trapezoidal_phase(), trapezoidal_phase(offset_m=300.0, scale=2.0)
    solved = SolvedValues([first[0], second[0]], [first[1], second[1]])
    read = solved(np.array([300.0, 400.0, 500.0, 600.0]), 26.0, 970.0)
    assert read["speed"] == pytest.approx([20.0, 24.0, 23.0, 22.0])
    assert read["controls"]["drive"] == pytest.approx([100.0, 140.0, 140.0])
