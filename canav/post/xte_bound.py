"""The best cross-track estimation error any smoother could reach on the simulator.

    python -m canav.post.xte_bound [--scenario paper] [--seeds 1-10] [--white-rtk]

A covariance analysis of an *ideal smoother* (docs/derivations/smoother.md,
section 7): the optimal fixed-interval smoother of a linear-Gaussian model that
is the simulator's true error model with information added, so that its
posterior variance is a lower bound on the mean squared error of any estimator
of the control point's cross-track position on that world:

- the constant gyro and accelerometer errors (biases, scale factors,
  misalignments) are known exactly, and so are roll, pitch and the speed along
  the track: the only INS error is the heading error psi, driven by the gyro's
  angle random walk and its first-order Gauss-Markov bias variation (the
  simulator's drawing laws, canav.sim.sensors.ImuConfig);
- the non-holonomic constraint is exact (the simulated tractor has no side
  slip): the INS position error moves only across the velocity,
  d(dr)/dt = psi (-v_E, v_N);
- the GNSS fixes (at the simulated fix times, none in an outage) are the
  antenna's position plus the simulator's error: white (sigma_w per axis) plus
  first-order Gauss-Markov (sigma_c, tau_c per axis), GnssConfig's values;
- the lever arm control point -> antenna is known: with dr the control point's
  position error the antenna's is dr + psi (-l_E, l_N), l the lever arm in NED.

Error states [dr_N, dr_E, psi, b_z, c_N, c_E] (dr of the control point, whose
velocity the constraint holds); measurements z = dr + psi (-l_E, l_N) + c + w.
Discretised exactly at the GNSS interval (the noise integral by quadrature), filtered forward and
smoothed backward (Rauch-Tung-Striebel); the figure is the root of the mean
posterior lateral variance over the evaluation's epochs (the expected sample
variance of a zero-mean error), the lateral direction being the line's normal.

Why it is a lower bound: conditioning on more data (the known constants,
exact constraint, known roll/pitch/speed) can only reduce a posterior variance,
and a process noise left out is information given (the data of the full model
with that noise known are those of the reduced model). So no estimator on this
world has a smaller expected squared cross-track error than this posterior.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np

_N = 6          # dr_N, dr_E, psi, b_z, c_N, c_E
_H = np.array([[1.0, 0, 0, 0, 1.0, 0], [0, 1.0, 0, 0, 0, 1.0]])


@dataclass(frozen=True)
class LateralModel:
    """The true error model of the ideal smoother (SI: rad, m, s)."""

    gyro_arw: float            # rad/s/sqrt(Hz): angle random walk density of the yaw gyro
    gyro_markov_sigma: float   # rad/s: Gauss-Markov bias variation, steady-state sigma
    gyro_markov_tau: float     # s
    gnss_white: float          # m per horizontal axis
    gnss_corr_std: float       # m per horizontal axis, Gauss-Markov part
    gnss_corr_tau: float       # s
    psi0_std: float = math.radians(1.0)     # prior of the heading error
    pos0_std: float = 10.0                  # prior of the position error [m]

    @classmethod
    def from_sim(cls, imu, gnss, **kw) -> LateralModel:
        """From canav.sim.sensors ImuConfig and GnssConfig."""
        return cls(imu.gyro_noise_density, imu.gyro_markov_sigma, imu.gyro_markov_tau,
                   gnss.white_std, gnss.correlated_std, gnss.correlated_tau, **kw)


def _continuous(m: LateralModel, vn: float, ve: float):
    """F and the noise density Qc of the error states."""
    F = np.zeros((_N, _N))
    F[0, 2], F[1, 2] = -ve, vn                  # d(dr)/dt = psi (-v_E, v_N)
    F[2, 3] = 1.0                               # psi' = b_z + n_g
    Qc = np.zeros((_N, _N))
    Qc[2, 2] = m.gyro_arw ** 2
    if m.gyro_markov_sigma > 0.0:
        F[3, 3] = -1.0 / m.gyro_markov_tau
        Qc[3, 3] = 2.0 * m.gyro_markov_sigma ** 2 / m.gyro_markov_tau
    if m.gnss_corr_std > 0.0:
        F[4, 4] = F[5, 5] = -1.0 / m.gnss_corr_tau
        Qc[4, 4] = Qc[5, 5] = 2.0 * m.gnss_corr_std ** 2 / m.gnss_corr_tau
    return F, Qc


def _transition(m: LateralModel, vn: float, ve: float, s: float) -> np.ndarray:
    """Phi(s) = expm(F s) in closed form (F of _continuous)."""
    Phi = np.eye(_N)
    tb = m.gyro_markov_tau
    eb = math.exp(-s / tb)
    Phi[3, 3] = eb
    Phi[2, 3] = tb * (1.0 - eb)                          # int_0^s e^{-r/tb} dr
    ib = tb * (s - tb * (1.0 - eb))                       # int_0^s tb (1 - e^{-r/tb}) dr
    Phi[0, 2], Phi[1, 2] = -ve * s, vn * s
    Phi[0, 3], Phi[1, 3] = -ve * ib, vn * ib
    ec = math.exp(-s / m.gnss_corr_tau)
    Phi[4, 4] = Phi[5, 5] = ec
    return Phi


# 5-point Gauss-Legendre on [0, 1]: Qd = int_0^dt Phi(s) Qc Phi(s)^T ds
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_X, _GL_W = 0.5 * (_GL_X + 1.0), 0.5 * _GL_W


def discretise(m: LateralModel, vn: float, ve: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Qd) over dt at the horizontal velocity (vn, ve): Phi exact, Qd by
    Gauss-Legendre quadrature (its integrand is smooth on the scale of dt;
    tests/post/test_xte_bound.py checks both against Van Loan's matrix exponential)."""
    _, Qc = _continuous(m, vn, ve)
    Qd = np.zeros((_N, _N))
    for x, w in zip(_GL_X, _GL_W):
        Ps = _transition(m, vn, ve, (1.0 - x) * dt)
        Qd += (w * dt) * (Ps @ Qc @ Ps.T)
    return _transition(m, vn, ve, dt), 0.5 * (Qd + Qd.T)


def smoothed_covariance(m: LateralModel, dt: float, vel_ne: np.ndarray, fix: np.ndarray,
                        lever_ne: np.ndarray | None = None) -> np.ndarray:
    """Posterior (smoothed) covariance of the ideal smoother's state at every epoch.

    Parameters
    ----------
    m : the error model
    dt : epoch interval [s] (the GNSS interval)
    vel_ne : (K, 2) true horizontal velocity (north, east) of the point whose
        position error is dr [m/s]
    fix : (K,) bool, a GNSS fix at epoch k
    lever_ne : (K, 2) horizontal lever arm from that point to the antenna, NED
        [m] (None: the fixes measure that point)

    Returns
    -------
    (K, 6, 6) covariance of [dr_N, dr_E, psi, b_z, c_N, c_E] given every fix.
    """
    vel_ne = np.asarray(vel_ne, dtype=float)
    fix = np.asarray(fix, dtype=bool)
    K = len(fix)
    R = m.gnss_white ** 2 * np.eye(2)
    P = np.diag([m.pos0_std ** 2] * 2 + [m.psi0_std ** 2, m.gyro_markov_sigma ** 2]
                + [m.gnss_corr_std ** 2] * 2)
    pf = np.empty((K, _N, _N))
    pp = np.empty((K, _N, _N))
    phis = np.empty((K, _N, _N))
    cache: dict = {}
    for k in range(K):
        if k > 0:
            v = 0.5 * (vel_ne[k - 1] + vel_ne[k])
            key = (round(float(v[0]), 2), round(float(v[1]), 2))     # 1 cm/s: F within 0.3 %
            if key not in cache:
                cache[key] = discretise(m, key[0], key[1], dt)
            Phi, Qd = cache[key]
            phis[k] = Phi
            P = Phi @ P @ Phi.T + Qd
        else:
            phis[k] = np.eye(_N)
        pp[k] = P
        if fix[k]:
            H = _H
            if lever_ne is not None:
                H = _H.copy()
                H[0, 2], H[1, 2] = -lever_ne[k, 1], lever_ne[k, 0]     # psi turns the lever arm
            S = H @ P @ H.T + R
            Kg = np.linalg.solve(S, H @ P).T
            IKH = np.eye(_N) - Kg @ H
            P = IKH @ P @ IKH.T + Kg @ R @ Kg.T          # Joseph form
        pf[k] = 0.5 * (P + P.T)
    ps = np.empty_like(pf)
    ps[-1] = pf[-1]
    for k in range(K - 2, -1, -1):
        # a state without noise (no Gauss-Markov part) has a zero row and column: left out
        live = np.diag(pp[k + 1]) > 0.0
        C = np.zeros((_N, _N))
        C[:, live] = np.linalg.solve(pp[k + 1][np.ix_(live, live)], (phis[k + 1] @ pf[k])[live]).T
        Pk = pf[k] + C @ (ps[k + 1] - pp[k + 1]) @ C.T
        ps[k] = 0.5 * (Pk + Pk.T)
    return ps


def lateral_variance(ps: np.ndarray, lever_ne: np.ndarray, normal_ne) -> np.ndarray:
    """Posterior variance of a point's cross-track error at every epoch:
    e = n . (dr + psi (-d_E, d_N)), d = lever_ne (K, 2) from the point of dr to it
    (zero for the point of dr itself)."""
    lever_ne = np.asarray(lever_ne, dtype=float)
    n = np.asarray(normal_ne, dtype=float)
    a = np.zeros((len(ps), _N))
    a[:, 0], a[:, 1] = n[0], n[1]
    a[:, 2] = -n[0] * lever_ne[:, 1] + n[1] * lever_ne[:, 0]
    return np.einsum("ki,kij,kj->k", a, ps, a)


def run_bound(run, model: LateralModel | None = None, white_rtk: bool = False):
    """The ideal smoother on one simulated run (canav.sim.scenario.SimRun): its
    epochs (the GNSS interval over the run), the posterior cross-track variance
    of the control point at each, and the model used."""
    cfg = run.config
    gnss = cfg.gnss
    if model is None:
        model = LateralModel.from_sim(cfg.imu, gnss)
    if white_rtk:
        model = LateralModel(**{**model.__dict__, "gnss_corr_std": 0.0})
    dt = 1.0 / gnss.rate
    t0, t1 = float(run.truth.t[0]), float(run.truth.t[-1])
    t = np.arange(math.ceil(t0 / dt) * dt, t1 + 1e-9, dt)
    tr = run.truth.at(t)
    vel = np.asarray(tr.cp_vel_ned, dtype=float)[:, :2]     # the constraint's point: the control point
    fix = np.ones(len(t), dtype=bool)
    for (a, d) in run.outages:
        fix &= ~((t >= a) & (t < a + d))
    # control point -> antenna in NED (antenna_lever: body FRD; level: the yaw turns it)
    la = np.asarray(cfg.antenna_lever, dtype=float)
    cy, sy = np.cos(tr.yaw), np.sin(tr.yaw)
    lever_ne = np.stack([cy * la[0] - sy * la[1], sy * la[0] + cy * la[1]], axis=1)
    ps = smoothed_covariance(model, dt, vel, fix, lever_ne)
    th = run.line.heading
    var = lateral_variance(ps, np.zeros((len(t), 2)), (-math.sin(th), math.cos(th)))
    return t, var, model


def evaluation_epochs(run, t: np.ndarray, settle: float = 30.0, after_outage: float = 10.0) -> np.ndarray:
    """The epochs the evaluation counts (canav.eval.evaluate.compare's gnss_mask
    without the navigator's validity): from `settle` s after the start of motion,
    outside each outage and the `after_outage` s after it."""
    m = t >= run.pass_times[0][0] + settle
    for a, d in run.outages:
        m &= ~((t >= a) & (t < a + d + after_outage))
    return m


def bound_for(run, white_rtk: bool = False) -> tuple[float, int, LateralModel]:
    """(root mean posterior cross-track variance [m] over the evaluation's epochs,
    number of epochs, model) of one run."""
    tb, var, model = run_bound(run, white_rtk=white_rtk)
    m = evaluation_epochs(run, tb)
    return math.sqrt(float(np.mean(var[m]))), int(np.sum(m)), model


def main(argv=None) -> int:
    import dataclasses

    from canav.eval.evaluate import parse_seeds
    from canav.sim.scenario import scenario, simulate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--white-rtk", action="store_true", help="the simulated RTK without its correlated part")
    a = ap.parse_args(argv)
    var, n_all = 0.0, 0
    model = None
    for seed in parse_seeds(a.seeds):
        cfg = scenario(a.scenario, seed=seed)
        if a.white_rtk:
            cfg = cfg.replace(gnss=dataclasses.replace(cfg.gnss, correlated_std=0.0))
        sig, n, model = bound_for(simulate(cfg))
        print(f"seed {seed}: ideal smoother cross-track 1-sigma {100 * sig:.3f} cm over {n} epochs")
        var += sig * sig * n
        n_all += n
    print(f"{a.scenario}, seeds {a.seeds}{', white RTK' if a.white_rtk else ''}: best achievable smoothed "
          f"cross-track RMS {100 * math.sqrt(var / n_all):.3f} cm (target: std <= 0.5 cm)\n  model: {model}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
