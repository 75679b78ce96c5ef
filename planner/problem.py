"""The minimum-time problem over distance, stated as its maths.

Independent variable: distance ``s`` along the route [m].

States
    ``v``  speed [m s^-1], entering the dynamics only through the kinetic energy per unit
           mass ``e = v^2 / 2``, whose derivative has no ``1/v``:
           ``de/ds = (F_drive - F_regen - F_brake - D - R - W_x) / M_e``  (eq. 2.18 over ds)
    ``E``  battery energy [J]:
           ``dE/ds = -(F_drive / eta_d - F_regen eta_r) - (P_aux - P_sun(s, t)) / v``
           with the car's losses (``[motor]``, the pack's resistance, the array's
           temperature): ``dE/dt = -P_chem(P_terminal, E)``, the terminal power
           ``P_traction(v, F) + P_aux - P_sun(s, t, v)`` (:class:`VehicleModel`)
    ``t``  clock time since the start [s]: ``dt/ds = 1 / v``

Controls (each sign-bounded, so the battery power is smooth without max/min)
    ``F_drive``, ``F_regen``, ``F_brake`` >= 0 [N]

Path constraints
    ``F_drive <= F_drive_max``, ``F_drive v <= P_drive_max``, ``F_regen <= F_regen_max``,
    ``F_brake <= F_brake_max``, ``v <= min(route limit, race maximum)``,
    ``min_soc C <= E <= max_soc C``

Boundary conditions
    ``t(0) = t_start``, ``E(0) = initial_soc C``, ``v(0)`` fixed or free,
    ``v(L)`` fixed, free or equal to ``v(0)``, ``E(L) >= final_soc C``

Objective
    ``t(L)``, plus a price on driving and braking at once, zero on any plan that does not,
    so a plan never does both even where energy is plentiful (:data:`OVERLAP_PENALTY`).

The transcription into a nonlinear program is a separate choice
(:mod:`planner.ocp.transcriptions`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

import casadi as ca

from . import losses, mathops
from . import physics
from .solar import SolarModel
from .scenario import DEFAULT_AIR_TEMPERATURE_K, Scenario

KPH = 1.0 / 3.6
#: Weight of the drive-times-braking-force penalty, per squared typical road load times
#: the route length, relative to the scaled arrival time [-].
OVERLAP_PENALTY = 1e-1
#: Lowest speed allowed away from a standing start [m s^-1]: the car never parks mid-stretch.
CREEP_SPEED = 0.5
#: Share of the pack's largest terminal power ``V_oc^2 / 4R`` a plan may ask for [-]: the
#: NLP bounds the terminal power below it, so the square root of the chemical power stays
#: real with room for the interior point's steps.
BATTERY_LIMIT_MARGIN = 0.98
#: Share of ``V_oc^2 / 4R`` at which the NLP's chemical power stops growing [-]: above
#: the plans' bound, so that a first guess beyond the limit stays finite.
BATTERY_GUARD = 0.99
#: Width of the smoothed floor on the regenerating motor's speed headroom ``V - k F`` [m s^-1]:
#: the regenerated power ``F (V - k F)`` is never below 0, exactly 0 at ``F = 0``, and
#: above the exact floor by ``F eps^2 / (4 (V - k F))`` away from it (1.25e-4 W at 100 N, 20 m/s).
REGEN_HEADROOM_SMOOTHING = 1e-2
#: The car's, air's, battery's and sun's numbers the model's expressions read, by name:
#: numbers here, symbols in the NLP (whose interval functions take them as an input, so
#: that their structure does not depend on them).  ``sun_scale`` multiplies the sun
#: model's power (1 for the scenario's own array) [-]; ``capacity_j`` is the battery's [J].
MODEL_NUMBERS = (
    "mass_kg",
    "effective_mass_ratio",
    "drag_area_m2",
    "lift_area_m2",
    "mu1",
    "mu2_s_per_m",
    "air_density_kg_m3",
    "drive_efficiency",
    "regen_efficiency",
    "aux_power_w",
    "sun_scale",
    "capacity_j",
)


@dataclass
class Stretch:
    """The route sampled at the collocation nodes of one driving stretch.

    Attributes
    ----------
    distance_m : node distances [m]
    grade_rad : road angle at the nodes [rad]
    speed_limit_mps : speed bound at the nodes [m s^-1]
    heading_deg : direction of travel at the nodes [deg] or None without coordinates
    elevation_m : elevation at the nodes [m]
    mean_grade_rad : road angle of each interval from its elevation change, so the work
        against gravity over an interval is exact [rad]
    midpoint_grade_rad : road angle at the interval midpoints [rad]
    midpoint_heading_deg : heading at the interval midpoints [deg] or None
    """

    distance_m: np.ndarray
    grade_rad: np.ndarray
    speed_limit_mps: np.ndarray
    heading_deg: np.ndarray | None
    elevation_m: np.ndarray
    mean_grade_rad: np.ndarray | None = None
    midpoint_grade_rad: np.ndarray | None = None
    midpoint_heading_deg: np.ndarray | None = None

    @property
    def intervals(self) -> int:
        return self.distance_m.size - 1


def _at_least(x, low):
    """``max(x, low)`` for numbers, arrays and CasADi values."""
    if mathops.is_symbolic(x):
        return ca.fmax(x, low)
    return np.maximum(x, low)


class ParkedArray:
    """A sun model whose parked power is what the battery's chemistry stores.

    Driving, ``power_w`` stays the sun model's own (the car model corrects it at the car's
    air speed).  Parked, ``stationary_power_w`` and ``stationary_energy_j`` are the
    array's power at the still-air cell temperature, capped at the pack's
    ``max_charge_power_w``, less the pack's resistive loss: charging at terminal power
    ``-P``, the chemistry stores ``-V_oc I`` with ``V_oc I - R I^2 = -P``.  The charge
    tables of stops and nights depend on the clock only, not on the state of charge, so
    the open-circuit voltage is the lowest over the battery's allowed states: a higher
    current, so the loss is never under-counted (exact for a constant voltage).
    Everything else is the sun model's.
    """

    def __init__(self, base, model: "VehicleModel", charging_voltage=None):
        self.base = base
        self.model = model
        self.charging_voltage = charging_voltage

    def __getattr__(self, name):
        return getattr(self.base, name)

    def stationary_power_w(self, distance_m, time_s):
        """Parked charge into the chemistry [W]."""
        model = self.model
        power = model.temperature_corrected_sun(self.base.stationary_power_w(distance_m, time_s), 0.0)
        power = np.minimum(power, model.max_charge_power_w)
        if self.charging_voltage is None:
            return power
        return -losses.battery_chemical_power(-power, self.charging_voltage, model.resistance)

    def stationary_energy_j(self, distance_m: float, t0_s: float, t1_s: float) -> float:
        """Parked energy [J]: the sun model's integral, of the stored power."""
        return SolarModel.stationary_energy_j(self, distance_m, t0_s, t1_s)

    def stationary_energies_j(self, distance_m, t0_s, t1_s) -> np.ndarray:
        """:meth:`stationary_energy_j` of many stops at once [J]."""
        return SolarModel.stationary_energies_j(self, distance_m, t0_s, t1_s)


class VehicleModel:
    """The car, its air and its bus, as expressions valid on numpy arrays and CasADi symbols.

    One object serves the transcription, the re-simulator and the plots, so the force
    balance has one source.

    Parameters
    ----------
    scenario : the scenario (car, environment)
    solar_model : object with ``power_w(distance_m, time_s)`` [W]
    wind_model : object with ``is_calm`` and ``velocity(distance_m, time_s)`` [m s^-1]
    """

    def __init__(self, scenario: Scenario, solar_model, wind_model=None):
        car = scenario.car
        self.car = car
        self.numbers = {
            "mass_kg": car.mass_kg,
            "effective_mass_ratio": car.effective_mass_ratio,
            "drag_area_m2": car.drag_area_m2,
            "lift_area_m2": car.lift_area_m2,
            "mu1": car.mu1,
            "mu2_s_per_m": car.mu2_s_per_m,
            "air_density_kg_m3": scenario.environment.density,
            "drive_efficiency": car.drive_efficiency,
            "regen_efficiency": car.regen_efficiency,
            "aux_power_w": car.aux_power_w,
            "sun_scale": 1.0,
            "capacity_j": scenario.battery.capacity_j,
        }
        self.solar_model = solar_model
        self.wind_model = wind_model
        #: the sun and wind as given, before the parked array's wrapper below
        self.given_models = (solar_model, wind_model)
        self.yaw_factor = (
            physics.YawDragFactor(car.yaw_table_deg, car.yaw_table_factor)
            if car.yaw_table_deg
            else None
        )
        # the car's losses (contract "Car losses"); each None/0 when absent
        self.motor = getattr(scenario, "motor", None)
        battery = scenario.battery
        self.resistance = getattr(battery, "internal_resistance_ohm", 0.0)
        self.open_circuit_voltage = None
        if self.resistance > 0.0:
            table = battery.open_circuit_voltage_v
            if isinstance(table, (list, tuple)):
                self.open_circuit_voltage = losses.OpenCircuitVoltage([r[0] for r in table], [r[1] for r in table])
            else:
                self.open_circuit_voltage = losses.OpenCircuitVoltage(float(table))
        self.max_discharge_power_w = getattr(battery, "max_discharge_power_w", np.inf)
        self.max_charge_power_w = getattr(battery, "max_charge_power_w", np.inf)
        solar = scenario.solar
        self.temperature_coefficient = getattr(solar, "temperature_coefficient_per_k", None)
        if self.temperature_coefficient is not None:
            self.irradiance_per_power = 1.0 / (solar.array_area_m2 * solar.array_efficiency)
            self.faiman = (solar.u0_w_per_m2k, solar.u1_w_s_per_m3k)
            air = scenario.environment.air_temperature_k
            self.air_temperature = DEFAULT_AIR_TEMPERATURE_K if air is None else air
        if self.has_array_temperature or self.has_resistance or np.isfinite(self.max_charge_power_w):
            # the charge at stops and nights: still-air cells, the charge limit, the pack's loss
            charging_voltage = None
            if self.has_resistance:
                states = np.linspace(battery.min_soc, battery.max_soc, 101)
                charging_voltage = float(np.min(self.open_circuit_voltage(states)))
            self.solar_model = ParkedArray(solar_model, self, charging_voltage)

    # ---- the numbers -----------------------------------------------------------------
    def with_numbers(self, numbers: dict) -> "VehicleModel":
        """The same car with some of :data:`MODEL_NUMBERS` replaced (numbers or CasADi
        symbols, e.g. an NLP's parameters); the sun model and the losses are shared."""
        unknown = set(numbers) - set(MODEL_NUMBERS)
        if unknown:
            raise KeyError(f"not a model number: {', '.join(sorted(unknown))}")
        other = copy.copy(self)
        other.numbers = dict(self.numbers, **numbers)
        return other

    @property
    def density(self) -> float:
        """Air density [kg m^-3]."""
        return self.numbers["air_density_kg_m3"]

    @property
    def effective_mass(self):
        """M_e = ratio * M [kg]."""
        return self.numbers["effective_mass_ratio"] * self.numbers["mass_kg"]

    @property
    def capacity_j(self):
        """The battery's usable capacity [J]."""
        return self.numbers["capacity_j"]

    @property
    def drive_efficiency(self):
        """Battery to wheel while driving, without ``[motor]`` [-]."""
        return self.numbers["drive_efficiency"]

    @property
    def aux_power_w(self):
        """Constant electrical load [W]."""
        return self.numbers["aux_power_w"]

    # ---- the motor's and the brakes' limits ------------------------------------------
    def full_drive_force(self, speed_mps, creep_mps: float = CREEP_SPEED):
        """The motor's largest wheel force [N] at ``speed_mps`` [m s^-1]: its force limit,
        or its power limit at the speed, taken as at least ``creep_mps`` [m s^-1] (a float
        for a float, an array for an array)."""
        car = self.car
        if isinstance(speed_mps, float):
            return min(car.max_drive_force_n, car.max_drive_power_w / max(speed_mps, creep_mps))
        return np.minimum(car.max_drive_force_n, car.max_drive_power_w / np.maximum(speed_mps, creep_mps))

    @property
    def regen_force_limit(self) -> float:
        """The largest regeneration force [N]: none where it recovers nothing."""
        car = self.car
        return car.max_regen_force_n if car.regen_efficiency > 0 else 0.0

    @property
    def full_braking_force(self) -> float:
        """The largest force that slows the car [N]: the brakes and the regeneration."""
        return self.car.max_brake_force_n + self.regen_force_limit

    # ---- which losses the car has ---------------------------------------------------
    @property
    def has_motor_losses(self) -> bool:
        return self.motor is not None

    @property
    def has_resistance(self) -> bool:
        return self.open_circuit_voltage is not None

    @property
    def has_array_temperature(self) -> bool:
        return self.temperature_coefficient is not None

    @property
    def has_terminal_limits(self) -> bool:
        """True when the terminal power is bounded (power limits or the pack's resistance)."""
        return self.has_resistance or np.isfinite(self.max_discharge_power_w) or np.isfinite(self.max_charge_power_w)

    @property
    def has_losses(self) -> bool:
        """True when any loss (or a terminal limit) makes the battery bookkeeping the
        terminal and chemical powers' rather than the constant efficiencies' per metre."""
        return self.has_motor_losses or self.has_array_temperature or self.has_terminal_limits

    @property
    def calm(self) -> bool:
        """True when there is no wind, so air speed equals the car's speed."""
        return self.wind_model is None or self.wind_model.is_calm

    def air(self, speed, distance, time, heading_deg, wind=None):
        """The relative wind at the car: axial and lateral air speed [m s^-1] and the drag
        factor c_D(beta)/c_D(0) [-] at its yaw angle.

        ``wind`` is the air's (east, north) velocity [m s^-1] where the caller has it
        already; otherwise the wind model gives it at (distance, time).  In calm air the
        relative wind is the car's speed from straight ahead.
        """
        if self.calm:
            return speed, 0.0, 1.0
        east, north = self.wind_model.velocity(distance, time) if wind is None else wind
        heading = 0.0 if heading_deg is None else heading_deg
        axial, lateral, yaw = physics.relative_wind_from_velocity(speed, heading, east, north)
        factor = 1.0 if self.yaw_factor is None else self.yaw_factor(yaw)
        return axial, lateral, factor

    def road_load(self, speed, grade, distance=0.0, time=0.0, heading_deg=None, wind=None):
        """Drag D, rolling resistance R and weight along the road W_x [N] of this car at
        ``speed`` [m s^-1] on ``grade`` [rad], in the air at (distance, time): drag and
        lift on the dynamic pressure of the whole relative wind (eqs. 2.1-2.2)."""
        axial, lateral, factor = self.air(speed, distance, time, heading_deg, wind)
        return physics.road_load(
            speed,
            grade,
            mass=self.numbers["mass_kg"],
            drag_area=self.numbers["drag_area_m2"],
            lift_area=self.numbers["lift_area_m2"],
            mu1=self.numbers["mu1"],
            mu2=self.numbers["mu2_s_per_m"],
            density=self.density,
            axial_air_speed=axial,
            lateral_air_speed=lateral,
            drag_factor=factor,
        )

    def resisting_force(self, speed, grade, distance=0.0, time=0.0, heading_deg=None, wind=None):
        """D + R + W_x [N] at ``speed`` [m s^-1] on ``grade`` [rad] (eq. 2.18)."""
        drag, rolling, weight_along = self.road_load(speed, grade, distance, time, heading_deg, wind)
        return drag + rolling + weight_along

    def air_and_rolling_force(self, speed, grade, distance=0.0, time=0.0, heading_deg=None, wind=None):
        """D + R [N]: the resisting force without the weight component along the road."""
        return self.resisting_force(speed, grade, distance, time, heading_deg, wind) - self.weight_along(grade)

    def weight_along(self, grade):
        """W_x = M g sin(alpha) [N] on ``grade`` [rad]."""
        return physics.weight_along_road(self.numbers["mass_kg"] * physics.STANDARD_GRAVITY, grade)

    def kinetic_energy_rate(self, speed, drive, regen, brake, grade, distance=0.0, time=0.0, heading_deg=None):
        """d(v^2/2)/ds = (F_d - F_r - F_b - D - R - W_x) / M_e [m s^-2]."""
        resisting = self.resisting_force(speed, grade, distance, time, heading_deg)
        return physics.acceleration(self.effective_mass, drive - regen - brake, resisting, 0.0, 0.0)

    def traction_energy_rate(self, drive, regen, speed=None):
        """Electrical energy per metre drawn for traction [J m^-1].

        With the motor's loss model it is the traction power over the speed (at least
        :data:`CREEP_SPEED`), which needs ``speed`` [m s^-1]; without it, ``speed`` is not used.
        """
        if self.has_motor_losses:
            return self.traction_power(speed, drive, regen) / _at_least(speed, CREEP_SPEED)
        return physics.traction_energy_per_metre(
            drive,
            regen,
            drive_efficiency=self.numbers["drive_efficiency"],
            regen_efficiency=self.numbers["regen_efficiency"],
        )

    def motor_loss_power(self, speed, drive, regen):
        """Power the motor and controller lose [W]: ``c0 + c1 V + c2 V^2 + k F_d^2 + c_F F_d``
        (all of it from the battery) plus ``k F_r^2 + c_F F_r`` while regenerating (from the
        braking work); 0 without the loss model."""
        if not self.has_motor_losses:
            return 0.0 * speed
        motor = self.motor
        base = losses.motor_loss(speed, drive, motor.constant_loss_w, motor.speed_loss_w_s_per_m,
                                 motor.speed2_loss_w_s2_per_m2, motor.force2_loss_w_per_n2, motor.force_loss_w_per_n)
        return base + (motor.force2_loss_w_per_n2 * regen + motor.force_loss_w_per_n) * regen

    def traction_power(self, speed, drive, regen):
        """Electrical power the motor draws from the bus [W] (negative = gives it back).

        Without ``[motor]``: ``F_d V / eta_d - F_r V eta_r``.  With the loss model:
        ``F_d V + P_loss(V, F_d)`` less the regenerated ``F_r (V - k F_r)``, floored
        smoothly at 0 (:data:`REGEN_HEADROOM_SMOOTHING`).  ``c0 + c1 V + c2 V^2`` is drawn
        whenever the car moves, driving, coasting or regenerating: the power is
        continuous where drive turns into regeneration, and a light regenerating force
        never earns back the controller's own draw.  Where ``F_r (V - k F_r)`` exceeds
        ``c0 + c1 V + c2 V^2`` this is the contract's ``-(F_r V - P_loss)``.
        """
        car = self.car
        if not self.has_motor_losses:
            return drive * speed / self.numbers["drive_efficiency"] - regen * speed * self.numbers["regen_efficiency"]
        motor = self.motor
        k = motor.force2_loss_w_per_n2
        drawn = losses.motor_drive_power(speed, drive, motor.constant_loss_w, motor.speed_loss_w_s_per_m,
                                         motor.speed2_loss_w_s2_per_m2, k, motor.force_loss_w_per_n)
        if car.max_regen_force_n <= 0.0:
            return drawn
        headroom = speed - k * regen - motor.force_loss_w_per_n
        floored = 0.5 * (headroom + mathops.sqrt(headroom * headroom + REGEN_HEADROOM_SMOOTHING**2))
        return drawn - regen * floored

    def air_speed(self, speed, distance=0.0, time=0.0, heading_deg=None, wind=None):
        """Speed of the air over the array [m s^-1] (the whole relative wind, smoothed at 0)."""
        axial, lateral, _ = self.air(speed, distance, time, heading_deg, wind)
        return losses.air_speed_over_array(axial, lateral)

    def sun_power(self, distance, time, speed=None, heading_deg=None, wind=None):
        """The array's power into the bus [W].

        With a temperature coefficient the sun model's power is at 25 degC cells, scaled by
        ``1 + gamma (T_cell - 25 degC)`` with Faiman's cell temperature from the irradiance
        (power / (area x efficiency)), the air's temperature and the air speed over the
        array at ``speed`` (still air when ``speed`` is None: parked).
        """
        power = self.solar_model.power_w(distance, time)
        if not self.has_array_temperature:
            return power * self.numbers["sun_scale"]
        air = 0.0 if speed is None else self.air_speed(speed, distance, time, heading_deg, wind)
        return self.temperature_corrected_sun(power, air)

    def temperature_corrected_sun(self, reference_power, air_speed):
        """The array's power [W] from the sun model's power at 25 degC cells [W] (before
        ``sun_scale``: a larger array at the same irradiance runs as warm) and the air
        speed [m s^-1]."""
        if not self.has_array_temperature:
            return reference_power * self.numbers["sun_scale"]
        irradiance = reference_power * self.irradiance_per_power
        u0, u1 = self.faiman
        cell = losses.cell_temperature_faiman(irradiance, self.air_temperature, air_speed, u0, u1)
        factor = losses.array_efficiency_at_temperature(1.0, self.temperature_coefficient, cell)
        return reference_power * self.numbers["sun_scale"] * factor

    def bus_power(self, distance, time, speed=None, heading_deg=None, wind=None):
        """Non-traction battery power P_aux - P_sun [W] (positive = discharge); the array's
        temperature (if modelled) at ``speed`` (None: parked, still air)."""
        return self.numbers["aux_power_w"] - self.sun_power(distance, time, speed, heading_deg, wind)

    def terminal_power(self, speed, drive, regen, distance, time, heading_deg=None, wind=None):
        """Power at the battery's terminals [W], positive = discharge: traction + aux - sun."""
        return self.traction_power(speed, drive, regen) + self.bus_power(distance, time, speed, heading_deg, wind)

    def chemical_power(self, terminal, energy, guarded=False):
        """Power the battery's chemistry gives for a terminal power [W] at energy ``energy`` [J]:
        ``V_oc I`` with ``V_oc I - R I^2 = P`` (:func:`planner.losses.battery_chemical_power`);
        the terminal power itself without internal resistance.

        Beyond ``V_oc^2 / 4R`` it is NaN; ``guarded`` (the NLP) evaluates it at most at
        :data:`BATTERY_GUARD` of that limit instead, which changes nothing where a plan
        may be (below :data:`BATTERY_LIMIT_MARGIN` of it) and keeps a first guess that
        asks for more finite.
        """
        if not self.has_resistance:
            return terminal
        voltage = self.open_circuit_voltage(energy / self.capacity_j)
        if guarded:
            ceiling = BATTERY_GUARD * losses.battery_power_limit(voltage, self.resistance)
            terminal = ca.fmin(terminal, ceiling) if mathops.is_symbolic(terminal, ceiling) else np.minimum(terminal, ceiling)
        return losses.battery_chemical_power(terminal, voltage, self.resistance)

    def terminal_power_limit(self, energy):
        """Largest terminal power a plan may ask for at ``energy`` [J]:
        :data:`BATTERY_LIMIT_MARGIN` times ``V_oc^2 / 4R`` [W]."""
        voltage = self.open_circuit_voltage(energy / self.capacity_j)
        return BATTERY_LIMIT_MARGIN * losses.battery_power_limit(voltage, self.resistance)

    def battery_power(self, speed, drive, regen, distance, time, energy=None, heading_deg=None):
        """Battery power [W], positive = discharge (INTERFACE.md bookkeeping): the rate at
        which the battery's (chemical) energy falls; with internal resistance it needs the
        battery's ``energy`` [J] (its open-circuit voltage)."""
        if not self.has_losses:
            return physics.battery_power(
                drive,
                regen,
                speed,
                drive_efficiency=self.numbers["drive_efficiency"],
                regen_efficiency=self.numbers["regen_efficiency"],
                aux_power=self.numbers["aux_power_w"],
                solar_power=self.sun_power(distance, time),
            )
        terminal = self.terminal_power(speed, drive, regen, distance, time, heading_deg)
        if self.has_resistance:
            return self.chemical_power(terminal, energy)
        return terminal


@dataclass
class Boundary:
    """Boundary conditions of one stretch.

    Attributes
    ----------
    initial_speed_mps : fixed start speed [m s^-1] or None (free)
    final_speed : fixed finish speed [m s^-1], None (free) or "initial"
    start_time_s : clock at the start of the stretch [s]
    initial_energy_j : battery energy at the start [J]
    min_energy_j, max_energy_j : bounds everywhere [J]
    final_min_energy_j : least energy at the finish [J]
    """

    initial_speed_mps: float | None
    final_speed: float | str | None
    start_time_s: float
    initial_energy_j: float
    min_energy_j: float
    max_energy_j: float
    final_min_energy_j: float


def race_speeds(race) -> tuple[float | None, float | str | None]:
    """Start and finish speeds of the race: [m s^-1], None (free), or "initial" (laps)."""
    initial = None if race.initial_speed_kph == "free" else float(race.initial_speed_kph) * KPH
    if race.final_speed_kph == "free":
        final = None
    elif race.final_speed_kph == "initial":
        final = "initial"
    else:
        final = float(race.final_speed_kph) * KPH
    return initial, final


def node_speed_limits(route, nodes_m, max_speed_kph: float) -> np.ndarray:
    """Speed bound at nodes [m s^-1]: the lower route limit on either side, and the race maximum.

    At a node where the limit changes the lower of the two applies, so the car enters a
    slower zone already slow and leaves it only after the zone ends.
    """
    nodes_m = np.asarray(nodes_m, dtype=float)
    ahead = route.speed_limit_at(nodes_m)
    behind = route.speed_limit_at(np.maximum(nodes_m - 1e-6, 0.0))
    return np.minimum(np.minimum(ahead, behind), max_speed_kph) * KPH
