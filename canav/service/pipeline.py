"""The one pipeline: CAN frames in, the frames canav sends out.

    frames -> InputDecoder -> samples -> Navigator (a solution on every IMU epoch)
           -> Guidance -> OutputEncoder at the configured rates -> frames

`canav run` (daemon) and `canav replay` drive exactly this class: `process(msg)`
for every received frame, `tick(now)` periodically (silence detection, address
claim timers, half IMU epochs). Nothing here reads a clock: time is the
frames' timestamps (kernel receive timestamps on SocketCAN, log timestamps in
replay), and `tick`'s argument on the same clock.

* Address claim first: nothing but the claim procedure is sent until the
  claimer holds an address (AddressClaimer.can_send, 250 ms plus CLAIM_MARGIN
  after the claim); the encoder and the decoder follow the claimed address.
* Output rates are scheduled on sensor time: an output is due on the first IMU
  epoch at or after its due time, so no output runs faster than the IMU.
* GNSS latency: 129029's time of fix is mapped onto the receive clock with a
  running minimum of (receive time - time of fix) over a window (the smallest
  delay seen is taken as the receiver's latency floor), and sets GnssFix.t_meas.
* IMU silence: from 1.5 IMU intervals (at least 10 ms more than one) after
  the last IMU epoch, every received frame and every tick is an epoch of the
  navigator's prediction (Navigator.predict: the last solution carried
  forward, IMU_DEGRADED), so the outputs keep their rates from frame times
  alone (replay) or the timer too (daemon); after `silence.imu` seconds the
  solution is sent as INVALID with NavFlag.IMU_SILENT (position fields n/a,
  steering not intended); the next IMU epoch recovers by itself (the
  navigator integrates over or re-bases on the gap).
* Receive timestamps that jump backwards or forwards: counted, the output
  schedule, silence clocks and the latency estimate restart on the new clock
  (the navigator detects and flags the jump itself).
* Frames that fail to decode are counted by kind and skipped.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque
from dataclasses import dataclass, field

import can
import numpy as np

from canav.bus import j1939 as J
from canav.bus.address_claim import CLAIM_WAIT, AddressClaimer
from canav.bus.errors import DecodeError
from canav.bus.inputs import InputDecoder, MachineStatus
from canav.bus.outputs import OutputEncoder, StatusFault
from canav.guidance.guidance import Guidance
from canav.guidance.solution import GuidanceSolution
from canav.nav.navigator import Navigator
from canav.nav.solution import NavFlag, NavSolution, NavState
from canav.samples import GnssFix, GnssVelocity, ImuSample, SlopeSample, SpeedSample
from canav.service.config import OUTPUT_NAMES, Config, input_config, load_line, name_of
from canav.service.fix_time import FixTimeMapper
from canav.service.schedule import OutputSchedules

# PGNs the pipeline needs to receive (kernel filters of the daemon)
INPUT_PGNS = (J.PGN_ARI, J.PGN_ACCS, J.PGN_SSI2, J.PGN_POSITION_RAPID, J.PGN_COG_SOG, J.PGN_GNSS_POSITION,
              J.PGN_GNSS_DOPS, J.PGN_WHEEL_SPEED, J.PGN_GROUND_SPEED, J.PGN_TP_CM, J.PGN_TP_DT,
              J.PGN_GUIDANCE_MACHINE_STATUS, J.PGN_ADDRESS_CLAIMED, J.PGN_REQUEST)

_GUIDANCE_OUTPUTS = frozenset(("cross_track", "guidance_command", "status"))
# outputs at up to the IMU rate that need nothing but the solution: encoded and sent
# first, before guidance and the slower outputs of the epoch (Pipeline.finish)
_FIRST_OUTPUTS = frozenset(("position_rapid", "heading", "rate_of_turn"))
TIME_JUMP_BACK = 0.5      # s: a frame this much older than the newest one is a jump backwards
TIME_JUMP_FORWARD = 5.0   # s: a gap this long between consecutive frames is a jump forwards


# s between Pipeline.tick calls, on the grid k * TICK of the receive clock: the daemon's
# timer and `canav replay`'s log-time ticks both use it
TICK = 0.05
# s added to ISO 11783-5's 250 ms contention window after our claim. The daemon runs a
# tick between frames TICK_LAG (canav.service.daemon, 20 ms) after its time on the receive
# clock, so a claim sent from such a tick leaves up to TICK_LAG after the `now` that starts
# the window, while a frame's ticks (stamped with its real time) end it on time: without
# the margin, outputs followed the claim on the wire after 235 ms (one CI run of
# tests/vcan). The margin is TICK_LAG plus 10 ms for an event loop that runs the tick
# late (at least TICK_LAG: a test says so). Replay waits as long: live and replay send
# the same frames.
CLAIM_MARGIN = 0.03


@dataclass
class PipelineStats:
    frames: int = 0
    sent: int = 0
    imu_epochs: int = 0
    solutions_valid: int = 0
    gnss_fixes: int = 0
    decode_errors: Counter = field(default_factory=Counter)
    time_jumps: int = 0
    silence_events: int = 0
    predicted: int = 0                 # epochs of the navigator's prediction (IMU late or silent)
    suppressed_unclaimed: int = 0      # output frames not sent: no address yet / lost


class Pipeline:
    """See the module doc. `process(msg)` and `tick(now)` return the frames to send."""

    def __init__(self, config: Config) -> None:
        self.config = cfg = config
        s = cfg.sensors
        self.claimer = AddressClaimer(name_of(cfg.node), cfg.node.preferred_address,
                                      cfg.node.arbitrary_address_capable,
                                      claim_wait=CLAIM_WAIT + CLAIM_MARGIN)
        icfg = cfg.input_config if cfg.input_config is not None else input_config(s)
        self.decoder = InputDecoder(dataclasses.replace(icfg, machine_status=True),
                                    own_address=cfg.node.preferred_address)
        self.fix_time = FixTimeMapper(s.gnss.latency_window, s.gnss.latency_floor, s.gnss.max_latency)
        self.navigator = Navigator(cfg.nav_config)
        self.guidance = Guidance(cfg.guidance_config, np.asarray(cfg.nav_config.imu_to_control_b, float))
        line = load_line(cfg)
        if line is not None:
            self.guidance.set_line(line)
        if cfg.guidance.engage_on_start:
            self.guidance.arm()         # engages once every condition holds (Guidance.arm)
        prio = {int(k): int(v) for k, v in cfg.outputs.priorities.items()}
        self.encoder = OutputEncoder(cfg.node.preferred_address, priorities=prio, name=name_of(cfg.node),
                                     xte_sign=cfg.outputs.xte_sign)
        r = cfg.outputs.rates
        self._sched = OutputSchedules({n: getattr(r, n) for n in OUTPUT_NAMES if getattr(r, n) > 0})
        self.stats = PipelineStats()
        self.started = False
        self.last_solution: NavSolution | None = None
        self.last_valid_solution: NavSolution | None = None
        self.last_guidance: GuidanceSolution | None = None
        self._rest: tuple | None = None     # (solution, t, outputs, guidance due) of the epoch, for finish()
        self._t_newest: float | None = None
        self._t_imu: float | None = None
        self._t_gnss: float | None = None
        self._silent = False
        self._next_flush = -math.inf
        self._err_window: deque[float] = deque()
        self._foreign_seen = 0
        self._address = self.claimer.address
        self._steer_dest = cfg.guidance.steering_address
        self._pair_window = s.imu.pairing_window

    # ------------------------------------------------------------------ public
    def start(self, now: float) -> list[can.Message]:
        """Begin the address claim (done by the first process/tick otherwise)."""
        if self.started:
            return []
        self.started = True
        out = self.claimer.start(now)
        self._follow_address()
        self.stats.sent += len(out)
        return out

    def process(self, msg: can.Message, split: bool = False) -> list[can.Message]:
        """The frames to send for one received frame. An IMU epoch comes in two
        parts: the solution and the navigation outputs first, then the navigator's
        covariance work, guidance and the slower outputs (finish()). With
        split=False (replay) both are done here; the daemon passes split=True, sends
        the first part, then calls finish() at once: the same work in the same
        order, the position frame sent before the rest."""
        st = self.stats
        st.frames += 1
        t = float(msg.timestamp)
        out = self.start(t) if not self.started else []
        last = self._t_newest
        if last is None or not (last - TIME_JUMP_BACK <= t <= last + TIME_JUMP_FORWARD):
            self._clock(t)
        elif t > last:
            self._t_newest = t
        claimer = self.claimer
        claim = claimer.on_frame(msg, t)
        more = claimer.tick(t)
        if more:
            claim = claim + more
        if claim:
            self._follow_address()
            out += claim
            st.sent += len(claim)
        dec = self.decoder
        try:
            samples = dec.feed(msg)
        except DecodeError as exc:
            st.decode_errors[exc.kind] += 1
            self._err_window.append(t)
            samples = []
        if dec.stats.foreign_frames != self._foreign_seen:
            # a sensor's PGN from a node that is not (or no longer) its source: a
            # second node transmitting as our IMU / GNSS / speed sensor
            self._foreign_seen = dec.stats.foreign_frames
            self._err_window.append(t)
        if t >= self._next_flush:       # half IMU epochs, stale fast-packet sessions
            self._next_flush = t + self._pair_window
            samples = self.decoder.flush(t) + samples
        tp = dec.take_frames(t)         # transport protocol replies (CTS, EoMA, Abort)
        if tp and claimer.can_send:
            out += tp
            st.sent += len(tp)
        imu_epochs = st.imu_epochs
        for smp in samples:
            out += self._sample(smp)
        if st.imu_epochs == imu_epochs:
            out += self._predicted(t)
        if not split and self.unfinished:
            out += self.finish()
        return out

    @property
    def unfinished(self) -> bool:
        """An epoch's second part is waiting for finish()."""
        return self._rest is not None or self.navigator.unsettled

    def finish(self) -> list[can.Message]:
        """The second part of the last IMU epoch: the navigator's covariance work
        (Navigator.settle), then guidance (when an output that carries it is due)
        and the outputs other than position, heading and rate of turn."""
        self.navigator.settle()
        return self._finish_rest()

    def _finish_rest(self) -> list[can.Message]:
        """Guidance and the slower outputs of the last epoch (finish() without the
        navigator's covariance work)."""
        rest = self._rest
        if rest is None:
            return []
        self._rest = None
        sol, t, names, guide = rest
        if guide:
            self.last_guidance = self.guidance.update(sol)
        return self._encode(names, sol, t)

    def tick(self, now: float) -> list[can.Message]:
        """Timers on the receive clock: claim, half epochs, silence."""
        out = self.start(now) if not self.started else []
        claim = self.claimer.tick(now)
        if claim:
            self._follow_address()
            out += claim
            self.stats.sent += len(claim)
        if self._t_newest is not None and now < self._t_newest - TIME_JUMP_BACK:
            return out          # the clock of `now` is behind the frames' clock: wait for frames
        for smp in self.decoder.flush(now):
            out += self._sample(smp)
        tp = self.decoder.take_frames(now)          # transport aborts after T1/T2
        if tp and self.claimer.can_send:
            out += tp
            self.stats.sent += len(tp)
        out += self._predicted(now)
        if self._t_imu is not None and now - self._t_imu > self.config.silence.imu:
            if not self._silent:
                self._silent = True
                self.stats.silence_events += 1
            sol = NavSolution(t=now, state=NavState.INVALID, flags=NavFlag.IMU_SILENT)
            out += self._emit(sol, now)
        if self.unfinished:
            out += self.finish()
        return out

    @property
    def address(self) -> int:
        return self.claimer.address

    @property
    def silent(self) -> bool:
        return self._silent

    def faults(self, now: float) -> StatusFault:
        f = StatusFault.NONE
        if self._t_gnss is None or now - self._t_gnss > self.config.silence.gnss:
            f |= StatusFault.GNSS_SILENT
        w = self._err_window
        while w and w[0] < now - 1.0:
            w.popleft()
        if len(w) > self.config.silence.error_rate:
            f |= StatusFault.INPUT_ERRORS
        return f

    def summary(self) -> str:
        """One line for systemd STATUS= and logs."""
        sol = self.last_solution
        state = sol.state.name if sol is not None else "WAITING"
        if self._silent:
            state = "IMU SILENT"
        st = self.stats
        errs = sum(st.decode_errors.values())
        addr = self.claimer.address
        line = (f"{state}; address 0x{addr:02X} {self.claimer.state.value}; frames {st.frames}, "
                f"sent {st.sent}, IMU epochs {st.imu_epochs}, fixes {st.gnss_fixes}, "
                f"decode errors {errs}, time jumps {st.time_jumps}")
        spikes = self.navigator.stats.get("imu_spikes", 0)
        if spikes:
            line += f", IMU spikes {spikes}"
        if st.predicted:
            line += f", predicted epochs {st.predicted}"
        foreign = self.decoder.stats.foreign
        if foreign:
            top = sorted(foreign.items(), key=lambda kv: -kv[1])[:3]
            line += "; foreign sources " + ", ".join(f"PGN {p} from 0x{a:02X} x{n}" for (p, a), n in top)
        return line

    def reload_line(self) -> str:
        """Re-read the configured guidance line (SIGHUP); returns its name."""
        line = load_line(self.config)
        self.guidance.set_line(line)
        return getattr(line, "name", "") if line is not None else "(none)"

    # ------------------------------------------------------------------ internals
    def _follow_address(self) -> None:
        a = self.claimer.address
        if a != self._address:
            self._address = a
            if a <= 0xFD:
                self.encoder.source_address = a
                self.decoder.own_address = a

    def _clock(self, t: float) -> None:
        last = self._t_newest
        if last is not None and (t < last - TIME_JUMP_BACK or t > last + TIME_JUMP_FORWARD):
            self.stats.time_jumps += 1
            self.fix_time.reset()
            if self._t_imu is not None:
                self._t_imu = t
            if self._t_gnss is not None:
                self._t_gnss = t
            self._err_window.clear()
            self._sched.restart()
            self._next_flush = -math.inf
            self._t_newest = t
        elif last is None or t > last:
            self._t_newest = t

    def _predicted(self, now: float) -> list[can.Message]:
        """The outputs due at `now` from the navigator's prediction while the IMU
        is late by more than half an interval (10 ms at least) and silent for at
        most silence.imu (module doc, "IMU silence")."""
        t_imu = self._t_imu
        if t_imu is None or self._silent:
            return []
        late = now - t_imu
        dt = self.navigator.dt_nom
        if late <= dt + max(0.5 * dt, 0.01) or late > self.config.silence.imu:
            return []
        sol = self.navigator.predict(now)
        if sol is None:
            return []
        self.stats.predicted += 1
        # while the IMU is silent the chances to send are the ticks and the other
        # sensors' frames, not IMU epochs: an output is taken up to half a tick early
        self._sched.follow_epoch_interval(max(self.navigator.dt_nom, TICK))
        return self._emit(sol, now)

    def _sample(self, s) -> list[can.Message]:
        if isinstance(s, ImuSample):
            self.stats.imu_epochs += 1
            self._t_imu = s.t
            self._silent = False
            sol = self.navigator.imu(s)
            self._sched.follow_epoch_interval(self.navigator.dt_nom)
            return self._emit(sol, s.t)
        if isinstance(s, GnssFix):
            self.stats.gnss_fixes += 1
            self._t_gnss = s.t
            if self.config.sensors.gnss.latency in ("offset", "auto"):
                s.t_meas = self.fix_time.t_meas(s.t, s.time_of_fix, s.date_days)
            self.navigator.gnss(s)
        elif isinstance(s, SpeedSample):
            self.navigator.speed(s)
        elif isinstance(s, GnssVelocity):
            self._t_gnss = s.t
            self.navigator.velocity(s)
        elif isinstance(s, MachineStatus):
            self.guidance.on_machine_status(s)
        elif isinstance(s, SlopeSample):
            pass    # SSI2 is decoded but not used by the navigator
        return []

    def _emit(self, sol: NavSolution, t: float) -> list[can.Message]:
        # an earlier epoch of this frame still unfinished: its frames come first. The
        # navigator's own deferred work (Navigator.settle) is not done here: the
        # position frame must not wait for it (it follows in finish())
        out = self._finish_rest() if self._rest is not None else []
        due = self._sched.due(t)
        self.last_solution = sol
        if sol.valid:
            self.stats.solutions_valid += 1
            self.last_valid_solution = sol
        # guidance runs when an output that carries it is due (its own rate), not on
        # every epoch; in finish(), after the first part is out
        guide = self.last_guidance is None or (due and not _GUIDANCE_OUTPUTS.isdisjoint(due))
        if due and not self.claimer.can_send:
            self.stats.suppressed_unclaimed += len(due)
            due = []
        first = [n for n in due if n in _FIRST_OUTPUTS]
        rest = [n for n in due if n not in _FIRST_OUTPUTS]
        if rest or guide:
            self._rest = (sol, t, rest, guide)
        if first:
            out += self._encode(first, sol, t)
        return out

    def _encode(self, names: list[str], sol: NavSolution, t: float) -> list[can.Message]:
        enc = self.encoder
        g = self.last_guidance
        out: list[can.Message] = []
        faults = self.faults(t) if "status" in names else StatusFault.NONE
        for name in names:
            out += enc.encode(name, sol, g, t, faults, self._steer_dest)
        for m in out:
            m.timestamp = t
        self.stats.sent += len(out)
        return out

