"""Parameters of the 2D car (longitudinal-vertical-pitch half car): one source of truth.

Every field is SI and named with its unit. Defaults: the paper's 2.2 t car with a 2.85 m wheelbase
and typical passenger-car values, tabulated with their sources in docs/models/car.md#parameters;
a field's comment names its source where it has one of its own.
The 2D model lumps the two tyres of an axle into one "wheel": stiffnesses, dampings and spin
inertias are **per axle** unless the name says ``per_tyre``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .._validation import ParameterError, check_choice, check_nonnegative, check_positive, check_range
from .fastmath import propagating_max, propagating_min
from .slip_control import SlipControlParams
from .tyre import SIMPLE_SURFACE_BCDE, SURFACES, MagicFormulaParams, slip_stiffness_n

#: the paper's integration step for cars [s] (the simulation driver's default)
CAR_PAPER_STEP_S = 1e-4
#: validated training step for cars [s]: the largest step that divides the control period and keeps
#: the paper's car case (default CarParams, PF, built-in road) within 2 % of the 0.1 ms run on max
#: and RMS spacing error and on every tyre's RMS longitudinal force (``bench/car_step_validation.py``,
#: the README's car step table), also wet and on the hard example road. PF only: with the other
#: topologies the last cars' rear-tyre force RMS departs by more than 2 % (PLF already at 0.2 ms,
#: the others measured at 1.25 ms; the README's figures). ``dt_s="training"`` in the env configs.
CAR_TRAINING_STEP_S = 1.25e-3


# ---------------------------------------------------------------------------------------------
# Powertrain and brake envelopes versus speed: the one implementation, compiled so that the
# control kernels (brake blending, the leader's acceleration ceiling) inline it; the methods
# of CarParams call the array kernels below. The speed is floored at 1 mm/s for the power
# limits (a car at rest has its force limit).
# ---------------------------------------------------------------------------------------------

#: speeds below this [m/s] take the force limits (the power limits P / v are unbounded at rest)
POWER_LIMIT_SPEED_FLOOR_MPS = 1e-3


@njit(cache=True, inline="always")
def car_traction_limit_at(speed_mps, max_drive_force_n, max_drive_power_w):
    """Largest traction at the wheels [N] at ``speed_mps``: ``min(F, P / max(|v|, 1 mm/s))``."""
    v = propagating_max(abs(speed_mps), POWER_LIMIT_SPEED_FLOOR_MPS)
    return propagating_min(max_drive_force_n, max_drive_power_w / v)


@njit(cache=True, inline="always")
def car_regen_brake_limit_at(speed_mps, max_regen_brake_force_n, max_regen_brake_power_w):
    """Largest regenerative (dynamic) brake force [N] at ``speed_mps`` (0 without one)."""
    if not max_regen_brake_force_n > 0.0:
        return 0.0
    v = propagating_max(abs(speed_mps), POWER_LIMIT_SPEED_FLOOR_MPS)
    return propagating_min(max_regen_brake_force_n, max_regen_brake_power_w / v)


@njit(cache=True, error_model="numpy")
def car_envelope_kernel(
    speed_mps,
    adhesion_n,
    active,
    max_drive_force_n,
    max_drive_power_w,
    max_friction_brake_force_n,
    max_regen_brake_force_n,
    max_regen_brake_power_w,
    traction_out,
    brake_out,
):
    """Traction and full-brake envelopes of (B, V) cars of one type, in place.

    Signature: ``speed_mps`` (B, V) [m/s], ``adhesion_n`` (B, V) [N] (the driven axles'
    adhesion limit: the traction is capped by it; ``inf`` for the powertrain alone),
    ``active`` (B,) bool (other platoons' outputs are left untouched), then the five envelope
    scalars of :meth:`CarParams.envelope_kernel_args` (``max_drive_force_n``,
    ``max_drive_power_w``, ``max_friction_brake_force_n``, ``max_regen_brake_force_n``,
    ``max_regen_brake_power_w``), and the outputs ``traction_out`` (B, V): the largest traction
    [N], ``brake_out`` (B, V): the full brake, friction plus regenerative [N] (magnitude).
    """
    n_platoons, n_cars = speed_mps.shape
    for b in range(n_platoons):
        if not active[b]:
            continue
        for i in range(n_cars):
            v = speed_mps[b, i]
            traction_out[b, i] = propagating_min(
                car_traction_limit_at(v, max_drive_force_n, max_drive_power_w), adhesion_n[b, i]
            )
            brake_out[b, i] = max_friction_brake_force_n + car_regen_brake_limit_at(
                v, max_regen_brake_force_n, max_regen_brake_power_w
            )


def _envelope_of_speeds(p, speed_mps, traction: bool):
    """Traction (``traction``) or full-brake envelope of car type ``p`` at speeds of any shape."""
    v = np.asarray(speed_mps, dtype=float)
    flat = np.ascontiguousarray(v).reshape(1, -1)
    traction_out, brake_out = np.empty_like(flat), np.empty_like(flat)
    every = np.ones(1, dtype=np.bool_)
    car_envelope_kernel(flat, np.full_like(flat, np.inf), every, *p.envelope_kernel_args(), traction_out, brake_out)
    out = (traction_out if traction else brake_out).reshape(v.shape)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class CarParams:
    """A passenger car in the longitudinal-vertical plane.

    Bodies: carbody (x, z, pitch) and two axle "wheels" (x, z, spin). Suspension per axle: a
    vertical and a longitudinal spring-damper between the carbody attachment point (at wheel
    centre height, above the axle) and the wheel centre. Tyre: a unilateral vertical
    spring-damper against the road and a Magic Formula longitudinal force acting through a
    first-order relaxation (transient slip) model.
    """

    mass_kg: float = 2200.0  #: total mass, carbody + both axles [kg] (paper)
    wheelbase_m: float = 2.85  #: [m] (paper)
    cg_to_front_axle_m: float = 1.28  #: whole-car centre of gravity behind the front axle [m]
    cg_height_m: float = 0.55  #: whole-car CG height above the road [m] (typical sedan)
    unsprung_mass_front_kg: float = 90.0  #: per axle [kg]
    unsprung_mass_rear_kg: float = 90.0  #: per axle [kg]
    pitch_inertia_kgm2: float = 3750.0  #: carbody (sprung mass) pitch inertia about its CG [kg m^2]
    wheel_radius_m: float = 0.33  #: effective rolling radius, also the tyre force lever arm [m]
    spin_inertia_front_kgm2: float = 2.0  #: both front wheels plus the driveline share [kg m^2]
    spin_inertia_rear_kgm2: float = 1.8  #: both rear wheels [kg m^2]
    susp_vertical_stiffness_front_npm: float = 63e3  #: per axle [N/m]
    susp_vertical_damping_front_nspm: float = 5.0e3  #: per axle [N s/m]
    susp_vertical_stiffness_rear_npm: float = 70e3
    susp_vertical_damping_rear_nspm: float = 4.8e3
    #: Longitudinal compliance of the suspension (bushings and links), per axle. Typical
    #: 1-3 kN/mm for a passenger car; damping gives the longitudinal wheel mode (about
    #: 24 Hz) a damping ratio near 0.2.
    susp_longitudinal_stiffness_npm: float = 2.0e6
    susp_longitudinal_damping_nspm: float = 5.0e3
    tyre_vertical_stiffness_per_tyre_npm: float = 200e3  #: (paper)
    tyre_vertical_damping_per_tyre_nspm: float = 250.0  #: small structural damping of the tyre
    tyres_per_axle: int = 2
    tyre: MagicFormulaParams = field(default_factory=MagicFormulaParams)  #: per tyre
    #: Longitudinal relaxation length sigma_kappa = Kx / C_Fx (slip stiffness over carcass
    #: longitudinal stiffness); 0.1-0.3 m for passenger-car tyres (Pacejka 2006, ch. 7).
    relaxation_length_m: float = 0.25
    #: Extra contact damping at very low speed, Pacejka's low-speed correction: below
    #: ``low_speed_threshold_mps`` the relaxation model alone leaves the wheel-spin/carcass
    #: mode undamped, so a stopped car would ring. Per axle [N s/m], applied to the slip speed
    #: ``omega r - v`` with a weight falling smoothly to zero at the threshold.
    low_speed_damping_nspm: float = 6.0e3
    low_speed_threshold_mps: float = 1.5
    rolling_resistance_coeff: float = 0.012  #: f_r [-], 0.010-0.015
    drag_coefficient: float = 0.30  #: Cd [-]
    frontal_area_m2: float = 2.3
    air_density_kgpm3: float = 1.2
    front_drive_share: float = 1.0  #: 1 front-wheel drive, 0 rear, 0.5 all-wheel (torque split)
    front_brake_share: float = 0.65  #: friction-brake torque on the front axle [-]
    #: Powertrain and brake envelope at the wheels, used by the actuator and the controllers.
    max_drive_force_n: float = 7000.0  #: low-speed traction limit at the wheels [N]
    max_drive_power_w: float = 120e3  #: wheel power limit [W]; traction <= P / v
    max_friction_brake_force_n: float = 20e3  #: [N], about 0.93 g
    max_regen_brake_force_n: float = 0.0  #: dynamic (regenerative) brake; 0 for a car without it
    max_regen_brake_power_w: float = 0.0
    gravity_mps2: float = 9.81
    #: Anti-lock brakes and traction control per axle, inside the kernel at every substep
    #: (:mod:`.slip_control`); ``SlipControlParams.off()`` lets the wheels lock and spin.
    slip_control: SlipControlParams = field(default_factory=SlipControlParams.car)

    def __post_init__(self) -> None:
        o = type(self).__name__
        self._check_mass_range()
        check_range(o, "wheelbase_m", self.wheelbase_m, 1.0, 8.0, unit="m")
        check_range(
            o, "cg_to_front_axle_m", self.cg_to_front_axle_m, 0.05 * self.wheelbase_m, 0.95 * self.wheelbase_m, unit="m"
        )
        check_range(o, "cg_height_m", self.cg_height_m, self.wheel_radius_m, 2.5, lo_open=True, unit="m")
        for name in (
            "unsprung_mass_front_kg",
            "unsprung_mass_rear_kg",
            "pitch_inertia_kgm2",
            "spin_inertia_front_kgm2",
            "spin_inertia_rear_kgm2",
            "susp_vertical_stiffness_front_npm",
            "susp_vertical_stiffness_rear_npm",
            "susp_longitudinal_stiffness_npm",
            "tyre_vertical_stiffness_per_tyre_npm",
            "relaxation_length_m",
            "low_speed_threshold_mps",
            "frontal_area_m2",
            "air_density_kgpm3",
            "gravity_mps2",
            "max_drive_force_n",
            "max_drive_power_w",
            "max_friction_brake_force_n",
        ):
            check_positive(o, name, getattr(self, name))
        for name in (
            "susp_vertical_damping_front_nspm",
            "susp_vertical_damping_rear_nspm",
            "susp_longitudinal_damping_nspm",
            "tyre_vertical_damping_per_tyre_nspm",
            "low_speed_damping_nspm",
            "drag_coefficient",
            "max_regen_brake_force_n",
            "max_regen_brake_power_w",
        ):
            check_nonnegative(o, name, getattr(self, name))
        check_range(o, "wheel_radius_m", self.wheel_radius_m, 0.15, 0.8, unit="m")
        check_range(o, "rolling_resistance_coeff", self.rolling_resistance_coeff, 0.0, 0.1)
        check_range(o, "front_drive_share", self.front_drive_share, 0.0, 1.0)
        check_range(o, "front_brake_share", self.front_brake_share, 0.0, 1.0)
        if not isinstance(self.tyres_per_axle, int) or self.tyres_per_axle not in (1, 2, 4):
            raise ParameterError(
                f"{o}.tyres_per_axle = {self.tyres_per_axle!r} is not one of the allowed values (1, 2, 4)"
            )
        if not isinstance(self.slip_control, SlipControlParams):
            raise ParameterError(
                f"{o}.slip_control must be a SlipControlParams, got {type(self.slip_control).__name__}"
            )
        if not isinstance(self.tyre, MagicFormulaParams):
            raise ParameterError(f"{o}.tyre must be a MagicFormulaParams, got {type(self.tyre).__name__}")
        self._check_mass_split()

    def _check_mass_range(self) -> None:
        check_range(type(self).__name__, "mass_kg", self.mass_kg, 300.0, 40000.0, unit="kg")

    def _check_mass_split(self) -> None:
        """The checks that involve the mass besides its range: the unsprung share and where it
        puts the carbody's centre of gravity."""
        o = type(self).__name__
        unsprung = self.unsprung_mass_front_kg + self.unsprung_mass_rear_kg
        if unsprung >= 0.5 * self.mass_kg:
            raise ParameterError(
                f"{o}.unsprung_mass_front_kg + unsprung_mass_rear_kg = {unsprung:.6g} kg must be "
                f"below half of mass_kg = {self.mass_kg:.6g} kg"
            )
        if self.sprung_cg_to_front_axle_m <= 0.0 or self.sprung_cg_to_front_axle_m >= self.wheelbase_m:
            raise ParameterError(
                f"{o}.cg_to_front_axle_m = {self.cg_to_front_axle_m:.6g} m puts the carbody CG at "
                f"{self.sprung_cg_to_front_axle_m:.6g} m, outside the wheelbase (0, {self.wheelbase_m:.6g}) m"
            )

    def with_mass(self, mass_kg: float, tyre: MagicFormulaParams | None = None) -> CarParams:
        """This car with the mass ``mass_kg`` (and the tyre ``tyre``, if given):
        ``dataclasses.replace`` that re-checks only what the mass takes part in (an episode's
        reset draws a mass per car; the full check of every field cost most of a reset)."""
        new = object.__new__(type(self))  # a shallow copy (copy.copy's protocol cost more than the rest)
        new.__dict__.update(self.__dict__)
        object.__setattr__(new, "mass_kg", float(mass_kg))
        if tyre is not None:
            if not isinstance(tyre, MagicFormulaParams):
                raise ParameterError(
                    f"{type(self).__name__}.tyre must be a MagicFormulaParams, got {type(tyre).__name__}"
                )
            object.__setattr__(new, "tyre", tyre)
        new._check_mass_range()
        new._check_mass_split()
        return new

    # ---- derived quantities (the kernel parameter vector is built from these) ----
    @property
    def sprung_mass_kg(self) -> float:
        return self.mass_kg - self.unsprung_mass_front_kg - self.unsprung_mass_rear_kg

    @property
    def cg_to_rear_axle_m(self) -> float:
        return self.wheelbase_m - self.cg_to_front_axle_m

    @property
    def sprung_cg_to_front_axle_m(self) -> float:
        """Carbody CG behind the front axle, so that the whole car's CG is at cg_to_front_axle_m."""
        return (
            self.mass_kg * self.cg_to_front_axle_m - self.unsprung_mass_rear_kg * self.wheelbase_m
        ) / self.sprung_mass_kg

    @property
    def sprung_cg_height_m(self) -> float:
        unsprung = self.unsprung_mass_front_kg + self.unsprung_mass_rear_kg
        return (self.mass_kg * self.cg_height_m - unsprung * self.wheel_radius_m) / self.sprung_mass_kg

    @property
    def static_axle_loads_n(self) -> tuple[float, float]:
        """Static vertical tyre force per axle on a flat road (front, rear) [N]."""
        w = self.mass_kg * self.gravity_mps2
        return (w * self.cg_to_rear_axle_m / self.wheelbase_m, w * self.cg_to_front_axle_m / self.wheelbase_m)

    @property
    def equivalent_mass_kg(self) -> float:
        """Translational mass plus the wheels' spin inertia seen at the road, m + sum I / r^2."""
        return self.mass_kg + (self.spin_inertia_front_kgm2 + self.spin_inertia_rear_kgm2) / self.wheel_radius_m**2

    def vertical_mode_frequencies_hz(self) -> dict[str, float]:
        """Undamped body-bounce and wheel-hop frequencies of the front and rear quarter cars [Hz].

        Each axle carries the sprung mass share its static load gives; the 2-DOF quarter car's
        frequencies are the roots of ``m_s m_u w^4 - (m_s (k_s + k_t) + m_u k_s) w^2 + k_s k_t``.
        These explain the peaks of a carbody vertical-acceleration spectrum."""
        b_s = self.wheelbase_m - self.sprung_cg_to_front_axle_m
        out = {}
        for axle, share, m_u, k_s in (
            ("front", b_s / self.wheelbase_m, self.unsprung_mass_front_kg, self.susp_vertical_stiffness_front_npm),
            ("rear", 1.0 - b_s / self.wheelbase_m, self.unsprung_mass_rear_kg, self.susp_vertical_stiffness_rear_npm),
        ):
            m_s = share * self.sprung_mass_kg
            k_t = self.tyres_per_axle * self.tyre_vertical_stiffness_per_tyre_npm
            a, b, c = m_s * m_u, -(m_s * (k_s + k_t) + m_u * k_s), k_s * k_t
            disc = math.sqrt(b * b - 4.0 * a * c)
            out[f"body_bounce_{axle}"] = math.sqrt((-b - disc) / (2.0 * a)) / (2.0 * math.pi)
            out[f"wheel_hop_{axle}"] = math.sqrt((-b + disc) / (2.0 * a)) / (2.0 * math.pi)
        return out

    def traction_limit_n(self, speed_mps):
        """Largest traction force at the wheels [N] at ``speed_mps``: the force limit, then the
        power limit ``P / v`` (vectorised)."""
        return _envelope_of_speeds(self, speed_mps, traction=True)

    def max_brake_force_n(self, speed_mps):
        """Largest brake force at the road [N] (magnitude): friction brake plus the regenerative
        brake within its force and power envelope at ``speed_mps`` (vectorised)."""
        return _envelope_of_speeds(self, speed_mps, traction=False)

    def envelope_kernel_args(self) -> tuple[float, float, float, float, float]:
        """The envelope scalars in the order :func:`car_envelope_kernel` and
        :func:`~platoon_env.control.actuators.car_actuation_kernel` take them:
        ``(max_drive_force_n, max_drive_power_w, max_friction_brake_force_n,
        max_regen_brake_force_n, max_regen_brake_power_w)``."""
        return (
            float(self.max_drive_force_n),
            float(self.max_drive_power_w),
            float(self.max_friction_brake_force_n),
            float(self.max_regen_brake_force_n),
            float(self.max_regen_brake_power_w),
        )

    def on_surface(self, friction: str) -> CarParams:
        """This car with its tyres on ``friction`` ("dry", "wet", "snow", "ice"): Pacejka's
        ``lambda_mu`` set to the surface's ratio of peak coefficients, as
        :meth:`.MagicFormulaParams.mf52` does."""
        import dataclasses

        check_choice(type(self).__name__ + ".on_surface", "friction", friction, SURFACES)
        scale = SIMPLE_SURFACE_BCDE[friction][2] / SIMPLE_SURFACE_BCDE["dry"][2]
        return dataclasses.replace(self, tyre=dataclasses.replace(self.tyre, friction_scale=scale))

    def peak_friction_coefficients(self, friction: str | None = None) -> tuple[float, float]:
        """Peak of the tyre law's ``Fx / Fz`` at each axle's static load (front, rear) [-].

        ``friction``: None for the tyre as given; a surface ("dry", "wet", "snow", "ice") for
        this tyre on that surface, i.e. with Pacejka's ``lambda_mu`` set to the surface's ratio
        of peak coefficients, as :meth:`.MagicFormulaParams.mf52` does (it replaces the tyre's
        ``friction_scale``, so a tyre already scaled to "wet" stays wet with "wet"). The peak
        of ``Dx sin(Cx atan(...))`` is ``Dx`` for ``Cx >= 1`` (reached at a finite slip) and
        ``Dx sin(Cx pi / 2)`` otherwise (approached as the slip grows), plus ``SVx``.
        """
        t = self.tyre
        if friction is None:
            scale = t.friction_scale
        else:
            check_choice(type(self).__name__ + ".peak_friction_coefficients", "friction", friction, SURFACES)
            scale = SIMPLE_SURFACE_BCDE[friction][2] / SIMPLE_SURFACE_BCDE["dry"][2]
        out = []
        for load in self.static_axle_loads_n:
            dfz = (load / self.tyres_per_axle - t.fz0_n) / t.fz0_n
            shape = 1.0 if t.pcx1 >= 1.0 else math.sin(0.5 * math.pi * t.pcx1)
            out.append(((t.pdx1 + t.pdx2 * dfz) * shape + t.pvx1 + t.pvx2 * dfz) * scale)
        return out[0], out[1]

    def adhesion_force_limit_n(self, friction: str | None = None, braking: bool = False) -> float:
        """Largest longitudinal force the road lets the car transmit [N] (magnitude).

        The peak friction coefficient of each axle (:meth:`peak_friction_coefficients`, on
        ``friction``) times its static load, summed over the driven axles (a drive share
        above 0) for traction and over both axles for braking: anti-lock and traction control
        hold each axle near its own peak. Static loads: the load transfer of an acceleration
        ``a`` moves ``m a h / L`` between the axles (it lowers a front-drive car's traction
        limit and leaves the all-axle braking limit nearly unchanged).
        """
        mu = self.peak_friction_coefficients(friction)
        loads = self.static_axle_loads_n
        if braking:
            return mu[0] * loads[0] + mu[1] * loads[1]
        shares = (self.front_drive_share, 1.0 - self.front_drive_share)
        return sum(m * f for m, f, s in zip(mu, loads, shares, strict=True) if s > 0.0)

    def running_resistance_n(self, speed_mps):
        """Rolling plus aerodynamic resistance on a level road [N] (magnitude; array-friendly)."""
        aero = 0.5 * self.air_density_kgpm3 * self.drag_coefficient * self.frontal_area_m2
        return self.rolling_resistance_coeff * self.mass_kg * self.gravity_mps2 + aero * speed_mps * abs(speed_mps)

    def free_rolling_deflection_m(self) -> tuple[float, float]:
        """Tyre longitudinal deflection (front, rear) [m] at which the Magic Formula force is
        zero under the static load: ``-sigma * SHx``. MF 5.2 has a small horizontal shift, so
        a car put down with zero deflection would first settle by a fraction of a millimetre."""
        out = []
        for load in self.static_axle_loads_n:
            dfz = (load / self.tyres_per_axle - self.tyre.fz0_n) / self.tyre.fz0_n
            out.append(-self.relaxation_length_m * (self.tyre.phx1 + self.tyre.phx2 * dfz))
        return out[0], out[1]

    def stability_step_bound_s(self) -> tuple[float, str]:
        """Largest explicit step [s] the stiff modes allow, and the name of the limiting mode.

        The kernel integrates with semi-implicit (symplectic) Euler. For a mode of natural
        frequency w and damping ratio z it is stable for ``h < 2 / (w (z + sqrt(z^2 + 1)))``;
        this returns half of the smallest such bound over the car's fast modes (safety 2), with
        the tyre carcass stiffness taken at 1.5 times the static load.
        """
        kt = self.tyre_vertical_stiffness_per_tyre_npm * self.tyres_per_axle
        ct = self.tyre_vertical_damping_per_tyre_nspm * self.tyres_per_axle
        modes = []
        for axle, m_u, kz, cz, inertia, load in (
            (
                "front",
                self.unsprung_mass_front_kg,
                self.susp_vertical_stiffness_front_npm,
                self.susp_vertical_damping_front_nspm,
                self.spin_inertia_front_kgm2,
                self.static_axle_loads_n[0],
            ),
            (
                "rear",
                self.unsprung_mass_rear_kg,
                self.susp_vertical_stiffness_rear_npm,
                self.susp_vertical_damping_rear_nspm,
                self.spin_inertia_rear_kgm2,
                self.static_axle_loads_n[1],
            ),
        ):
            modes.append((f"{axle} wheel vertical (tyre + suspension)", kt + kz, ct + cz, m_u))
            modes.append(
                (
                    f"{axle} wheel longitudinal (suspension)",
                    self.susp_longitudinal_stiffness_npm,
                    self.susp_longitudinal_damping_nspm,
                    m_u,
                )
            )
            fz_tyre = 1.5 * load / self.tyres_per_axle
            carcass = self.tyres_per_axle * slip_stiffness_n(fz_tyre, self.tyre) / self.relaxation_length_m
            # wheel spin and wheel translation both load the carcass spring: reduced mass
            m_eq = 1.0 / (self.wheel_radius_m**2 / inertia + 1.0 / m_u)
            modes.append((f"{axle} tyre carcass / wheel spin", carcass, self.low_speed_damping_nspm, m_eq))
        best = (math.inf, "")
        for name, k, c, m in modes:
            w = math.sqrt(k / m)
            z = c / (2.0 * math.sqrt(k * m))
            h = 0.5 * 2.0 / (w * (z + math.sqrt(z * z + 1.0)))
            if h < best[0]:
                best = (h, name)
        return best

    def check_step(self, dt_s: float) -> None:
        """Raise :class:`ParameterError` if ``dt_s`` exceeds :meth:`stability_step_bound_s`."""
        bound, mode = self.stability_step_bound_s()
        if not (0.0 < dt_s <= bound):
            raise ParameterError(
                f"dt_s = {dt_s:.6g} s is outside the allowed range (0, {bound:.6g}] s: the "
                f"{mode} mode of these CarParams limits the explicit step"
            )
