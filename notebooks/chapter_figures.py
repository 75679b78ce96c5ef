"""Figures 2.11-2.16 of Thacher, *A Solar Car Primer*, ch. 2, from the project's own physics.

Shared by ``01_chapter2_forces.ipynb`` and ``make_figures.py`` so that the notebook and the
README's pictures are drawn by one piece of code.  Every force, speed and power is
computed by :mod:`planner.physics` or :mod:`planner.simulate`; this module only chooses
the grids, finds the crossings and draws.

The figures are built on :class:`matplotlib.figure.Figure` directly (not through
``pyplot``), so importing this module selects no backend and a notebook shows each figure
exactly once, as the value of its cell.

Book values quoted here are from the chapter text (shared/seed/solar-car-primer-ch2-
interactions.txt, secs. 2.21-2.25, Table 2.2); the chapter's figures themselves are
available only as captions, so the comparisons are against the numbers the text reads off
them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from planner import physics, simulate

KPH = 1.0 / 3.6  # [m s^-1] per [km h^-1]

# --------------------------------------------------------------------------------------
# The chapter's car and the numbers the text reads off its figures
# --------------------------------------------------------------------------------------
#: Drag speed the book quotes "using values from Chap. 8" (sec. 2.21) [m s^-1].
BOOK_DRAG_SPEED_MPS = 237.8
#: Drag-rolling crossover read off fig. 2.12 (sec. 2.22) [-] and its speed [km h^-1].
BOOK_CROSSOVER_V_STAR = 0.075
BOOK_CROSSOVER_KPH = 64.2
#: Solar zone of fig. 2.13 (sec. 2.22): dimensionless wheel power with the array only
#: and with a hard battery discharge [-], and the V* ranges the text reads off.
SOLAR_ZONE_P_STAR = (0.001, 0.006)
BOOK_SOLAR_ZONE_V_STAR = {0.0: (0.08, 0.17), 0.10: (0.01, 0.055)}
#: Fig. 2.15 set-up (sec. 2.23): wind 8 km/h from 225 deg, car heading due west, level
#: road, speeds 1-88 km/h; the book reports a largest error of about 3 % and about 1 %
#: at 88 km/h.
YAW_WIND_SPEED_MPS = 8.0 * KPH
YAW_WIND_FROM_DEG = 225.0
YAW_HEADING_DEG = 270.0
BOOK_YAW_MAX_ERROR_PERCENT = 3.0
BOOK_YAW_ERROR_AT_88_PERCENT = 1.0
#: ASSUMED c_D(beta)/c_D(0) of a solar racer: a falling table shaped like the solar-racer
#: curve of fig. 2.14 (the chapter gives no numbers for it).
YAW_TABLE_DEG = (0.0, 5.0, 10.0, 15.0, 20.0)
YAW_TABLE_FACTOR = (1.0, 0.97, 0.92, 0.86, 0.80)
#: Example 2.6 (sec. 2.25): 40 -> 88.5 km/h on a level road, 1-s steps, the book's
#: tractive force [N] (its own formula gives 60.63 N; see tests/test_physics.py).
EX26_START_KPH = 40.0
EX26_TARGET_KPH = 88.5
EX26_BOOK_FORCE_N = 58.57
#: Table 2.2 as printed: t [s], V [m s^-1], D [N], R [N], a [m s^-2], P [W].  The first
#: row's P is (D_0 + R_0) V_0, the power that holds 40 km/h; rows 1-3 are T V.
TABLE_2_2 = np.array(
    [
        [0.0, 11.11, 8.012, 16.943, 0.0947, 277.3],
        [1.0, 11.205, 8.160, 16.974, 0.0942, 656.3],
        [2.0, 11.299, 8.299, 17.006, 0.0937, 661.8],
        [3.0, 11.393, 8.437, 17.037, 0.0933, 667.3],
    ]
)


@dataclass(frozen=True)
class ChapterCar:
    """The car of secs. 2.21-2.25 (Chap. 8 specification, Example 2.6).

    Attributes
    ----------
    mass_kg : M [kg] (footnote 17: 338 kg; Example 2.6 writes W = 3315 N)
    effective_mass_ratio : M_e / M [-] (Example 2.6: 1.05)
    drag_area_m2 : c_D A_D [m^2] (Example 2.6: 0.11)
    density_kg_m3 : rho [kg m^-3] (Example 2.6: 1.18)
    mu1 : rolling coefficient [-] (sec. 2.22: 0.004)
    mu2_s_per_m : rolling speed coefficient [s m^-1] (sec. 2.22: 0.0001)
    """

    mass_kg: float = 338.0
    effective_mass_ratio: float = 1.05
    drag_area_m2: float = 0.11
    density_kg_m3: float = 1.18
    mu1: float = 0.004
    mu2_s_per_m: float = 1.0e-4

    @property
    def weight_n(self) -> float:
        """W = M g_0 [N]."""
        return self.mass_kg * physics.STANDARD_GRAVITY

    @property
    def drag_speed_mps(self) -> float:
        """V_D of eq. (2.19) [m s^-1]."""
        return float(physics.drag_speed(self.weight_n, self.drag_area_m2, self.density_kg_m3))

    @property
    def mu2_star(self) -> float:
        """mu2* = mu2 V_D [-]."""
        return float(physics.dimensionless_mu2(self.mu2_s_per_m, self.drag_speed_mps))

    def march_arguments(self) -> dict:
        """Keyword arguments of :func:`planner.simulate.march_to_speed` for this car."""
        return dict(
            mass=self.mass_kg,
            effective_mass=self.effective_mass_ratio * self.mass_kg,
            drag_area=self.drag_area_m2,
            density=self.density_kg_m3,
            mu1=self.mu1,
            mu2=self.mu2_s_per_m,
        )

    def road_load(self, speed, grade_angle=0.0, axial_air_speed=None, drag_factor=1.0, lateral_air_speed=0.0):
        """(D, R, W_x) [N] at ``speed`` [m s^-1] by :func:`planner.physics.road_load`, in
        a relative wind of ``axial_air_speed`` and ``lateral_air_speed`` [m s^-1]."""
        return physics.road_load(
            speed,
            grade_angle,
            mass=self.mass_kg,
            drag_area=self.drag_area_m2,
            lift_area=0.0,
            mu1=self.mu1,
            mu2=self.mu2_s_per_m,
            density=self.density_kg_m3,
            axial_air_speed=axial_air_speed,
            lateral_air_speed=lateral_air_speed,
            drag_factor=drag_factor,
        )


#: The car of secs. 2.21-2.23 and figs. 2.11-2.15 (M = 338 kg).
CHAPTER_CAR = ChapterCar()
#: Example 2.6 / Table 2.2 / fig. 2.16 write the weight as W = 3315 N, i.e. M = 338.04 kg.
EXAMPLE_2_6_CAR = ChapterCar(mass_kg=3315.0 / physics.STANDARD_GRAVITY)


# --------------------------------------------------------------------------------------
# Numbers behind the figures
# --------------------------------------------------------------------------------------
def bisect(function, low, high, tolerance=1e-12):
    """Root of a continuous ``function`` that changes sign on [low, high].

    Parameters
    ----------
    function : callable float -> float
    low, high : bracket [same unit as the root]
    tolerance : bracket width at which to stop [same unit]

    Returns
    -------
    the root [same unit]
    """
    f_low = function(low)
    if f_low * function(high) > 0:
        raise ValueError(f"no sign change of the function between {low} and {high}")
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        f_middle = function(middle)
        if f_middle * f_low > 0:
            low, f_low = middle, f_middle
        else:
            high = middle
    return 0.5 * (low + high)


def tractive_components(v_star, car=CHAPTER_CAR, grade=0.0, wind_star=0.0):
    """D*, R*, W_x* and T* of eq. (2.20) at steady speed (a* = 0), lift neglected.

    Parameters
    ----------
    v_star : dimensionless speed V* [-]
    car : :class:`ChapterCar`
    grade : road grade, rise over run [-]
    wind_star : dimensionless wind, negative from ahead [-]

    Returns
    -------
    dict with ``drag``, ``rolling``, ``grade``, ``tractive`` [-]
    """
    drag = physics.dimensionless_drag(v_star, wind_star)
    rolling = physics.dimensionless_rolling(car.mu1, car.mu2_star, v_star)
    grade_star = physics.dimensionless_grade_force(physics.grade_angle(grade))
    tractive = physics.dimensionless_tractive_force(
        car.effective_mass_ratio, 0.0, drag, rolling, grade_star
    )
    return {"drag": drag, "rolling": rolling, "grade": grade_star, "tractive": tractive}


def drag_rolling_crossover(car=CHAPTER_CAR):
    """V* at which D* = R* on a level road in still air [-]."""
    def excess(v_star):
        parts = tractive_components(v_star, car)
        return parts["drag"] - parts["rolling"]

    return bisect(excess, 1e-4, 1.0)


def climbing_speed(power_star, grade, car=CHAPTER_CAR):
    """Steady V* on a grade at which the wheel power is ``power_star`` (p* = T* V*) [-].

    Parameters
    ----------
    power_star : p* [-]
    grade : rise over run [-]
    car : :class:`ChapterCar`
    """
    def excess(v_star):
        return physics.dimensionless_power(tractive_components(v_star, car, grade)["tractive"], v_star) - power_star

    return bisect(excess, 0.0, 1.0)


def yaw_study(speed_mps, car=CHAPTER_CAR, yaw_factor=None):
    """Tractive force with and without the yaw drag factor, fig. 2.15's set-up.

    Level road, steady speed, wind 8 km/h from 225 deg, car heading due west.  The drag
    takes the dynamic pressure of the whole relative wind from
    :func:`planner.physics.relative_wind` (eqs. 2.1-2.2) in both cases; the cases differ
    only in c_D(beta)/c_D(0).

    Parameters
    ----------
    speed_mps : car speeds [m s^-1]
    car : :class:`ChapterCar`
    yaw_factor : callable yaw [rad] -> c_D(beta)/c_D(0) [-]; the assumed table when None

    Returns
    -------
    dict of arrays: ``yaw_deg`` [deg], ``axial_air_mps`` and ``lateral_air_mps``
    [m s^-1], ``factor`` [-],
    ``tractive_yawed_n`` and ``tractive_zero_yaw_n`` [N], ``error_percent``
    (zero-yaw minus yawed, of the yawed) [%]
    """
    if yaw_factor is None:
        yaw_factor = assumed_yaw_factor()
    speed = np.asarray(speed_mps, dtype=float)
    axial, lateral, yaw = physics.relative_wind(speed, YAW_HEADING_DEG, YAW_WIND_SPEED_MPS, YAW_WIND_FROM_DEG)
    factor = yaw_factor(yaw)
    yawed = physics.steady_tractive_force(*car.road_load(speed, 0.0, axial, factor, lateral))
    zero_yaw = physics.steady_tractive_force(*car.road_load(speed, 0.0, axial, 1.0, lateral))
    return {
        "yaw_deg": np.degrees(yaw),
        "axial_air_mps": axial,
        "lateral_air_mps": lateral,
        "factor": factor,
        "tractive_yawed_n": yawed,
        "tractive_zero_yaw_n": zero_yaw,
        "error_percent": 100.0 * (zero_yaw - yawed) / yawed,
    }


def assumed_yaw_factor():
    """The assumed c_D(beta)/c_D(0) table as a :class:`planner.physics.YawDragFactor`."""
    return physics.YawDragFactor(YAW_TABLE_DEG, YAW_TABLE_FACTOR)


def cruise_force(speed_mps, car=CHAPTER_CAR):
    """Tractive force that holds ``speed_mps`` on a level road in still air, eq. (2.17) [N]."""
    return float(physics.steady_tractive_force(*car.road_load(speed_mps)))


def accelerated_motion(car=EXAMPLE_2_6_CAR, multiples=(1.0, 4.0), time_step=1.0, max_time=600.0,
                       force_n=None):
    """Example 2.6 / fig. 2.16: 40 -> 88.5 km/h under constant tractive force.

    Parameters
    ----------
    car : :class:`ChapterCar`
    multiples : multiples of the force to march with [-]
    time_step : Euler step of eq. (2.21) [s]
    max_time : longest march [s]
    force_n : the base force [N]; the cruise force at 88.5 km/h when None

    Returns
    -------
    dict multiple -> march result of :func:`planner.simulate.march_to_speed`
    """
    base = cruise_force(EX26_TARGET_KPH * KPH, car) if force_n is None else force_n
    return {
        multiple: simulate.march_to_speed(
            multiple * base,
            EX26_START_KPH * KPH,
            EX26_TARGET_KPH * KPH,
            time_step,
            max_time,
            **car.march_arguments(),
        )
        for multiple in multiples
    }


def table_2_2(car=EXAMPLE_2_6_CAR, initial_speed_mps=11.11):
    """Table 2.2 recomputed: 3 one-second steps with the book's 58.57 N.

    Parameters
    ----------
    car : :class:`ChapterCar`
    initial_speed_mps : start speed [m s^-1]; the book steps from the rounded 11.11

    Returns
    -------
    array of rows t [s], V [m s^-1], D [N], R [N], a [m s^-2], P [W] (as TABLE_2_2)
    """
    result = simulate.march_constant_force(
        EX26_BOOK_FORCE_N, initial_speed_mps, 1.0, 3, **car.march_arguments()
    )
    return np.column_stack([result[key] for key in simulate.MARCH_COLUMNS])


# --------------------------------------------------------------------------------------
# The figures
# --------------------------------------------------------------------------------------
def _new_figure(width=7.5, height=4.8):
    """A pyplot-free figure [matplotlib Figure]."""
    return Figure(figsize=(width, height), layout="constrained")


def _speed_axis_kph(ax, car):
    """A top axis in km/h for an axis of V* [-]."""
    scale = car.drag_speed_mps / KPH
    top = ax.secondary_xaxis("top", functions=(lambda v: v * scale, lambda kph: kph / scale))
    top.set_xlabel(f"car speed [km/h]  (V_D = {car.drag_speed_mps:.1f} m/s)")
    return top


def figure_2_11_drag_speed(car=CHAPTER_CAR):
    """Fig. 2.11: drag speed V_D against mass, drag area and air density [Figure]."""
    figure = _new_figure(11.0, 4.0)
    axes = figure.subplots(1, 3, sharey=True)
    g = physics.STANDARD_GRAVITY
    mass = np.linspace(150.0, 600.0, 200)
    area = np.linspace(0.06, 0.30, 200)
    density = np.linspace(0.90, 1.30, 200)
    for drag_area in (0.08, 0.11, 0.15, 0.20):
        axes[0].plot(mass, physics.drag_speed(mass * g, drag_area, car.density_kg_m3),
                     label=f"c_D A_D = {drag_area:.2f} m²")
    axes[0].set_xlabel("mass M [kg]")
    axes[0].set_title(f"ρ = {car.density_kg_m3} kg/m³", fontsize=10)
    for mass_kg in (250.0, 338.0, 450.0):
        axes[1].plot(area, physics.drag_speed(mass_kg * g, area, car.density_kg_m3), label=f"M = {mass_kg:.0f} kg")
    axes[1].set_xlabel("drag area c_D A_D [m²]")
    axes[1].set_title(f"ρ = {car.density_kg_m3} kg/m³", fontsize=10)
    for drag_area in (0.08, 0.11, 0.15):
        axes[2].plot(density, physics.drag_speed(car.weight_n, drag_area, density), label=f"c_D A_D = {drag_area:.2f} m²")
    axes[2].set_xlabel("air density ρ [kg/m³]")
    axes[2].set_title(f"M = {car.mass_kg:.0f} kg", fontsize=10)
    here = (car.mass_kg, car.drag_area_m2, car.density_kg_m3)
    for ax, x in zip(axes, here):
        ax.plot([x], [car.drag_speed_mps], "ko", ms=5, label=f"Ex. 2.6 car: {car.drag_speed_mps:.1f} m/s")
        ax.axhline(BOOK_DRAG_SPEED_MPS, color="0.5", lw=0.8, ls=":", label=f"book: {BOOK_DRAG_SPEED_MPS} m/s")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[0].set_ylabel("drag speed V_D [m/s]")
    figure.suptitle("Fig. 2.11 — drag speed, eq. (2.19): V_D = √(2W / (c_D A_D ρ))", fontsize=11)
    return figure


def figure_2_12_tractive_components(car=CHAPTER_CAR, v_star_max=0.2):
    """Fig. 2.12: T*, D* and R* against V*, level road, still air, a* = 0 [Figure]."""
    figure = _new_figure()
    ax = figure.subplots()
    v_star = np.linspace(0.0, v_star_max, 400)
    parts = tractive_components(v_star, car)
    ax.plot(v_star, parts["tractive"], color="k", lw=2.0, label="tractive force T* = D* + R*")
    ax.plot(v_star, parts["drag"], color="tab:blue", lw=1.5, label="drag D* = V*²")
    ax.plot(v_star, parts["rolling"], color="tab:orange", lw=1.5, label=f"rolling R* = μ1 + μ2* V*  (μ2* = {car.mu2_star:.4f})")
    crossing = drag_rolling_crossover(car)
    level = tractive_components(crossing, car)["drag"]
    ax.axvline(crossing, color="tab:red", lw=0.8, ls="--")
    ax.plot([crossing], [level], "o", color="tab:red")
    ax.annotate(
        f"D* = R* at V* = {crossing:.4f}\n({crossing * car.drag_speed_mps / KPH:.1f} km/h;"
        f" book ≈ {BOOK_CROSSOVER_V_STAR}, {BOOK_CROSSOVER_KPH} km/h)",
        (crossing, level), xytext=(0.012, 0.026), textcoords="data", fontsize=8, color="tab:red",
        arrowprops=dict(arrowstyle="-", color="tab:red", lw=0.6),
    )
    ax.set_xlim(0.0, v_star_max)
    ax.set_ylim(0.0, None)
    ax.set_xlabel("dimensionless speed V* = V / V_D [-]")
    ax.set_ylabel("dimensionless force F / W [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    _speed_axis_kph(ax, car)
    ax.set_title(
        f"Fig. 2.12 — tractive force components (μ1 = {car.mu1}, μ2 = {car.mu2_s_per_m} s/m, "
        f"M = {car.mass_kg:.0f} kg, c_D A_D = {car.drag_area_m2} m²)",
        fontsize=9,
    )
    return figure


def figure_2_13_climbing(car=CHAPTER_CAR, grades=(0.0, 0.02, 0.04, 0.06, 0.08, 0.10), v_star_max=0.2):
    """Fig. 2.13: T* to climb 0-10 % grades at steady V*, with constant-p* curves [Figure]."""
    figure = _new_figure(7.5, 5.5)
    ax = figure.subplots()
    v_star = np.linspace(1e-3, v_star_max, 400)
    colours = [f"C{i}" for i in range(len(grades))]
    for grade, colour in zip(grades, colours):
        ax.plot(v_star, tractive_components(v_star, car, grade)["tractive"], color=colour, lw=1.6,
                label=f"{grade * 100:.0f} % grade")
    top = float(tractive_components(v_star_max, car, max(grades))["tractive"]) * 1.05
    grid_v, grid_t = np.meshgrid(np.linspace(1e-3, v_star_max, 300), np.linspace(0.0, top, 300))
    power = physics.dimensionless_power(grid_t, grid_v)
    low, high = SOLAR_ZONE_P_STAR
    ax.contourf(grid_v, grid_t, power, levels=[low, high], colors=["gold"], alpha=0.25)
    lines = ax.contour(grid_v, grid_t, power, levels=[0.001, 0.002, 0.004, 0.006, 0.010, 0.015],
                       colors="0.45", linewidths=0.7, linestyles="--")
    ax.clabel(lines, fmt=lambda p: f"p*={p:g}", fontsize=7)
    for grade, colour in ((0.0, colours[0]), (max(grades), colours[-1])):
        ends = [climbing_speed(p, grade, car) for p in SOLAR_ZONE_P_STAR]
        loads = [tractive_components(v, car, grade)["tractive"] for v in ends]
        ax.plot(ends, loads, "o", color=colour, ms=5, mec="k")
    ax.fill_between([], [], color="gold", alpha=0.25, label=f"solar zone p* = {low}–{high}")
    ax.set_xlim(0.0, v_star_max)
    ax.set_ylim(0.0, top)
    ax.set_xlabel("dimensionless speed V* = V / V_D [-]")
    ax.set_ylabel("dimensionless tractive force T* = T / W [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    _speed_axis_kph(ax, car)
    ax.set_title("Fig. 2.13 — climbing at steady speed; dashed: constant wheel power p* = T* V*", fontsize=10)
    return figure


def figure_2_15_yaw_error(car=CHAPTER_CAR, yaw_factor=None):
    """Fig. 2.15: error from neglecting yaw against speed, with the assumed c_D(beta) [Figure]."""
    if yaw_factor is None:
        yaw_factor = assumed_yaw_factor()
    figure = _new_figure(11.0, 4.2)
    table_ax, error_ax = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
    beta = np.linspace(0.0, 45.0, 300)
    table_ax.plot(beta, yaw_factor(np.radians(beta)), color="tab:green", label="YawDragFactor fit")
    table_ax.plot(YAW_TABLE_DEG, YAW_TABLE_FACTOR, "ks", ms=5, label="assumed table")
    table_ax.set_xlabel("yaw angle β [deg]")
    table_ax.set_ylabel("c_D(β) / c_D(0) [-]")
    table_ax.set_title("ASSUMED solar-racer drag vs yaw\n(shaped like fig. 2.14; not the book's data)", fontsize=9)
    table_ax.grid(True, alpha=0.3)
    table_ax.legend(fontsize=8)

    speed_kph = np.linspace(1.0, 88.0, 400)
    study = yaw_study(speed_kph * KPH, car, yaw_factor)
    error_ax.plot(speed_kph, study["error_percent"], color="tab:red", lw=1.8, label="tractive-force error")
    peak = int(np.argmax(study["error_percent"]))
    error_ax.plot([speed_kph[peak]], [study["error_percent"][peak]], "o", color="tab:red")
    error_ax.annotate(f"max {study['error_percent'][peak]:.2f} % at {speed_kph[peak]:.0f} km/h",
                      (speed_kph[peak], study["error_percent"][peak]), xytext=(8, -14),
                      textcoords="offset points", fontsize=8, color="tab:red")
    error_ax.set_xlabel("car speed [km/h]  (heading 270°, wind 8 km/h from 225°)")
    error_ax.set_ylabel("(T at c_D(0) − T yawed) / T yawed [%]", color="tab:red")
    error_ax.set_ylim(0.0, 1.15 * float(np.max(study["error_percent"])))
    error_ax.grid(True, alpha=0.3)
    yaw_ax = error_ax.twinx()
    yaw_ax.plot(speed_kph, np.abs(study["yaw_deg"]), color="tab:blue", lw=1.2, ls="--",
                label="|yaw angle| (wind from the car's left)")
    yaw_ax.set_ylabel("|yaw angle| of the relative wind [deg]", color="tab:blue")
    yaw_ax.set_ylim(0.0, None)
    handles = error_ax.get_legend_handles_labels()[0] + yaw_ax.get_legend_handles_labels()[0]
    error_ax.legend(handles, [h.get_label() for h in handles], loc="upper center", bbox_to_anchor=(0.5, -0.16),
                    ncol=2, fontsize=8, frameon=False)
    error_ax.set_title("Fig. 2.15 — error from neglecting yaw (level road, steady speed)", fontsize=10)
    return figure


def figure_2_16_accelerated_motion(car=EXAMPLE_2_6_CAR, max_time=600.0):
    """Fig. 2.16: speed against time from 40 to 88.5 km/h under constant force [Figure]."""
    figure = _new_figure()
    ax = figure.subplots()
    runs = accelerated_motion(car, (1.0, 4.0), 1.0, max_time)
    base = cruise_force(EX26_TARGET_KPH * KPH, car)
    book = accelerated_motion(car, (1.0,), 1.0, max_time, force_n=EX26_BOOK_FORCE_N)[1.0]
    styles = {1.0: ("tab:blue", "-"), 4.0: ("tab:red", "-")}
    for multiple, run in runs.items():
        colour, style = styles[multiple]
        reached = run["speed_mps"][-1] >= EX26_TARGET_KPH * KPH
        note = f"reaches 88.5 km/h at {run['time_s'][-1]:.0f} s" if reached else "approaches 88.5 km/h asymptotically"
        ax.plot(run["time_s"], run["speed_mps"] / KPH, color=colour, ls=style, lw=1.8,
                label=f"T = {multiple:g} × {base:.2f} N: {note}")
    level = bisect(lambda v: cruise_force(v, car) - EX26_BOOK_FORCE_N, 1.0, EX26_TARGET_KPH * KPH)
    ax.plot(book["time_s"], book["speed_mps"] / KPH, color="0.4", ls=":", lw=1.4,
            label=f"T = book's {EX26_BOOK_FORCE_N} N: never gets there, levels off at {level / KPH:.1f} km/h")
    ax.axhline(EX26_TARGET_KPH, color="0.5", lw=0.8, ls="--")
    ax.set_xlim(0.0, max_time)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [km/h]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Fig. 2.16 — accelerated motion, level road, still air (Euler steps of 1 s, eq. 2.21)", fontsize=10)
    return figure
