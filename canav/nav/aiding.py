"""The error-state filter at work: covariance steps, measurement updates and
the closed loop.

`InsAiding` runs the INS filter (canav.nav.ins_filter) beside the
mechanisation: the covariance step of each covariance interval, the GNSS
position update with the pitch and heading of the 12-state filter (eq. 34,
gated; consecutive rejected fixes judged by canav.nav.innovation_monitor and,
when they agree, taken on a covariance opened by canav.nav.gating), the pseudo-measurements
(ZUPT / ZARU at rest, the non-holonomic constraint) and the wheel speed, each
built by canav.nav.measurements; every accepted estimate is fed back into the
mechanisation, its history and the sensor corrections, and the error state is
reset. The navigator (canav.nav.navigator) decides when each runs.

With the optional blocks (docs/derivations/noise-latency-mount.md): the GNSS
latency tau (every fix is the antenna at t_meas - tau; outside turns the state
is a Schmidt "consider" state, NavConfig.latency_turn_rate), the mount residual
(fed back into the input rotation, canav.nav.input_rotation), and the R of each
measurement type scaled by covariance matching (canav.nav.adaptive_noise).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from canav.nav import attitude, measurements as M
from canav.nav.adaptive_noise import InnovationScaler, coast_fading, fading_factor
from canav.nav.course_turn import CourseTurn
from canav.nav.gating import fix_agrees, reacquire_covariance
from canav.nav.input_rotation import vehicle_attitude_map
from canav.nav.innovation_monitor import InnovationMonitor
from canav.nav.lever_arm import antenna_velocity_in_turn
from canav.nav.solution import NavFlag
from canav.nav.state import D, E, N, NAV_FIRST, NAV_LAST, X, Y, Z
from canav.nav.strapdown import SNAP_H, SNAP_LAT, SNAP_LON, SNAP_Q, SNAP_VEL
from canav.nav.vibration_tone import ACCEL
from canav.samples import FixMethod, GnssFix, SpeedSample

_NF_FILTER_RESET = int(NavFlag.FILTER_RESET)
_NF_GNSS_OUTLIER = int(NavFlag.GNSS_OUTLIER)


# The tone channels (canav.nav.vibration_tone) whose swing reads as each accelerometer
# axis's bias (x, y, z): the gyro of the tilt about the other horizontal axis (g times
# the swung pitch / roll) and the accelerometer axis itself; a swung heading is none.
_TONE_READS_AS_BIAS = ((Y, ACCEL + X), (X, ACCEL + Y), (ACCEL + Z,))


class InsAiding:
    """Measurement updates and feedback of the INS filter.

    Parameters
    ----------
    cfg : NavConfig.
    layout : the error-state layout (canav.nav.state.ins_layout_for).
    history, gnss_filter, detector : the navigator's state history, 12-state
        filter and stationary detector (fixes that pass go to both filters).
    stats, innovations : the navigator's counters and innovation record.
    direction_hint, mean_rate : callables of the navigator: direction of travel
        at a time (+1 / -1 / 0) and the mean corrected body rate (3,).
    rotation : canav.nav.input_rotation.InputRotation (the mount feedback turns it).
    noise : canav.nav.measured_noise.MeasuredImuNoise (the gyro noise in use).
    turn_body : callable of the navigator, told of R(mu) after a mount feedback
        (its held body-frame values turn with the axes).

    `start(ins, kf, corrections, t_fix, fix_method)` binds the mechanisation and
    the filter when the INS starts; `flags` collects NavFlag bits for the next
    solution (read and cleared by the navigator).
    """

    def __init__(self, cfg, layout, history, gnss_filter, detector, stats: dict, innovations: list,
                 gnss_bias_std: np.ndarray, imu_to_antenna_b: np.ndarray, imu_to_control_b: np.ndarray,
                 direction_hint, mean_rate, rotation, noise, turn_body):
        self.cfg = cfg
        self.layout = layout
        self._nav = layout.span(NAV_FIRST, NAV_LAST)   # attitude, velocity, position
        self.history = history
        self.gnss_filter = gnss_filter
        self.detector = detector
        self.stats = stats
        self.innovations = innovations
        self.gnss_bias_std = gnss_bias_std
        self.imu_to_antenna_b = imu_to_antenna_b
        self.imu_to_control_b = imu_to_control_b
        self.direction_hint = direction_hint
        self.mean_rate = mean_rate
        self.rotation = rotation
        self.noise = noise
        self.turn_body = turn_body
        # GNSS latency estimate [s] subtracted from every fix's t_meas
        self.tau_gnss = float(cfg.latency_init) if layout.latency is not None else 0.0
        self.latency_active = cfg.latency_start_turn_rate <= 0.0   # (else: from the first turn on)
        self.course = CourseTurn(cfg.latency_turn_window)           # the GNSS velocity's turn (the consider rule)
        self.coast_stood = False        # a zero-velocity update since the last fix taken
        self.fading = 0                 # fixes left that may fade P after a coast's end (apply_fix)
        self.t_zupt = -math.inf         # the last zero-velocity update taken
        self.t_rejected = -math.inf     # t_meas of the last position fix rejected
        self.r_scale = {k: InnovationScaler(cfg.adaptive_window, cfg.adaptive_max_scale)
                        for k in ("position", "attitude", "nhc", "speed")}
        self.ins = None
        self.kf = None
        self.corrections = None
        self.held = None
        self.flags = 0
        self.t_fix_used = -math.inf     # t_meas of the last fix the INS filter used
        self.fix_method: FixMethod | None = None
        self.last_position_nis = math.nan
        self.monitor = InnovationMonitor(cfg.innovation_monitor)   # rejected fixes: bad, or the filter wrong
        self.att_holdoff_until = -math.inf
        self.hold_until = -math.inf     # sensor states held until then (after a reacquisition)
        self._held = self._held_after_reacquire()
        # per accelerometer axis: its bias held until then (a loose tone, tone_loose)
        self.tone_hold_until = [-math.inf, -math.inf, -math.inf]
        self._accel_bias = [layout.comp("accel_bias", k) for k in (X, Y, Z)]
        self.att_next_t = -math.inf
        self.nhc_next_t = -math.inf
        self.speed_next_t = -math.inf
        self._cache = None

    def start(self, ins, kf, corrections, held, t_fix: float, fix_method) -> None:
        """The INS runs: its mechanisation, filter, corrections and held-value account."""
        self.ins, self.kf, self.corrections, self.held = ins, kf, corrections, held
        self.t_fix_used = t_fix
        self.fix_method = fix_method
        self.fading = 0
        self.t_zupt = -math.inf
        self.t_rejected = -math.inf
        self._cache = None

    def stop(self) -> None:
        """The INS stopped (restart after IMU silence)."""
        self.ins = self.kf = None
        self.t_fix_used = -math.inf
        self._cache = None

    def shift_time(self, dt: float) -> None:
        """The receive clock was re-based by dt."""
        if math.isfinite(self.t_fix_used):
            self.t_fix_used += dt
        self.monitor.shift_time(dt)
        self.course.shift_time(dt)
        self.att_holdoff_until += dt
        self.hold_until += dt
        self.tone_hold_until = [u + dt for u in self.tone_hold_until]
        self.t_zupt += dt
        self.t_rejected += dt
        self.att_next_t += dt
        self.nhc_next_t += dt
        self.speed_next_t += dt

    def restarted_timers(self) -> None:
        """After a bridged silence: the next attitude and NHC updates are due now."""
        self.monitor.accepted()
        self.att_next_t = -math.inf
        self.nhc_next_t = -math.inf

    # ---------------------------------------------------------------- covariance
    def invalidate(self) -> None:
        """The covariance changed outside this class."""
        self._cache = None

    def solution_terms(self) -> dict:
        """Covariance blocks and sensor estimates of the solution (cached until P changes)."""
        if self._cache is None:
            P = self.kf.P
            L = self.layout
            _, p, y = self.ins.euler()
            J = M.euler_jacobian(p, y)
            if L.mount is None:
                pa, pos_att = P[L.att, L.att].copy(), P[L.pos, L.att].copy()
            else:
                # the vehicle's attitude error psi = A e: the INS body's and the mount
                # residual's (canav.nav.input_rotation.vehicle_attitude_map)
                A = vehicle_attitude_map(self.ins.dcm(), L.att, L.mount, P.shape[0])
                PA = P @ A.T
                pa, pos_att = A @ PA, PA[L.pos]
            self._cache = dict(
                pos_cov=P[L.pos, L.pos].copy(),
                pos_att=pos_att,
                vel_std=np.sqrt(np.maximum(P.diagonal()[L.vel], 0.0)),
                att_cov=pa,
                euler_std=np.sqrt(np.maximum((J @ pa @ J.T).diagonal(), 0.0)),
                gyro_bias=np.array(self.corrections.total_gyro_bias),
                accel_bias=np.array(self.corrections.accel_bias),
            )
        return self._cache

    def gap_inflate(self, dt: float, w_b) -> None:
        """A gap of dt in the IMU data was integrated with the mean of one sample:
        open the covariance to what the vehicle could have done meanwhile (a clock
        jump forwards looks the same, and then the vehicle did not move); w_b the
        last corrected body rate."""
        ins, L = self.ins, self.layout
        v = math.hypot(ins.vn, ins.ve)
        wz = abs(w_b[Z])
        self.kf.inflate(L.pos, v * dt + 0.05)
        self.kf.inflate(L.vel, 0.3 + 0.2 * dt)
        self.kf.inflate(L.part("att", N, D), math.radians(0.5) * dt)
        self.kf.inflate(L.part("att", D, D + 1), wz * dt + math.radians(1.0))
        self._cache = None

    def propagate(self) -> np.ndarray:
        """The covariance step over the mechanisation's accumulated interval;
        returns the interval's mean corrected body rate."""
        ins, kf = self.ins, self.kf
        dt, fn, wmean = ins.take_accumulated()
        if dt <= 0.0:
            return wmean
        if self.noise.coast is not None:
            # coasting: no fix taken for coast_adapt_after s (the scale learnt from the gaps' ends)
            self.noise.set_coasting(kf, self.coasted_for(self.history.span[1], self.cfg.coast_adapt_after))
        ok = kf.propagate(dt, ins.dcm(), fn, wmean, ins.vel, ins.lat, ins.h)
        if self.layout.gnss_bias is not None:
            self.corrections.decay_gnss_bias(dt, self.cfg.gnss_bias_tau)
        held = self.held.take()
        if held is not None:
            # unusable IMU data were replaced by the last good ones (canav.nav.imu_checks.HeldValues,
            # docs/derivations/ins-filter.md, "Degraded input")
            vg, va = held
            if vg > 0.0:
                kf.inflate(self.layout.att, math.sqrt(vg))
            if va > 0.0:
                kf.inflate(self.layout.vel, math.sqrt(va))
        if not ok:
            self.stats["cov_repairs"] += 1
            self.flags |= _NF_FILTER_RESET
        self._cache = None
        return wmean

    def flush_covariance(self) -> None:
        """A measurement uses the covariance of the last propagation when that is
        less than half a covariance interval old (docs: "Covariance timing")."""
        if self.ins is not None and self.ins.acc_dt > 0.5 * self.cfg.cov_interval:
            self.propagate()

    # ---------------------------------------------------------------- diagnostics
    def _std(self, i: int) -> float:
        if self.kf is None:
            return math.nan
        return math.sqrt(max(float(self.kf.P[i, i]), 0.0))

    @property
    def latency_std(self) -> float:
        """1-sigma of tau_gnss [s] (nan before the filter runs / without the state)."""
        L = self.layout
        return math.nan if L.latency is None else self._std(L.comp("latency", X))

    @property
    def mount_std(self) -> tuple[float, float]:
        """1-sigma [rad] of the mount residual's (pitch, yaw) (nan before the filter runs)."""
        L = self.layout
        if L.mount is None:
            return (math.nan, math.nan)
        return (self._std(L.comp("mount", X)), self._std(L.comp("mount", Y)))

    # ---------------------------------------------------------------- closed loop
    def feedback(self, dx: np.ndarray) -> None:
        """The error estimate into the mechanisation, its history and the sensor corrections."""
        ins = self.ins
        d = np.asarray(dx, dtype=float).tolist()      # Python floats: the same values as float(dx[i])
        if not all(map(math.isfinite, d)):
            self.flags |= _NF_FILTER_RESET
            return
        L = self.layout
        phi, dv, dr = d[L.att], d[L.vel], d[L.pos]
        lat0, lon0, h0 = ins.lat, ins.lon, ins.h
        ins.correct(phi, dv, dr)
        self.history.correct((ins.lat - lat0, ins.lon - lon0, ins.h - h0, -dv[N], -dv[E], -dv[D]),
                             tuple(attitude.rotvec_to_quat(phi).tolist()))
        self.corrections.apply(d, L)
        if L.latency is not None:
            # dtau = estimated minus true delay; kept within [latency_min, latency_max]
            c = self.cfg
            self.tau_gnss = min(c.latency_max, max(c.latency_min, self.tau_gnss - d[L.comp("latency", X)]))
        if L.mount is not None:
            self._feed_mount(d[L.comp("mount", X)], d[L.comp("mount", Y)])
        self._cache = None

    def _feed_mount(self, mu_pitch: float, mu_yaw: float) -> None:
        """Closed-loop feedback of the mount residual mu = (0, mu_pitch, mu_yaw) (the
        INS body axes rotated by mu from the vehicle's): the input rotation becomes
        R(mu) C_m, the INS attitude C_b^n (I - [mu x]) (= a nav-frame correction by
        -C_b^n mu) and the body-frame sensor corrections turn with the axes, so the
        physical IMU's attitude is unchanged and the INS body is the vehicle
        (docs/derivations/noise-latency-mount.md, "Mount residual")."""
        r = self.rotation.rotate(mu_pitch, mu_yaw)
        if r is None:
            return          # the residual would pass mount_max
        ins = self.ins
        phi = -(ins.dcm() @ np.array([0.0, mu_pitch, mu_yaw]))
        ins.correct(phi, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.history.correct((0.0,) * 6, tuple(attitude.rotvec_to_quat(phi).tolist()))
        self.corrections.rotate_body(r)
        self.turn_body(r)

    def delayed(self, f: GnssFix) -> GnssFix:
        """The fix at its time of validity: t_meas - tau_gnss (with the latency state)."""
        if self.layout.latency is None or self.tau_gnss == 0.0:
            return f
        return dataclasses.replace(f, t_meas=float(f.t_meas if f.t_meas is not None else f.t) - self.tau_gnss)

    def _consider(self, t: float):
        """States an update at t must not estimate now: every state but attitude,
        velocity and position for reacquire_hold after a reacquisition; else the
        accelerometer bias of the axes a loose vibration tone reads as (tone_loose)
        and the latency outside turns (docs)."""
        L, c = self.layout, self.cfg
        if t < self.hold_until:
            return self._held or None
        held = [i for i, u in zip(self._accel_bias, self.tone_hold_until) if t < u] or None
        if L.latency is None or c.latency_turn_rate <= 0.0:
            return held
        i = L.comp("latency", X)
        if self.kf.P[i, i] <= c.latency_free_std ** 2 or abs(self.turn_rate(t)) >= c.latency_turn_rate:
            return held
        return [i] if held is None else held + [i]

    def tone_loose(self, t: float, channels) -> None:
        """The canceller's channels on which its tone is loose (shown, not
        subtracted) from t on (6 flags: gyro x y z, accelerometer x y z): an
        accelerometer axis's bias is held while a channel that reads as that bias
        is loose, and for tone_hold_after s after (NavConfig.tone_hold)."""
        after = self.cfg.tone_hold_after
        for k, chans in enumerate(_TONE_READS_AS_BIAS):
            if any(channels[i] for i in chans):
                self.tone_hold_until[k] = math.inf
            elif self.tone_hold_until[k] == math.inf:
                self.tone_hold_until[k] = t + after

    def turn_rate(self, t: float) -> float:
        """How fast the vehicle's velocity turns over the latency_turn_window before t
        [rad/s]: the INS heading's change (from the state history; the mean gyro rate
        where the history does not reach back so far), confirmed by the GNSS
        velocity's course where that can be read (canav.nav.course_turn: moving at
        1.5 m/s or more, fixes taken): then the smaller of the two when they turn the
        same way, else 0. Vibration aliased into the yaw gyro swings the INS heading by
        degrees within a second, which on a slow road turn (2.4 deg/s) passed 3 deg/s;
        the fixes' course does not swing with it (docs, "A turn is a turn of the
        velocity")."""
        w = self.cfg.latency_turn_window
        a, b = self.history.at(t - w), self.history.at(t)
        if a is None or b is None:
            heading = float(self.mean_rate()[Z])
        else:
            heading = attitude.wrap_pi(attitude.quat_to_euler(b[SNAP_Q])[Z] - attitude.quat_to_euler(a[SNAP_Q])[Z]) / w
        course = self.course.rate(t)
        if course is None:
            return heading
        if course * heading <= 0.0:
            return 0.0
        return course if abs(course) < abs(heading) else heading

    def _held_after_reacquire(self) -> list[int]:
        """Indices of the states beyond attitude, velocity and position. Right after a
        reacquisition the navigation error is far outside the linear range their
        correlations with it were built in: an update would move them by what is
        really a position, velocity or heading error."""
        L = self.layout
        nav = set()
        for name in ("att", "vel", "pos"):
            sl = getattr(L, name)
            nav.update(range(sl.start, sl.stop))
        return [i for i in range(L.n) if i not in nav]

    def _scaled(self, kind: str, R: np.ndarray) -> np.ndarray:
        """R of a measurement type times its covariance-matching scale (>= 1)."""
        if not self.cfg.adaptive_noise or kind not in self.r_scale:
            return R
        s = self.r_scale[kind].scale
        return R * s if s != 1.0 else R

    def _adapt(self, kind: str, t: float, res, R_used, R_nom, rows=slice(None)) -> None:
        """An accepted innovation (its rows `rows`) into the scale of its type."""
        if not res.accepted or res.innovation is None:
            return
        if kind == "position":       # the process noise's whiteness law (cfg.q_adapt)
            self.noise.innovation(t, res.innovation[rows], res.s_diag[rows])
        if not self.cfg.adaptive_noise or kind not in self.r_scale:
            return
        self.r_scale[kind].add(t, res.innovation[rows], res.s_diag[rows], R_used, R_nom)

    def update(self, kind: str, t: float, z, H, R, gate):
        """A gated update of kind `kind` (R scaled by its type's covariance
        matching), recorded, fed back when accepted."""
        R_nom, R = R, self._scaled(kind, R)
        res = self.kf.update(z, H, R, gate, self._consider(t))
        self.record(kind, t, res.nis, res.dof, res.accepted, z)
        if res.accepted:
            self.feedback(res.dx)
            self._adapt(kind, t, res, R, R_nom)
        return res

    def record(self, kind, t, nis, dof, accepted, z) -> None:
        if self.cfg.record_innovations:
            self.innovations.append((t, kind, nis, dof, accepted, np.array(z, dtype=float)))

    # ---------------------------------------------------------------- GNSS
    def apply_fix(self, f: GnssFix, t_now: float) -> None:
        """A fix of the antenna at f.t_meas (at most history_length before t_now):
        position rows and, when due, pitch and heading in one update (eq. 34)."""
        c = self.cfg
        L = self.layout
        tm = float(f.t_meas)
        self.flush_covariance()
        past = self.history.at(tm)
        # the error state is the INS's now (the history's last time): the fix is that much older
        age = max(0.0, self.history.span[1] - tm) if past is not None else 0.0
        if past is None:
            if t_now - tm > 1e-6:
                lo, hi = self.history.span
                if math.isfinite(lo) and tm < lo:
                    self.stats["gnss_stale"] += 1   # older than the buffer: useless
                    return
            past = self.ins.snapshot()
        cbn = attitude.quat_to_dcm(past[SNAP_Q])
        if L.gnss_bias is not None and self.fix_method is not None and f.method != self.fix_method:
            self.reset_gnss_bias()       # another fix type: another error process
        sh, sv = c.gnss_sigma(f.method, f.hdop)
        v_ant = None
        if L.latency is not None:
            if not self.latency_active:
                self.latency_active = abs(float(self.mean_rate()[Z])) >= c.latency_start_turn_rate
            if self.latency_active:
                # the antenna's velocity at tm for the latency column, turning with the
                # vehicle's turn rate (lever_arm.antenna_velocity_in_turn)
                v_ant = antenna_velocity_in_turn(past[SNAP_VEL], cbn, self.mean_rate(), self.imu_to_antenna_b)
        z, H, R_nom = M.gnss_position(L, past[SNAP_LAT], past[SNAP_LON], past[SNAP_H], cbn, self.imu_to_antenna_b,
                                      f.lat, f.lon, f.height, sh, sv, self.corrections.gnss_bias, v_ant, age)
        R = self._scaled("position", R_nom)
        no_height = 1.0 if f.height is not None else 0.85      # about chi2(2) / chi2(3) at the same level
        gate = c.gate_position * no_height
        gap = self._coast_end(tm, z, H, R)
        unfaded = self._fade_at_coast_end(tm, z, H, R)
        nis = self.kf.nis(z, H, R)
        if nis > gate and tm - self.t_zupt <= c.pull_away_window and self._moved_from_rest(tm, z, R, cbn):
            nis = self.kf.nis(z, H, R)
        self.last_position_nis = nis
        if unfaded is not None and nis > c.gate_position_in_run * no_height:
            # faded to the ceiling and still far outside (a wild fix: another sensor's frame
            # read as a position): not a coast's growth, P back as it was
            self.kf.P[...] = unfaded
            self._cache = None
            unfaded = None
            nis = self.kf.nis(z, H, R)
            self.last_position_nis = nis
        if unfaded is not None:
            # as after a reacquisition: the navigation error is beyond the range the sensor
            # states' correlations with it were built in; they are held
            self.hold_until = max(self.hold_until, tm + c.reacquire_hold)
            self.stats["coast_faded"] += 1
        if nis > gate:
            self._rejected(tm, nis, z)
            # an isolated outlier stays rejected; consecutive rejections that agree
            # with each other mean the filter (or the fixes as a whole) moved
            v = self.monitor.rejected(tm, z, R)
            if v is not None and v.consistent:
                self._reacquire(v, f, tm, z, H, R, sh, sv, gap)
            return
        v = self.monitor.passed(tm, z, R)        # a run of rejections: tested with this fix first
        if v is not None and v.consistent:
            self._reacquire(v, f, tm, z, H, R, sh, sv, gap)
            return
        if v is not None and (nis > c.gate_position_in_run * no_height
                              or self.monitor.burst_member(z, self.kf.innovation_covariance(H, R))):
            # the rejections point their own ways (a burst) and this fix, grown under the
            # gate by the covariance of the run, lies far out too or among them: one more
            # of them (kept in the window)
            self._rejected(tm, nis, z)
            return
        self.record("position", tm, nis, z.size, True, z)
        if gap is not None:
            self.noise.gap_end(*gap)
        self._fix_accepted(f, tm, sh, sv)
        # one update with the position rows and, when available, pitch and heading
        n_pos = z.size
        att = Ra = Ra_nom = None
        if c.use_gnss_attitude and tm >= self.att_holdoff_until and tm >= self.att_next_t - 1e-6:
            # the INS state at tm looked up above (nothing has moved the INS or its
            # history since; the current state where the history does not reach tm)
            att = self._attitude_rows(tm, past, cbn)
            if att is not None:
                self.att_next_t = tm + c.attitude_interval
        if att is not None:
            za, Ha, Ra_nom = att
            Ra = self._scaled("attitude", Ra_nom)
            nis_a = self.kf.nis(za, Ha, Ra)
            ok = nis_a <= c.gate_attitude * za.size
            self.record("attitude", tm, nis_a, za.size, ok, za)
            if ok:
                self.stats["attitude_used"] += 1
                z = np.concatenate([z, za])
                H = np.concatenate([H, Ha])      # (= np.vstack of the two 2-D blocks)
                R = np.concatenate([R, Ra])
            else:
                Ra = None
        res = self.kf.update(z, H, R, None, self._consider(tm))
        if res.accepted:
            self.feedback(res.dx)
            self._adapt("position", tm, res, R[:n_pos], R_nom, slice(None, n_pos))
            if Ra is not None:
                self._adapt("attitude", tm, res, Ra, Ra_nom, slice(n_pos, None))

    def _fade_at_coast_end(self, tm: float, z, H, R) -> np.ndarray | None:
        """The fix ending a coast (no fix arrived for coast_adapt_after, none rejected:
        a run of rejections is the innovation monitor's to judge), the next (the first
        shows the position, the next the velocity), and each after them until one
        agrees with P: the navigation block of P faded to the fix's innovation
        (eq. 19-21), before the gate. Returns P as it was before, or None (not faded)."""
        c = self.cfg
        if c.coast_fade_max > 1.0 and self.coasted_for(tm, c.coast_adapt_after) and self.t_rejected <= self.t_fix_used:
            self.fading = 2
        if self.fading <= 0:
            return None
        unfaded = None
        lam = fading_factor(z, H @ self.kf.P @ H.T, R, c.coast_fade_max)
        if lam > 1.0:
            unfaded = self.kf.P.copy()
            coast_fading(self.kf.P, self._nav, lam, self.layout.att, c.coast_fade_attitude_max)
            self._cache = None
        self.fading = max(self.fading - 1, 1 if unfaded is not None else 0)
        return unfaded

    def coasted_for(self, t: float, seconds: float) -> bool:
        """Whether no fix has been taken for at least `seconds` before t (False
        before the first fix)."""
        return math.isfinite(self.t_fix_used) and t - self.t_fix_used >= seconds

    def _coast_end(self, tm: float, z, H, R) -> tuple | None:
        """(|z_h|^2, tr(H P- H^T), tr R) of the horizontal rows when this fix ends a
        coast of at least coast_adapt_learn s without a stop in it (a zero-velocity
        update held the error; measured if the fix is taken), else None."""
        c = self.cfg
        if self.noise.coast is None or self.coast_stood or not self.coasted_for(tm, c.coast_adapt_learn):
            return None
        Hh = H[:2]
        hph = float(np.einsum("ij,jk,ik->", Hh, self.kf.P, Hh))
        return float(z[0] * z[0] + z[1] * z[1]), hph, float(R[0] + R[1])

    def _moved_from_rest(self, tm: float, z, R, cbn) -> bool:
        """A fix beyond the gate within pull_away_window of a zero-velocity update: the
        vehicle pulling away before the stationary detector sees it in a vibrating
        IMU's window. The fix's displacement from the held INS
        over the time since the last fix taken is a speed; beyond the detector's
        speed-hint threshold (max(speed_hint_max, speed_hint_nsigma sigma)) it vetoes
        rest (StationaryDetector.speed_hint) and the covariance the zero-velocity
        updates shrank is opened to it: velocity by that speed, position by the
        displacement, per horizontal axis. Else the next fixes, and the GNSS filter's
        speed that would end the rest, stay rejected until the innovation monitor
        reacquires (road, seed 7: 4 good fixes at each pull-away). A pull-away moves
        the vehicle along its body x axis, forward or back, and at most as far as
        pull_away_accel (from rest) carries it over pull_away_window: a fix displaced
        across the axis beyond its noise (3 sigma plus 10 % of the displacement: sideslip,
        heading error), or further, is not one: an outlier or a foreign frame's position
        at rest would otherwise be taken with the covariance opened to it. Returns
        whether P was opened."""
        c = self.cfg
        dt = tm - self.t_fix_used
        if not (math.isfinite(dt) and dt > 0.0):
            return False
        d = math.hypot(float(z[N]), float(z[E]))
        if d > 0.5 * c.pull_away_accel * c.pull_away_window ** 2:
            return False
        fn, fe = float(cbn[N, X]), float(cbn[E, X])          # body x in the horizontal plane
        fh = math.hypot(fn, fe)
        if not fh > 0.5:
            return False
        across = abs(float(z[N]) * fe - float(z[E]) * fn) / fh
        if across > 3.0 * math.sqrt(max(float(R[N]), float(R[E]))) + 0.1 * d:
            return False
        sp = d / dt
        sd = math.sqrt(float(R[0] + R[1])) / dt
        hc = self.detector.cfg
        if not sp > max(hc.speed_hint_max, hc.speed_hint_nsigma * sd):
            return False
        self.detector.speed_hint(tm, sp, sd)
        L, P = self.layout, self.kf.P
        for i in (N, E):
            v, p = L.comp("vel", i), L.comp("pos", i)
            P[v, v] += (float(z[i]) / dt) ** 2
            P[p, p] += float(z[i]) ** 2
        self._cache = None
        self.stats["pull_away"] += 1
        return True

    def _rejected(self, tm: float, nis: float, z) -> None:
        self.t_rejected = tm
        self.record("position", tm, nis, z.size, False, z)
        self.stats["gnss_rejected"] += 1
        self.flags |= _NF_GNSS_OUTLIER

    def _reacquire(self, v, f: GnssFix, tm: float, z, H, R, sh: float, sv: float, gap=None) -> None:
        """The rejected fixes agree with each other: open the navigation
        covariance to what they show, take the fix and the drift of the rejected
        innovations as a measurement of the velocity error. When the 12-state filter
        agrees with the fix the INS is wrong (heading opened by
        reacquire_floor.heading_ins_wrong, the 12-state filter kept); otherwise
        the fixes jumped (reacquire_floor.heading, the 12-state filter restarted,
        its attitude held off as after a shift)."""
        c = self.cfg
        fl = c.reacquire_floor
        ins_wrong = fix_agrees(self.gnss_filter, f, sh)
        if gap is not None:
            # the end of a coast, measured before the covariance is opened (after a gap the
            # 12-state filter's constant-jerk extrapolation is no judge of a jump of the fixes)
            self.noise.gap_end(*gap)
        reacquire_covariance(self.kf.P, self.layout, v, sh, sv, self.ins.vel,
                             attitude.dcm_to_euler(self.ins.dcm())[2], fl.velocity,
                             fl.heading_ins_wrong if ins_wrong else fl.heading)
        self._cache = None
        self.hold_until = tm + c.reacquire_hold
        res = self.update("shift", tm, z, H, R, None)
        self.monitor.accepted()
        if not res.accepted:
            return
        # the drift is the INS velocity's error: measured, so that the velocity the
        # next updates linearise about is the fixes' (an INS rolling back at 1.5 m/s
        # while the vehicle drives at 13 m/s couples heading and position backwards)
        zv, Hv, Rv = M.velocity_from_drift(self.layout, v.rate, v.rate_std, fl.velocity)
        self.update("shift_velocity", tm, zv, Hv, Rv, None)
        self.stats["shifts"] += 1
        if not ins_wrong:
            self.gnss_filter.reset()
            self.reset_gnss_bias()
            self.att_holdoff_until = tm + c.shift_attitude_holdoff
        self._fix_accepted(f, tm, sh, sv)

    def reset_gnss_bias(self) -> None:
        """A new error process of the fixes: b_r and its covariance start again."""
        L = self.layout
        if L.gnss_bias is None or self.kf is None:
            return
        self.corrections.gnss_bias = [0.0, 0.0, 0.0]
        P = self.kf.P
        P[L.gnss_bias, :] = 0.0
        P[:, L.gnss_bias] = 0.0
        P[L.gnss_bias, L.gnss_bias] = np.diag(self.gnss_bias_std ** 2)
        self._cache = None
        if self.kf.recorder is not None:       # post-processing: the block starts again (canav.post.recorder)
            self.kf.recorder.restarted(self.kf, L.gnss_bias)

    def _fix_accepted(self, f: GnssFix, tm: float, sh: float, sv: float) -> None:
        self.monitor.accepted()
        self.coast_stood = False
        self.stats["gnss_used"] += 1
        self.t_fix_used = max(self.t_fix_used, tm) if math.isfinite(self.t_fix_used) else tm
        self.fix_method = f.method
        # the 12-state filter sees only fixes that passed the gate (docs: gating vs fading)
        self.gnss_filter.update(f, np.array([sh, sh, sv]))
        if self.gnss_filter.initialised and self.gnss_filter.n_updates >= 3:
            v = self.gnss_filter.velocity_ned
            self.course.add(tm, float(v[N]), float(v[E]))
        if self.gnss_filter.initialised:
            self.detector.speed_hint(tm, self.gnss_filter.speed)
            self.noise.speed_hint(tm, self.gnss_filter.speed)

    def _attitude_rows(self, tm: float, past: tuple, cbn: np.ndarray):
        """(z, H, R) of the pitch and heading differences INS - 12-state filter
        (eq. 7-8, 34), or None; past: the INS state at tm, cbn its C_b^n."""
        c = self.cfg
        gf = self.gnss_filter
        v_min = c.heading_min_speed if c.nhc else c.heading_min_speed_no_nhc
        if not gf.initialised or gf.n_updates < 10 or gf.speed < v_min:
            return None
        ins = self.ins
        roll, pitch, yaw = attitude.dcm_to_euler(cbn)
        direction = self.direction_hint(tm)
        if direction == 0:
            direction = 1
        w_in = np.array(ins.earth_rate()) + np.array(ins.transport_rate())
        w_b = self.mean_rate() - cbn.T @ w_in
        rate = math.sqrt(float(w_b @ w_b))
        psi_ref, psi_std, theta_ref, theta_std = M.gnss_attitude_reference(
            gf, cbn, roll, pitch, w_b, self.imu_to_antenna_b, self.imu_to_control_b, direction)
        # de-weighted in turns and while the 12-state filter fades
        turn_rate = c.heading_turn_rate if c.nhc else c.heading_turn_rate_no_nhc
        deweight = (1.0 + (rate / turn_rate) ** 2) * math.sqrt(max(1.0, float(gf.fading_factor)))
        s_psi = max(psi_std, c.heading_sigma_floor) * deweight if math.isfinite(psi_std) else math.inf
        s_th = max(theta_std, c.pitch_sigma_floor) * deweight
        rates = None
        if self.latency_active:
            # (pitch rate, yaw rate) of the Euler angles, for the latency column
            sr, cr = math.sin(roll), math.cos(roll)
            rates = (cr * w_b[Y] - sr * w_b[Z], (sr * w_b[Y] + cr * w_b[Z]) / max(math.cos(pitch), 1e-3))
        return M.pitch_heading(self.layout, pitch, yaw, psi_ref, s_psi if s_psi <= c.heading_max_sigma else None,
                               theta_ref, s_th if s_th <= c.heading_max_sigma else None, rates, cbn)

    # ---------------------------------------------------------------- pseudo-measurements
    def pseudo_measurements(self, t: float, wmean: np.ndarray, stationary: bool) -> None:
        """ZUPT / ZARU at rest and the non-holonomic constraint, after a covariance step."""
        c = self.cfg
        ins = self.ins
        v = ins.vel
        if stationary and c.use_zupt and math.hypot(v[N], v[E]) < c.zupt_max_speed:
            var_rate = self.noise.gyro_noise ** 2 / max(c.cov_interval, 1e-3) + c.zaru_sigma ** 2
            z, H, R = M.zero_velocity_rate(self.layout, ins.dcm(), ins.vel, wmean, np.array(ins.earth_rate()),
                                           c.zupt_sigma ** 2, var_rate)
            if self.update("zupt", t, z, H, R, 50.0).accepted:
                self.stats["zupt"] += 1
                self.t_zupt = t
                self.coast_stood = True     # a stop in this coast: its end does not measure a free coast
        if c.nhc:
            coasting = t - self.t_fix_used > c.gnss_gap
            if coasting or t >= self.nhc_next_t - 1e-6:
                self.nhc_next_t = t + c.nhc_interval
                if float(np.linalg.norm(wmean)) <= c.nhc_max_rate:
                    slip = c.nhc_slip_gain * M.correlated_as_white(
                        c.nhc_slip_tau, c.cov_interval if coasting else c.nhc_interval)
                    z, H, R = M.nonholonomic(self.layout, ins.dcm(), ins.vel, wmean, np.array(ins.earth_rate()),
                                             self.imu_to_control_b, c.nhc_sigma_lat, c.nhc_sigma_vert, slip)
                    res = self.update("nhc", t, z, H, R, c.gate_nhc)
                    self.stats["nhc_used" if res.accepted else "nhc_rejected"] += 1

    def speed_due(self, sp: SpeedSample | None, t: float) -> bool:
        c = self.cfg
        return sp is not None and c.use_speed and t >= self.speed_next_t and t - sp.t <= c.speed_timeout

    def speed_update(self, sp: SpeedSample, t: float) -> None:
        """Wheel or radar speed along body x with its scale factor."""
        c = self.cfg
        ins = self.ins
        self.speed_next_t = t + c.speed_interval
        self.flush_covariance()
        z, H, R = M.wheel_speed(self.layout, ins.dcm(), ins.vel, self.mean_rate(), np.array(ins.earth_rate()),
                                self.imu_to_control_b, sp.speed, sp.direction, self.corrections.odo_scale,
                                c.speed_sigma, c.speed_sigma_rel)
        res = self.update("speed", t, z, H, R, c.gate_speed)
        self.stats["speed_used" if res.accepted else "speed_rejected"] += 1
