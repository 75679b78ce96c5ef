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
# # A first plan: 60 km of rolling hills
#
# Loads `routes/hilly_road.toml` (60 km of hills with grades up to about 6 %,
# a 60 km/h town from 20 to 23 km, a 1 kWh battery, 800 W of sun,
# regeneration at 70 %), computes the minimum-time plan, draws it and reads its
# numbers. Then it drives the same road at the best *constant* speed that
# meets the same energy budget, and shows where, kilometre by kilometre, the
# optimum gains its time.
#
# **How to run.** From the `notebooks/` folder of a checkout, either open it in Jupyter
# (`jupyter lab`, which needs `pip install jupyterlab`) and run all cells, or execute it
# headless with nbclient, as the tests do: `jupyter execute 02_first_plan.ipynb`
# (`jupyter nbconvert --to notebook --execute 02_first_plan.ipynb` works too if you have nbconvert; it is
# optional). The notebook finds the `planner` package of the checkout by itself, so
# `pip install -e .` is not required.
#
# *This notebook's source is the percent script `02_first_plan.py` beside it (paired by
# jupytext); the `.ipynb` is stored **without outputs**. Edit either one in Jupyter with
# jupytext installed, or edit the `.py` and run `jupytext --sync 02_first_plan.py`; do not commit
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
scenario = load_scenario(ROOT / "routes" / "hilly_road.toml")
print(f"{Path(scenario.source).name}: {scenario.car.mass_kg:g} kg, c_D A_D {scenario.car.drag_area_m2:g} m^2, "
      f"{scenario.car.max_drive_power_w:g} W motor, battery {scenario.battery.capacity_wh:g} Wh, "
      f"sun {scenario.solar.model}")

# %%
plan = solve(scenario)
summary = plan.summary()
print(f"{summary['status']}: {summary['distance_m'] / 1000:.1f} km in {summary['total_time_s']:.1f} s "
      f"({summary['total_time_s'] / 60:.2f} min), {summary['average_speed_kph']:.2f} km/h on average")
print(f"final SOC {summary['final_soc']:.3f}, lowest SOC {summary['min_soc']:.3f}, "
      f"top speed {summary['max_speed_kph']:.1f} km/h")
print(f"{summary['nodes']} nodes, {summary['iterations']} IPOPT iterations, "
      f"{summary['solve_time_s']:.1f} s, first guess: {summary['first_guess']}")
check = summary["resimulation"]
print(f"independent re-simulation: time off by {check['resimulation_time_error']:.1e}, "
      f"energy off by {check['resimulation_energy_error']:.1e} of the throughput")

# %%
show(plot_plan(plan))

# %% [markdown]
# ## Reading the plan
#
# Where does the energy go, and how much of the road is driven at the speed
# limit or at full motor power? All from the plan's per-node arrays
# (`Plan.drive_force_n`, `regen_force_n`, `brake_force_n`, `solar_power_w`, ...).

# %%
J_PER_WH = 3600.0
car = scenario.car
s, v = plan.distance_m, plan.speed_mps
ds = np.diff(s)


def along_road(force):
    """Work of a node force over the route, trapezoidal in distance [J]."""
    return float(np.sum(0.5 * (force[1:] + force[:-1]) * ds))


def share_of_road(mask):
    """Fraction of the distance where a node condition holds [-]."""
    return float(np.sum(ds * 0.5 * (mask[1:] + mask[:-1])) / (s[-1] - s[0]))


solar_in = float(np.sum(0.5 * (plan.solar_power_w[1:] + plan.solar_power_w[:-1]) * np.diff(plan.time_s)))
drive_work = along_road(plan.drive_force_n)
regen_work = along_road(plan.regen_force_n)
brake_work = along_road(plan.brake_force_n)
print(f"battery used        {(plan.energy_j[0] - plan.energy_j[-1]) / J_PER_WH:7.1f} Wh")
print(f"sun collected       {solar_in / J_PER_WH:7.1f} Wh")
print(f"drive work at wheel {drive_work / J_PER_WH:7.1f} Wh")
print(f"regenerated         {regen_work * car.regen_efficiency / J_PER_WH:7.1f} Wh "
      f"(of {regen_work / J_PER_WH:.1f} Wh braking work taken by the motor)")
print(f"friction braking    {brake_work / J_PER_WH:7.1f} Wh")
at_limit = v >= plan.speed_limit_mps - 0.1 / 3.6  # within 0.1 km/h
full_power = plan.drive_force_n * v >= 0.99 * car.max_drive_power_w
coasting = (plan.drive_force_n + plan.regen_force_n + plan.brake_force_n) < 1.0
print(f"at the speed limit on {100 * share_of_road(at_limit):.0f} % of the road, "
      f"at full power on {100 * share_of_road(full_power):.0f} %, coasting on {100 * share_of_road(coasting):.0f} %")

# %% [markdown]
# ## Against the best constant speed
#
# The fair comparison is a driver who holds one cruise speed wherever the car
# allows it: from the standing start at full motor force and power, braking
# into the town in time, holding the town's limit, and slowing on a climb only
# where the motor's 5 kW cannot hold the cruise. The planner itself drives that:
# the same scenario with `race.max_speed_kph` set to the cruise and a battery so
# large that energy never limits gives the fastest drive that never exceeds the
# cruise. Its battery is then counted on the real battery (from its initial
# charge, full at most, never below the floor, ending with the required energy),
# and the cruise is the highest that meets the budget, found by bisection.

# %%
SCENARIO = ROOT / "routes" / "hilly_road.toml"
battery = scenario.battery
capacity_j = battery.capacity_wh * J_PER_WH


def cruise_plan(cruise_kph):
    """The planner's fastest drive that never goes above cruise_kph, energy to spare."""
    changes = [f"race.max_speed_kph={cruise_kph}", "battery.capacity_wh=1000000", "battery.initial_soc=1",
               "battery.min_soc=0", "battery.final_soc=0"]
    return solve(load_scenario(SCENARIO, overrides=changes), global_guess=False)


def real_battery(drive):
    """The real battery along a drive [J]: its initial charge, the drive's energy steps,
    the array's surplus lost where the battery is full."""
    energy = [battery.initial_soc * capacity_j]
    for step in np.diff(drive.energy_j):
        energy.append(min(energy[-1] + step, battery.max_soc * capacity_j))
    return np.array(energy)


def meets_budget(drive):
    energy = real_battery(drive)
    return energy.min() >= battery.min_soc * capacity_j and energy[-1] >= battery.final_soc * capacity_j


low, high = 30.0, float(scenario.race.max_speed_kph)
while high - low > 0.1:
    middle = 0.5 * (low + high)
    low, high = (middle, high) if meets_budget(cruise_plan(middle)) else (low, middle)
cruise_kph = low
constant = cruise_plan(cruise_kph)
constant_energy = real_battery(constant)

gap = constant.total_time_s - plan.total_time_s
print(f"best constant speed {cruise_kph:.2f} km/h: {constant.total_time_s:.1f} s, "
      f"final energy {constant_energy[-1] / J_PER_WH:.1f} Wh (needs {battery.final_soc * capacity_j / J_PER_WH:.0f} Wh)")
print(f"optimum: {plan.total_time_s:.1f} s, {gap:.1f} s faster ({100 * gap / constant.total_time_s:.2f} %), "
      f"{1000 * gap / (s[-1] - s[0]):.2f} s per km")
assert meets_budget(constant) and not meets_budget(cruise_plan(high))
assert plan.total_time_s < constant.total_time_s

# %%
from matplotlib.figure import Figure

km_marks = np.arange(0.0, s[-1] / 1000.0 + 1e-9, 1.0)
optimum_clock = np.interp(km_marks * 1000.0, s, plan.time_s)
constant_clock = np.interp(km_marks * 1000.0, constant.distance_m, constant.time_s)
gain_per_km = np.diff(constant_clock) - np.diff(optimum_clock)  # [s] in each kilometre

figure = Figure(figsize=(11, 8), layout="constrained")
speed_ax, gain_ax, total_ax = figure.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1.4, 1]})
speed_ax.plot(s / 1000, plan.speed_limit_mps * 3.6, color="tab:red", ls="--", lw=0.8, label="speed limit")
speed_ax.plot(s / 1000, plan.speed_mps * 3.6, color="tab:blue", lw=1.5, label="optimum")
speed_ax.plot(constant.distance_m / 1000, constant.speed_mps * 3.6, color="tab:orange", lw=1.2,
              label=f"best constant speed ({cruise_kph:.1f} km/h where the car can)")
speed_ax.set_ylabel("speed [km/h]")
speed_ax.set_ylim(0, 110)
speed_ax.legend(loc="lower center", fontsize=8, ncol=3)
height = speed_ax.twinx()
height.fill_between(s / 1000, plan.elevation_m, plan.elevation_m.min() - 5, color="0.85", zorder=0)
height.set_ylabel("elevation [m]", color="0.5")
speed_ax.set_zorder(height.get_zorder() + 1)
speed_ax.patch.set_visible(False)
gain_ax.bar(km_marks[:-1] + 0.5, gain_per_km, width=0.85,
            color=np.where(gain_per_km >= 0, "tab:green", "tab:red"))
gain_ax.axhline(0.0, color="0.4", lw=0.6)
gain_ax.set_ylabel("time gained\nper km [s]")
total_ax.plot(km_marks, constant_clock - optimum_clock, color="k")
total_ax.set_ylabel("time ahead of\nconstant speed [s]")
total_ax.set_xlabel("distance [km]")
for ax in (speed_ax, gain_ax, total_ax):
    ax.grid(True, alpha=0.3)
speed_ax.set_title(f"optimum {plan.total_time_s:.0f} s vs best constant speed {constant.total_time_s:.0f} s "
                   f"on the same energy budget", fontsize=10)
show(figure)


# %% [markdown]
# **Where the optimum gains.** Kilometre by kilometre the gain is small and
# nearly uniform: the optimum rides the 100 km/h limit almost everywhere, and it
# pays for that speed by *coasting* over the crests and into the descents, where
# gravity brings it back up to the limit, instead of braking. The
# constant-speed driver must brake on every descent steeper than about 2 % to
# hold its cruise, and regeneration returns only 70 % of that energy; so the same
# budget buys it a lower cruise everywhere. The optimum loses time (red bars) where
# its coast over a crest dips below the constant cruise, and above all in two
# places: it brakes earlier and gently into the town, with the motor alone, to
# regenerate; and in the last kilometre it lets the car slow down, because the
# final speed is free and the car's kinetic energy is worth more as distance.

# %%
def work_of(drive, force):
    """Work of a force column over the route [J] (the plan's forces, interval by interval)."""
    return float(np.sum(force[:-1] * np.diff(drive.distance_m)))


def braking_work(drive):
    return work_of(drive, drive.regen_force_n + drive.brake_force_n)


for label, drive in (("constant", constant), ("optimum", plan)):
    print(f"{label:9s} drive work {work_of(drive, drive.drive_force_n) / J_PER_WH:6.1f} Wh, "
          f"braking work {braking_work(drive) / J_PER_WH:6.1f} Wh")
assert braking_work(plan) < braking_work(constant)
