"""Exchange rates: the optimum's sensitivity to the scenario's numbers, from the solve itself.

The NLP ``min f(x, p)  s.t.  g(x, p) in [lbg, ubg], x in [lbx, ubx]`` has the scenario's
numbers as its parameters ``p`` (:mod:`planner.ocp.parameters`).  At a regular optimum
whose active set does not change for small changes of ``p``, the envelope theorem (the
first-order parametric sensitivity of nonlinear programming) gives the derivative of the
optimal objective as the partial derivative of the Lagrangian,
``df*/dp = df/dp + lam_g' dg/dp``; IPOPT's multipliers at the solution give it without a
re-solve (CasADi's ``lam_p``, which is ``-df*/dp``).  The objective is the arrival over
:attr:`planner.ocp.nlp.RaceNLP.objective_scale`, so the arrival's rate is
``-lam_p * objective_scale`` [s per unit]; for a race for distance the objective is minus
the distance over the route length and the rate is in metres per unit.

What it assumes: the active set is the same on both sides (a speed limit that starts or
stops binding, a stop moving to the next day, makes the rate one-sided); the objective's
small prices (driving and braking at once, friction braking, spilled sun) count with the
arrival, about 1e-4 of it; the rate is that of the NLP's optimum on the plan's mesh, not
of the plan's post-processing (the battery's interior-point slack given back).  Where the
battery's bounds do not bind anywhere (never empty, never full, the finish above its
least charge), energy is worth nothing: the rates of the numbers that act only through
the battery are exactly 0, and the summary says so.
"""

from __future__ import annotations

import numpy as np

from ..plan import J_PER_WH
from .parameters import EFFICIENCY_KEYS, sun_keys_in

#: A battery bound counts as binding when the plan comes within this share of the
#: capacity of it [-] (an inactive bound's interior-point gap is about 1e-8 of it).
BINDING_SHARE = 1e-3
#: The keys that act on the plan only through the battery.
BATTERY_ONLY_KEYS = ("car.aux_power_w", "battery.capacity_wh", "battery.initial_soc") + EFFICIENCY_KEYS


def battery_binds(ctx, values) -> bool:
    """True when any of the battery's bounds comes within :data:`BINDING_SHARE` of the
    capacity of the solution's battery (its node values, each phase's [J])."""
    margin = BINDING_SHARE * ctx.capacity_j
    energy = np.concatenate([np.asarray(v["energy"], dtype=float) for v in values])
    final = float(values[-1]["energy"][-1])
    return bool(
        np.min(energy) <= ctx.min_energy_j + margin
        or np.max(energy) >= ctx.max_energy_j - margin
        or final <= ctx.final_min_energy_j + margin
    )


def exchange_rates(ctx, keys, values_of_keys, gradient, values) -> tuple[dict, list]:
    """The summary's ``exchange_rates`` and the notes that go with them.

    Parameters
    ----------
    ctx : the race (its battery's bounds)
    keys : dotted scenario keys
    values_of_keys : their values [units of the keys]
    gradient : derivative of the arrival [s per unit], or of minus the distance for a
        race for distance [m per unit], by key
    values : the solution's physical values of each phase (the battery nodes)
    """
    distance = ctx.end_s is not None
    unit, percent = ("metres_per_unit", "metres_per_percent") if distance else ("seconds_per_unit", "seconds_per_percent")
    binds = battery_binds(ctx, values)
    energy_only = set(BATTERY_ONLY_KEYS) | set(sun_keys_in(keys))
    rates, zero = {}, []
    for key, value, slope in zip(keys, values_of_keys, gradient):
        rate = -float(slope) if distance else float(slope)
        if not binds and key in energy_only:
            rate = 0.0
            zero.append(key)
        rates[key] = {unit: rate, percent: rate * float(value) / 100.0 + 0.0}  # + 0.0: no -0
    notes = []
    if zero:
        notes.append(
            f"the battery's bounds never bind (it stays {BINDING_SHARE * ctx.capacity_j / J_PER_WH:.1f} Wh or more from "
            f"empty, full and the finish's least charge): energy is worth nothing, so {', '.join(zero)} change nothing (exactly 0)"
        )
    return rates, notes


def rates_table(rates: dict, values: dict) -> list[str]:
    """The exchange rates as lines of a table: key, value, per unit, per 1 %."""
    if not rates:
        return ["no exchange rates"]
    first = next(iter(rates.values()))
    per_unit = "seconds_per_unit" if "seconds_per_unit" in first else "metres_per_unit"
    per_percent = per_unit.replace("unit", "percent")
    label = "s" if per_unit.startswith("seconds") else "m"
    lines = [f"{'key':28s} {'value':>12s} {label + ' per unit':>16s} {label + ' per 1 %':>12s}"]
    for key, rate in rates.items():
        lines.append(f"{key:28s} {values[key]:12.6g} {rate[per_unit]:16.6g} {rate[per_percent]:12.4g}")
    return lines
