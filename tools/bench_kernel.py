#!/usr/bin/env python3
"""What a compiled kernel would buy: the INS filter's matrix work, numpy against numba.

    python tools/bench_kernel.py [--reps 2000] [--rounds 7]

canav does not depend on numba; this benchmark needs it installed
(`pip install numba`) and prints a note otherwise. It takes the error-state
filter's two matrix kernels as canav runs them, on the default state layout
with a real F (canav.nav.ins_filter.error_dynamics at 2 m/s heading north):

* the covariance step, `discretise` (Phi and Q_k, the Van Loan series) and
  Phi P Phi^T + Q_k, as `InsFilter.propagate` does it;
* a 3-row Joseph update (a GNSS position), as `InsFilter.update` does it;

and the same arithmetic in one numba-compiled function each. It prints the
median CPU time per call of each, and the largest difference between the two
results relative to the largest entry. With the call counts of
`tools/bench_navigator.py`'s breakdown this gives what compiling these kernels
would save per IMU sample. A benchmark, not a test: the figures depend on the
machine and its load.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from canav.nav.config import NavConfig  # noqa: E402
from canav.nav.ins_filter import discretise, error_dynamics, noise_density  # noqa: E402
from canav.nav.state import ins_layout_for  # noqa: E402


def _median_us(fn, reps: int, rounds: int) -> float:
    out = []
    for _ in range(rounds):
        t0 = time.process_time()
        for _ in range(reps):
            fn()
        out.append((time.process_time() - t0) / reps * 1e6)
    return statistics.median(out)


def _compiled():
    import numba

    @numba.njit(cache=False)
    def propagate(F, qc, P, dt, e_markov, gm0, gm1):
        n = F.shape[0]
        eye = np.eye(n)
        A = F * dt
        Phi = eye + A @ (eye + 0.5 * A @ (eye + A / 3.0))
        for i in range(gm0, gm1):
            Phi[i, i] = e_markov
        G = F * qc
        M = G + G.T
        c = 0.5 * dt * dt
        Qd = M * c
        for m in (2, 3, 4):
            G = F @ M
            M = G + G.T
            c *= dt / (m + 1)
            Qd += M * c
        for i in range(n):
            Qd[i, i] += qc[i] * dt
        return Phi @ P @ Phi.T + Qd

    @numba.njit(cache=False)
    def joseph(P, H, R, z):
        n = P.shape[0]
        PHt = P @ H.T
        S = H @ PHt + R
        K = PHt @ np.linalg.inv(S)
        IKH = np.eye(n) - K @ H
        Pn = IKH @ P @ IKH.T + (K @ R) @ K.T
        return 0.5 * (Pn + Pn.T), K @ z

    return numba.__version__, propagate, joseph


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=7)
    a = ap.parse_args(argv)
    cfg = NavConfig()
    L = ins_layout_for(cfg.gyro_scale_states, cfg.gnss_bias, cfg.latency_state, cfg.mount_states)
    n = L.n
    lat, h, dt, tau = math.radians(-33.9), 50.0, 0.1, cfg.imu.gyro_markov_tau
    F = error_dynamics(L, np.eye(3), np.array([0.0, 0.0, -9.81]), np.array([0.0, 0.0, 0.01]),
                       np.array([2.0, 0.0, 0.0]), lat, h, tau, cfg.gnss_bias_tau)
    qc = noise_density(L, cfg.imu, cfg.gnss_bias_std, cfg.gnss_bias_tau, cfg.latency_rw, cfg.mount_rw)
    A0 = np.random.default_rng(1).normal(size=(n, n))
    P = A0 @ A0.T * 1e-4 + np.eye(n) * 1e-6
    H = np.zeros((3, n))
    H[:, L.pos] = np.eye(3)
    R = np.diag([1e-4, 1e-4, 4e-4])
    z = np.array([0.01, -0.02, 0.005])
    gm = L.gyro_markov

    def np_propagate():
        Phi, Qd = discretise(L, F, qc, dt, tau)
        return Phi @ P @ Phi.T + Qd

    def np_joseph():
        PHt = P @ H.T
        K = PHt @ np.linalg.inv(H @ PHt + R)
        IKH = np.eye(n) - K @ H
        Pn = IKH @ P @ IKH.T + (K @ R) @ K.T
        return 0.5 * (Pn + Pn.T), K @ z

    try:
        version, nb_propagate, nb_joseph = _compiled()
    except ImportError:
        print("numba is not installed (pip install numba): nothing to compare; canav itself does not use it")
        return 0
    e = math.exp(-dt / tau)
    t0 = time.process_time()
    ref_p, ref_j = nb_propagate(F, qc, P, dt, e, gm.start, gm.stop), nb_joseph(P, H, R, z)
    compile_s = time.process_time() - t0
    d_p = float(np.max(np.abs(np_propagate() - ref_p)) / np.max(np.abs(ref_p)))
    d_j = float(np.max(np.abs(np_joseph()[0] - ref_j[0])) / np.max(np.abs(ref_j[0])))
    print(f"{n}-state error-state filter (default layout); numba {version}, compiled in {compile_s:.1f} s CPU")
    print(f"  covariance step (discretise + Phi P Phi^T + Q): numpy {_median_us(np_propagate, a.reps, a.rounds):.1f} us, "
          f"numba {_median_us(lambda: nb_propagate(F, qc, P, dt, e, gm.start, gm.stop), a.reps, a.rounds):.1f} us; "
          f"largest relative difference {d_p:.1e}")
    print(f"  3-row Joseph update: numpy {_median_us(np_joseph, a.reps, a.rounds):.1f} us, "
          f"numba {_median_us(lambda: nb_joseph(P, H, R, z), a.reps, a.rounds):.1f} us; "
          f"largest relative difference {d_j:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
