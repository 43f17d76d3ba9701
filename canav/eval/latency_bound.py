"""A lower bound on the GNSS latency sigma any estimator can reach on a simulated
run (issue 10: "latency estimate within 5 ms of the truth after 2 minutes").

    python -m canav.eval.latency_bound --seeds 1-3      # the tractor case, short form

The latency is observable only through changes of the antenna's velocity: a fix
delayed by tau is the antenna's position minus v_ant(t) tau. Whatever the
estimator, it has to tell -v_ant tau apart from the errors that look alike: the
INS's own position error (driven by the accelerometer's white noise), the
time-correlated RTK error and the fixes' white noise. This module computes the
Riccati (Kalman) covariance of tau for a linear-Gaussian model of exactly those,
with the simulator's TRUE values, and everything else taken as known:

    per horizontal axis a (N, E):
        p_a' = u_a,  u_a' = w_a                  INS position / velocity error, E[w w] = q_a^2 (true
                                                 white accelerometer density, no vibration, no bias,
                                                 no scale error, attitude known)
        b_a' = -b_a / T + n_a                    Gauss-Markov RTK error (true sigma, T)
    tau' = 0                                     the latency floor, prior N(tau0, sigma0^2)
    z_a(t_k) = p_a + b_a - v_ant,a(t_k) tau + e_a,   e ~ N(0, sigma_white^2)      every fix
    0 = u_a + e_u  while the vehicle stands      (a perfect stationarity detector)

with the true antenna velocity in the latency column. For a linear-Gaussian model
the Kalman covariance is the Bayesian Cramer-Rao bound; the real problem has more
unknowns and more noise (vibration, biases, scale errors, attitude, the velocity
itself estimated), each of which can only raise it. So no estimator with the
same prior gets its latency sigma below this on the run
(docs/derivations/noise-latency-mount.md, "Latency: the information bound").

The same model's position covariance bounds the position error of any estimator
(`share_bound`, Anderson's inequality): the expected share of epochs within r, and so
whether a p95 <= r target is reachable at all (issue 10's fault cases: 5 cm;
noise-latency-mount.md, "The first straight: what any estimator's position can be").

    python -m canav.eval.latency_bound --full --seeds 1-10 [--within 0.05] [--prior 0.0375]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from canav.eval.evaluate import parse_seeds

STATIONARY_SIGMA = 1e-3       # m/s, the zero-velocity pseudo-measurement while standing (optimistic)


def ideal_covariances(t_fix: np.ndarray, v_ant: np.ndarray, sigma_white: float, sigma_gm: float, tau_gm: float,
                      accel_density: float, sigma0: float, stationary: np.ndarray | None = None,
                      p0: float = 10.0, u0: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Posterior covariances of the linear-Gaussian model above after each fix.

    Parameters
    ----------
    t_fix : (n,) fix times [s], increasing.
    v_ant : (n, 2) horizontal antenna velocity (N, E) at the fixes [m/s].
    sigma_white, sigma_gm, tau_gm : white and Gauss-Markov RTK error per axis [m], GM time constant [s]
        (sigma_gm 0: no GM state).
    accel_density : white accelerometer noise density [m/s^2/sqrt(Hz)] (0: an error-free INS).
    sigma0 : prior sigma of the latency [s].
    stationary : (n,) bool, the vehicle stands at the fix (zero-velocity information), or None.
    p0, u0 : prior sigmas of the INS position [m] and velocity [m/s] errors.

    Returns
    -------
    tau_sigma : (n,) the latency's posterior sigma after each fix [s].
    pos_cov : (n, 2, 2) the posterior covariance of the horizontal position error (N, E) [m^2]:
        the error of the position itself, since the INS's position is known.
    """
    t_fix = np.asarray(t_fix, dtype=float)
    v_ant = np.asarray(v_ant, dtype=float)
    gm = sigma_gm > 0.0
    # state: [pN, uN, bN, pE, uE, bE, tau] (b rows kept, at zero variance without GM)
    P = np.diag([p0**2, u0**2, sigma_gm**2, p0**2, u0**2, sigma_gm**2, sigma0**2])
    out = np.empty(len(t_fix))
    pos = np.empty((len(t_fix), 2, 2))
    q2 = accel_density**2
    for k, t in enumerate(t_fix):
        if k > 0:
            dt = t - t_fix[k - 1]
            phi = np.eye(7)
            Q = np.zeros((7, 7))
            e = math.exp(-dt / tau_gm) if gm else 0.0
            for o in (0, 3):
                phi[o, o + 1] = dt
                phi[o + 2, o + 2] = e
                Q[o:o + 2, o:o + 2] = q2 * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
                Q[o + 2, o + 2] = sigma_gm**2 * (1.0 - e * e) if gm else 0.0
            P = phi @ P @ phi.T + Q
        rows, r = [], []
        for a, o in enumerate((0, 3)):
            h = np.zeros(7)
            h[o] = 1.0
            h[o + 2] = 1.0 if gm else 0.0
            h[6] = -v_ant[k, a]
            rows.append(h)
            r.append(sigma_white**2)
            if stationary is not None and stationary[k]:
                hu = np.zeros(7)
                hu[o + 1] = 1.0
                rows.append(hu)
                r.append(STATIONARY_SIGMA**2)
        H = np.array(rows)
        S = H @ P @ H.T + np.diag(r)
        K = P @ H.T @ np.linalg.inv(S)
        IKH = np.eye(7) - K @ H
        P = IKH @ P @ IKH.T + K @ np.diag(r) @ K.T
        P = 0.5 * (P + P.T)
        out[k] = math.sqrt(max(P[6, 6], 0.0))
        pos[k] = P[np.ix_((0, 3), (0, 3))]
    return out, pos


def latency_sigma(t_fix: np.ndarray, v_ant: np.ndarray, sigma_white: float, sigma_gm: float, tau_gm: float,
                  accel_density: float, sigma0: float, stationary: np.ndarray | None = None,
                  p0: float = 10.0, u0: float = 1.0) -> np.ndarray:
    """Latency sigma [s] after each fix of the linear-Gaussian model above
    (`ideal_covariances`, whose parameters it takes)."""
    return ideal_covariances(t_fix, v_ant, sigma_white, sigma_gm, tau_gm, accel_density, sigma0, stationary,
                             p0, u0)[0]


def within_probability(cov: np.ndarray, r: float, n_angles: int = 256) -> np.ndarray:
    """P(|e| <= r) for e ~ N(0, cov), cov (n, 2, 2) [m^2]: for each epoch, the largest
    probability ANY estimator has of a horizontal error within r (Anderson's
    inequality: a centred Gaussian posterior puts the most mass in a centred ball).

    With e = (sqrt(l1) z1, sqrt(l2) z2), z = rho (cos t, sin t), rho^2 ~ chi2(2)
    independent of t ~ U(0, 2 pi): P = E_t[1 - exp(-r^2 / (2 q(t)))],
    q(t) = l1 cos^2 t + l2 sin^2 t (a periodic integrand: the trapezoid rule).
    """
    lam = np.maximum(np.linalg.eigvalsh(np.asarray(cov, dtype=float)), 1e-30)    # (n, 2)
    t = 2.0 * math.pi * np.arange(n_angles) / n_angles
    q = lam[:, :1] * np.cos(t)[None, :] ** 2 + lam[:, 1:] * np.sin(t)[None, :] ** 2
    return np.mean(1.0 - np.exp(-r * r / (2.0 * q)), axis=1)


def _run_model(run, sigma0: float | None):
    """The linear-Gaussian model's inputs on a simulated run, with the world's true noise."""
    from canav.nav.config import NavConfig
    g = run.gnss_truth
    tm = np.asarray(g["t_meas"], dtype=float)
    T = run.truth
    v = np.column_stack([np.interp(tm, T.t, T.ant_vel_ned[:, 0]), np.interp(tm, T.t, T.ant_vel_ned[:, 1])])
    still = np.interp(tm, T.t, np.abs(T.speed)) < 1e-3
    w = run.world
    if w is not None:
        white, gm, tau = w.gnss_white_std, w.gnss_correlated_std, w.gnss_correlated_tau
    else:
        gc = run.config.gnss
        white, gm, tau = gc.white_std, gc.correlated_std, gc.correlated_tau
    q = run.imu_config.accel_noise_density if run.imu_config is not None else run.config.imu.accel_noise_density
    s0 = NavConfig().latency_init_std if sigma0 is None else sigma0
    return tm, ideal_covariances(tm, v, white, gm, tau, q, s0, still)


def sigma_after(run, tm: np.ndarray, tau_sigma: np.ndarray, t_after: float) -> float:
    """The latency sigma of the model (`_run_model`) t_after s after the start of motion."""
    k = int(np.searchsorted(tm, run.pass_times[0][0] + t_after))
    return float(tau_sigma[min(k, len(tau_sigma) - 1)])


def share_at(tm: np.ndarray, pos_cov: np.ndarray, t_eval: np.ndarray, r: float) -> np.ndarray:
    """Per epoch t_eval, P(|e| <= r) under the model's posterior after the last fix
    at or before it (0 before the first fix); see `share_bound`."""
    p = within_probability(pos_cov, r)
    k = np.searchsorted(tm, np.asarray(t_eval, dtype=float), side="right") - 1
    return np.where(k >= 0, p[np.clip(k, 0, len(p) - 1)], 0.0)


def run_bound(run, t_after: float = 120.0, sigma0: float | None = None) -> float:
    """The bound on a simulated run at t_after s after the start of motion (the
    first pass), with the world's true noise and the navigator's latency prior."""
    tm, (sig, _) = _run_model(run, sigma0)
    return sigma_after(run, tm, sig, t_after)


def share_bound(run, t_eval: np.ndarray, r: float = 0.05, sigma0: float | None = None) -> np.ndarray:
    """Per evaluated epoch t_eval (s, with fixes), the largest probability any
    estimator has of a horizontal position error within r [m]: the model's
    posterior after the last fix at or before the epoch (its prediction to the
    epoch only adds noise, so this is an upper bound). Its mean over the epochs
    bounds the expected share of epochs within r (linearity of expectation): a
    p95 <= r target is out of reach in expectation where the mean is below 0.95."""
    tm, (_, pos) = _run_model(run, sigma0)
    return share_at(tm, pos, t_eval, r)


def navigating_fix_times(run) -> np.ndarray:
    """The fix times from the first at which the vehicle moves at the aligner's
    min_heading_speed (where canav's INS starts and the evaluation begins) on."""
    from canav.nav.alignment import AlignmentConfig
    tm = np.asarray(run.gnss_truth["t_meas"], dtype=float)
    T = run.truth
    fast = np.nonzero(np.interp(tm, T.t, np.abs(T.speed)) >= AlignmentConfig().min_heading_speed)[0]
    return tm[fast[0]:] if len(fast) else tm[:0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m canav.eval.latency_bound", description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="1-3")
    p.add_argument("--case", default="tractor", choices=("tractor", "road"),
                   help="the mismatched world's profile (canav evaluate-real's cases)")
    p.add_argument("--full", action="store_true", help="the full scenario, not the short (CI) form")
    p.add_argument("--after", type=float, default=120.0, help="s after the start of motion")
    p.add_argument("--within", type=float, default=0.05, metavar="R",
                   help="radius [m] of the share bound (issue 10's fault cases: p95 <= 5 cm)")
    p.add_argument("--prior", type=float, default=None, metavar="S",
                   help="prior sigma of the latency [s] (default: the navigator's latency_init_std)")
    a = p.parse_args(argv)
    from canav.eval.realworld import _scenario
    from canav.sim.scenario import simulate
    try:
        seeds = parse_seeds(a.seeds)
    except ValueError as exc:
        p.exit(2, f"{p.prog}: --seeds {a.seeds!r}: {exc}\n")
    for name, val in (("--within", a.within), ("--prior", a.prior)):
        if val is not None and not (math.isfinite(val) and val > 0.0):
            p.exit(2, f"{p.prog}: {name} {val!r}: expected a positive number\n")
    shares = []
    for seed in seeds:
        run = simulate(_scenario(a.case, seed, not a.full))
        tm, (sig, pos) = _run_model(run, a.prior)          # the model once for both figures
        b = sigma_after(run, tm, sig, a.after)
        sh = share_at(tm, pos, navigating_fix_times(run), a.within)
        shares.append(sh)
        w = run.world
        print(f"{a.case} seed {seed}: latency {1e3 * w.latency:.0f} ms, GNSS {w.gnss_rate:g} Hz: "
              f"latency sigma bound after {a.after:g} s of driving {1e3 * b:.1f} ms (target 5 ms: "
              f"{'reachable' if b <= 5e-3 else 'NOT reachable by any estimator'}); "
              f"share of epochs within {100 * a.within:g} cm any estimator can expect <= {100 * np.mean(sh):.1f} %")
    pooled = float(np.mean(np.concatenate(shares))) if shares else math.nan
    print(f"pooled over the seeds: share within {100 * a.within:g} cm <= {100 * pooled:.1f} % "
          f"(a pooled p95 <= {100 * a.within:g} cm needs 95 %: "
          f"{'possible' if pooled >= 0.95 else 'out of reach in expectation for any estimator'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
