"""The plan figure: speed with its limit, elevation, state of charge and the power budget.

Four panels over distance share one axis: speed and limit (with clock time on the top
axis), elevation, state of charge with its floor, and the power budget (drive power at
the wheel, solar power, battery power).  Day ends and control stops are marked where the
plan has them.
"""

from __future__ import annotations

import io

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure


def _clock_labels(plan, ax):
    """A top axis with the clock time [h] at evenly spaced distances."""
    top = ax.twiny()
    top.set_xlim(ax.get_xlim())
    km = plan.distance_m / 1000.0
    ticks = np.linspace(km[0], km[-1], 7)
    hours = np.interp(ticks, km, plan.time_s) / 3600.0
    top.set_xticks(ticks)
    top.set_xticklabels([f"{h:.2f} h" for h in hours], fontsize=8)
    top.set_xlabel("elapsed time", fontsize=8)


def _mark_events(plan, axes):
    """Vertical lines at day ends and control stops, if the plan has them."""
    for day in plan.days[:-1]:
        for ax in axes:
            ax.axvline(day.end_distance_m / 1000.0, color="0.4", lw=0.8, ls="--")
    for stop in plan.stops:
        for ax in axes:
            ax.axvline(stop.distance_m / 1000.0, color="tab:purple", lw=0.8, ls=":")
        axes[0].annotate(stop.name, (stop.distance_m / 1000.0, axes[0].get_ylim()[1]), fontsize=7,
                         rotation=90, va="top", ha="right", color="tab:purple")


def plan_figure(plan, figure=None):
    """The plan figure [matplotlib Figure].

    Parameters
    ----------
    plan : :class:`planner.plan.Plan`
    figure : a Figure to draw into; a new pyplot figure (shown inline in notebooks) when None
    """
    km = plan.distance_m / 1000.0
    if figure is None:
        figure = plt.figure(figsize=(11, 9))
    axes = figure.subplots(4, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.4, 1.6, 2]})
    speed_ax, elevation_ax, soc_ax, power_ax = axes

    limit = np.where(np.isfinite(plan.speed_limit_mps), plan.speed_limit_mps * 3.6, np.nan)
    speed_ax.plot(km, limit, color="tab:red", lw=1.0, ls="--", drawstyle="steps-post", label="speed limit")
    speed_ax.plot(km, plan.speed_mps * 3.6, color="tab:blue", lw=1.6, label="planned speed")
    speed_ax.set_ylabel("speed [km/h]")
    speed_ax.set_ylim(0, max(np.nanmax(plan.speed_mps * 3.6), np.nanmax(limit) if np.any(np.isfinite(limit)) else 0) * 1.08)
    speed_ax.legend(loc="lower right", fontsize=8)
    summary = plan.summary()
    speed_ax.set_title(
        f"{summary['distance_m'] / 1000:.1f} km in {summary['total_time_s'] / 3600:.3f} h, "
        f"{summary['average_speed_kph']:.1f} km/h average, final SOC {summary['final_soc']:.3f}",
        fontsize=10,
    )

    elevation_ax.fill_between(km, plan.elevation_m, np.min(plan.elevation_m) - 5, color="0.8")
    elevation_ax.plot(km, plan.elevation_m, color="0.3", lw=0.8)
    elevation_ax.set_ylabel("elevation [m]")

    soc_ax.plot(km, plan.soc * 100.0, color="tab:green", lw=1.5)
    floor = plan.min_soc_floor
    if floor is not None:
        soc_ax.axhline(floor * 100.0, color="tab:red", lw=0.8, ls="--", label="floor")
    soc_ax.set_ylabel("SOC [%]")
    soc_ax.set_ylim(min(0.0, np.min(plan.soc) * 100.0 - 2.0), 102)

    drive_power = plan.drive_force_n * plan.speed_mps
    power_ax.plot(km, drive_power / 1000.0, color="tab:orange", lw=1.0, label="drive power at the wheel")
    power_ax.plot(km, plan.solar_power_w / 1000.0, color="gold", lw=1.5, label="solar power")
    power_ax.plot(km, plan.battery_power_w / 1000.0, color="tab:green", lw=1.0, label="battery power (+ discharge)")
    power_ax.axhline(0.0, color="0.5", lw=0.6)
    power_ax.set_ylabel("power [kW]")
    power_ax.set_xlabel("distance [km]")
    power_ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), fontsize=8, ncol=3, frameon=False)

    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(km[0], km[-1])
    _clock_labels(plan, speed_ax)
    _mark_events(plan, axes)
    figure.tight_layout()
    return figure


def plan_figure_png(plan) -> bytes:
    """The plan figure as PNG bytes (drawn off-screen, whatever the pyplot backend)."""
    figure = plan_figure(plan, Figure(figsize=(11, 9)))
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()
