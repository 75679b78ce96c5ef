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
# # What if? Race time against mass, drag area, array power and battery size
#
# A small sweep on `routes/flat_track.toml` (20 km, level, 400 Wh battery,
# 600 W of sun, energy-limited): each of four design numbers is changed on its
# own, four values each, and the minimum race time is solved for every value.
# The changes are applied the way `planner solve --set` applies them, through
# `load_scenario(path, overrides=[...])`. The whole sweep takes a few seconds.
#
# **How to run.** From the `notebooks/` folder of a checkout, either open it in Jupyter
# (`jupyter lab`, which needs `pip install jupyterlab`) and run all cells, or execute it
# headless with nbclient, as the tests do: `jupyter execute 04_what_if.ipynb`
# (`jupyter nbconvert --to notebook --execute 04_what_if.ipynb` works too if you have nbconvert; it is
# optional). The notebook finds the `planner` package of the checkout by itself, so
# `pip install -e .` is not required.
#
# *This notebook's source is the percent script `04_what_if.py` beside it (paired by
# jupytext); the `.ipynb` is stored **without outputs**. Edit either one in Jupyter with
# jupytext installed, or edit the `.py` and run `jupytext --sync 04_what_if.py`; do not commit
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
import functools
import time

BASE = ROOT / "routes" / "flat_track.toml"
# key: (axis label, values, the step a sensitivity is quoted per, its text)
SWEEP = {
    "car.mass_kg": ("mass [kg]", [250.0, 300.0, 338.0, 400.0], 10.0, "10 kg"),
    "car.drag_area_m2": ("drag area c_D A_D [m²]", [0.08, 0.10, 0.11, 0.13], 0.01, "0.01 m²"),
    "solar.power_w": ("array power into the bus [W]", [300.0, 600.0, 900.0, 1200.0], 100.0, "100 W"),
    "battery.capacity_wh": ("battery capacity [Wh]", [300.0, 400.0, 500.0, 600.0], 100.0, "100 Wh"),
}
#: the values of flat_track.toml
BASELINE = {"car.mass_kg": 338.0, "car.drag_area_m2": 0.11, "solar.power_w": 600.0, "battery.capacity_wh": 400.0}


@functools.lru_cache(maxsize=None)
def race_time(overrides, global_guess=False):
    """Minimum race time [s] and top speed [km/h] of the flat track with some keys changed."""
    plan = solve(load_scenario(BASE, overrides=list(overrides)), global_guess=global_guess)
    return plan.total_time_s, plan.summary()["max_speed_kph"]


def sweep_point(key, value):
    """race_time with one key changed (the file itself, solved once, at its own value)."""
    return race_time(() if value == BASELINE[key] else (f"{key}={value}",))


# On this flat, energy-limited track the optimum is very nearly one cruise speed,
# so the cheap cruise first guess is enough; check that the dynamic-programming
# guess (the default) would give the same optimum.
default_time, _ = race_time((), True)
quick_time, _ = race_time(())
print(f"base: {default_time:.2f} s with the DP first guess, {quick_time:.2f} s without")
assert abs(default_time - quick_time) <= 1e-6 * default_time

# %%
cap_kph = load_scenario(BASE).race.max_speed_kph
solved_before = race_time.cache_info().currsize
clock = time.perf_counter()
results = {}
for key, (label, values, _, _) in SWEEP.items():
    results[key] = [sweep_point(key, value) for value in values]
print(f"{race_time.cache_info().currsize - solved_before} new solves in {time.perf_counter() - clock:.1f} s\n")

for key, (label, values, _, _) in SWEEP.items():
    print(label)
    for value, (seconds, top) in zip(values, results[key]):
        capped = "  <- at the race's speed cap" if top >= cap_kph - 0.01 else ""
        print(f"  {value:8g}: {seconds:7.1f} s = {seconds / 60:5.2f} min "
              f"({20.0 / (seconds / 3600):5.1f} km/h average, top {top:5.1f} km/h){capped}")

# %%
from matplotlib.figure import Figure

figure = Figure(figsize=(10, 7), layout="constrained")
axes = figure.subplots(2, 2, sharey=True).ravel()
for ax, (key, (label, values, step, step_text)) in zip(axes, SWEEP.items()):
    seconds = np.array([r[0] for r in results[key]])
    ax.plot(values, seconds / 60.0, "o-", color="tab:blue")
    at = values.index(BASELINE[key])
    ax.plot([values[at]], [seconds[at] / 60.0], "o", ms=10, mfc="none", mec="tab:red", label="flat_track.toml")
    slope = np.gradient(seconds, values)[at] * step  # central difference at the base [s per step]
    ax.set_title(f"{key}: {slope:+.1f} s per {step_text} at the base", fontsize=9)
    ax.set_xlabel(label)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
axes[0].set_ylabel("minimum race time [min]")
axes[2].set_ylabel("minimum race time [min]")
figure.suptitle("20 km flat track: what one design change buys", fontsize=11)
show(figure)

# %% [markdown]
# On an energy-limited race every watt-hour saved or gained turns into speed.
# A heavier car pays mostly through rolling resistance (and the standing start),
# a larger drag area through the drag at cruise speed; more array power or a
# bigger battery simply means more energy to spend over the same distance.
# The checks below hold the physics to its signs: the race gets slower with mass
# and drag area and faster with sun and battery.

# %%
slower_with = {"car.mass_kg": True, "car.drag_area_m2": True, "solar.power_w": False, "battery.capacity_wh": False}
for key, increasing in slower_with.items():
    steps = np.diff([r[0] for r in results[key]])
    assert np.all(steps > 0) if increasing else np.all(steps < 0), key
print("race time rises with mass and drag area and falls with array power and battery size")
