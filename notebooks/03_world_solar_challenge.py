# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The World Solar Challenge: Darwin to Adelaide in several days
#
# Loads `routes/wsc.toml` (3,022 km of the Stuart Highway with the event's
# control stops and a daily driving window), computes the multi-day plan and
# shows its days, its control stops, the state of charge and the sun, from
# `plan.summary()["days"]`, `plan.summary()["stops"]` and the plan's arrays.
#
# The multi-day planner is new; `tests/test_notebooks.py` skips this notebook
# while `routes/wsc.toml` is not in the checkout.
#
# **How to run.** From the `notebooks/` folder of a checkout, either open it in Jupyter
# (`jupyter lab`, which needs `pip install jupyterlab`) and run all cells, or execute it
# headless with nbclient, as the tests do: `jupyter execute 03_world_solar_challenge.ipynb`
# (`jupyter nbconvert --to notebook --execute 03_world_solar_challenge.ipynb` works too if you have nbconvert; it is
# optional). The notebook finds the `planner` package of the checkout by itself, so
# `pip install -e .` is not required.
#
# *This notebook's source is the percent script `03_world_solar_challenge.py` beside it (paired by
# jupytext); the `.ipynb` is stored **without outputs**. Edit either one in Jupyter with
# jupytext installed, or edit the `.py` and run `jupytext --sync 03_world_solar_challenge.py`; do not commit
# executed copies.*

# %%
# Make the checkout's `planner` importable when the package is not installed
# (the working folder is notebooks/, the repository root is its parent).
import sys
from pathlib import Path

ROOT = Path.cwd().resolve().parent
if (ROOT / "planner" / "__init__.py").is_file() and str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

import planner
from planner import load_scenario, plot_plan, solve
# %matplotlib inline


def show(figure):
    """Show a figure once, whether pyplot manages it or not."""
    display(figure)
    plt.close(figure)


# %%
scenario_path = ROOT / "routes" / "wsc.toml"
if not scenario_path.is_file():
    raise FileNotFoundError(f"{scenario_path} is not in this checkout yet; this notebook needs it.")
scenario = load_scenario(scenario_path)
print(f"{Path(scenario.source).name}: {scenario.car.mass_kg:g} kg, c_D A_D {scenario.car.drag_area_m2:g} m^2, "
      f"{scenario.car.max_drive_power_w:g} W motor, battery {scenario.battery.capacity_wh:g} Wh, "
      f"sun {scenario.solar.model}")

# %%
plan = solve(scenario)
summary = plan.summary()
print(f"{summary['status']}: {summary['distance_m'] / 1000:.0f} km in {summary['total_time_h']:.2f} h elapsed, "
      f"{summary['driving_time_s'] / 3600:.2f} h of driving, {summary['average_speed_kph']:.1f} km/h over the elapsed time")
print(f"final SOC {summary['final_soc']:.3f}, lowest SOC {summary['min_soc']:.3f}, "
      f"{summary['nodes']} nodes, solved in {summary['solve_time_s']:.0f} s")
days, stops = summary["days"], summary["stops"]
print(f"{len(days)} days, {len(stops)} control stops")
assert summary["status"] == "optimal" and len(days) >= 1

# %%
show(plot_plan(plan))


# %%
def table(rows, columns):
    """Print the ``columns`` (key, header, format) of a list of dicts that the rows have."""
    columns = [c for c in columns if any(c[0] in row for row in rows)]
    cells = [[form(row[key]) if key in row else "" for key, _, form in columns] for row in rows]
    widths = [max(len(header), *(len(line[i]) for line in cells)) for i, (_, header, _) in enumerate(columns)]
    print("  ".join(header.rjust(width) for (_, header, _), width in zip(columns, widths)))
    for line in cells:
        print("  ".join(cell.rjust(width) for cell, width in zip(line, widths)))


def clock(text):
    """'2023-10-22T12:23:46+09:30' -> '10-22 12:23'."""
    return str(text)[5:16].replace("T", " ")


def km(metres):
    return f"{metres / 1000:.1f}"


def hours(seconds):
    return f"{seconds / 3600:.2f}"


def wh(value):
    return f"{value:.0f}"


print("Days (distances in km, times in h, energies in Wh)")
table(days, [
    ("day", "day", str), ("start_clock", "start", clock), ("end_clock", "end", clock),
    ("start_distance_m", "from km", km), ("end_distance_m", "to km", km),
    ("driving_time_s", "driving h", hours), ("stopped_at", "night at", str),
    ("start_energy_wh", "E start", wh), ("end_energy_wh", "E end", wh),
    ("solar_driving_wh", "sun driving", wh), ("stop_charge_wh", "sun at stops", wh),
    ("overnight_charge_wh", "sun overnight", wh), ("energy_in_wh", "E in", wh), ("energy_out_wh", "E out", wh),
])
print("\nControl stops")
table(stops, [
    ("name", "name", str), ("distance_m", "km", km), ("day", "day", str),
    ("arrival_clock", "arrival", clock), ("departure_clock", "departure", clock),
    ("minutes", "minutes", "{:g}".format), ("charge_wh", "charged Wh", wh),
])
print("\nkeys of a day:", ", ".join(days[0]))
print("keys of a stop:", ", ".join(stops[0]) if stops else "(no stops)")

# %%
from matplotlib.figure import Figure

distance_km = plan.distance_m / 1000.0
elapsed_h = (plan.time_s - plan.time_s[0]) / 3600.0
day = plan.day_index if plan.day_index is not None else np.ones(distance_km.size, dtype=int)
first_day = int(np.min(day))

figure = Figure(figsize=(11, 8), layout="constrained")
soc_ax, speed_ax, sun_ax = figure.subplots(3, 1)
for number in np.unique(day):
    on = day == number
    soc_ax.plot(distance_km[on], 100 * plan.soc[on], lw=1.2, label=f"day {number - first_day + 1}")
    speed_ax.plot(distance_km[on], 3.6 * plan.speed_mps[on], lw=0.8)
    sun_ax.plot(elapsed_h[on], plan.solar_power_w[on], lw=1.0)
for entry in days[:-1]:
    for ax in (soc_ax, speed_ax):
        ax.axvline(entry["end_distance_m"] / 1000.0, color="0.4", lw=0.8, ls="--")
for stop in stops:
    soc_ax.axvline(stop["distance_m"] / 1000.0, color="tab:purple", lw=0.6, ls=":")
    soc_ax.annotate(stop.get("name", ""), (stop["distance_m"] / 1000.0, 100), fontsize=7,
                    rotation=90, va="top", ha="right", color="tab:purple")
soc_ax.set_ylabel("SOC [%]")
soc_ax.legend(fontsize=7, ncol=6, loc="lower left")
speed_ax.set_ylabel("speed [km/h]")
speed_ax.set_xlabel("distance from Darwin [km]  (dashed: end of a day, dotted: control stop)")
sun_ax.set_ylabel("solar power while driving [W]")
sun_ax.set_xlabel("time since the start [h]")
for ax in (soc_ax, speed_ax, sun_ax):
    ax.grid(True, alpha=0.3)
soc_ax.set_title("World Solar Challenge plan: charge, speed and sun, day by day", fontsize=10)
show(figure)

# %% [markdown]
# ## What each of the car's losses does to the plan
#
# `routes/wsc_losses.toml` is the same race and car with the losses teams model (its
# comments cite the values): a motor loss model in place of the 95 % / 80 % efficiencies,
# the pack behind its internal resistance, and an array that loses efficiency as it warms.
# The motor's losses are taken out, then all of them, and the race planned again, at 20 km
# steps so that the three plans take well under a minute (the mesh is refined where the
# check asks); `without(with_losses, "battery")` and `without(with_losses, "array")` take
# out the pack's resistance or the array's warming alone the same way.

# %%
import tomllib

losses_path = ROOT / "routes" / "wsc_losses.toml"
with open(losses_path, "rb") as stream:
    with_losses = tomllib.load(stream)
with_losses["route"]["step_m"] = 20_000.0
MOTOR_KEYS = {"drive_efficiency": 0.95, "regen_efficiency": 0.80}
BATTERY_KEYS = ("open_circuit_voltage_v", "internal_resistance_ohm", "max_discharge_power_w", "max_charge_power_w")
ARRAY_KEYS = ("temperature_coefficient_per_k", "cell_temperature_model", "u0_w_per_m2k", "u1_w_s_per_m3k")


def without(data, loss):
    """The scenario with one loss taken out (or all of them)."""
    data = {section: dict(table) for section, table in data.items()}
    if loss in ("motor", "all"):
        data.pop("motor", None)
        data["car"].update(MOTOR_KEYS)
    if loss in ("battery", "all"):
        for key in BATTERY_KEYS:
            data["battery"].pop(key, None)
    if loss in ("array", "all"):
        for key in ARRAY_KEYS:
            data["solar"].pop(key, None)
        data.get("environment", {}).pop("air_temperature_k", None)  # the cells' air, here alone
    return data


plans = {}
for name, data in [("all losses", with_losses), ("no motor losses", without(with_losses, "motor")),
                   ("none", without(with_losses, "all"))]:
    plans[name] = planner.Race.from_dict(data, source=losses_path).solve()
reference = plans["none"].total_time_s
for name, one in plans.items():
    print(f"{name:20s} {one.total_time_s / 3600:8.3f} h  ({(one.total_time_s - reference) / 60:+7.1f} min against none)")

# %%
figure = Figure(figsize=(11, 4), layout="constrained")
ax = figure.subplots()
for name in ("none", "all losses"):
    one = plans[name]
    ax.plot(one.distance_m / 1000.0, 3.6 * one.speed_mps, lw=0.8, label=name)
ax.set_xlabel("distance from Darwin [km]")
ax.set_ylabel("speed [km/h]")
ax.set_title("The plan with and without the car's losses (10 km steps)", fontsize=10)
ax.legend(fontsize=8)
ax.grid(True, alpha=0.3)
show(figure)
