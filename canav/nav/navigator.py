"""The navigator: samples in, a navigation solution after every IMU sample out.

Pipeline (Geng et al. 2007, Fig. 4, extended):
  IMU sample -> checks (canav.nav.imu_checks) -> input rotation (configured
  mount and online residual, canav.nav.input_rotation; the noise at rest is
  measured here, canav.nav.measured_noise) -> Aligner (levelling, gyro bias,
  eq. 3-6) until aligned, then the strapdown mechanisation (canav.nav.strapdown)
  at IMU rate with the sensor corrections (canav.nav.corrections);
  GNSS fix -> innovation gate and shift detector (canav.nav.gating) ->
  error-state filter (canav.nav.ins_filter; position of the antenna, eq. 34)
  and the 12-state GNSS dynamic filter (eq. 9-33), whose pitch and heading
  (eq. 7-8, lever-arm corrected) are a second measurement;
  pseudo-measurements: non-holonomic constraint, zero velocity / angular rate
  at rest; wheel or radar speed with an estimated scale factor. Every
  measurement model is in canav.nav.measurements.
Closed loop: every estimate is fed back into the mechanisation and the sensor
corrections and the error state is reset.

This module keeps the state machine and the time handling; the IMU-sample
front end is canav.nav.imu_frontend, the GNSS-fix front end
canav.nav.fix_intake, the solution's assembly canav.nav.solution_assembly and
the prediction over a short IMU silence canav.nav.held_prediction.
Covariance propagation runs at NavConfig.cov_interval (10 Hz by default) with
the transition of the interval built from the interval's mean specific force
and angular rate; the mechanisation runs at the full IMU rate. The derivation
is in docs/derivations/ins-filter.md.

Pure numerics: no I/O, no asyncio, no CAN. Never sees the simulator's truth.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from canav.nav.aiding import InsAiding
from canav.nav.alignment import Aligner
from canav.nav.config import NavConfig
from canav.nav.corrections import SensorCorrections
from canav.nav.diagnostics import NavDiagnostics
from canav.nav.fix_intake import FixIntake
from canav.nav.gnss_filter import GnssDynamicFilter
from canav.nav.held_prediction import held_prediction
from canav.nav.history import StateHistory
from canav.nav.imu_checks import gyro_plausible
from canav.nav.imu_frontend import ImuFrontEnd
from canav.nav.input_rotation import InputRotation
from canav.nav.ins_filter import InsFilter
from canav.nav.measured_noise import MeasuredImuNoise
from canav.nav.silence import bridge_silence
from canav.nav.solution import NavFlag, NavSolution, NavState
from canav.nav.solution_assembly import aligning_solution, ins_solution, repeated_solution
from canav.nav.startup import init_heading, initial_sigmas, start_state
from canav.nav.state import X, Y, Z, ins_layout_for
from canav.nav.stationary import StationaryDetector
from canav.nav.strapdown import Strapdown
from canav.samples import FixMethod, GnssFix, GnssVelocity, ImuFlag, ImuSample, SpeedSample

_NF_COAST_LIMIT = int(NavFlag.COAST_LIMIT)
_NF_FILTER_RESET = int(NavFlag.FILTER_RESET)
_NF_GNSS_LOST = int(NavFlag.GNSS_LOST)
_NF_IMU_DEGRADED = int(NavFlag.IMU_DEGRADED)
_NF_IMU_FAULT = int(NavFlag.IMU_FAULT)
_NF_NONE = int(NavFlag.NONE)
_NF_STATIONARY = int(NavFlag.STATIONARY)
_NF_TIME_JUMP = int(NavFlag.TIME_JUMP)
_IF_DEGRADED = int(ImuFlag.GYRO_DEGRADED | ImuFlag.ACCEL_DEGRADED)

# ImuFlag(v), one shared object per value (as solution.navflag)
_imu_flag = functools.cache(ImuFlag)


class Navigator(NavDiagnostics):
    """Samples one at a time in time order; `imu` returns a NavSolution every call.

    Public read-only attributes for diagnostics: state, aligner, gnss_filter,
    ins (Strapdown or None), kf (InsFilter or None), corrections
    (SensorCorrections), layout (the error-state layout), stats (counters),
    innovations (list, only with NavConfig.record_innovations),
    last_position_nis, and those of canav.nav.diagnostics (latency, mount
    residual, process noise in use, R scales).
    """

    def __init__(self, cfg: NavConfig | None = None):
        self.cfg = cfg or NavConfig()
        c = self.cfg
        self.layout = ins_layout_for(c.gyro_scale_states, c.gnss_bias, c.latency_state, c.mount_states)
        self.rotation = InputRotation(c.imu_rotation, c.mount_max)   # IMU axes -> vehicle axes
        self.noise = MeasuredImuNoise(c)                              # process noise from the data
        self._gb_std = np.array([1.0, 1.0, c.gnss.vertical_ratio]) * c.gnss_bias_std
        self.imu_to_antenna_b = np.asarray(c.imu_to_antenna_b, dtype=float)
        self.imu_to_control_b = np.asarray(c.imu_to_control_b, dtype=float)
        # own copies: the aligner and the detector refine their gravity in place
        self.aligner = Aligner(dataclasses.replace(c.alignment))
        self.detector = StationaryDetector(dataclasses.replace(c.alignment))
        self.gnss_filter = GnssDynamicFilter(c.gnss_filter)
        self.history = StateHistory(c.history_length)
        self.ins: Strapdown | None = None
        self.kf: InsFilter | None = None
        self.state = NavState.WAITING
        self.stats = {k: 0 for k in ("imu", "imu_bad", "imu_skipped", "time_jumps", "gnss", "gnss_used",
                                     "gnss_rejected", "gnss_stale", "shifts", "attitude_used", "nhc_used",
                                     "nhc_rejected", "speed_used", "speed_rejected", "zupt", "cov_repairs",
                                     "gnss_duplicate", "imu_bridged", "imu_spikes", "coast_faded", "pull_away",
                                     "imu_tone")}
        self.innovations: list = []
        # post-processing: handed to every error-state filter, told of each propagation
        # and update (canav.post.recorder); None in the daemon
        self.recorder = None
        self.corrections = SensorCorrections()
        self._kept_corrections: SensorCorrections | None = None   # over an INS restart
        self.front = ImuFrontEnd(c, self.rotation, self.stats)   # checked, corrected samples
        self._tone_loose = None        # the canceller's loose tone last handed to the process noise
        self.aiding = InsAiding(c, self.layout, self.history, self.gnss_filter, self.detector, self.stats,
                                self.innovations, self._gb_std, self.imu_to_antenna_b, self.imu_to_control_b,
                                self._direction_hint, self.front.mean_rate, self.rotation, self.noise,
                                self.front.turn)
        # time bookkeeping
        self.t_last: float | None = None
        self.dt_nom = 0.1
        self.fixes = FixIntake(c, self.gnss_filter, self.stats)   # dedup, waiting fixes, pre-INS gate
        # the IMU time whose measurement work waits for settle() (100 Hz)
        self._unsettled: float | None = None
        self._w_raw_recent = (0.0, 0.0, 0.0)
        self._flags_event = _NF_NONE   # carried to the next solution
        self._speed: SpeedSample | None = None
        self._stationary = False
        self._det_active = False
        self._fixes_in_gap = 0          # fixes that arrived while the IMU was silent
        self._last_sol: NavSolution | None = None
        self._good_snap = None

    @property
    def t_fix_used(self) -> float:
        """t_meas of the last fix the INS filter used (-inf: none)."""
        return self.aiding.t_fix_used

    @property
    def fix_method(self) -> FixMethod | None:
        return self.aiding.fix_method

    @property
    def last_position_nis(self) -> float:
        return self.aiding.last_position_nis

    def feed(self, s) -> NavSolution | None:
        """Hand one sample to the method for its type (samples in time order).
        Returns the solution for an IMU sample, None for every other sample."""
        if isinstance(s, ImuSample):
            return self.imu(s)
        if isinstance(s, GnssFix):
            self.gnss(s)
        elif isinstance(s, SpeedSample):
            self.speed(s)
        elif isinstance(s, GnssVelocity):
            self.velocity(s)
        return None

    # ================================================================ IMU
    @property
    def unsettled(self) -> bool:
        """The last IMU sample's measurement work waits for settle()."""
        return self._unsettled is not None

    @property
    def _after_solution(self) -> bool:
        """IMU samples faster than half the covariance interval (100 Hz): the
        measurement work of a sample follows its solution (settle())."""
        return self.dt_nom < 0.5 * self.cfg.cov_interval

    def settle(self) -> None:
        """The measurement work of the last IMU sample at 100 Hz (covariance
        propagation, NHC and ZUPT, the fixes that were waiting for the IMU to
        reach their time, wheel speed), done after that sample's solution: by the
        caller once it has sent the solution (the service), else at the start of
        the next imu() or gnss() call, so the results are the same either way."""
        t = self._unsettled
        if t is None:
            return
        self._unsettled = None
        if self.ins is not None:
            self._measurements(t)

    def _measurements(self, t: float) -> None:
        aid = self.aiding
        # ---- covariance propagation and pseudo-measurements at cov_interval
        if self.ins.acc_dt >= self.cfg.cov_interval - 1e-9:
            wmean = aid.propagate()
            aid.pseudo_measurements(t, wmean, self._stationary)
        # ---- GNSS fixes that were waiting for the IMU to reach their time
        # (most samples have none: no generator for them)
        if self.fixes.pending:
            for f in self.fixes.due(t):
                aid.apply_fix(f, t)
        # ---- speed
        if aid.speed_due(self._speed, t):
            aid.speed_update(self._speed, t)

    @property
    def _detectors(self) -> tuple:
        """The stationary detectors whose thresholds follow the noise measured at rest."""
        return (self.aligner.detector, self.detector)

    def _gap_limit(self) -> float:
        """A gap: more than 5 sample intervals (50 ms at 100 Hz), at most max_imu_dt."""
        return min(self.cfg.max_imu_dt, max(5.0 * self.dt_nom, 0.05))

    def _time_step(self, t: float, s: ImuSample, gap: float) -> tuple[float | None, int] | None:
        """(dt, flags) of a sample at t (gap: _gap_limit()), None for a sample to skip. A clock
        stepping back is re-based; a long silence is bridged, restarts the INS or
        (without GNSS meanwhile) is taken for a clock jump; a gap is flagged and
        the covariance opened either way."""
        c = self.cfg
        flags = _NF_NONE
        if self.t_last is None:
            return None, flags
        dt = t - self.t_last
        if dt <= 0.0:
            if dt > -1.5 * self.dt_nom:
                return None         # duplicate or reordered sample (less than ~a period late)
            # the receive clock went back: re-base (the vehicle did not stop)
            self._rebase(t, forward=False)
            return self.dt_nom, flags | _NF_TIME_JUMP
        if dt > c.time_jump_limit:
            if self.ins is not None and self._fixes_in_gap >= 3:
                # GNSS went on while the IMU was silent: not a clock jump.
                flags |= _NF_FILTER_RESET | _NF_IMU_DEGRADED
                if self._bridge_silence(t, dt, s.gyro):
                    return self.dt_nom, flags    # attitude carried over the silence by the last rates
                # too long to carry the heading: restart the INS (keeping the
                # sensor corrections) and take the heading from GNSS again
                self._restart_ins()
                return None, flags
            self._rebase(t, forward=True, gap=dt)
            return self.dt_nom, flags | _NF_TIME_JUMP
        if dt > gap:
            return dt, flags | _NF_IMU_DEGRADED    # a gap: integrated over, covariance inflated
        self.dt_nom += 0.05 * (dt - self.dt_nom)
        return dt, flags

    def imu(self, s: ImuSample) -> NavSolution:
        if self._unsettled is not None:
            self.settle()
        c = self.cfg
        self.stats["imu"] += 1
        t = float(s.t)
        if not math.isfinite(t):
            self.stats["imu_skipped"] += 1
            return self._repeat(_NF_IMU_FAULT)
        gap = self._gap_limit()
        step = self._time_step(t, s, gap)
        if step is None:
            self.stats["imu_skipped"] += 1
            return self._repeat(_NF_TIME_JUMP)
        dt, flags = step
        self.t_last = t
        self._fixes_in_gap = 0

        # ---- sample quality
        chk = self.front.checked(s, dt if dt is not None else self.dt_nom)
        flags |= chk.nav_flags
        if self.front.tone is not None and self.front.tone.loose is not self._tone_loose:
            # the canceller's loose tone changes at most once a block: handed over then
            self._tone_loose = self.front.tone.loose
            self.noise.set_tone(self.kf if self.ins is not None else None, self._tone_loose,
                                c.vibration_tone.bandwidth)
            if c.tone_hold:
                self.aiding.tone_loose(t, self.front.tone.loose_channels)
        if chk.usable and not (chk.imu_flags & _IF_DEGRADED):
            self.noise.add(t, dt, chk.gyro, chk.accel)

        # ---- before the INS runs: alignment
        if self.ins is None:
            if chk.gyro_ok and chk.accel_ok:
                self.aligner.add_imu(ImuSample(t, np.array(chk.gyro), np.array(chk.accel), _imu_flag(chk.imu_flags)))
                self._w_raw_recent = chk.gyro
            else:
                self.stats["imu_bad"] += 1
            self.state = self.aligner.state
            if self.state == NavState.NAVIGATING:   # aligned but not yet started (no fix yet)
                self.state = NavState.HEADING_PENDING
            if self.noise.due(t):
                self.noise.apply(t, None, self._detectors)
            self._maybe_start(t)
            if self.ins is None:
                return self._pre_solution(t, flags)
            return self._solution(t, flags)

        if dt is None:  # cannot happen once the INS runs (it starts after a sample)
            dt = self.dt_nom

        # ---- corrected sensor output
        corr = self.corrections
        w, f = self.front.corrected(chk, t, dt, gap, corr, self.ins)

        # ---- mechanisation
        self.ins.step(w, f, dt)
        if self.noise.due(t):
            self.noise.apply(t, self.kf, self._detectors)
        corr.decay_markov(dt, c.imu.gyro_markov_tau)
        self.history.append(t, self.ins.snapshot())
        # stationary detection only at low speed (it is costly and meaningless when moving)
        if c.use_zupt and chk.usable and math.hypot(self.ins.vn, self.ins.ve) < c.zupt_max_speed:
            self._stationary = self.detector.update(s)
            self._det_active = True
        elif self._det_active:
            self.detector.reset()
            self._det_active = False
            self._stationary = False
        if flags & _NF_IMU_DEGRADED and dt > gap:
            self.aiding.gap_inflate(dt, self.front.w_c)

        # ---- measurements. At 100 Hz they follow this sample's solution (settle()):
        # the output's critical path is the mechanisation alone, and a measurement
        # reaches the output one sample (10 ms) later. At 10 Hz that would be a
        # whole interval late (heading std +1 % over ten seeds with NHC alone):
        # done here, before the solution.
        if self._after_solution:
            self._unsettled = t
        else:
            self._measurements(t)
        return self._solution(t, flags)

    # ================================================================ GNSS
    def gnss(self, f: GnssFix) -> None:
        """A position fix of the antenna (applied at f.t_meas)."""
        if self._unsettled is not None:
            self.settle()
        c = self.cfg
        self.stats["gnss"] += 1
        f = self.fixes.admit(f)
        if f is None:
            return
        f = self.aiding.delayed(f)      # the antenna at t_meas - the estimated latency
        tm = float(f.t_meas)
        if self.ins is None:
            if not self.fixes.pre_ins_update(f):
                return
            if self.gnss_filter.initialised:
                self.aligner.speed_hint(tm, self.gnss_filter.speed)
                self.detector.speed_hint(tm, self.gnss_filter.speed)
                self.noise.speed_hint(tm, self.gnss_filter.speed)
            self.fixes.last_pre_ins = f
            init_heading(self.aligner, self.gnss_filter, self.cfg, self._direction_hint(f.t_meas),
                         self._recent_rate(), self.imu_to_antenna_b, self.imu_to_control_b)
            return
        t_now = self.t_last if self.t_last is not None else tm
        if tm > t_now + 1e-9 or self._after_solution:
            if tm - t_now <= c.history_length:
                # ahead of the IMU: waits until the IMU reaches its time; at 100 Hz
                # also a fix of the past waits, for the next sample's settle()
                self.fixes.queue(f)
                return
            # far ahead of the IMU (IMU silent, or the clocks disagree): no INS
            # state exists for it; not used by the INS (counted), but the 12-state
            # filter follows it so that a restart after IMU silence has a heading
            self.stats["gnss_stale"] += 1
            self._fixes_in_gap += 1
            self.fixes.pre_ins_update(f)
            return
        self.aiding.apply_fix(f, t_now)

    def velocity(self, v: GnssVelocity) -> None:
        """COG/SOG (129026): used only as a speed hint for the stationary detector."""
        if v.sog is not None and math.isfinite(float(v.sog)):
            self.aligner.speed_hint(v.t, float(v.sog))
            self.detector.speed_hint(v.t, float(v.sog))

    def speed(self, s: SpeedSample) -> None:
        """Wheel- or radar-based speed along body x (direction +1/-1/0)."""
        try:
            sp = float(s.speed)
            ts = float(s.t)
        except (TypeError, ValueError):
            return
        if not (math.isfinite(sp) and math.isfinite(ts)) or sp < 0.0 or sp > 100.0:
            return
        self._speed = s
        self.aligner.speed_hint(ts, sp)
        self.detector.speed_hint(ts, sp)

    # ============================================================ start-up
    def _recent_rate(self) -> np.ndarray:
        return np.asarray(self._w_raw_recent, dtype=float) - np.asarray(self.aligner.gyro_bias, dtype=float)

    def _direction_hint(self, t: float) -> int:
        sp = self._speed
        if sp is not None and sp.direction in (-1, 1) and abs(t - sp.t) <= self.cfg.speed_timeout:
            return int(sp.direction)
        if self.ins is not None:
            vx = self.ins.forward_speed()
            if vx < -self.cfg.reverse_speed:
                return -1
            if vx > self.cfg.reverse_speed:
                return 1
        return 0

    def _maybe_start(self, t: float) -> None:
        al, gf, c = self.aligner, self.gnss_filter, self.cfg
        if not (al.aligned and gf.initialised):
            return
        st = start_state(al, gf, t, self._recent_rate(), self.imu_to_antenna_b)
        if st is None:
            return
        (lat, lon, h), v_imu, q = st
        self.ins = Strapdown(lat, lon, h, v_imu, q, coning_sculling=c.coning_sculling, gap_limit=c.max_imu_dt)
        if self._kept_corrections is not None:
            # restart after IMU silence: keep what the filter had learnt about the sensors
            self.corrections, self._kept_corrections = self._kept_corrections, None
        else:
            self.corrections = SensorCorrections.from_gyro_bias(al.gyro_bias)
        self.corrections.gnss_bias = [0.0, 0.0, 0.0]
        self.kf = InsFilter(self.layout, c.imu, initial_sigmas(self.layout, c, al, gf, self._gb_std),
                            gnss_bias_std=self._gb_std, gnss_bias_tau=c.gnss_bias_tau,
                            latency_rw=c.latency_rw, mount_rw=c.mount_rw)
        self.noise.restart()
        self.kf.recorder = self.recorder
        self.history.clear()
        self.history.append(t, self.ins.snapshot())
        self.aiding.start(self.ins, self.kf, self.corrections, self.front.held, gf.t,
                          self.fixes.last_pre_ins.method if self.fixes.last_pre_ins is not None else None)
        self.state = NavState.NAVIGATING

    # ========================================================== time jumps
    def _rebase(self, t: float, forward: bool, gap: float = 0.0) -> None:
        """The receive clock jumped: keep the navigation state, move the time
        references onto the new clock, forget time-indexed buffers."""
        self.stats["time_jumps"] += 1
        self.aiding.shift_time(t - self.dt_nom - (self.t_last if self.t_last is not None else t))
        self.fixes.clear()
        self.history.clear()
        self.gnss_filter.reset()
        self.aiding.reset_gnss_bias()
        self.detector.reset()
        self._speed = None
        if self.ins is not None and self.kf is not None:
            self.ins.reset_history()
            if forward:
                # if it was real silence the vehicle moved: let the next fix in
                self.aiding.gap_inflate(gap, self.front.w_c)
        else:
            self.aligner = Aligner(self.aligner.cfg)

    def _bridge_silence(self, t: float, gap: float, gyro_now) -> bool:
        """Carry the INS over an IMU silence of `gap` s (canav.nav.silence);
        False: a restart is needed."""
        t0 = t - self.dt_nom                      # the state is set here; the sample integrates to t
        try:
            g = self.rotation.apply((float(gyro_now[X]), float(gyro_now[Y]), float(gyro_now[Z])))
            w_now = self.corrections.correct_gyro(*g)
        except (TypeError, IndexError, ValueError):
            w_now = None
        if w_now is not None and not gyro_plausible(w_now):
            w_now = None
        ins = self.ins
        direction = self._direction_hint(t0) if self.gnss_filter.speed >= self.cfg.silence_course_min_speed else 1
        b = bridge_silence(self.cfg, self.layout, self.gnss_filter, self.kf.P, ins.euler(), self.front.w_c, w_now,
                           gap, t0, direction, self.imu_to_antenna_b, self.imu_to_control_b)
        if b is None:
            return False
        ins.set_state(lat=b.lat, lon=b.lon, h=b.h, vel_ned=b.vel_ned, q_bn=b.q_bn)
        ins.reset_history()
        ins.take_accumulated()
        self.kf.P = b.P
        self.kf.check(full=True)
        self.history.clear()
        self.history.append(t0, ins.snapshot())
        self.fixes.clear()
        self.front.restart()
        self.detector.reset()
        self._stationary = False
        self.aiding.restarted_timers()
        self.aiding.invalidate()
        self.stats["imu_bridged"] += 1
        return True

    def _restart_ins(self) -> None:
        self._kept_corrections = self.corrections.copy()
        self.ins = None
        self.kf = None
        self.history.clear()
        self.fixes.clear()
        self.front.restart(clear_held=True)
        self.detector.reset()
        self._stationary = False
        self.aligner.reset_heading()
        self.aiding.stop()

    # ============================================================ solutions
    def _event_flags(self, flags: int) -> int:
        """flags with the events since the last solution (then cleared)."""
        flags |= self._flags_event | self.aiding.flags | self.fixes.flags
        self._flags_event = self.aiding.flags = self.fixes.flags = _NF_NONE
        return flags

    def _pre_solution(self, t: float, flags: int) -> NavSolution:
        flags = self._event_flags(flags)
        if self.aligner.stationary:
            flags |= _NF_STATIONARY
        sol = aligning_solution(t, self.state, flags, self.aligner, self.gnss_filter)
        self._last_sol = sol
        return sol

    def _solution(self, t: float, flags: int) -> NavSolution:
        c = self.cfg
        ins = self.ins
        # never return NaN: restore the last good state if the mechanisation broke
        snap = ins.snapshot()
        if not math.isfinite(sum(snap)):
            self._recover()
            flags |= _NF_FILTER_RESET
            snap = ins.snapshot()
        ch = self.aiding.solution_terms()
        # GNSS age and state
        t_fix = self.aiding.t_fix_used
        gnss_age = t - t_fix if math.isfinite(t_fix) else math.inf
        if gnss_age < 0.0:
            gnss_age = 0.0
        if self.front.bad_time > c.imu_fault_limit:
            state = NavState.INVALID
            flags |= _NF_IMU_FAULT
        elif gnss_age > c.gnss_gap:
            state = NavState.COASTING
            flags |= _NF_GNSS_LOST
        else:
            state = NavState.NAVIGATING
        coast = gnss_age if gnss_age > c.gnss_gap else 0.0
        if coast > c.coast_limit:
            state = NavState.INVALID
            flags |= _NF_COAST_LIMIT
        self.state = state
        flags = self._event_flags(flags)
        if self._stationary:
            flags |= _NF_STATIONARY
        sp = self._speed
        direction = 0
        if sp is not None and sp.direction in (-1, 1) and abs(t - sp.t) <= c.speed_timeout:
            direction = int(sp.direction)
        method = self.aiding.fix_method
        if state != NavState.NAVIGATING and coast > 0.0:
            method = FixMethod.DEAD_RECKONING
        sol = ins_solution(t, state, flags, ins, ch, self.front.w_out, self.front.f_c, direction, c.reverse_speed, method,
                           gnss_age, coast, float(self.gnss_filter.fading_factor))
        self._last_sol = sol
        self._good_snap = snap
        return sol

    def _recover(self) -> None:
        if self._good_snap is not None:
            self.ins.restore(self._good_snap)
        self.kf.reset_covariance()
        self.history.clear()
        self.aiding.invalidate()
        self.stats["cov_repairs"] += 1

    def _repeat(self, flag: int) -> NavSolution:
        """The previous solution again (for a sample that could not be used)."""
        self._last_sol = repeated_solution(self._last_sol, self.t_last, self.state, flag)
        return self._last_sol

    # ============================================== prediction (IMU silence)
    def predict(self, t: float) -> NavSolution | None:
        """The solution carried forward to t, after the last IMU sample, with the
        last corrected body rate and specific force held (canav.nav.held_prediction;
        issue 10 item 7: the outputs keep their rates through a short IMU silence).
        The navigator's own state is not changed. None before the INS runs, when
        the last solution is not valid, or when t is not within
        (t_last, t_last + imu_fault_limit]."""
        last = self._last_sol
        if self.ins is None or last is None or not last.valid or self.t_last is None:
            return None
        dt = t - self.t_last
        if not (0.0 < dt <= self.cfg.imu_fault_limit):
            return None
        return held_prediction(self.cfg, self.ins, last, self.front.w_c, self.front.f_c, dt, t, self.t_fix_used)
