"""Parameters of metro carriages and trains (2D: x, z, pitch for every body): one source of truth.

SI units in every field name. Defaults (tabulated with their sources in
docs/models/rail.md#parameters): the paper's 53.3 t carriage (length 19 m, bogie centres 12.6 m,
wheelset spacing 2.2 m) with a wheel radius of 0.42 m and a typical metro mass split and
suspension. Where a field has a source of its own, its comment names it or the reasoning.
The 2D model lumps the two wheels of a wheelset: contact stiffness and creep forces are
**per wheelset**, Polach is evaluated for one wheel with half the wheelset load and doubled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .._arrays import flat_float, flat_floats
from .._validation import ParameterError, check_choice, check_nonnegative, check_positive, check_range
from .coupler import DraftGearParams, coupler_damping_bound, coupler_stiffness_bound
from .fastmath import propagating_max, propagating_min
from .polach import (
    POLACH_DRY,
    POLACH_WET,
    PolachParams,
    contact_patch,
    polach_creep_force_reference,
    polach_initial_slope_n,
)
from .rail_resistance import DavisParams
from .slip_control import SlipControlParams


@dataclass(frozen=True)
class RailCarriageParams:
    """One metro carriage: carbody, two bogies, four wheelsets, primary and secondary suspension."""

    length_m: float = 19.0  #: over couplers; the coupled distance between carbody centres [m] (paper)
    bogie_centre_spacing_m: float = 12.6  #: (paper)
    wheelset_spacing_m: float = 2.2  #: within a bogie (paper)
    wheel_radius_m: float = 0.42  #: (paper)
    carbody_mass_kg: float = 40700.0  #: 53.3 t in service = 40.7 + 2 x 3.3 + 4 x 1.5 (docs/models/rail.md#parameters)
    carbody_pitch_inertia_kgm2: float = 1.5e6
    bogie_mass_kg: float = 3300.0
    bogie_pitch_inertia_kgm2: float = 1800.0
    wheelset_mass_kg: float = 1500.0
    #: Polar inertia of a wheelset about its axle, including the motor rotor and gear reflected
    #: through the gear ratio on a motored one (typical metro values 100-400 kg m^2).
    wheelset_spin_inertia_kgm2: float = 150.0
    carbody_cg_height_m: float = 1.70  #: above the rail head (metro carbody, typical)
    bogie_cg_height_m: float = 0.60
    secondary_height_m: float = 0.90  #: air-spring / traction-rod level above the rail
    coupler_height_m: float = 0.72  #: coupler centre line above the rail (metro automatic couplers)
    primary_vertical_stiffness_npm: float = 2.0e6  #: per wheelset (typical, docs/models/rail.md#parameters)
    primary_vertical_damping_nspm: float = 17e3
    #: Axlebox longitudinal guidance per wheelset; 10-20 MN/m is typical for a metro bogie
    #: (Iwnicki, Handbook of Railway Vehicle Dynamics, ch. 4).
    primary_longitudinal_stiffness_npm: float = 12e6
    primary_longitudinal_damping_nspm: float = 20e3
    secondary_vertical_stiffness_npm: float = 0.6e6  #: per bogie (typical, docs/models/rail.md#parameters)
    secondary_vertical_damping_nspm: float = 44e3
    #: Traction rod (bogie-carbody longitudinal link) with its rubber bushes, per bogie.
    secondary_longitudinal_stiffness_npm: float = 5e6
    secondary_longitudinal_damping_nspm: float = 50e3
    contact_stiffness_npm: float = 80e6  #: vertical wheel-rail contact per wheelset (paper)
    #: Contact damping: about 10 % of critical for the wheelset on the contact spring.
    contact_damping_nspm: float = 70e3
    davis: DavisParams = field(default_factory=DavisParams)
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_range(o, "length_m", self.length_m, 5.0, 40.0, unit="m")
        check_range(
            o,
            "bogie_centre_spacing_m",
            self.bogie_centre_spacing_m,
            2.0 * self.wheelset_spacing_m,
            self.length_m,
            lo_open=True,
            hi_open=True,
            unit="m",
        )
        check_range(o, "wheelset_spacing_m", self.wheelset_spacing_m, 1.0, 4.0, unit="m")
        check_range(o, "wheel_radius_m", self.wheel_radius_m, 0.2, 0.7, unit="m")
        for name in (
            "carbody_mass_kg",
            "carbody_pitch_inertia_kgm2",
            "bogie_mass_kg",
            "bogie_pitch_inertia_kgm2",
            "wheelset_mass_kg",
            "wheelset_spin_inertia_kgm2",
            "primary_vertical_stiffness_npm",
            "primary_longitudinal_stiffness_npm",
            "secondary_vertical_stiffness_npm",
            "secondary_longitudinal_stiffness_npm",
            "contact_stiffness_npm",
            "gravity_mps2",
        ):
            check_positive(o, name, getattr(self, name))
        for name in (
            "primary_vertical_damping_nspm",
            "primary_longitudinal_damping_nspm",
            "secondary_vertical_damping_nspm",
            "secondary_longitudinal_damping_nspm",
            "contact_damping_nspm",
        ):
            check_nonnegative(o, name, getattr(self, name))
        check_range(o, "bogie_cg_height_m", self.bogie_cg_height_m, self.wheel_radius_m, 1.5, unit="m")
        check_range(
            o, "secondary_height_m", self.secondary_height_m, self.bogie_cg_height_m, self.carbody_cg_height_m, unit="m"
        )
        check_range(o, "carbody_cg_height_m", self.carbody_cg_height_m, self.secondary_height_m, 4.0, unit="m")
        check_range(o, "coupler_height_m", self.coupler_height_m, 0.3, 1.5, unit="m")
        if not isinstance(self.davis, DavisParams):
            raise ParameterError(f"{o}.davis must be a DavisParams, got {type(self.davis).__name__}")

    @property
    def mass_kg(self) -> float:
        return self.carbody_mass_kg + 2.0 * self.bogie_mass_kg + 4.0 * self.wheelset_mass_kg

    @property
    def equivalent_mass_kg(self) -> float:
        """Mass plus the wheelsets' spin inertia seen at the rail, m + 4 I / r^2."""
        return self.mass_kg + 4.0 * self.wheelset_spin_inertia_kgm2 / self.wheel_radius_m**2

    def vertical_mode_frequencies_hz(self) -> dict[str, float]:
        """Undamped vertical mode estimates [Hz]: carbody bounce (half carbody on secondary,
        primary and contact springs in series), bogie bounce (secondary plus primary in series
        with the contact) and the wheelset on its contact spring (``bench/rail_modes.py``
        compares them with the full chain and with simulated free decay)."""
        k1, k2, k3 = (
            self.secondary_vertical_stiffness_npm,
            2.0 * self.primary_vertical_stiffness_npm,
            2.0 * self.contact_stiffness_npm,
        )
        ks = 1.0 / (1.0 / k1 + 1.0 / k2 + 1.0 / k3)
        two_pi = 2.0 * math.pi
        return {
            "carbody_bounce": math.sqrt(ks / (0.5 * self.carbody_mass_kg)) / two_pi,
            "bogie_bounce": math.sqrt((k1 + k2 * k3 / (k2 + k3)) / self.bogie_mass_kg) / two_pi,
            "wheelset_on_contact": math.sqrt(
                (self.contact_stiffness_npm + self.primary_vertical_stiffness_npm) / self.wheelset_mass_kg
            )
            / two_pi,
        }

    @property
    def static_wheelset_load_n(self) -> float:
        """Vertical contact force of each wheelset at rest on level track [N]."""
        return 0.25 * self.mass_kg * self.gravity_mps2


@dataclass(frozen=True)
class TractionEnvelope:
    """Traction or dynamic-brake force of ONE motor carriage versus speed (at the rail).

    Constant force ``max_force_n`` up to ``base_speed_mps``, then constant power
    ``max_force_n * base_speed_mps``; zero above ``cutoff_speed_mps``. ``fade_speed_mps``
    ramps the force linearly from zero at standstill (dynamic brake fades at low speed, the
    friction brake takes over; set 0 for traction).
    """

    max_force_n: float
    base_speed_mps: float
    cutoff_speed_mps: float = math.inf
    fade_speed_mps: float = 0.0

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_nonnegative(o, "max_force_n", self.max_force_n, "N")
        check_positive(o, "base_speed_mps", self.base_speed_mps, "m/s")
        if self.cutoff_speed_mps != math.inf:  # inf: no cut-off
            check_range(o, "cutoff_speed_mps", self.cutoff_speed_mps, self.base_speed_mps, None, unit="m/s")
        check_range(o, "fade_speed_mps", self.fade_speed_mps, 0.0, self.base_speed_mps, unit="m/s")

    def force_n(self, speed_mps):
        """Force [N] at ``speed_mps`` (a float, or an array of speeds: vectorised)."""
        v = np.asarray(speed_mps, dtype=float)
        flat = np.ascontiguousarray(v).reshape(-1)
        out = np.empty_like(flat)
        _envelope_force_elementwise(flat, *self.kernel_args(), out)
        out = out.reshape(v.shape)
        return float(out) if out.ndim == 0 else out

    def kernel_args(self) -> tuple[float, float, float, float]:
        """``(max_force_n, base_speed_mps, cutoff_speed_mps, fade_speed_mps)``: the envelope as
        :func:`envelope_force_at` (and :func:`distribute_train_force_kernel`) take it."""
        return (
            float(self.max_force_n),
            float(self.base_speed_mps),
            float(self.cutoff_speed_mps),
            float(self.fade_speed_mps),
        )


@njit(cache=True, inline="always")
def envelope_force_at(speed_mps, max_force_n, base_speed_mps, cutoff_speed_mps, fade_speed_mps):
    """:meth:`TractionEnvelope.force_n` of one speed [N], compiled (the one implementation)."""
    v = abs(speed_mps)
    if v <= base_speed_mps:
        f = max_force_n
    else:
        # constant power above the base speed
        f = max_force_n * base_speed_mps / propagating_max(v, base_speed_mps)
    if fade_speed_mps > 0.0 and v < fade_speed_mps:
        f = f * v / fade_speed_mps
    if v > cutoff_speed_mps:
        f = 0.0
    return f


@njit(cache=True, error_model="numpy")
def _envelope_force_elementwise(speed, max_force_n, base_speed_mps, cutoff_speed_mps, fade_speed_mps, out):
    for k in range(speed.size):
        out[k] = envelope_force_at(speed[k], max_force_n, base_speed_mps, cutoff_speed_mps, fade_speed_mps)


#: Metro defaults (docs/models/rail.md#traction-and-brakes): 6 cars of 53.3 t, 4 motored, 1.0 m/s^2 at starting
#: including a rotating-mass factor of 1.08: 1.08 * 6 * 53.3 t / 4 = 86.3 kN per motor car,
#: constant up to 38 km/h, constant power above, top speed 80 km/h.
METRO_TRACTION = TractionEnvelope(max_force_n=86.3e3, base_speed_mps=38.0 / 3.6, cutoff_speed_mps=82.0 / 3.6)
#: Dynamic brake: the same force up to 40 km/h (regenerative, constant power above), fading below 8 km/h.
METRO_DYNAMIC_BRAKE = TractionEnvelope(max_force_n=86.3e3, base_speed_mps=40.0 / 3.6, fade_speed_mps=8.0 / 3.6)


@dataclass(frozen=True)
class TrainParams:
    """A consist of carriages coupled by draft gears, with its traction and brake equipment.

    ``layout``: one letter per carriage, ``M`` motor (traction and dynamic brake) or ``T``
    trailer; every carriage has a friction brake. ``friction_brake_max_decel_mps2``: the
    friction brake of a carriage can give at most this deceleration of its own mass (it is
    load-weighed: limited by the carriage's vertical load).
    """

    layout: str = "TMMMMT"
    carriage: RailCarriageParams = field(default_factory=RailCarriageParams)
    coupler: DraftGearParams = field(default_factory=DraftGearParams)
    traction: TractionEnvelope = METRO_TRACTION
    dynamic_brake: TractionEnvelope = METRO_DYNAMIC_BRAKE
    friction_brake_max_decel_mps2: float = 1.3
    max_speed_mps: float = 80.0 / 3.6
    rail: str = "dry"  #: "dry" or "wet": Polach's parameter set (a route's friction overrides it)
    #: Wheel-slide protection and anti-slip control per wheelset, inside the kernel at every
    #: substep (:mod:`.slip_control`); ``SlipControlParams.off()`` lets wheelsets lock and spin.
    slip_control: SlipControlParams = field(default_factory=SlipControlParams.train)

    def __post_init__(self) -> None:
        o = type(self).__name__
        if not isinstance(self.layout, str) or not (1 <= len(self.layout) <= 16) or set(self.layout) - {"M", "T"}:
            raise ParameterError(
                f"{o}.layout = {self.layout!r} must be 1 to 16 letters, each 'M' (motor) or 'T' (trailer)"
            )
        check_range(o, "friction_brake_max_decel_mps2", self.friction_brake_max_decel_mps2, 0.1, 3.0, unit="m/s^2")
        check_positive(o, "max_speed_mps", self.max_speed_mps, "m/s")
        check_choice(o, "rail", self.rail, ("dry", "wet"))
        if not isinstance(self.slip_control, SlipControlParams):
            raise ParameterError(
                f"{o}.slip_control must be a SlipControlParams, got {type(self.slip_control).__name__}"
            )

    @classmethod
    def with_motors(cls, n_carriages: int, motor_indices: tuple[int, ...], **kw) -> TrainParams:
        """A consist of ``n_carriages`` with motors at ``motor_indices`` (a named error if outside)."""
        if n_carriages < 1:
            raise ParameterError(f"TrainParams.n_carriages = {n_carriages} must be >= 1")
        for k in motor_indices:
            if not 0 <= k < n_carriages:
                raise ParameterError(
                    f"TrainParams motor index {k} is outside the consist of {n_carriages} carriages: "
                    f"allowed range [0, {n_carriages - 1}]"
                )
        return cls(layout="".join("M" if k in motor_indices else "T" for k in range(n_carriages)), **kw)

    @property
    def n_carriages(self) -> int:
        return len(self.layout)

    @property
    def n_motor(self) -> int:
        return self.layout.count("M")

    def distribution_kernel_args(self) -> tuple:
        """The parameters of :func:`distribute_train_force_kernel` after its inputs, in its
        order: ``motor`` (n_carriages,) bool (True on a motor carriage), the traction
        envelope's and the dynamic brake's :meth:`TractionEnvelope.kernel_args`, and
        ``friction_brake_max_decel_mps2``."""
        motor = np.array([c == "M" for c in self.layout], dtype=np.bool_)
        return (
            motor,
            *self.traction.kernel_args(),
            *self.dynamic_brake.kernel_args(),
            float(self.friction_brake_max_decel_mps2),
        )

    @property
    def mass_kg(self) -> float:
        return self.n_carriages * self.carriage.mass_kg

    def running_resistance_n(self, speed_mps):
        """Davis resistance of the whole train [N] (magnitude): the lead carriage with its C
        multiplier, the others plain (curving resistance and grade are not included).
        Vectorised over arrays of speeds."""
        v_kmh = 3.6 * np.abs(np.asarray(speed_mps, dtype=float))
        c = self.carriage.davis
        lead, trail = c.coefficients(lead_car=True), c.coefficients(lead_car=False)
        total = 0.0
        for a, b, cc in [lead] + [trail] * (self.n_carriages - 1):
            total = total + (a + v_kmh * (b + cc * v_kmh))
        return float(total) if np.ndim(total) == 0 else total

    def traction_limit_n(self, speed_mps):
        """Largest traction force of the whole train at ``speed_mps`` [N]: motors x their
        envelope. Vectorised."""
        return self.n_motor * self.traction.force_n(speed_mps)

    def max_brake_force_n(self, speed_mps, carriage_mass_kg=None):
        """Largest brake force of the whole train at ``speed_mps`` [N] (magnitude): the dynamic
        brake of every motor carriage within its envelope plus every carriage's friction brake
        at its load-weighed limit (what :func:`distribute_train_force` gives a full demand).
        Vectorised; ``carriage_mass_kg`` (broadcastable) overrides the carriage's mass."""
        mass = self.carriage.mass_kg if carriage_mass_kg is None else np.asarray(carriage_mass_kg, dtype=float)
        return (
            self.n_motor * self.dynamic_brake.force_n(speed_mps)
            + self.n_carriages * self.friction_brake_max_decel_mps2 * mass
        )

    @property
    def polach(self) -> PolachParams:
        return POLACH_DRY if self.rail == "dry" else POLACH_WET

    def adhesion_coefficient(self, rail: str | None = None, speed_mps: float = 0.0) -> float:
        """Peak of Polach's ``F / Q`` over the creepage at ``speed_mps`` [-] (static wheel load).

        ``rail``: "dry" or "wet" (None: this train's :attr:`rail`). Polach's friction falls with
        the slip velocity, so the peak falls with speed (wet rail: 0.29 at standstill, 0.23 at
        20 m/s; dry: 0.53, 0.40). The creepage is searched up to 1 (a locked or a twice-too-fast
        wheel), referred to ``max(|v|, v_floor)`` as in the kernels; at standstill the peak is
        the value at creepage 1.
        """
        from .rail_kernel import CREEP_SPEED_FLOOR_MPS  # the kernel's creepage reference

        o = type(self).__name__ + ".adhesion_coefficient"
        if rail is not None:
            check_choice(o, "rail", rail, ("dry", "wet"))
        check_range(o, "speed_mps", speed_mps, -200.0, 200.0, unit="m/s")  # either direction
        polach = self.polach if rail is None else (POLACH_DRY if rail == "dry" else POLACH_WET)
        a_m, b_m, c11 = contact_constants(self.carriage, polach)
        q = 0.5 * self.carriage.static_wheelset_load_n
        creepage = np.geomspace(1e-5, 1.0, 2001)
        v_ref = max(abs(float(speed_mps)), CREEP_SPEED_FLOOR_MPS)
        force = polach_creep_force_reference(creepage, creepage * v_ref, q, a_m, b_m, c11, *polach.kernel_args())
        return float(force.max() / q)

    def adhesion_force_limit_n(self, rail: str | None = None, braking: bool = False, speed_mps: float = 0.0) -> float:
        """Largest longitudinal force the rail lets the train transmit at ``speed_mps`` [N] (magnitude).

        :meth:`adhesion_coefficient` times the static load of the motor carriages' wheelsets
        (traction and dynamic brake act there) or, with ``braking``, of every wheelset (the
        friction brake acts on all). The slip and slide protection keeps each wheelset near this
        peak; what the equipment can give (:meth:`traction_limit_n`, the brake envelope) is a
        separate limit, the smaller of the two binds.
        """
        mu = self.adhesion_coefficient(rail, speed_mps)
        carriages = self.n_carriages if braking else self.n_motor
        return mu * carriages * self.carriage.mass_kg * self.carriage.gravity_mps2


def contact_constants(carriage: RailCarriageParams, polach: PolachParams) -> tuple[float, float, float]:
    """Hertz semi-axes (a, b) [m] and Kalker c11 at the static wheel load (half a wheelset's).

    The patch is computed once from the static load: it varies with ``Q^(1/3)``, and on the
    paper's irregularity the dynamic load stays within +-30 % of static, i.e. +-10 % of a and b.
    """
    return contact_patch(0.5 * carriage.static_wheelset_load_n, polach, wheel_radius_m=carriage.wheel_radius_m)


@dataclass(frozen=True)
class ForceSplit:
    """A train-level force demand distributed over the carriages (all forces at the rail, N).

    ``traction_n`` and ``dynamic_brake_n`` (>= 0, brake magnitudes) live on motor carriages,
    ``friction_brake_n`` (>= 0) on every carriage; ``achieved_n`` is what the equipment can give
    (positive traction, negative braking), which differs from the demand when it saturates.
    """

    traction_n: tuple[float, ...]
    dynamic_brake_n: tuple[float, ...]
    friction_brake_n: tuple[float, ...]
    achieved_n: float


@njit(cache=True, error_model="numpy")
def distribute_train_force_kernel(
    demand_n,
    speed_mps,
    carriage_mass_kg,
    active,
    motor,
    traction_max_force_n,
    traction_base_speed_mps,
    traction_cutoff_speed_mps,
    traction_fade_speed_mps,
    brake_max_force_n,
    brake_base_speed_mps,
    brake_cutoff_speed_mps,
    brake_fade_speed_mps,
    friction_brake_max_decel_mps2,
    traction_out,
    dynamic_brake_out,
    friction_brake_out,
):
    """The blending of :func:`distribute_train_force_arrays` for (B, T) trains of one layout, in place.

    Signature: ``demand_n`` (B, T) whole-train demands [N] (traction > 0, brake < 0),
    ``speed_mps`` (B, T), ``carriage_mass_kg`` (B, T) (the friction brake's load), ``active``
    (B,) bool (other platoons' outputs are left untouched), then
    :meth:`TrainParams.distribution_kernel_args`: ``motor`` (n_carriages,) bool, the traction
    envelope's and the dynamic brake's four :meth:`TractionEnvelope.kernel_args` each, and
    ``friction_brake_max_decel_mps2``; outputs (B, T, n_carriages) [N]: ``traction_out``,
    ``dynamic_brake_out``, ``friction_brake_out`` (brakes as magnitudes >= 0).
    """
    n_platoons, n_trains = demand_n.shape
    n = motor.size
    n_motor = 0
    for c in range(n):
        if motor[c]:
            n_motor += 1
    per_motor_divisor = max(n_motor, 1)
    for b in range(n_platoons):
        if not active[b]:
            continue
        for t in range(n_trains):
            d = demand_n[b, t]
            v = speed_mps[b, t]
            traction_side = d >= 0.0
            per_motor_t = propagating_min(
                d / per_motor_divisor,
                envelope_force_at(
                    v, traction_max_force_n, traction_base_speed_mps, traction_cutoff_speed_mps, traction_fade_speed_mps
                ),
            )
            need = -d
            per_motor_b = propagating_min(
                need / per_motor_divisor,
                envelope_force_at(
                    v, brake_max_force_n, brake_base_speed_mps, brake_cutoff_speed_mps, brake_fade_speed_mps
                ),
            )
            dynamic_sum = 0.0
            for c in range(n):
                traction = per_motor_t if (traction_side and motor[c]) else 0.0
                dynamic = per_motor_b if (not traction_side and motor[c]) else 0.0
                traction_out[b, t, c] = traction
                dynamic_brake_out[b, t, c] = dynamic
                dynamic_sum += dynamic
            rest = need - dynamic_sum
            # identical carriages: share by mass = share equally, capped by the load-weighed limit
            cap = friction_brake_max_decel_mps2 * carriage_mass_kg[b, t]
            per_fb = propagating_min(rest / n, cap) if (not traction_side and rest > 0.0) else 0.0
            for c in range(n):
                friction_brake_out[b, t, c] = per_fb


def distribute_train_force_arrays(train: TrainParams, demand_n, speed_mps, carriage_mass_kg=None):
    """Split whole-train traction (> 0) or brake (< 0) demands [N] over the carriages, for
    arrays of trains of one layout at once.

    Traction and dynamic brake go equally over the motor carriages, each within its envelope at
    ``speed_mps``; a brake demand takes the dynamic brake first and the friction brake for the
    rest, shared by carriage mass and capped by each carriage's load-weighed limit
    (``carriage_mass_kg``, broadcastable to the demands: default the carriage's mass).
    ``demand_n`` and ``speed_mps`` broadcast to (...); returns ``(traction, dynamic_brake,
    friction_brake)``, each (..., n_carriages) [N] (brakes as magnitudes >= 0). The one
    implementation of the blending (:func:`distribute_train_force_kernel`):
    :func:`distribute_train_force` is its scalar form.
    """
    shape, (d, v) = flat_floats(demand_n, speed_mps)
    mass = flat_float(train.carriage.mass_kg if carriage_mass_kg is None else carriage_mass_kg, shape)
    flat = [a.reshape(1, -1) for a in (d, v, mass)]
    outs = np.empty((3, 1, flat[0].shape[1], train.n_carriages))
    distribute_train_force_kernel(*flat, np.ones(1, dtype=np.bool_), *train.distribution_kernel_args(), *outs)
    return tuple(out.reshape(shape + (train.n_carriages,)) for out in outs)


def distribute_train_force(train: TrainParams, demand_n: float, speed_mps: float) -> ForceSplit:
    """Split a whole-train traction (> 0) or brake (< 0) demand [N] over the carriages
    (:func:`distribute_train_force_arrays` for one train). This is the function the
    controllers call every control period."""
    if not math.isfinite(demand_n):
        raise ValueError(f"distribute_train_force: demand_n = {demand_n} is not finite")
    traction, dynamic, friction = distribute_train_force_arrays(train, demand_n, speed_mps)
    achieved = float(traction.sum()) if demand_n >= 0.0 else -(float(dynamic.sum()) + float(friction.sum()))
    return ForceSplit(
        tuple(float(x) for x in traction), tuple(float(x) for x in dynamic), tuple(float(x) for x in friction), achieved
    )


def carriage_step_bound_s(carriage: RailCarriageParams, coupler: DraftGearParams) -> tuple[float, str]:
    """Largest explicit step [s] the carriage's and coupler's fast modes allow, and the limiting mode.

    Semi-implicit Euler on a mode of frequency w and damping ratio z is stable for
    ``h < 2 / (w (z + sqrt(z^2 + 1)))``; this returns half of the smallest bound (safety 2).
    The wheel-rail creep mode is integrated linearly implicitly and does not limit the step.
    """
    c = carriage
    reduced_carbody = 0.5 * c.carbody_mass_kg
    modes = [
        (
            "wheelset vertical on the contact spring",
            c.contact_stiffness_npm + c.primary_vertical_stiffness_npm,
            c.contact_damping_nspm + c.primary_vertical_damping_nspm,
            c.wheelset_mass_kg,
        ),
        (
            "wheelset longitudinal on the primary suspension",
            c.primary_longitudinal_stiffness_npm,
            c.primary_longitudinal_damping_nspm,
            c.wheelset_mass_kg,
        ),
        (
            "bogie vertical",
            2.0 * c.primary_vertical_stiffness_npm + c.secondary_vertical_stiffness_npm,
            2.0 * c.primary_vertical_damping_nspm + c.secondary_vertical_damping_nspm,
            c.bogie_mass_kg,
        ),
        (
            "bogie longitudinal",
            2.0 * c.primary_longitudinal_stiffness_npm + c.secondary_longitudinal_stiffness_npm,
            2.0 * c.primary_longitudinal_damping_nspm + c.secondary_longitudinal_damping_nspm,
            c.bogie_mass_kg,
        ),
        ("coupler lock-up", coupler_stiffness_bound(coupler), coupler_damping_bound(coupler), reduced_carbody),
    ]
    best = (math.inf, "")
    for name, k, damping, m in modes:
        w = math.sqrt(k / m)
        z = damping / (2.0 * math.sqrt(k * m))
        h = 1.0 / (w * (z + math.sqrt(z * z + 1.0)))
        if h < best[0]:
            best = (h, name)
    return best


#: the paper's integration step for trains [s] (the simulation driver's default)
RAIL_PAPER_STEP_S = 1e-4
#: validated training step for trains [s]: within 2 % of the 0.1 ms run on the train case
#: (``bench/rail_step_validation.py``, the README's rail step paragraph). ``dt_s="training"``.
RAIL_TRAINING_STEP_S = 6.25e-4


def check_rail_step(train: TrainParams, dt_s: float) -> None:
    bound, mode = carriage_step_bound_s(train.carriage, train.coupler)
    if not (0.0 < dt_s <= bound):
        raise ParameterError(
            f"dt_s = {dt_s:.6g} s is outside the allowed range (0, {bound:.6g}] s: the {mode} mode "
            f"of these train parameters limits the explicit step"
        )


__all__ = [
    "RailCarriageParams",
    "TractionEnvelope",
    "TrainParams",
    "ForceSplit",
    "distribute_train_force",
    "contact_constants",
    "carriage_step_bound_s",
    "check_rail_step",
    "METRO_TRACTION",
    "RAIL_PAPER_STEP_S",
    "RAIL_TRAINING_STEP_S",
    "METRO_DYNAMIC_BRAKE",
    "polach_initial_slope_n",
]
