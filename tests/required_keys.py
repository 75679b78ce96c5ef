"""The keys every scenario must state, filled in for tests that vary other keys.

A scenario file or dict must state the car, the battery and the sun (INTERFACE.md: no
silent defaults).  Tests that are about something else build partial dicts; they pass
them through :func:`with_required_keys`, which adds the required keys they leave out,
with the values of the reference car below (the values the planner once took silently,
so the tests' races are the ones they always were).  The product itself has no such
defaults.
"""

from __future__ import annotations

import copy

#: The reference car, battery and sun of the tests.
REQUIRED_FOR_TESTS = {
    "car": {
        "mass_kg": 338.0,
        "drag_area_m2": 0.11,
        "mu1": 0.004,
        "drive_efficiency": 0.90,
        "max_drive_power_w": 5000.0,
    },
    "battery": {"capacity_wh": 5000.0},
    "solar": {"model": "constant", "power_w": 800.0},
}


def with_required_keys(data: dict) -> dict:
    """A copy of the scenario dict ``data`` with every required key it leaves out added.

    A drag given as ``drag_coefficient`` (with ``frontal_area_m2``) is kept as it is; a
    sun whose ``model`` is given is completed only when it is the constant sun; a dict
    that states a sun model other than the constant one must state its keys itself.

    Parameters
    ----------
    data : dict of sections, as TOML gives them

    Returns
    -------
    dict, the input left unchanged
    """
    complete = copy.deepcopy(data)
    car = complete.setdefault("car", {})
    for key, value in REQUIRED_FOR_TESTS["car"].items():
        if key == "drag_area_m2" and "drag_coefficient" in car:
            continue
        car.setdefault(key, value)
    complete.setdefault("battery", {}).setdefault("capacity_wh", REQUIRED_FOR_TESTS["battery"]["capacity_wh"])
    solar = complete.setdefault("solar", {})
    solar.setdefault("model", "constant")
    if solar["model"] == "constant":
        solar.setdefault("power_w", REQUIRED_FOR_TESTS["solar"]["power_w"])
    return complete
