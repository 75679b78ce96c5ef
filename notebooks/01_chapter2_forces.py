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
# # Chapter 2 of *A Solar Car Primer*: the forces, redrawn by the planner's physics
#
# This notebook reproduces figures 2.11, 2.12, 2.13, 2.15 and 2.16 of Thacher,
# *A Solar Car Primer*, chapter 2 ("Interactions"), and checks them against the
# numbers the chapter's text reads off them and against its Table 2.2. Nothing
# is re-derived here: every force, speed and power comes from
# `planner.physics` and `planner.simulate`, the same functions the optimiser,
# the re-simulator and the plots use. The drawing code is shared with
# `make_figures.py` in `chapter_figures.py`.
#
# The car is the chapter's (Chap. 8 specification, Example 2.6):
# mu1 = 0.004, mu2 = 0.0001 s/m, M = 338 kg, c_D A_D = 0.11 m^2,
# rho = 1.18 kg/m^3, M_e/M = 1.05; the drag speed V_D comes from eq. (2.19).
#
# **How to run.** From the `notebooks/` folder of a checkout, either open it in Jupyter
# (`jupyter lab`, which needs `pip install jupyterlab`) and run all cells, or execute it
# headless with nbclient, as the tests do: `jupyter execute 01_chapter2_forces.ipynb`
# (`jupyter nbconvert --to notebook --execute 01_chapter2_forces.ipynb` works too if you have nbconvert; it is
# optional). The notebook finds the `planner` package of the checkout by itself, so
# `pip install -e .` is not required.
#
# *This notebook's source is the percent script `01_chapter2_forces.py` beside it (paired by
# jupytext); the `.ipynb` is stored **without outputs**. Edit either one in Jupyter with
# jupytext installed, or edit the `.py` and run `jupytext --sync 01_chapter2_forces.py`; do not commit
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
from planner import physics
# %matplotlib inline


def show(figure):
    """Show a figure once, whether pyplot manages it or not."""
    display(figure)
    plt.close(figure)


# %%
import chapter_figures as cf

car = cf.CHAPTER_CAR
print(f"M = {car.mass_kg:g} kg, W = M g0 = {car.weight_n:.1f} N, M_e/M = {car.effective_mass_ratio}")
print(f"c_D A_D = {car.drag_area_m2} m^2, rho = {car.density_kg_m3} kg/m^3, "
      f"mu1 = {car.mu1}, mu2 = {car.mu2_s_per_m} s/m")
print(f"drag speed V_D = {car.drag_speed_mps:.1f} m/s = {car.drag_speed_mps / cf.KPH:.0f} km/h"
      f"   (book: {cf.BOOK_DRAG_SPEED_MPS} m/s)")
print(f"mu2* = mu2 V_D = {car.mu2_star:.4f}   (with the book's V_D: "
      f"{physics.dimensionless_mu2(car.mu2_s_per_m, cf.BOOK_DRAG_SPEED_MPS):.4f})")
print(f"V* at 88 km/h = {physics.dimensionless_speed(88 * cf.KPH, car.drag_speed_mps):.3f}   (book: 0.103)")

# %% [markdown]
# ## Fig. 2.11: drag speed
#
# Eq. (2.19), V_D = sqrt(2 W / (c_D A_D rho)), is the speed at which the drag
# would equal the weight. The chapter quotes V_D = 237.8 m/s "using values from
# Chap. 8", but the car of Example 2.6 gives 226.0 m/s; 237.8 m/s would need
# c_D A_D = 0.099 m^2 at rho = 1.184 kg/m^3, and no combination of the chapter's
# weights, drag areas and densities gives it (see `tests/test_physics.py`). The
# figures below use the 226.0 m/s of the car they describe; the book's value is
# drawn as a dotted line.

# %%
show(cf.figure_2_11_drag_speed(car))

# %% [markdown]
# ## Fig. 2.12: dimensionless tractive force and its parts
#
# Eq. (2.20) at steady speed on a level road in still air: T* = D* + R* with
# D* = V*^2 and R* = mu1 + mu2* V*. Drag is below rolling resistance up to the
# crossover, marked in red. The book reads "approximately 0.075" off its
# figure (64.2 km/h is 0.075 x 856 km/h). The exact root is V* = 0.0762
# (65.3 km/h) with the book's V_D and V* = 0.0755 with V_D = 226.0 m/s.

# %%
show(cf.figure_2_12_tractive_components(car))

crossover = cf.drag_rolling_crossover(car)
print(f"D* = R* at V* = {crossover:.4f} = {crossover * car.drag_speed_mps / cf.KPH:.1f} km/h "
      f"(book: about {cf.BOOK_CROSSOVER_V_STAR}, {cf.BOOK_CROSSOVER_KPH} km/h)")
assert abs(crossover - cf.BOOK_CROSSOVER_V_STAR) < 0.002, "the book's reading of its figure is to about 0.002"

print("\n speed   D*/R*")
for kph in (30, 40, 64, 88, 105):
    parts = cf.tractive_components(physics.dimensionless_speed(kph * cf.KPH, car.drag_speed_mps), car)
    print(f"{kph:4d} km/h  {parts['drag'] / parts['rolling']:.2f}")
city = cf.tractive_components(physics.dimensionless_speed(30 * cf.KPH, car.drag_speed_mps), car)
freeway = cf.tractive_components(physics.dimensionless_speed(105 * cf.KPH, car.drag_speed_mps), car)
assert city["drag"] < 0.5 * city["rolling"], "city traffic: drag less than half the rolling resistance"
assert freeway["drag"] > 2.0 * freeway["rolling"], "105 km/h: drag more than twice the rolling resistance"

# %% [markdown]
# ## Fig. 2.13: climbing at steady speed, and the solar zone
#
# T* = D* + R* + sin(alpha) for grades of 0-10 %, with curves of constant
# wheel power p* = T* V* (dashed). Sunrayce-class cars deliver roughly
# p* = 0.001 from the array alone and 0.006 with a hard battery discharge
# (shaded). The dots mark where the level road and the 10 % grade enter and
# leave that zone; the table compares them with the V* ranges the text reads
# off the book's figure.

# %%
show(cf.figure_2_13_climbing(car))

print("grade   p*      V* here   V* book   km/h here")
for grade, book_range in cf.BOOK_SOLAR_ZONE_V_STAR.items():
    for power_star, book_v in zip(cf.SOLAR_ZONE_P_STAR, book_range):
        v_star = cf.climbing_speed(power_star, grade, car)
        print(f"{grade * 100:4.0f} %  {power_star:.3f}   {v_star:.4f}    {book_v:<6}    "
              f"{v_star * car.drag_speed_mps / cf.KPH:5.1f}")
        # the text gives these to one or two significant digits
        assert abs(v_star - book_v) < 0.005

# %% [markdown]
# The text also says that an 8 km/h headwind raises V_R* by only 0.0093 yet, at
# 88 km/h, the drag "and therefore the tractive force" by about 19 %. The drag
# does rise by about 19 %; the tractive force rises less, because the rolling
# resistance does not change with the wind.

# %%
v88 = physics.dimensionless_speed(88 * cf.KPH, car.drag_speed_mps)
headwind = physics.dimensionless_speed(-8 * cf.KPH, car.drag_speed_mps)
still = cf.tractive_components(v88, car)
windy = cf.tractive_components(v88, car, wind_star=headwind)
print(f"V_W* = {headwind:.4f} (book: -0.0093 with V_D = 237.8 m/s)")
print(f"drag +{100 * (windy['drag'] / still['drag'] - 1):.1f} %, "
      f"tractive force +{100 * (windy['tractive'] / still['tractive'] - 1):.1f} %")
assert abs(windy["drag"] / still["drag"] - 1.19) < 0.01

# %% [markdown]
# ## Fig. 2.15: the error of ignoring yaw
#
# The car drives due west (heading 270 deg) at 1-88 km/h on a level road; the
# wind blows at 8 km/h from 225 deg (south-west), so the relative wind comes
# from ahead and from the car's left. `planner.physics.relative_wind` gives the
# air speed along the car's axis and the yaw angle; the tractive force is
# computed once with c_D(beta) and once with the zero-yaw c_D, both at the same
# axial air speed, and the error is (T_zero-yaw - T_yawed) / T_yawed.
#
# **Assumption.** The chapter gives fig. 2.14 (c_D/c_D0 against yaw for a solar
# racer similar to the *Spirit of Biel*) only as a picture. This notebook uses
# an **assumed** falling table shaped like it, yaw 0, 5, 10, 15, 20 deg ->
# 1.0, 0.97, 0.92, 0.86, 0.80, through `planner.physics.YawDragFactor`, the same
# fit the planner uses for `car.yaw_drag_table` (left panel: the table and the
# fitted curve the computation actually uses). The book also lets c_D depend on
# the Reynolds number and plots against it; here c_D is constant and the
# abscissa is the speed. The book reports a largest error of about 3 % and
# about 1 % at 88 km/h; with this table the error peaks lower.

# %%
factor = cf.assumed_yaw_factor()
show(cf.figure_2_15_yaw_error(car, factor))

speeds_kph = np.linspace(1.0, 88.0, 400)
study = cf.yaw_study(speeds_kph * cf.KPH, car, factor)
peak = int(np.argmax(study["error_percent"]))
print(f"largest error {study['error_percent'][peak]:.2f} % at {speeds_kph[peak]:.0f} km/h "
      f"(yaw {abs(study['yaw_deg'][peak]):.1f} deg); book: about {cf.BOOK_YAW_MAX_ERROR_PERCENT} %")
print(f"at 88 km/h {study['error_percent'][-1]:.2f} % (yaw {abs(study['yaw_deg'][-1]):.1f} deg); "
      f"book: about {cf.BOOK_YAW_ERROR_AT_88_PERCENT} %")
# the fit passes through the assumed table, and a falling c_D(beta) means the
# zero-yaw coefficient always over-predicts the force
assert np.allclose(factor(np.radians(cf.YAW_TABLE_DEG)), cf.YAW_TABLE_FACTOR, atol=1e-9)
assert np.all(study["error_percent"] >= 0.0)

# %% [markdown]
# ## Fig. 2.16 and Table 2.2: accelerating under a constant tractive force
#
# Example 2.6 marches eq. (2.18) in 1-s explicit Euler steps, eq. (2.21), from
# 40 to 88.5 km/h (`planner.simulate.march_constant_force` /
# `march_to_speed`). The example writes the weight as 3315 N (M = 338.04 kg).
#
# First Table 2.2, with the book's tractive force of 58.57 N and its rounded
# start speed of 11.11 m/s. The speed, rolling-resistance and power columns
# agree to the printed digits. The printed drag in rows 1-3 is 0.011-0.013 N
# above 0.5 rho c_D A_D V^2 even at the printed speeds, and the acceleration in
# row 2 follows that drag. The first row's power, 277.3 W, is (D_0 + R_0) V_0,
# the power that holds 40 km/h; the other rows are T V.

# %%
book = cf.TABLE_2_2
ours = cf.table_2_2()
columns = ["t [s]", "V [m/s]", "D [N]", "R [N]", "a [m/s^2]", "P [W]"]
print("".join(f"{c:>22}" for c in columns))
for b_row, o_row in zip(book, ours):
    print("".join(f"{o:>12.4f} ({b:>7g})" for o, b in zip(o_row, b_row)))
print("(planner, book in brackets)")

half_digit = {"V": 5e-4, "R": 5e-4, "a": 5e-5, "P": 0.05}
assert np.all(np.abs(ours[:, 1] - book[:, 1]) <= half_digit["V"])
assert np.all(np.abs(ours[:, 3] - book[:, 3]) <= half_digit["R"])
assert np.all(np.abs(ours[[0, 1, 3], 4] - book[[0, 1, 3], 4]) <= half_digit["a"])
assert np.all(np.abs(ours[1:, 5] - book[1:, 5]) <= half_digit["P"])
v0 = cf.EX26_START_KPH * cf.KPH
hold_40 = physics.wheel_power(cf.cruise_force(v0, cf.EXAMPLE_2_6_CAR), v0)
print(f"power that holds 40 km/h: {hold_40:.1f} W (book's first P: {book[0, 5]} W)")
assert abs(hold_40 - book[0, 5]) <= half_digit["P"]
print("D above the formula by", np.round(book[1:, 2] - ours[1:, 2], 4), "N")

# %% [markdown]
# Now the figure. The force that holds 88.5 km/h is, by the chapter's own formula,
# 60.63 N, not the 58.57 N the example prints (3.4 % less; with 58.57 N the car
# levels off at 86.4 km/h and never gets there). With exactly the cruise force
# the car only approaches 88.5 km/h (time constant about 100 s); with four times
# that force it gets there in 24 s.

# %%
show(cf.figure_2_16_accelerated_motion())

runs = cf.accelerated_motion()
target = cf.EX26_TARGET_KPH * cf.KPH
cruise = cf.cruise_force(target, cf.EXAMPLE_2_6_CAR)
once, four = runs[1.0], runs[4.0]
print(f"cruise force at 88.5 km/h: {cruise:.2f} N (book: {cf.EX26_BOOK_FORCE_N} N)")
print(f"4 x cruise force: 88.5 km/h after {four['time_s'][-1]:.0f} s")
print(f"1 x cruise force: {once['speed_mps'][-1] / cf.KPH:.2f} km/h after {once['time_s'][-1]:.0f} s")
assert four["speed_mps"][-1] >= target and four["speed_mps"][-2] < target
assert np.all(once["speed_mps"] < target) and np.all(np.diff(once["speed_mps"]) > 0)

# %% [markdown]
# ## Where the redrawn figures differ from the book's, and why
#
# * **Drag speed.** The book's V_D = 237.8 m/s cannot be obtained from the car
#   it describes; the Example 2.6 car gives 226.0 m/s. Everything dimensionless
#   depends on V_D only through mu2* = mu2 V_D (0.0226 instead of 0.0238), so
#   figs. 2.12 and 2.13 shift little in V*, but their km/h scales are 5 % lower
#   than the book's.
# * **Fig. 2.12.** Crossover at V* = 0.0755 (61.5 km/h) against the book's
#   "approximately 0.075" (64.2 km/h = 0.075 x 856 km/h).
# * **Fig. 2.13.** The solar-zone speeds agree with the text's readings to
#   their one or two digits.
# * **Fig. 2.15.** Same shape (the error rises, peaks where the yaw angle has
#   fallen to a few degrees and drag has overtaken rolling resistance, then
#   falls to about 1 % at 88 km/h), but a lower peak, because the c_D(beta)
#   table is an assumption and c_D does not depend on the Reynolds number here.
# * **Fig. 2.16 / Table 2.2.** The table is reproduced except the book's own
#   drift in its drag column; the example's 58.57 N is not the cruise force
#   its formula gives (60.63 N), so the 1x curve here uses the latter and the
#   book's force is drawn dotted for comparison.
