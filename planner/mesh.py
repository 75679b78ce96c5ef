"""Collocation meshes over distance: a target step, exact breakpoints, graded refinement.

The minimum-time speed profile is smooth on open road but has corners where the car
starts from rest and where speed limits change (full acceleration or braking meets
cruise).  A uniform mesh wastes nodes on the open road or resolves the corners badly, so
the mesh keeps every breakpoint as a node and grades the spacing geometrically from a
fine step at each breakpoint up to the target step.
"""

from __future__ import annotations

import numpy as np

#: Finest interval placed at a refined breakpoint [m].
FINEST_STEP_M = 5.0
#: Ratio of neighbouring intervals in a graded zone [-].
GROWTH = 1.35


def graded_offsets(step_m: float, finest_m: float = FINEST_STEP_M, growth: float = GROWTH) -> np.ndarray:
    """Distances from a breakpoint of nodes whose spacing grows from ``finest_m`` to ``step_m``.

    Parameters
    ----------
    step_m : target interval far from the breakpoint [m]
    finest_m : first interval [m]
    growth : ratio between consecutive intervals [-]

    Returns
    -------
    increasing offsets [m], starting with ``finest_m``, the last interval below ``step_m``
    """
    offsets, h, total = [], min(finest_m, step_m), 0.0
    while h < step_m:
        total += h
        offsets.append(total)
        h *= growth
    return np.asarray(offsets)


def build_mesh(
    length_m: float,
    step_m: float,
    breakpoints_m=(),
    refine_at_m=(),
    finest_m: float = FINEST_STEP_M,
) -> np.ndarray:
    """Node distances from 0 to ``length_m``.

    Parameters
    ----------
    length_m : route length [m]
    step_m : target interval [m]
    breakpoints_m : distances that must be nodes (limit changes, stops) [m]
    refine_at_m : distances around which the mesh is graded down to ``finest_m`` [m]
        (both sides); the route start is refined when it is listed here
    finest_m : finest interval [m]

    Returns
    -------
    strictly increasing node distances [m], first 0 and last ``length_m``
    """
    step_m = float(min(step_m, length_m))
    fixed = [0.0, float(length_m)]
    fixed += [float(b) for b in breakpoints_m if 0.0 < b < length_m]
    offsets = graded_offsets(step_m, finest_m)
    graded = []
    for point in refine_at_m:
        graded.extend(point + offsets)
        graded.extend(point - offsets)
    anchors = np.unique(np.asarray(fixed + graded))
    anchors = anchors[(anchors >= 0.0) & (anchors <= length_m)]
    # Fill every gap between anchors with near-equal intervals no longer than step_m.
    nodes = [anchors[:1]]
    for a, b in zip(anchors[:-1], anchors[1:]):
        pieces = max(1, int(np.ceil((b - a) / step_m - 1e-9)))
        nodes.append(np.linspace(a, b, pieces + 1)[1:])
    nodes = np.concatenate(nodes)
    # Merge nodes closer than a tenth of the finest step (coincident anchors).
    keep = np.concatenate([[True], np.diff(nodes) > 0.1 * finest_m])
    keep[-1] = True
    nodes = nodes[keep]
    if nodes.size >= 2 and nodes[-1] - nodes[-2] < 0.1 * finest_m:
        nodes = np.delete(nodes, -2)
    return nodes

