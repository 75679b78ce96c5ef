"""The plan's figures: the profile, the days against the local clock, and the map.

``profile.png``: four panels over distance share one axis: speed and limit (with the
local clock and day on the top axis), elevation, state of charge with its floor and the
final target (and the charge collected at each stop and night), and the power budget
(drive power at the wheel, solar, battery; its scale set by the driving, the launch
peaks clipped and said so).  Day ends and control stops are drawn and in the legend;
stop names are written level and staggered so that they do not overlap.

``days.png`` (races in days): one panel per day, speed against the local clock, the
driving window and the stops shaded.  ``map.png`` (routes with coordinates): the route
coloured by planned speed.
"""

from __future__ import annotations

import io

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from .text import event_clock_iso

#: The power panel's scale covers the powers where the car drives at least this share of
#: its median speed (not the launches and the stops) [-] ...
CRUISE_SHARE = 0.8
#: ... with this margin [-]; launch peaks above it are clipped (and the figure says so).
POWER_MARGIN = 1.3
DAY_COLOUR, STOP_COLOUR = "0.35", "tab:purple"


def _clocks(plan, time_s) -> list[str]:
    """Local clock labels ``Mon 11:08`` (or elapsed ``+h:mm`` without a race start)."""
    import datetime as _dt

    texts = event_clock_iso(getattr(plan, "race_start", None), time_s)
    if texts is None:
        return [f"+{int(t // 3600)}:{int(t % 3600 // 60):02d}" for t in np.asarray(time_s, dtype=float)]
    return [_dt.datetime.fromisoformat(text).strftime("%a %H:%M") for text in texts]


def _clock_axis(plan, ax):
    """A top axis with the local clock (weekday and time) at evenly spaced distances."""
    top = ax.twiny()
    top.set_xlim(ax.get_xlim())
    km = plan.distance_m / 1000.0
    ticks = np.linspace(km[0], km[-1], 7)
    keep = np.r_[True, np.diff(km) > 0]
    top.set_xticks(ticks)
    top.set_xticklabels(_clocks(plan, np.interp(ticks, km[keep], plan.time_s[keep])), fontsize=8)
    has_clock = getattr(plan, "race_start", None) is not None
    top.set_xlabel("local clock (race.start's offset)" if has_clock else "elapsed time [h:mm]", fontsize=8)


def _mark_events(plan, axes):
    """Day ends and control stops as vertical lines; stop names level, staggered in height."""
    for day in plan.days[:-1]:
        for ax in axes:
            ax.axvline(day.end_distance_m / 1000.0, color=DAY_COLOUR, lw=0.8, ls="--")
    speed_ax = axes[0]
    top = speed_ax.get_ylim()[1]
    for index, stop in enumerate(plan.stops):
        for ax in axes:
            ax.axvline(stop.distance_m / 1000.0, color=STOP_COLOUR, lw=0.8, ls=":")
        level = top * (0.97 - 0.07 * (index % 3))
        speed_ax.text(stop.distance_m / 1000.0, level, f" {stop.name}", fontsize=7, va="top", ha="left", color=STOP_COLOUR,
                      bbox=dict(facecolor="white", edgecolor="none", alpha=0.8, pad=0.5))


def _parked_charges(plan):
    """(distance [km], SOC after [-], charge [Wh]) of each stop and night where the array charged."""
    marks = []
    for stop in plan.stops:
        marks.append((stop.distance_m / 1000.0, stop.charge_wh))
    for day in plan.days[:-1]:
        marks.append((day.end_distance_m / 1000.0, day.overnight_charge_wh))
    return [(km, wh) for km, wh in marks if wh > 0.05]


def _title(plan, summary) -> str:
    name = getattr(plan, "scenario_name", None)
    driving = summary.get("driving_time_s") or summary["total_time_s"]
    average = summary["distance_m"] / max(driving, 1e-9) * 3.6
    elapsed = summary["total_time_s"] / 3600.0
    head = f"{name}: " if name else ""
    return (
        f"{head}{summary['distance_m'] / 1000:.1f} km in {elapsed:.2f} h elapsed ({driving / 3600:.2f} h driving, "
        f"{average:.1f} km/h driving average), final SOC {summary['final_soc']:.3f}"
    )


def plan_figure(plan, figure=None):
    """The plan figure [matplotlib Figure].

    Parameters
    ----------
    plan : :class:`planner.plan.Plan`
    figure : a Figure to draw into; a new pyplot figure (shown inline in notebooks) when None
    """
    km = plan.distance_m / 1000.0
    if figure is None:
        figure = plt.figure(figsize=(11, 9.5))
    axes = figure.subplots(4, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.2, 1.8, 2]})
    speed_ax, elevation_ax, soc_ax, power_ax = axes
    summary = plan.summary()

    limit = np.where(np.isfinite(plan.speed_limit_mps), plan.speed_limit_mps * 3.6, np.nan)
    speed_ax.plot(km, limit, color="tab:red", lw=1.0, ls="--", drawstyle="steps-post", label="speed limit")
    speed_ax.plot(km, plan.speed_mps * 3.6, color="tab:blue", lw=1.4, label="planned speed")
    speed_ax.set_ylabel("speed [km/h]")
    top = max(np.nanmax(plan.speed_mps * 3.6), np.nanmax(limit) if np.any(np.isfinite(limit)) else 0.0)
    speed_ax.set_ylim(0, top * 1.3)  # room above for the stop names
    handles, _ = speed_ax.get_legend_handles_labels()
    if len(plan.days) > 1:
        handles.append(Line2D([], [], color=DAY_COLOUR, lw=0.8, ls="--", label="end of a day"))
    if plan.stops:
        handles.append(Line2D([], [], color=STOP_COLOUR, lw=0.8, ls=":", label="control stop"))
    speed_ax.legend(handles=handles, loc="lower right", fontsize=8, ncol=len(handles), framealpha=0.9)
    speed_ax.set_title(_title(plan, summary), fontsize=10)

    elevation_ax.fill_between(km, plan.elevation_m, np.min(plan.elevation_m) - 5, color="0.8")
    elevation_ax.plot(km, plan.elevation_m, color="0.3", lw=0.8)
    elevation_ax.set_ylabel("elevation [m]")

    soc_ax.plot(km, plan.soc * 100.0, color="tab:green", lw=1.4, label="SOC")
    battery = getattr(getattr(plan, "scenario", None), "battery", None)
    floor = battery.min_soc if battery is not None else plan.min_soc_floor
    if floor is not None:
        soc_ax.axhline(floor * 100.0, color="tab:red", lw=0.8, ls="--", label=f"floor {floor * 100:.0f} %")
    if battery is not None and battery.final_soc > 0.0:
        soc_ax.plot([km[-1]], [battery.final_soc * 100.0], marker="<", color="tab:red", ls="none",
                    label=f"final target {battery.final_soc * 100:.0f} %")
    for index, (where, wh) in enumerate(sorted(_parked_charges(plan))):
        soc_ax.annotate(f"+{wh:.0f}", (where, 100.5 + 6.0 * (index % 2)), fontsize=6, color="darkgoldenrod", ha="center", va="bottom")
    if _parked_charges(plan):
        soc_ax.plot([], [], ls="none", marker="$+$", color="darkgoldenrod", label="charge while parked [Wh]")
    soc_ax.set_ylabel("SOC [%]")
    soc_ax.set_ylim(min(0.0, np.min(plan.soc) * 100.0 - 2.0), 116)
    soc_ax.legend(loc="lower left", fontsize=7, ncol=3, framealpha=0.9)

    drive_power = plan.drive_force_n * plan.speed_mps / 1000.0
    series = (drive_power, plan.solar_power_w / 1000.0, plan.battery_power_w / 1000.0)
    power_ax.plot(km, series[0], color="tab:orange", lw=0.9, label="drive power at the wheel")
    power_ax.plot(km, series[1], color="gold", lw=1.5, label="solar power")
    power_ax.plot(km, series[2], color="tab:green", lw=0.9, label="battery power (+ discharge)")
    power_ax.axhline(0.0, color="0.5", lw=0.6)
    cruising = plan.speed_mps >= CRUISE_SHARE * float(np.median(plan.speed_mps))
    scale = max(float(np.percentile(np.abs(np.concatenate([p[cruising] for p in series])), 99.0)) * POWER_MARGIN, 0.1)
    peak = float(np.max(np.abs(np.concatenate(series))))
    power_ax.set_ylim(-scale, scale)
    if peak > scale:
        power_ax.text(0.995, 0.97, f"peaks up to {peak:.1f} kW clipped", transform=power_ax.transAxes, fontsize=7,
                      ha="right", va="top", color="0.3")
    power_ax.set_ylabel("power [kW]")
    power_ax.set_xlabel("distance [km]")
    power_ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), fontsize=8, ncol=3, frameon=False)

    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(km[0], km[-1])
    _clock_axis(plan, speed_ax)
    _mark_events(plan, axes)
    figure.tight_layout()
    return figure


def days_figure(plan, figure=None):
    """A race in days, day by day against the local clock: speed, the window, the stops."""
    days = plan.days
    if figure is None:
        figure = plt.figure(figsize=(11, 1.6 + 1.5 * len(days)))
    axes = np.atleast_1d(figure.subplots(len(days), 1, sharex=True, squeeze=False)[:, 0])
    clock_h = _local_hours(plan)
    window = getattr(getattr(getattr(plan, "scenario", None), "race", None), "driving_window", None)
    top = float(np.max(plan.speed_mps)) * 3.6 * 1.15
    for ax, day in zip(axes, days):
        inside = (plan.time_s >= day.start_time_s - 1e-6) & (plan.time_s <= day.end_time_s + 1e-6)
        ax.plot(clock_h[inside], plan.speed_mps[inside] * 3.6, color="tab:blue", lw=1.0)
        if window is not None:
            opening, closing = (int(t[:2]) + int(t[3:]) / 60.0 for t in window)
            ax.axvspan(opening, closing, color="tab:green", alpha=0.06)
            ax.axvline(opening, color="tab:green", lw=0.8)
            ax.axvline(closing, color="tab:green", lw=0.8)
        for stop in plan.stops:
            if day.start_time_s - 1 <= stop.arrival_time_s <= day.end_time_s + 1:
                a = _hour_of(plan, stop.arrival_time_s)
                b = a + (min(stop.departure_time_s, day.end_time_s) - stop.arrival_time_s) / 3600.0
                ax.axvspan(a, b, color=STOP_COLOUR, alpha=0.25)
                ax.text(a, top * 0.95, f" {stop.name}", fontsize=7, color=STOP_COLOUR, va="top")
        ax.set_ylim(0, top)
        ax.set_ylabel(f"day {day.day}\n[km/h]", fontsize=8)
        ax.text(0.005, 0.06, f"km {day.start_distance_m / 1000:.0f} to {day.end_distance_m / 1000:.0f}, "
                f"{day.driving_time_s / 3600:.2f} h driving, ends at {day.stopped_at}",
                transform=ax.transAxes, fontsize=7, color="0.3")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("local clock [h] (race.start's offset); green: the driving window; purple: control stops")
    name = getattr(plan, "scenario_name", None)
    axes[0].set_title(f"{name + ': ' if name else ''}each day against the local clock", fontsize=10)
    figure.tight_layout()
    return figure


def _local_hours(plan, time_s=None) -> np.ndarray:
    """Local clock hours after midnight [h] of the plan's nodes (or of ``time_s`` [s])."""
    time_s = np.asarray(plan.time_s if time_s is None else time_s, dtype=float)
    start = getattr(plan, "race_start", None)
    if start is None:
        return time_s / 3600.0
    offset = (start - start.replace(hour=0, minute=0, second=0, microsecond=0)).total_seconds()
    return np.mod(time_s + offset, 86400.0) / 3600.0


def _hour_of(plan, time_s: float) -> float:
    return float(_local_hours(plan, time_s))


def map_figure(plan, figure=None):
    """The route coloured by planned speed, with the stops and day ends marked."""
    if figure is None:
        figure = plt.figure(figsize=(7, 8))
    ax = figure.subplots()
    lon, lat = np.asarray(plan.longitude_deg), np.asarray(plan.latitude_deg)
    points = np.column_stack([lon, lat]).reshape(-1, 1, 2)
    segments = np.concatenate([points[:-1], points[1:]], axis=1)
    speed = 0.5 * (plan.speed_mps[1:] + plan.speed_mps[:-1]) * 3.6
    moving = speed[speed > 1.0]
    low = float(np.percentile(moving, 20.0)) if moving.size else 0.0
    lines = LineCollection(segments, cmap="viridis", linewidths=3)
    lines.set_array(speed)
    lines.set_clim(low, max(float(np.max(speed)), low + 1.0))  # the driving speeds, not the stops
    ax.add_collection(lines)
    figure.colorbar(lines, ax=ax, label="planned speed [km/h] (slower at stops and starts)", extend="min")
    for stop in plan.stops:
        k = int(np.argmin(np.abs(plan.distance_m - stop.distance_m)))
        ax.plot(lon[k], lat[k], "o", color=STOP_COLOUR, ms=4)
        ax.text(lon[k], lat[k], f"  {stop.name}", fontsize=7, color=STOP_COLOUR, va="center")
    for day in plan.days[:-1]:
        k = int(np.argmin(np.abs(plan.distance_m - day.end_distance_m)))
        ax.plot(lon[k], lat[k], "s", color=DAY_COLOUR, ms=4)
        ax.text(lon[k], lat[k], f"  end of day {day.day}", fontsize=6, color=DAY_COLOUR, va="top")
    ax.set_xlim(lon.min() - 0.5, lon.max() + 0.5)
    ax.set_ylim(lat.min() - 0.5, lat.max() + 0.5)
    ax.set_aspect(1.0 / max(np.cos(np.radians(np.mean(lat))), 0.1))
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("latitude [deg]")
    name = getattr(plan, "scenario_name", None)
    ax.set_title(f"{name + ': ' if name else ''}planned speed along the route", fontsize=10)
    figure.tight_layout()
    return figure


def _png(figure) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return buffer.getvalue()


def plan_figure_png(plan) -> bytes:
    """The plan figure as PNG bytes (drawn off-screen, whatever the pyplot backend)."""
    return _png(plan_figure(plan, Figure(figsize=(11, 9.5))))


def plan_figures_png(plan) -> dict[str, bytes]:
    """Every figure of a plan by file name: ``profile.png``, ``days.png`` (races in
    days) and ``map.png`` (routes with coordinates)."""
    figures = {"profile.png": plan_figure_png(plan)}
    if len(plan.days) > 1:
        figures["days.png"] = _png(days_figure(plan, Figure(figsize=(11, 1.6 + 1.5 * len(plan.days)))))
    if getattr(plan, "latitude_deg", None) is not None:
        figures["map.png"] = _png(map_figure(plan, Figure(figsize=(7, 8))))
    return figures
