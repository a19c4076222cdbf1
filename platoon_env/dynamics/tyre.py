"""Longitudinal tyre force: the Magic Formula, pure longitudinal slip.

One formula serves both coefficient families the project ships:

- **MF 5.2** (Pacejka 2006, *Tire and Vehicle Dynamics*, 2nd ed., Table A3.1, a 205/60R15 91V
  tyre), with load dependence::

      dfz = (Fz - Fz0)/Fz0
      Cx  = pCx1
      Dx  = (pDx1 + pDx2 dfz) lambda_mu Fz
      Ex  = min(1, (pEx1 + pEx2 dfz + pEx3 dfz^2)(1 - pEx4 sgn kx))
      Kx  = Fz (pKx1 + pKx2 dfz) exp(pKx3 dfz)
      Bx  = Kx / (Cx Dx)
      kx  = kappa + pHx1 + pHx2 dfz
      Fx  = Dx sin(Cx atan(Bx kx - Ex (Bx kx - atan(Bx kx)))) + Fz (pVx1 + pVx2 dfz) lambda_mu

  ``SVx`` stands outside the sine (one public port puts it inside; that is a bug).
- **Simple B, C, D, E sets** ``Fx = Fz D sin(C atan(B k - E(B k - atan B k)))`` for dry, wet,
  snow and ice. They are the MF 5.2 formula with every load-dependence coefficient zero and
  ``pCx1 = C, pDx1 = D, pEx1 = E, pKx1 = B C D``, so the kernel evaluates one formula only.

For MF 5.2 on a surface other than dry, the friction scaling ``lambda_mu`` takes the ratio of the
simple sets' peak coefficients (wet 0.82, snow 0.30, ice 0.10): Pacejka's scaling factor
lambda_mux is exactly the knob for a change of road friction, and leaves the slip stiffness
``Kx`` unchanged, so the peak moves to smaller slip as on a real wet road.

``Bx kx`` is carried as the ratio ``n / cd`` with ``n = (pKx1 + pKx2 dfz) exp(pKx3 dfz) kx`` and
``cd = Cx (pDx1 + pDx2 dfz) lambda_mu``, in which ``Fz`` cancels, so a tyre that leaves the road
(``Fz -> 0``) gives ``Fx -> 0`` with no division by zero. Each ``atan`` takes its ratio directly
(:func:`.fastmath.atan_ratio_nonnegative`): ``atan(Bx kx) = atan(n / cd)`` and
``Bx kx - Ex (Bx kx - a) = (n - Ex (n - cd a)) / cd``, so ``Bx`` itself is never divided out.

The formula is odd in ``n`` (``cd > 0``; for ``Ex <= 1`` the argument of the outer ``atan``
has the sign of ``n``), so the chain runs on ``|n|`` and the sign multiplies ``Dx`` instead,
which is known long before the chain ends: no sign handling inside the two ``atan`` and no
second fold in the ``sin``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from .._validation import ParameterError, check_choice, check_positive, check_range
from .fastmath import EXP_SMALL_DOMAIN, atan_ratio_nonnegative, fast_exp_small, select_max, select_min, sin_nonnegative

SURFACES = ("dry", "wet", "snow", "ice")

#: Simple Magic Formula sets (B, C, D, E) by surface (Pacejka; widely tabulated, e.g. the
#: MathWorks "Tire-Road Interaction (Magic Formula)" block).
SIMPLE_SURFACE_BCDE: dict[str, tuple[float, float, float, float]] = {
    "dry": (10.0, 1.9, 1.0, 0.97),
    "wet": (12.0, 2.3, 0.82, 1.0),
    "snow": (5.0, 2.0, 0.3, 1.0),
    "ice": (4.0, 2.0, 0.1, 1.0),
}


@dataclass(frozen=True)
class MagicFormulaParams:
    """Magic Formula coefficients for pure longitudinal slip of ONE tyre (SI units).

    Defaults are the MF 5.2 205/60R15 91V set of Pacejka (2006), Table A3.1, on a dry road.
    Use :meth:`simple` for the B, C, D, E surface sets and :meth:`mf52` with a surface for
    MF 5.2 on wet, snow or ice.
    """

    fz0_n: float = 4000.0  #: nominal load Fz0 [N]
    pcx1: float = 1.685  #: shape factor C [-], 0 < C <= 3 (the kernel's sine covers |C atan| <= 3 pi/2)
    pdx1: float = 1.210  #: peak friction at Fz0 [-]
    pdx2: float = -0.037  #: variation of peak friction with load [-]
    pex1: float = 0.344  #: curvature E at Fz0 [-]
    pex2: float = 0.095
    pex3: float = -0.020
    pex4: float = 0.0  #: asymmetry of E between drive and brake
    pkx1: float = 21.51  #: slip stiffness Kx/Fz at Fz0 [-]
    pkx2: float = -0.163
    pkx3: float = 0.245
    phx1: float = -0.002  #: horizontal shift at Fz0 [-]
    phx2: float = 0.002
    pvx1: float = 0.0  #: vertical shift SVx/Fz at Fz0 [-]
    pvx2: float = 0.0
    friction_scale: float = 1.0  #: Pacejka's lambda_mux: road friction relative to the test road [-]

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_positive(owner, "fz0_n", self.fz0_n, "N")
        check_range(owner, "pcx1", self.pcx1, 0.0, 3.0, lo_open=True)
        check_range(owner, "pdx1", self.pdx1, 0.0, 3.0, lo_open=True)
        check_range(owner, "pkx1", self.pkx1, 0.0, 200.0, lo_open=True)
        check_range(owner, "friction_scale", self.friction_scale, 0.0, 2.0, lo_open=True)
        check_range(owner, "pex4", self.pex4, -1.0, 1.0)
        # exp(pKx3 dfz) must stay in the kernels' exp domain down to dfz = -1 (no load)
        check_range(owner, "pkx3", self.pkx3, -EXP_SMALL_DOMAIN, EXP_SMALL_DOMAIN)
        for f in fields(self):
            check_range(owner, f.name, getattr(self, f.name))
        # The peak coefficient must stay positive over the loads a car sees (0 to 3 Fz0).
        for dfz in (-1.0, 2.0):
            if self.pdx1 + self.pdx2 * dfz <= 0.0:
                raise ParameterError(
                    f"{owner}.pdx2 = {self.pdx2:.6g} makes the peak friction pdx1 + pdx2*dfz "
                    f"non-positive at dfz = {dfz:g}; allowed: pdx1 + pdx2*dfz > 0 for dfz in [-1, 2]"
                )

    @classmethod
    def mf52(cls, surface: str = "dry") -> MagicFormulaParams:
        """MF 5.2 205/60R15 set, friction scaled to ``surface`` (dry, wet, snow, ice)."""
        check_choice(cls.__name__, "surface", surface, SURFACES)
        return cls(friction_scale=SIMPLE_SURFACE_BCDE[surface][2] / SIMPLE_SURFACE_BCDE["dry"][2])

    @classmethod
    def simple(cls, surface: str = "dry") -> MagicFormulaParams:
        """The simple B, C, D, E set of ``surface`` written as MF 5.2 coefficients."""
        check_choice(cls.__name__, "surface", surface, SURFACES)
        b, c, d, e = SIMPLE_SURFACE_BCDE[surface]
        return cls(
            pcx1=c,
            pdx1=d,
            pdx2=0.0,
            pex1=e,
            pex2=0.0,
            pex3=0.0,
            pex4=0.0,
            pkx1=b * c * d,
            pkx2=0.0,
            pkx3=0.0,
            phx1=0.0,
            phx2=0.0,
            pvx1=0.0,
            pvx2=0.0,
            friction_scale=1.0,
        )

    def as_array(self) -> np.ndarray:
        """Coefficients in the kernel's order (see :data:`MF_FIELDS`)."""
        return np.array([getattr(self, name) for name in MF_FIELDS], dtype=np.float64)


#: Order of the coefficients in the kernels' parameter arrays.
MF_FIELDS = tuple(f.name for f in fields(MagicFormulaParams))


#: The kernels' form of the coefficients: products and shifts that depend only on the
#: coefficients are formed once per call (:func:`mf_kernel_coefficients`), so that every
#: substep's chains start with fewer steps.
MF_KERNEL_FIELDS = (
    "fz_max",  # (1 + load_dependence_limit) Fz0 n_tyres: the load dependence is frozen beyond [N]
    "inv_fz0",  # 1 / (Fz0 n_tyres) [1/N]
    "pcx1",
    "mu1",
    "mu2",  # pDx1 lambda_mu, pDx2 lambda_mu: Dx/Fz = mu1 + mu2 dfz
    "cd1",
    "cd2",  # pCx1 mu1, pCx1 mu2: Cx Dx/Fz = cd1 + cd2 dfz
    "pex1",
    "pex2",
    "pex3",
    "e_drive",
    "e_brake",  # 1 - pEx4, 1 + pEx4
    "pkx1",
    "pkx2",
    "pkx3",
    "phx1",
    "phx2",
    "sv1",
    "sv2",  # pVx1 lambda_mu, pVx2 lambda_mu: SVx/Fz = sv1 + sv2 dfz
)
_K_PCX1, _K_PKX1, _K_PKX2, _K_PKX3, _K_SV1, _K_SV2 = (
    MF_KERNEL_FIELDS.index(f) for f in ("pcx1", "pkx1", "pkx2", "pkx3", "sv1", "sv2")
)


#: The load dependence is evaluated up to dfz = 10 (11 Fz0) at most, far beyond any fitted range.
MAX_LOAD_INCREMENT = 10.0


@njit(cache=True)
def load_dependence_limit(pdx1, pdx2, pkx3):
    """Largest ``dfz = (Fz - Fz0)/Fz0`` at which the load dependence is evaluated: the load is
    clamped to ``Fz0 (1 + limit)``. It is :data:`MAX_LOAD_INCREMENT`, less where a coefficient
    set needs it to keep ``exp(pKx3 dfz)`` inside the polynomial's domain
    (``|pKx3 dfz| <= 2.5``) and the peak coefficient ``pDx1 + pDx2 dfz`` above half of ``pDx1``
    (a set with a steeply falling peak would otherwise turn ``Dx`` negative at a high load). The
    shipped sets keep 10."""
    limit = MAX_LOAD_INCREMENT
    if abs(pkx3) * limit > EXP_SMALL_DOMAIN:
        limit = EXP_SMALL_DOMAIN / abs(pkx3)
    if pdx2 < 0.0 and pdx1 + pdx2 * limit < 0.5 * pdx1:
        limit = 0.5 * pdx1 / -pdx2
    return limit


@njit(cache=True, inline="always")
def mf_kernel_coefficients(
    fz0, pcx1, pdx1, pdx2, pex1, pex2, pex3, pex4, pkx1, pkx2, pkx3, phx1, phx2, pvx1, pvx2, lam_mu, n_tyres=1.0
):
    """The coefficients in :data:`MF_FIELDS` order turned into :data:`MF_KERNEL_FIELDS`, for an
    axle of ``n_tyres`` identical tyres at the same slip: with ``Fz0`` scaled by ``n_tyres`` the
    formula takes the axle's load and gives the axle's force (``Fz`` enters only through
    ``dfz`` and the factors ``Fz`` of ``Dx`` and ``SVx``), which saves the kernels a division of
    the load and a multiplication of the force on every chain."""
    fz0_axle = fz0 * n_tyres
    mu1 = pdx1 * lam_mu
    mu2 = pdx2 * lam_mu
    return (
        (1.0 + load_dependence_limit(pdx1, pdx2, pkx3)) * fz0_axle,
        1.0 / fz0_axle,
        pcx1,
        mu1,
        mu2,
        pcx1 * mu1,
        pcx1 * mu2,
        pex1,
        pex2,
        pex3,
        1.0 - pex4,
        1.0 + pex4,
        pkx1,
        pkx2,
        pkx3,
        phx1,
        phx2,
        pvx1 * lam_mu,
        pvx2 * lam_mu,
    )


@njit(cache=True, inline="always")
def _mf_load_terms(kappa, fz, k):
    """The load-dependent terms: load (at least 0), ``dfz``, ``Dx/Fz``, ``kx``, ``Ex``,
    ``Cx Dx/Fz`` (``k``: :data:`MF_KERNEL_FIELDS`)."""
    (
        fz_max,
        inv_fz0,
        _pcx1,
        mu1,
        mu2,
        cd1,
        cd2,
        pex1,
        pex2,
        pex3,
        e_drive,
        e_brake,
        _pkx1,
        _pkx2,
        _pkx3,
        phx1,
        phx2,
        _sv1,
        _sv2,
    ) = k
    # the load dependence is frozen beyond (1 + load_dependence_limit) Fz0 (11 Fz0 for the
    # shipped sets): MF 5.2 is not fitted there, and the clamp keeps exp() inside the domain of
    # fast_exp_small; Dx and SVx still grow with the load itself
    fz_pos = select_max(fz, 0.0)
    dfz = select_min(fz_pos, fz_max) * inv_fz0 - 1.0
    kx = kappa + (phx1 + phx2 * dfz)
    # E's drive/brake asymmetry 1 - pEx4 sgn(kx): at kx = 0 the force does not depend on E
    # (n = 0), so one test serves
    e_x = select_min((pex1 + pex2 * dfz + pex3 * dfz * dfz) * (e_drive if kx > 0.0 else e_brake), 1.0)
    return fz_pos, dfz, mu1 + mu2 * dfz, kx, e_x, cd1 + cd2 * dfz


@njit(cache=True, inline="always")
def _mf_stiffness_slip(dfz, kx, k):
    """``Bx kx`` times ``Cx Dx / Fz``, i.e. ``Kx kx / Fz`` (the numerator of ``Bx kx``)."""
    pkx1, pkx2, pkx3 = k[_K_PKX1], k[_K_PKX2], k[_K_PKX3]
    return (pkx1 + pkx2 * dfz) * fast_exp_small(pkx3 * dfz) * kx


@njit(cache=True, inline="always")
def _mf_combined_slip(n_abs, cd, e_x, atan_bk):
    """The numerator of ``|Bx kx - Ex (Bx kx - atan(Bx kx))|`` over ``cd``."""
    return n_abs - e_x * (n_abs - cd * atan_bk)


@njit(cache=True, inline="always")
def _mf_force(fz_pos, dfz, mu_x, n, sine, k):
    """``Dx sin(.) sgn(n) + SVx``; a tyre off the road (``fz <= 0``, so ``fz_pos = 0``) gives 0
    without a test, and a NaN load stays NaN for the health checks."""
    peak = mu_x * fz_pos
    return (peak if n >= 0.0 else -peak) * sine + fz_pos * (k[_K_SV1] + k[_K_SV2] * dfz)


@njit(cache=True, inline="always")
def magic_formula_fx(
    kappa, fz, fz0, pcx1, pdx1, pdx2, pex1, pex2, pex3, pex4, pkx1, pkx2, pkx3, phx1, phx2, pvx1, pvx2, lam_mu
):
    """Longitudinal force [N] of one tyre at longitudinal slip ``kappa`` [-] and load ``fz`` [N].

    ``fz <= 0`` (tyre off the road) gives 0. Uses the polynomial ``atan``, ``sin`` and ``exp``
    of :mod:`.fastmath`, in the same steps as the kernels' :func:`magic_formula_fx_pair`.
    """
    k = mf_kernel_coefficients(
        fz0, pcx1, pdx1, pdx2, pex1, pex2, pex3, pex4, pkx1, pkx2, pkx3, phx1, phx2, pvx1, pvx2, lam_mu
    )
    fz_pos, dfz, mu_x, kx, e_x, cd = _mf_load_terms(kappa, fz, k)
    n = _mf_stiffness_slip(dfz, kx, k)
    n_abs = abs(n)
    a = atan_ratio_nonnegative(_mf_combined_slip(n_abs, cd, e_x, atan_ratio_nonnegative(n_abs, cd)), cd)
    return _mf_force(fz_pos, dfz, mu_x, n, sin_nonnegative(pcx1 * a), k)


@njit(cache=True, inline="always")
def magic_formula_fx_pair(kappa_a, fz_a, kappa_b, fz_b, k):
    """:func:`magic_formula_fx` of two tyres with the same coefficients ``k`` (a tuple in
    :data:`MF_KERNEL_FIELDS` order), in the same steps.

    The formula is one long chain of dependent steps; here the two tyres' chains advance
    step by step side by side, so that both are inside the processor's reordering window and
    it overlaps them (two calls in a row would run one chain after the other).
    """
    fzp_a, dfz_a, mu_a, kx_a, e_a, cd_a = _mf_load_terms(kappa_a, fz_a, k)
    fzp_b, dfz_b, mu_b, kx_b, e_b, cd_b = _mf_load_terms(kappa_b, fz_b, k)
    n_a = _mf_stiffness_slip(dfz_a, kx_a, k)
    n_b = _mf_stiffness_slip(dfz_b, kx_b, k)
    na_a = abs(n_a)
    na_b = abs(n_b)
    a_a = atan_ratio_nonnegative(na_a, cd_a)
    a_b = atan_ratio_nonnegative(na_b, cd_b)
    a_a = atan_ratio_nonnegative(_mf_combined_slip(na_a, cd_a, e_a, a_a), cd_a)
    a_b = atan_ratio_nonnegative(_mf_combined_slip(na_b, cd_b, e_b, a_b), cd_b)
    sin_a = sin_nonnegative(k[_K_PCX1] * a_a)
    sin_b = sin_nonnegative(k[_K_PCX1] * a_b)
    return (_mf_force(fzp_a, dfz_a, mu_a, n_a, sin_a, k), _mf_force(fzp_b, dfz_b, mu_b, n_b, sin_b, k))


@njit(cache=True, inline="always")
def magic_formula_fx_triple(kappa_a, fz_a, kappa_b, fz_b, k_ab, kappa_c, fz_c, k_c):
    """:func:`magic_formula_fx_pair` of tyres a and b and :func:`magic_formula_fx` of a third
    tyre c with its own coefficients, the three chains side by side (three still fit the
    processor's window; LLVM's scheduler spills and serialises four)."""
    fzp_a, dfz_a, mu_a, kx_a, e_a, cd_a = _mf_load_terms(kappa_a, fz_a, k_ab)
    fzp_b, dfz_b, mu_b, kx_b, e_b, cd_b = _mf_load_terms(kappa_b, fz_b, k_ab)
    fzp_c, dfz_c, mu_c, kx_c, e_c, cd_c = _mf_load_terms(kappa_c, fz_c, k_c)
    n_a = _mf_stiffness_slip(dfz_a, kx_a, k_ab)
    n_b = _mf_stiffness_slip(dfz_b, kx_b, k_ab)
    n_c = _mf_stiffness_slip(dfz_c, kx_c, k_c)
    na_a = abs(n_a)
    na_b = abs(n_b)
    na_c = abs(n_c)
    a_a = atan_ratio_nonnegative(na_a, cd_a)
    a_b = atan_ratio_nonnegative(na_b, cd_b)
    a_c = atan_ratio_nonnegative(na_c, cd_c)
    a_a = atan_ratio_nonnegative(_mf_combined_slip(na_a, cd_a, e_a, a_a), cd_a)
    a_b = atan_ratio_nonnegative(_mf_combined_slip(na_b, cd_b, e_b, a_b), cd_b)
    a_c = atan_ratio_nonnegative(_mf_combined_slip(na_c, cd_c, e_c, a_c), cd_c)
    sin_a = sin_nonnegative(k_ab[_K_PCX1] * a_a)
    sin_b = sin_nonnegative(k_ab[_K_PCX1] * a_b)
    sin_c = sin_nonnegative(k_c[_K_PCX1] * a_c)
    return (
        _mf_force(fzp_a, dfz_a, mu_a, n_a, sin_a, k_ab),
        _mf_force(fzp_b, dfz_b, mu_b, n_b, sin_b, k_ab),
        _mf_force(fzp_c, dfz_c, mu_c, n_c, sin_c, k_c),
    )


def magic_formula_fx_reference(kappa, fz, p: MagicFormulaParams):
    """Plain NumPy Magic Formula (``np.arctan``, ``np.sin``), for tests and the reference kernel."""
    kappa = np.asarray(kappa, dtype=float)
    fz = np.asarray(fz, dtype=float)
    fz_pos = np.maximum(fz, 1e-12)
    # the kernels' clamp of the load dependence (see load_dependence_limit)
    fz_dep = np.minimum(fz_pos, (1.0 + load_dependence_limit(p.pdx1, p.pdx2, p.pkx3)) * p.fz0_n)
    dfz = (fz_dep - p.fz0_n) / p.fz0_n
    mu_x = (p.pdx1 + p.pdx2 * dfz) * p.friction_scale
    kx = kappa + p.phx1 + p.phx2 * dfz
    e_x = np.minimum(1.0, (p.pex1 + p.pex2 * dfz + p.pex3 * dfz**2) * (1.0 - p.pex4 * np.sign(kx)))
    k_x = fz_pos * (p.pkx1 + p.pkx2 * dfz) * np.exp(p.pkx3 * dfz)
    b_x = k_x / (p.pcx1 * mu_x * fz_pos)
    fx = mu_x * fz_pos * np.sin(p.pcx1 * np.arctan(b_x * kx - e_x * (b_x * kx - np.arctan(b_x * kx))))
    fx = fx + fz_pos * (p.pvx1 + p.pvx2 * dfz) * p.friction_scale
    return np.where(fz > 0.0, fx, 0.0)


def magic_formula_fx_scalar(kappa: float, fz: float, p: MagicFormulaParams) -> float:
    """Python-callable wrapper of the compiled scalar formula (for tests and plots)."""
    return float(magic_formula_fx(float(kappa), float(fz), *p.as_array()))


def slip_stiffness_n(fz: float, p: MagicFormulaParams) -> float:
    """Longitudinal slip stiffness ``Kx = dFx/dkappa`` at zero slip [N per unit slip]."""
    dfz = (fz - p.fz0_n) / p.fz0_n
    return fz * (p.pkx1 + p.pkx2 * dfz) * math.exp(p.pkx3 * dfz)
