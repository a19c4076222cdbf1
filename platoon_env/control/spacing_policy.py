"""Spacing policies: the desired gap to the predecessor and the desired offsets behind the leader.

Reference points. The controllers see ONE longitudinal coordinate per vehicle and never a
vehicle length: a "gap" is the difference of two reference coordinates, and the policy's
spacing is the desired value of that difference. Which point is the reference is the
caller's choice, and the controllers are agnostic to it:

* cars (the paper's case study): the car centre, spacing 12.0 m centre to centre
  (:data:`CAR_SPACING_M`);
* trains: the paper asks for 49 m between the centres of the adjacent carriages of adjacent
  trains (:data:`TRAIN_CARRIAGE_SPACING_M`, a 30 m gap for 19 m carriages). With one
  coordinate per train, broadcast (say) each train's front-carriage centre and use
  ``49 + span`` as the spacing, ``span`` being the distance from the front-carriage centre to
  the rear-carriage centre of the train ahead (5 x 19 m = 95 m for the paper's six-carriage
  trains, giving 144 m); or pass a coordinate already shifted by the caller so that the
  difference is the carriage-to-carriage distance. Either way, the error the controller
  drives to zero is "difference of the reference coordinates minus the spacing".

Offsets. For the position-based observer of :mod:`~platoon_env.control.adaptive_law` a
follower of platoon rank ``k`` (``k = 1`` directly behind the leader) needs the desired
distance ``D_k`` between its own reference point and the leader's, and, for a neighbour of
rank ``m``, the desired distance between the two, ``D_k - D_m``. Both come from
:meth:`pair_offset` (``n_gaps`` gaps apart, a negative ``n_gaps`` meaning the other vehicle is
behind):

* constant spacing ``d``: ``pair_offset(n, .) = n d``, hence ``D_k = k d`` exactly;
* constant time headway ``(r, h)`` (gap = ``r + h v`` with ``v`` the speed of the REAR vehicle
  of the gap, the usual convention): the true cumulative offset is
  ``D_k = sum_{m=1..k} (r + h v_m)`` (:meth:`ConstantTimeHeadway.cumulative_offsets`), which
  needs the speeds of every follower ahead. A distributed follower does not have them, so the
  observer evaluates every gap between a pair at the speed of the rear vehicle OF THE PAIR:
  ``pair_offset(n, v_rear) = n (r + h v_rear)``. Thus follower ``k`` uses ``D_k = k (r + h v_k)``
  (its own measured speed) for the leader term and for any vehicle ahead, and the neighbour's
  received speed for a neighbour behind (BD, BDL). Properties: exact for adjacent pairs
  (the usual CTH gap), equal to the true sum at a common speed (so steady state is exact),
  antisymmetric (the two ends of a link agree on the offset), and computable from the
  follower's own data plus what it receives. Its rate, ``n h a_rear``
  (:meth:`ConstantTimeHeadway.pair_offset_rate`), enters the speed error of observers that
  know accelerations (the adaptive law's lag model); without it a CTH follower would hold a
  spacing error of about ``K2 h a / K1`` while the platoon accelerates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .._validation import check_nonnegative, check_positive

#: the paper's car case: desired spacing between car centres [m]
CAR_SPACING_M = 12.0
#: the paper's train case: desired distance between the centres of the adjacent carriages
#: of adjacent trains [m] (a 30 m gap for 19 m carriages)
TRAIN_CARRIAGE_SPACING_M = 49.0

ArrayLike = float | np.ndarray


@runtime_checkable
class SpacingPolicy(Protocol):
    """What the controllers need from a spacing policy."""

    def desired_gap(self, rear_speed_mps: ArrayLike) -> np.ndarray: ...

    def pair_offset(self, n_gaps: ArrayLike, rear_speed_mps: ArrayLike) -> np.ndarray: ...

    def offset_behind_leader(self, rank: ArrayLike, own_speed_mps: ArrayLike) -> np.ndarray: ...

    def pair_offset_rate(self, n_gaps: ArrayLike, rear_accel_mps2: ArrayLike) -> np.ndarray: ...

    def cumulative_offsets(self, speeds_mps: ArrayLike) -> np.ndarray: ...


@dataclass(frozen=True)
class ConstantSpacing:
    """Constant spacing ``spacing_m`` between reference points, whatever the speed."""

    spacing_m: float = CAR_SPACING_M

    def __post_init__(self) -> None:
        check_positive(type(self).__name__, "spacing_m", self.spacing_m, "m")

    @property
    def headway_s(self) -> float:
        return 0.0

    @property
    def standstill_m(self) -> float:
        return float(self.spacing_m)

    def desired_gap(self, rear_speed_mps: ArrayLike = 0.0) -> np.ndarray:
        """Desired gap to the predecessor [m] (``spacing_m``, broadcast to the speed's shape)."""
        return np.full(np.shape(rear_speed_mps), float(self.spacing_m))

    def pair_offset(self, n_gaps: ArrayLike, rear_speed_mps: ArrayLike = 0.0) -> np.ndarray:
        """Desired distance of a vehicle ``n_gaps`` places behind another: ``n_gaps * spacing``."""
        off = np.asarray(n_gaps, dtype=float) * float(self.spacing_m)
        sp = np.shape(rear_speed_mps)  # only the shape of the speed is used, never its value
        if sp != () and sp != off.shape:
            off = np.array(np.broadcast_to(off, np.broadcast_shapes(off.shape, sp)))
        return off

    def offset_behind_leader(self, rank: ArrayLike, own_speed_mps: ArrayLike = 0.0) -> np.ndarray:
        """``D_k = k * spacing`` for platoon rank ``k`` (1 = directly behind the leader)."""
        return self.pair_offset(rank, own_speed_mps)

    def pair_offset_rate(self, n_gaps: ArrayLike, rear_accel_mps2: ArrayLike = 0.0) -> np.ndarray:
        """Time derivative of :meth:`pair_offset`: zero."""
        return self.pair_offset(n_gaps, rear_accel_mps2) * 0.0

    def cumulative_offsets(self, speeds_mps: ArrayLike) -> np.ndarray:
        """``D_k`` for ranks ``1..N`` of a platoon whose follower speeds are ``speeds_mps`` (N,)."""
        v = np.atleast_1d(np.asarray(speeds_mps, dtype=float))
        return np.arange(1, v.size + 1, dtype=float) * float(self.spacing_m)


@dataclass(frozen=True)
class ConstantTimeHeadway:
    """Constant time headway: desired gap ``standstill_m + headway_s * v_rear``.

    ``v_rear`` is the speed of the rear vehicle of the gap (the follower's own speed for the
    gap to its predecessor). See the module docstring for the offsets the observer uses.
    Defaults: 7 m between car centres at standstill (a ~2.3 m bumper gap for 4.7 m cars) and
    0.6 s, a typical CACC headway (Milanes et al., IEEE T-ITS 15(1), 2014).
    """

    standstill_m: float = 7.0
    headway_s: float = 0.6

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_positive(o, "standstill_m", self.standstill_m, "m")
        check_nonnegative(o, "headway_s", self.headway_s, "s")

    def desired_gap(self, rear_speed_mps: ArrayLike) -> np.ndarray:
        """Desired gap to the predecessor [m]: ``r + h * v_rear``."""
        return float(self.standstill_m) + float(self.headway_s) * np.asarray(rear_speed_mps, dtype=float)

    def pair_offset(self, n_gaps: ArrayLike, rear_speed_mps: ArrayLike) -> np.ndarray:
        """Desired distance of a vehicle ``n_gaps`` places behind another, every gap between
        them evaluated at ``rear_speed_mps`` (the speed of the rear vehicle of the pair):
        ``n_gaps * (r + h * v_rear)``."""
        return np.asarray(n_gaps, dtype=float) * self.desired_gap(rear_speed_mps)

    def offset_behind_leader(self, rank: ArrayLike, own_speed_mps: ArrayLike) -> np.ndarray:
        """The observer's ``D_k = k (r + h v_k)`` with ``v_k`` the follower's OWN speed."""
        return self.pair_offset(rank, own_speed_mps)

    def pair_offset_rate(self, n_gaps: ArrayLike, rear_accel_mps2: ArrayLike) -> np.ndarray:
        """Time derivative of :meth:`pair_offset` at a fixed ``n_gaps``: ``n_gaps * h * a_rear``."""
        return np.asarray(n_gaps, dtype=float) * float(self.headway_s) * np.asarray(rear_accel_mps2, dtype=float)

    def cumulative_offsets(self, speeds_mps: ArrayLike) -> np.ndarray:
        """True ``D_k = sum_{m<=k} (r + h v_m)`` from every follower's speed ``speeds_mps`` (N,)
        (for the caller's spacing-error bookkeeping; the distributed law uses
        :meth:`offset_behind_leader`)."""
        v = np.atleast_1d(np.asarray(speeds_mps, dtype=float))
        return np.cumsum(self.desired_gap(v))
