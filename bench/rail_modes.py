"""Natural frequencies of the rail carriage: analytic estimates against simulated free decays.

Run: ``python bench/rail_modes.py``. Prints, for the default metro carriage
(:class:`~platoon_env.dynamics.rail_params.RailCarriageParams`):

- the vertical bounce modes (carbody, bogie, wheelset on the wheel-rail contact spring) of the
  exact 3-mass chain (symmetric motion of one half carriage), the closed-form one-mass estimates,
  and the FFT peaks of an undamped simulated free decay (all damping set to zero);
- the same modes with the default damping: damped frequency and damping ratio from the complex
  eigenvalues of the damped chain, and from a matrix-pencil fit of the simulated decay;
- the pitch modes of carbody and bogie: vertical-spring estimates against the simulated peaks
  (these couple to the longitudinal suspension through the attachment heights; see the notes).

The wheelset-on-contact mode is the one the paper sees near 40 Hz.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from platoon_env.dynamics import rail_kernel as rk
from platoon_env.dynamics.rail_params import RailCarriageParams, TrainParams
from platoon_env.dynamics.train_platoon import TrainPlatoonDynamics
from platoon_env.route import Route

TRACK = Route.uniform(2000.0, 25.0, kind="track", name="level")
DT = 1e-4


def undamped(c: RailCarriageParams) -> RailCarriageParams:
    return replace(
        c,
        primary_vertical_damping_nspm=0.0,
        secondary_vertical_damping_nspm=0.0,
        contact_damping_nspm=0.0,
        primary_longitudinal_damping_nspm=0.0,
        secondary_longitudinal_damping_nspm=0.0,
    )


def chain(c: RailCarriageParams):
    """Mass, damping and stiffness matrices of the half-carriage bounce chain (z_c, z_b, z_w)."""
    m = np.diag([0.5 * c.carbody_mass_kg, c.bogie_mass_kg, 2 * c.wheelset_mass_kg])

    def tri(a1, a2, a3):
        return np.array([[a1, -a1, 0.0], [-a1, a1 + a2, -a2], [0.0, -a2, a2 + a3]])

    k = tri(c.secondary_vertical_stiffness_npm, 2 * c.primary_vertical_stiffness_npm, 2 * c.contact_stiffness_npm)
    d = tri(c.secondary_vertical_damping_nspm, 2 * c.primary_vertical_damping_nspm, 2 * c.contact_damping_nspm)
    return m, d, k


def chain_modes(c: RailCarriageParams):
    """(damped frequency [Hz], damping ratio) of the three modes, from the state-space eigenvalues."""
    m, d, k = chain(c)
    mi = np.linalg.inv(m)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-mi @ k, -mi @ d]])
    lam = np.linalg.eigvals(a)
    lam = sorted((x for x in lam if x.imag > 0), key=lambda x: abs(x))
    return [(x.imag / (2 * math.pi), -x.real / abs(x)) for x in lam]


def closed_form(c: RailCarriageParams):
    k1, k2, k3 = c.secondary_vertical_stiffness_npm, 2 * c.primary_vertical_stiffness_npm, 2 * c.contact_stiffness_npm
    ks = 1.0 / (1.0 / k1 + 1.0 / k2 + 1.0 / k3)
    return (
        math.sqrt(ks / (0.5 * c.carbody_mass_kg)) / (2 * math.pi),
        math.sqrt((k1 + k2 * k3 / (k2 + k3)) / c.bogie_mass_kg) / (2 * math.pi),
        math.sqrt((c.contact_stiffness_npm + c.primary_vertical_stiffness_npm) / c.wheelset_mass_kg) / (2 * math.pi),
    )


def free_decay(c: RailCarriageParams, duration_s: float, rec_s: float, bounce: bool):
    sim = TrainPlatoonDynamics(
        TrainParams(layout="T", carriage=c), n_trains=1, routes=TRACK, dt_s=DT, record_interval_s=rec_s
    )
    sim.reset(x_m=[[100.0]])
    if bounce:
        sim.state[rk.S_ZC] += 0.02
        for kb in range(2):
            sim.state[rk.S_BOGIE + 6 * kb + rk.B_Z] += 0.005
        for q in range(4):
            sim.state[rk.S_WHEELSET + 5 * q + rk.W_Z] += 2e-4
    else:
        sim.state[rk.S_THC] += 0.002
        sim.state[rk.S_BOGIE + rk.B_TH] += 0.002
        sim.state[rk.S_BOGIE + 6 + rk.B_TH] -= 0.002
    r = sim.advance(0.0, 0.0, duration_s)
    assert sim.status[0] == rk.STATUS_OK, sim.failure_message(0)
    return r


def fft_peak(signal, fs, f_lo, f_hi):
    sig = signal - signal.mean()
    n = len(sig) * 16
    spec = np.abs(np.fft.rfft(sig * np.hanning(len(sig)), n))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    band = (f > f_lo) & (f < f_hi)
    return f[band][np.argmax(spec[band])]


def matrix_pencil(signal, dt, order):
    """Poles s_k (1/s) of a sum of damped exponentials fitted to ``signal`` (Hua and Sarkar 1990)."""
    y = np.asarray(signal, dtype=float)
    n = len(y)
    pencil = n // 3  # the pencil parameter L, n/3 being Hua and Sarkar's choice for noisy data
    hankel = np.array([y[i : i + pencil + 1] for i in range(n - pencil)])
    _, _, vt = np.linalg.svd(hankel, full_matrices=False)
    v = vt[:order].T
    z = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:])
    return np.log(z.astype(complex)) / dt


def damped_estimate(signal, dt, f_guess, order=8):
    """(frequency [Hz], damping ratio) of the pole nearest ``f_guess``."""
    s = matrix_pencil(signal - signal[-1], dt, order)
    s = s[s.imag > 0]
    best = s[np.argmin(np.abs(s.imag / (2 * math.pi) - f_guess))]
    return best.imag / (2 * math.pi), -best.real / abs(best)


def main() -> None:
    base = RailCarriageParams()
    c0 = undamped(base)
    print("Vertical bounce modes of the default metro carriage (symmetric motion, half carriage = 3-mass chain)")
    print(
        f"  masses: half carbody {0.5 * base.carbody_mass_kg:.0f} kg, bogie {base.bogie_mass_kg:.0f} kg, "
        f"2 wheelsets {2 * base.wheelset_mass_kg:.0f} kg; "
        f"springs: secondary {base.secondary_vertical_stiffness_npm:.3g}, "
        f"2 x primary {2 * base.primary_vertical_stiffness_npm:.3g}, "
        f"2 x contact {2 * base.contact_stiffness_npm:.3g} N/m"
    )
    exact = [f for f, _ in chain_modes(c0)]
    est = closed_form(c0)
    r = free_decay(c0, 40.0, 1e-3, bounce=True)
    sim_f = (
        fft_peak(r.channel("z_m")[0, 0], 1000.0, 0.3, 2.0),
        fft_peak(r.channel("secondary_fz_1_n")[0, 0], 1000.0, 3.0, 12.0),
        fft_peak(r.channel("wr_fz_1_n")[0, 0], 1000.0, 20.0, 80.0),
    )
    names = ("carbody bounce", "bogie bounce", "wheelset on contact")
    print("\n  undamped            chain [Hz]  closed form [Hz] (err)   simulated FFT [Hz] (vs chain)")
    for name, fe, fc, fs in zip(names, exact, est, sim_f, strict=True):
        print(
            f"  {name:20s} {fe:9.4f}   {fc:9.4f} ({100 * (fc / fe - 1):+5.2f} %)   "
            f"{fs:9.4f} ({100 * (fs / fe - 1):+5.2f} %)"
        )
    print(
        "  closed forms: carbody = half carbody on secondary + primary + contact in series;"
        "\n                bogie   = bogie on secondary (carbody held) + primary in series with contact;"
        "\n                wheelset = one wheelset on contact + primary (bogie held)"
    )

    damped = chain_modes(base)
    r = free_decay(base, 20.0, DT, bounce=True)
    z = r.channel("z_m")[0, 0]
    sec = r.channel("secondary_fz_1_n")[0, 0]
    fz = r.channel("wr_fz_1_n")[0, 0]
    fits = (
        damped_estimate(z[::100][:1000], 100 * DT, damped[0][0]),  # 10 s at 100 Hz
        damped_estimate(sec[::10][:1500], 10 * DT, damped[1][0]),  # 1.5 s at 1 kHz
        damped_estimate(fz[:1500], DT, damped[2][0]),
    )  # 0.15 s at 10 kHz
    print("\n  default damping      chain f_d [Hz]  zeta     simulated (matrix pencil) f_d [Hz]  zeta")
    for name, (fd, zd), (fs, zs) in zip(names, damped, fits, strict=True):
        print(f"  {name:20s} {fd:10.4f}   {zd:7.4f}          {fs:10.4f}               {zs:7.4f}")

    print("\nPitch modes (undamped; antisymmetric disturbance)")
    r = free_decay(c0, 40.0, 1e-3, bounce=False)
    p = r.channel("pitch_rad")[0, 0]
    fzp = r.channel("wr_fz_1_n")[0, 0]
    k1, k2, k3 = (
        c0.secondary_vertical_stiffness_npm,
        2 * c0.primary_vertical_stiffness_npm,
        2 * c0.contact_stiffness_npm,
    )
    ks = 1.0 / (1.0 / k1 + 1.0 / k2 + 1.0 / k3)
    hb, hw = 0.5 * c0.bogie_centre_spacing_m, 0.5 * c0.wheelset_spacing_m
    f_cp = math.sqrt(2 * ks * hb**2 / c0.carbody_pitch_inertia_kgm2) / (2 * math.pi)
    kp = 1.0 / (1.0 / c0.primary_vertical_stiffness_npm + 1.0 / c0.contact_stiffness_npm)
    k_vert = 2 * kp * hw**2
    dzp = c0.wheel_radius_m - c0.bogie_cg_height_m
    dzb = c0.secondary_height_m - c0.bogie_cg_height_m
    k_long = 2 * c0.primary_longitudinal_stiffness_npm * dzp**2 + c0.secondary_longitudinal_stiffness_npm * dzb**2
    f_bp_lo = math.sqrt(k_vert / c0.bogie_pitch_inertia_kgm2) / (2 * math.pi)
    f_bp_hi = math.sqrt((k_vert + k_long) / c0.bogie_pitch_inertia_kgm2) / (2 * math.pi)
    sim_cp = fft_peak(p, 1000.0, 0.3, 2.0)
    sim_bp = fft_peak(fzp, 1000.0, 7.0, 12.0)
    print(
        f"  carbody pitch       estimate {f_cp:7.4f} Hz (secondary, primary, contact in series at +-{hb:.2f} m)"
        f"   simulated {sim_cp:7.4f} Hz ({100 * (sim_cp / f_cp - 1):+5.2f} %)"
    )
    print(
        f"  bogie pitch         estimates {f_bp_lo:6.3f} Hz (vertical primary only) - {f_bp_hi:6.3f} Hz "
        f"(+ longitudinal primary and traction rod, wheelsets and carbody held)   simulated {sim_bp:7.4f} Hz"
    )
    print(
        "  (the pitch modes couple to the longitudinal suspension through the attachment heights; the"
        "\n   wheelsets are not held longitudinally but roll, so the bogie pitch falls between the two estimates)"
    )


if __name__ == "__main__":
    main()
