"""What a car can physically reach: bounds for grids, checks and resource estimates.

These are bounds, not predictions: :func:`top_speed_bound_mps` is a speed no car with the
given power and drag can exceed on a road no steeper downhill than ``descent_sin``, so a
speed grid or a speed range cut there loses nothing the car could drive.
"""

from __future__ import annotations

import math

from .physics import STANDARD_GRAVITY


def top_speed_bound_mps(
    max_drive_power_w: float,
    drag_area_m2: float,
    density_kg_m3: float,
    mass_kg: float,
    descent_sin: float = 0.0,
) -> float:
    """A speed no drive can take the car past [m s^-1] (rolling resistance left out).

    Above the root ``V`` of ``rho c_D A V^3 / 2 = P + M g sin(descent) V`` the drag alone
    exceeds the largest drive force at that speed plus gravity on the steepest descent,
    so the car slows whatever the controls do.

    Parameters
    ----------
    max_drive_power_w : largest drive power at the wheel [W]
    drag_area_m2 : c_D A_D [m^2]; 0 means no bound
    density_kg_m3 : air density [kg m^-3]
    mass_kg : total mass [kg]
    descent_sin : sine of the steepest descent on the road, >= 0 [-]

    Returns
    -------
    float, ``inf`` when there is no drag to bound the speed
    """
    drag = 0.5 * density_kg_m3 * drag_area_m2
    if not drag > 0.0:
        return math.inf
    pull = mass_kg * STANDARD_GRAVITY * max(descent_sin, 0.0)
    power = max(max_drive_power_w, 0.0)

    def excess(speed: float) -> float:
        return drag * speed**3 - pull * speed - power

    low, high = 0.0, 1.0
    while excess(high) < 0.0:
        low, high = high, 2.0 * high
    for _ in range(200):
        middle = 0.5 * (low + high)
        if excess(middle) < 0.0:
            low = middle
        else:
            high = middle
        if high - low <= 1e-9 * high:
            break
    return high
