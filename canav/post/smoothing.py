"""The smoothed navigation solution: the forward solutions corrected by the
smoothed error state (canav.post.smoother over canav.post.recorder's record).

At every IMU epoch j of step k (the last step whose propagation came before
solution j), the error of the forward solution is

    e_j = (1 - w) dx_s(k) + w (dx_s(k+1) + fb(k+1)) + sum of step k's feedback not yet in solution j,
    w   = (t_j - t_k) / (t_k+1 - t_k)

the smoothed error interpolated linearly over the covariance interval between
its value after step k's feedback and its value relative to the nominal that
arrives at step k+1 (docs/derivations/smoother.md, "Between steps"), and its
covariance likewise. The smoothed solution is the forward one minus e_j
(every error is computed minus true): position r - dr, velocity v - dv,
attitude C <- (I + [phi x]) C, and the sensor corrections plus their residual
errors (gyro bias + eps_b + eps_r, accelerometer bias + nabla).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from canav.nav import attitude, earth
from canav.nav.input_rotation import vehicle_attitude_map
from canav.nav.measurements import euler_jacobian
from canav.nav.solution import NavFlag, NavSolution
from canav.post.recorder import FilterRecorder
from canav.post.smoother import SmoothedSteps, rts_smooth

_BREAK = int(NavFlag.FILTER_RESET) | int(NavFlag.TIME_JUMP)


# the blocks the smoothed solution needs (canav.nav.state's names)
NAV_BLOCKS = ("att", "vel", "pos", "gyro_bias", "gyro_markov", "accel_bias")


def layout_blocks(layout) -> dict[str, slice]:
    """Named blocks of the error state in state order (canav.nav.state.StateLayout):
    the smoother is generic over them; the smoothed solution needs NAV_BLOCKS."""
    blocks = {name: layout.block(name) for name in layout.names()}
    missing = [b for b in NAV_BLOCKS if b not in blocks]
    if missing:
        raise ValueError(f"the error state has no {', '.join(missing)} block(s): {layout!r}")
    return blocks


@dataclass
class SmoothedTrack:
    solutions: list                 # NavSolution per forward solution (smoothed where a step covers it)
    smoothed: np.ndarray            # (M,) bool: solution j was corrected
    err: np.ndarray                 # (M, n) the error e_j removed from forward solution j
    sigma: np.ndarray               # (M, n) smoothed 1-sigma of every error state
    blocks: dict                    # name -> slice of the error state
    steps: SmoothedSteps
    n_steps: int
    n_unlinked: int
    gyro_bias_sigma: np.ndarray | None = None   # (M, 3) 1-sigma of the total gyro bias


def _step_of(count: np.ndarray, M: int) -> np.ndarray:
    return np.searchsorted(count, np.arange(M), side="right") - 1


def smooth_solutions(sols: list, rec: FilterRecorder, layout) -> SmoothedTrack:
    """The smoothed track of the forward solutions `sols` (every solution the
    navigator returned, in order) from the record `rec` of that run."""
    M = len(sols)
    A = rec.arrays()
    N = len(A["t"])
    n = rec.n or layout.n
    blocks = layout_blocks(layout)
    if N == 0:
        steps = SmoothedSteps(np.zeros((0, n)), np.zeros((0, n, n)), np.zeros(0, bool))
        return SmoothedTrack(list(sols), np.zeros(M, bool), np.zeros((M, n)), np.full((M, n), np.nan),
                             blocks, steps, 0, 0)
    count, t_step = A["count"], A["t"]
    link = A["link"].copy()
    # a reset of the nominal state (restored state, re-based clock, re-set covariance): no link across it
    flags = np.array([int(s.flags) for s in sols], dtype=np.int64)
    step_of = _step_of(count, M)
    for i in np.nonzero(flags & _BREAK)[0]:
        k = step_of[i]
        for kk in (k, k + 1):
            if 0 <= kk < N:
                link[kk] = False
    steps = rts_smooth(A["phi"], A["p_pred"], A["p_filt"], A["fb"], link)
    dx_s, P_s = steps.dx, steps.P
    # ---- the error of every forward solution
    err = np.zeros((M, n))
    ok = step_of >= 0
    t_sol = np.array([s.t for s in sols], dtype=float)
    kj = np.where(ok, step_of, 0)
    nxt = np.minimum(kj + 1, N - 1)
    has_next = ok & (kj + 1 < N) & steps.linked[kj]
    dt = np.where(has_next, t_step[nxt] - t_step[kj], 1.0)
    w = np.where(has_next & (dt > 0), np.clip((t_sol - t_step[kj]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0), 0.0)
    a = dx_s[kj]
    b = np.where(has_next[:, None], dx_s[nxt] + A["fb"][nxt], a)
    err[:] = a + w[:, None] * (b - a)
    err[~ok] = 0.0
    # feedback of a step that solution j does not contain yet (recorded after it)
    for kk, c, dx in rec.events:
        j0 = int(count[kk])
        if c > j0:
            err[j0:c] += dx
    sigma = np.full((M, n), np.nan)
    gb_sigma = np.full((M, 3), np.nan)
    gb, gm = blocks["gyro_bias"], blocks["gyro_markov"]
    out = []
    smoothed = np.zeros(M, dtype=bool)
    for c0 in range(0, M, 2048):            # covariances in chunks (memory: n x n per sample)
        sl = slice(c0, min(M, c0 + 2048))
        kc, nc, wc = kj[sl], nxt[sl], w[sl]
        covs = (1.0 - wc)[:, None, None] * P_s[kc] + wc[:, None, None] * np.where(
            has_next[sl][:, None, None], P_s[nc], P_s[kc])
        sigma[sl] = np.sqrt(np.maximum(np.einsum("jii->ji", covs), 0.0))
        # the total gyro bias (constant + Gauss-Markov): its variance with their covariance
        vb = (np.einsum("jii->ji", covs[:, gb, gb]) + np.einsum("jii->ji", covs[:, gm, gm])
              + 2.0 * np.einsum("jii->ji", covs[:, gb, gm]))
        gb_sigma[sl] = np.sqrt(np.maximum(vb, 0.0))
        for i, j in enumerate(range(sl.start, sl.stop)):
            s = sols[j]
            if ok[j] and s.valid and np.isfinite(s.lat):
                out.append(_corrected(s, err[j], covs[i], blocks))
                smoothed[j] = True
            else:
                out.append(s)
    sigma[~ok] = np.nan
    gb_sigma[~smoothed] = np.nan
    return SmoothedTrack(out, smoothed, err, sigma, blocks, steps, N, int(np.sum(~link[1:])), gb_sigma)


def _corrected(s: NavSolution, e: np.ndarray, P: np.ndarray, b: dict) -> NavSolution:
    vel, pos = b["vel"], b["pos"]
    dv, dr = e[vel], e[pos]
    rm, rn = earth.radii(s.lat)
    lat = s.lat - float(dr[0]) / (rm + s.height)
    lon = s.lon - float(dr[1]) / ((rn + s.height) * math.cos(s.lat))
    h = s.height + float(dr[2])
    # the forward solution's attitude is the INS body's, whose mount estimate is zero
    # after every feedback: the vehicle's error psi = A e (mount residual included)
    C_bn = attitude.euler_to_dcm(s.roll, s.pitch, s.yaw)
    A = vehicle_attitude_map(C_bn, b["att"], b.get("mount"), e.shape[0])
    psi = A @ e
    # C_v^n(true) = (I + [psi x]) C_v^n(computed), as Strapdown.correct
    q = attitude.euler_to_quat(s.roll, s.pitch, s.yaw)
    qs = attitude.quat_normalise(attitude.quat_multiply(attitude.rotvec_to_quat(psi), q))
    roll, pitch, yaw = attitude.dcm_to_euler(attitude.quat_to_dcm(qs))
    yaw = yaw % (2.0 * math.pi)
    # the sensor states are the residual errors of the corrected outputs: estimate + residual
    dw = e[b["gyro_bias"]] + e[b["gyro_markov"]]
    rates = np.asarray(s.rates, dtype=float) - dw
    accel = np.asarray(s.accel, dtype=float).copy()
    if "mount" in b:
        # body (INS) axes -> vehicle axes: x^v = (I + [mu x]) x^b
        Rv = np.eye(3) + attitude.skew(np.array([0.0, *e[b["mount"]]]))
        rates, accel = Rv @ rates, Rv @ accel
    pa = A @ P @ A.T
    J = euler_jacobian(pitch, yaw)
    return NavSolution(
        t=s.t, state=s.state, flags=s.flags, lat=lat, lon=lon, height=h,
        vel_ned=np.asarray(s.vel_ned, dtype=float) - dv, roll=roll, pitch=pitch, yaw=yaw,
        rates=rates, accel=accel,
        pos_cov_ned=P[pos, pos].copy(), vel_std=np.sqrt(np.maximum(np.diag(P[vel, vel]), 0.0)),
        att_cov=pa, euler_std=np.sqrt(np.maximum(np.diag(J @ pa @ J.T), 0.0)),
        pos_att_cov=P[pos, :] @ A.T,
        gyro_bias=np.asarray(s.gyro_bias, dtype=float) + dw,
        accel_bias=np.asarray(s.accel_bias, dtype=float) + e[b["accel_bias"]],
        gnss_age=s.gnss_age, fix_method=s.fix_method, coast_time=s.coast_time, fading_factor=s.fading_factor)


def navigate_and_smooth(samples, nav_cfg) -> tuple[list, SmoothedTrack, object]:
    """A fresh Navigator over `samples` (time order, as the pipeline would give
    them) with a recorder, then the smoother: (forward solutions, smoothed
    track, navigator)."""
    from canav.nav.navigator import Navigator
    nav = Navigator(nav_cfg)
    rec = FilterRecorder().attach(nav)
    sols = []
    for s in samples:
        sol = nav.feed(s)
        if sol is not None:
            sols.append(sol)
            rec.count_solution()
    nav.settle()
    return sols, smooth_solutions(sols, rec, nav.layout), nav
