"""IPOPT's multipliers of a solved race, kept phase by phase along the route, so that a
re-plan of the rest of the race starts IPOPT at the duals as well as at the values.

From a plan's own state a re-plan's optimum is the plan's rest (the principle of
optimality), and so are its multipliers: each constraint's price in seconds of arrival
per unit of the constraint.  Started at the plan's values alone, IPOPT spends most of a
warm re-plan finding those prices again (the rest of the WSC from half-way: 11 iterations,
against 4 to 5 from the plan's multipliers and 3 from the rest's own).  Refinement rounds
start from the last round's the same way.  Each multiplier is stored in physical units, per second of arrival and per
unit of its variable or row, so that it carries over to an NLP scaled otherwise; a
phase's groups are read at the distances of the new nodes or intervals.  A collocated
row's price is the price density of its continuous constraint times the road it stands
for, so the groups are kept per metre and read back times the new mesh's lengths (a
re-plan's first interval is cut by the car's place; a refined mesh splits intervals).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .phases import phase_holding

#: Widest row group laid per interval (rows per interval) [-].
MOST_ROWS_PER_INTERVAL = 8
#: Shortest road an entry is taken to stand for (a phase's lone end node) [m].
MIN_LENGTH_M = 1e-3


def _split(name: str):
    """(kind, phase index) of a phase's group name such as ``"speed_mid_3"``, or None."""
    kind, _, index = name.rpartition("_")
    return (kind, int(index)) if kind and index.isdigit() and kind != "night" else None


def _along(size: int, nodes_m: np.ndarray):
    """Where a group's entries sit: ``(distances [m], lengths [m], width)`` per node or
    per interval (the length of road each entry stands for), or None."""
    n = nodes_m.size
    steps = np.diff(nodes_m)
    if size == n:
        return nodes_m, 0.5 * (np.r_[steps, 0.0] + np.r_[0.0, steps]), 1
    if n > 1 and size % (n - 1) == 0 and size // (n - 1) <= MOST_ROWS_PER_INTERVAL:
        return 0.5 * (nodes_m[1:] + nodes_m[:-1]), steps, size // (n - 1)
    return None


@dataclass
class RaceMultipliers:
    """A solved race's multipliers, by phase and group, in seconds of arrival per unit.

    Attributes
    ----------
    phases : per phase, ``(node distances [m], {kind: (entry distances [m] or None, values)})``
        with ``values`` of shape (entries, width), per metre of road each entry stands
        for [s per unit per m] (scalar groups: no distances, per entry [s per unit])
    single : multipliers of the race's own variables (``night_3``: a day's end) by name
    offset_m : distance of the solve's route start on the whole route [m]
    """

    phases: list
    single: dict = field(default_factory=dict)
    offset_m: float = 0.0

    @classmethod
    def of(cls, program, raw: dict, nodes: list, objective_scale: float):
        """The multipliers of a solution: ``raw`` holds IPOPT's ``lam_x`` and ``lam_g``,
        ``nodes`` each phase's node distances [m], ``objective_scale`` the objective's
        unit [s] (the arrival over it)."""
        phases = [(np.asarray(n, dtype=float), {}) for n in nodes]
        single = {}
        groups = [(program.variable_groups(), raw["lam_x"]), (program.row_groups(), raw["lam_g"])]
        for table, lam in groups:
            for name, (sl, scale) in table.items():
                physical = lam[sl] * objective_scale / scale
                parsed = _split(name)
                if parsed is None:
                    single[name] = physical
                    continue
                kind, index = parsed
                if index >= len(phases):
                    continue
                where = _along(physical.size, phases[index][0])
                if where is None:
                    phases[index][1][kind] = (None, physical.reshape(-1, 1))
                else:
                    # a collocated row's price grows with the road it stands for: kept per metre
                    at, lengths, width = where
                    phases[index][1][kind] = (at, physical.reshape(-1, width) / np.maximum(lengths, MIN_LENGTH_M)[:, None])
        return cls(phases, single)

    def shifted(self, offset_m: float) -> "RaceMultipliers":
        """The same multipliers with their distances ``offset_m`` further along [m]."""
        return replace(self, offset_m=self.offset_m + float(offset_m))

    def read(self, kind: str, nodes_m, size: int, offset_m: float = 0.0):
        """The multipliers of group ``kind`` (``"battery"``, ``"speed"``, ``"link_time"``...)
        for a phase with node distances ``nodes_m`` [m] on a route starting ``offset_m``
        along the whole route, laid as ``size`` entries (per node or per interval, as
        the group is), read from the phase that holds it [s per unit]; None where it has
        no such group."""
        nodes = np.asarray(nodes_m, dtype=float) + offset_m - self.offset_m
        _, groups = phase_holding(self.phases, nodes)
        if kind not in groups:
            return None
        where_old, old = groups[kind]
        if where_old is None:
            return old.ravel() if old.size == size else None
        where_new = _along(size, nodes)
        if where_new is None or where_new[2] != old.shape[1] or where_old.size < 2:
            return None
        at, lengths, width = where_new
        per_metre = np.column_stack([np.interp(at, where_old, old[:, k]) for k in range(width)])
        return (per_metre * np.maximum(lengths, MIN_LENGTH_M)[:, None]).ravel()

    def warm(self, program, nodes: list, objective_scale: float, offset_m: float = 0.0):
        """IPOPT's ``lam_x0`` and ``lam_g0`` for a new race NLP (``program``) whose phases
        have node distances ``nodes`` [m] on a route starting ``offset_m`` along the whole
        route, its objective the arrival over ``objective_scale`` [s]: each group read
        (:meth:`read`) from the old phase that holds the new one, zero where none does."""
        out = []
        for table, count in zip((program.variable_groups(), program.row_groups()), program.sizes):
            lam = np.zeros(count)
            for name, (sl, scale) in table.items():
                size = sl.stop - sl.start
                parsed = _split(name)
                if parsed is None:
                    value = self.single.get(name)
                    value = value if value is not None and value.size == size else None
                elif parsed[1] < len(nodes):
                    value = self.read(parsed[0], nodes[parsed[1]], size, offset_m)
                else:
                    value = None
                if value is not None:
                    lam[sl] = value * scale / objective_scale
            out.append(lam)
        return out[0], out[1]
