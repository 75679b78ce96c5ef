"""The scenario's numbers as NLP parameters.

The car's, battery's and sun's scalar numbers enter the NLP as its parameter vector
``p`` (``casadi.nlpsol``'s), by dotted scenario key, so that one built solver serves
other values of them, and IPOPT's multipliers give the optimum's sensitivity to each
(:mod:`planner.ocp.sensitivity`).  The sun enters as a multiplier of the sun model's
power: ``solar.power_w`` for a constant sun, ``solar.array_efficiency`` times
``solar.array_area_m2`` for a sun from irradiance, relative to the values the NLP was
built with (the sun model's numbers are laid into the NLP as they are; a race without
sun has no sun parameter).  The battery's
capacity scales every battery node together with its bounds (the nodes are in units of
the capacity the bounds were laid for), and the race's initial energy is
``initial_soc * capacity``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..solar import ConstantSolar

#: The car's keys that are parameters (without ``[motor]``, also the efficiencies).
CAR_KEYS = ("car.mass_kg", "car.effective_mass_ratio", "car.drag_area_m2", "car.lift_area_m2", "car.mu1", "car.mu2_s_per_m", "car.aux_power_w")
EFFICIENCY_KEYS = ("car.drive_efficiency", "car.regen_efficiency")
BATTERY_KEYS = ("battery.capacity_wh", "battery.initial_soc")
#: The model number each car key sets (:data:`planner.problem.MODEL_NUMBERS`, named as the keys).
_MODEL_NUMBER = {key: key.split(".")[1] for key in CAR_KEYS + EFFICIENCY_KEYS}


def sun_keys(solar_model) -> tuple:
    """The keys whose product scales the sun model's power: ``solar.power_w`` (constant
    sun), the array's efficiency and area (a sun from irradiance), none for a table of
    the array's power."""
    base = getattr(solar_model, "base", solar_model)  # the warm-array wrapper's own model
    if isinstance(base, ConstantSolar):
        return ("solar.power_w",)
    if getattr(base, "per_array", True):
        return ("solar.array_efficiency", "solar.array_area_m2")
    return ()


def scenario_value(scenario, key: str) -> float:
    """A dotted key's value in the scenario [its unit]."""
    section, name = key.split(".")
    return float(getattr(getattr(scenario, section), name))


@dataclass
class RaceParameters:
    """The NLP's parameters: their keys, the values the NLP was built with, its symbol.

    Attributes
    ----------
    keys : dotted scenario keys, in ``p``'s order
    built : their values when the NLP was built [units of the keys]
    symbol : ``p``, an MX column
    """

    keys: tuple
    built: np.ndarray
    symbol: object

    @classmethod
    def of(cls, scenario, model) -> "RaceParameters":
        """The parameters of a race's scenario and car model."""
        keys = list(CAR_KEYS)
        if not model.has_motor_losses:
            keys += EFFICIENCY_KEYS
        sun = sun_keys(model.solar_model)
        if _product(scenario_value(scenario, key) for key in sun) <= 0.0:
            sun = ()  # no sun: its multiplier would be 0 / 0
        keys += list(BATTERY_KEYS) + list(sun)
        values = np.array([scenario_value(scenario, key) for key in keys], dtype=float)
        return cls(tuple(keys), values, ca.MX.sym("p", len(keys)))

    def values_of(self, scenario) -> np.ndarray:
        """The values of these keys in ``scenario`` (another case of the same race)."""
        return np.array([scenario_value(scenario, key) for key in self.keys], dtype=float)

    def _named(self, p):
        return {key: p[i] for i, key in enumerate(self.keys)}

    def model_numbers(self, p=None) -> dict:
        """Model numbers (:data:`planner.problem.MODEL_NUMBERS`) as expressions of ``p``
        (the symbol when None; numbers for a numeric ``p``)."""
        named = self._named(self.symbol if p is None else p)
        numbers = {_MODEL_NUMBER[key]: value for key, value in named.items() if key in _MODEL_NUMBER}
        numbers["capacity_j"] = named["battery.capacity_wh"] * 3600.0
        sun = sun_keys_in(self.keys)
        if sun:
            built = dict(zip(self.keys, self.built))
            numbers["sun_scale"] = _product(named[k] for k in sun) / _product(built[k] for k in sun)
        return numbers

    def capacity_ratio(self, p=None):
        """The capacity over the one the NLP was built with [-]."""
        named = self._named(self.symbol if p is None else p)
        return named["battery.capacity_wh"] / self.built[self.keys.index("battery.capacity_wh")]

    def initial_energy_j(self, p=None):
        """The battery at the race's start [J]: ``initial_soc * capacity``."""
        named = self._named(self.symbol if p is None else p)
        return named["battery.initial_soc"] * (named["battery.capacity_wh"] * 3600.0)


def sun_keys_in(keys) -> tuple:
    """The sun's keys among ``keys``."""
    return tuple(key for key in keys if key.startswith("solar."))


def _product(values):
    result = 1.0
    for value in values:
        result = result * value
    return result
