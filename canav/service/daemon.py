"""`canav run --config FILE`: the asyncio daemon around the one Pipeline.

* Any python-can interface of the configuration (socketcan on the tractor,
  virtual in tests). Frames are read through the bus's file descriptor on the
  event loop (loop.add_reader on bus.fileno(), draining with recv(0)) where the
  interface has one, else through can.Notifier; sensor time is the frames'
  receive timestamps (kernel timestamps on SocketCAN).
* Kernel CAN filters: only the PGNs (and sources, where configured) canav
  reads, plus frames using canav's own address (address conflicts), reach
  Python; a flood of unrelated traffic costs no Python time.
* systemd Type=notify: READY=1 when the bus is open, STATUS=... every
  service.status_interval, WATCHDOG=1 at half of WATCHDOG_USEC from the event
  loop's tick task (a stuck loop stops the pings), STOPPING=1 on exit.
  sd_notify is written here: one datagram to the AF_UNIX socket NOTIFY_SOCKET.
* SIGTERM/SIGINT: clean exit within a second. SIGHUP: reload the guidance line.
* Interface down/up, bus errors: the bus is closed and reopened with
  exponential backoff (bus.reconnect_min .. reconnect_max), flagged in STATUS
  and the log; the pipeline flags the gap itself (silence, time jump).
* Logs go to stderr; under journald (JOURNAL_STREAM set) with <N> priority
  prefixes, which journald turns into log levels.
* Optional recording of every received frame to a rotating candump -L log.
* Hosts the guidance control socket (canav.guidance.control.ControlServer).
"""

from __future__ import annotations

import asyncio
import errno
import logging
import os
import signal
import socket
import sys
import time
from pathlib import Path

import can

from canav.bus import j1939 as J
from canav.bus.candump import RotatingCandump, recorded_time
from canav.service.config import Config, ConfigError
from canav.service.pipeline import INPUT_PGNS, TICK, Pipeline
from canav.service.ticks import TickClock

log = logging.getLogger("canav")

TICK_LAG = 0.02         # s: between frames a tick runs this long after its time on the
                        # receive clock (a frame stamped just before may not be in the socket yet);
                        # pipeline.CLAIM_MARGIN lengthens the claim's contention window to cover it


# ---------------------------------------------------------------------------- systemd

def sd_notify(state: str, env: dict | None = None) -> bool:
    """Send one sd_notify datagram ("READY=1", "STATUS=...") to $NOTIFY_SOCKET.
    Returns False when not running under systemd (no socket) or on error."""
    path = (env if env is not None else os.environ).get("NOTIFY_SOCKET")
    if not path:
        return False
    if path.startswith("@"):
        path = "\0" + path[1:]          # abstract namespace
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.connect(path)
            s.sendall(state.encode("utf-8", "replace"))
        return True
    except OSError as exc:
        log.debug("sd_notify(%s) failed: %s", state, exc)
        return False


def watchdog_interval(env: dict | None = None) -> float | None:
    """Half of WATCHDOG_USEC in seconds when the watchdog is meant for us."""
    env = env if env is not None else os.environ
    usec = env.get("WATCHDOG_USEC")
    pid = env.get("WATCHDOG_PID")
    if not usec:
        return None
    if pid and pid.isdigit() and int(pid) != os.getpid():
        return None
    try:
        return max(0.01, int(usec) / 2e6)
    except ValueError:
        return None


class JournalFormatter(logging.Formatter):
    PRIO = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3, logging.CRITICAL: 2}

    def __init__(self, journal: bool) -> None:
        super().__init__("%(name)s: %(message)s" if journal else "%(asctime)s %(levelname)s %(name)s: %(message)s")
        self.journal = journal

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        if self.journal:
            prio = self.PRIO.get(record.levelno, 6)
            return "\n".join(f"<{prio}>{line}" for line in text.splitlines())
        return text


def setup_logging(level: str = "info") -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JournalFormatter(bool(os.environ.get("JOURNAL_STREAM"))))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(getattr(logging, level.upper(), logging.INFO))


# ---------------------------------------------------------------------------- helpers

def kernel_filters(config: Config, own_address: int) -> list[dict]:
    """python-can filters (applied by the kernel on SocketCAN) for canav's inputs."""
    s = config.sensors
    sources = {J.PGN_ARI: s.imu.sources, J.PGN_ACCS: s.imu.sources,
               J.PGN_POSITION_RAPID: s.gnss.sources, J.PGN_COG_SOG: s.gnss.sources,
               J.PGN_GNSS_POSITION: s.gnss.sources, J.PGN_GNSS_DOPS: s.gnss.sources,
               J.PGN_WHEEL_SPEED: s.speed.sources, J.PGN_GROUND_SPEED: s.speed.sources,
               J.PGN_GUIDANCE_MACHINE_STATUS: s.steering.sources}
    out = []
    for pgn in INPUT_PGNS:
        if J.is_pdu1(pgn):
            can_id, mask = (pgn & 0x3FF00) << 8, 0x3FF0000
        else:
            can_id, mask = pgn << 8, 0x3FFFF00
        srcs = sources.get(pgn)
        if srcs:
            out += [{"can_id": can_id | sa, "can_mask": mask | 0xFF, "extended": True} for sa in srcs]
        else:
            out.append({"can_id": can_id, "can_mask": mask, "extended": True})
    if own_address <= 0xFD:
        out.append({"can_id": own_address, "can_mask": 0xFF, "extended": True})
    return out


def socketcan_problem(channel: str, sys_root: str = "/") -> tuple[bool, str] | None:
    """What keeps SocketCAN interface `channel` from working: (fatal, message),
    or None when nothing is known to be wrong. Fatal means it cannot come by
    itself (the kernel has no CAN, or a virtual interface that nobody created
    while its module is not even loaded): the daemon exits instead of retrying
    forever. Not fatal: the interface is missing (adapter unplugged) or down."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError) as exc:
        if getattr(exc, "errno", None) in (errno.EAFNOSUPPORT, errno.EPROTONOSUPPORT) \
                or isinstance(exc, AttributeError):
            return True, ("this kernel has no SocketCAN (socket(AF_CAN, CAN_RAW): "
                          f"{getattr(exc, 'strerror', exc)}): load it with `modprobe can-raw` "
                          "(kernel CAN support, CONFIG_CAN); for a virtual bus also `modprobe vcan` and "
                          f"`ip link add dev {channel} type vcan && ip link set up {channel}`")
        return None
    net = Path(sys_root) / "sys/class/net" / channel
    if not net.exists():
        if channel.startswith("vcan") and not (Path(sys_root) / "sys/module/vcan").exists():
            return True, (f"no CAN interface {channel} and the vcan module is not loaded: "
                          f"`modprobe vcan && ip link add dev {channel} type vcan && ip link set up {channel}`")
        return False, (f"no CAN interface {channel} (adapter unplugged, or not created: "
                       f"`ip link add dev {channel} type vcan` for a virtual one); waiting for it")
    try:
        flags = int((net / "flags").read_text(), 16)
    except (OSError, ValueError):
        return None
    if not flags & 0x1:
        return False, (f"CAN interface {channel} is down: `ip link set {channel} up type can bitrate 250000` "
                       "(or systemd-networkd with 80-can0.network); waiting for it")
    return None


# ---------------------------------------------------------------------------- daemon

class Daemon:
    """One running canav service; `await run()` until `stop()` (or a signal)."""

    def __init__(self, config: Config, config_path: str | Path | None = None, env: dict | None = None,
                 install_signals: bool = True) -> None:
        self.config = config
        self.config_path = config_path
        self.env = env if env is not None else os.environ
        self.install_signals = install_signals
        self.pipeline = Pipeline(config)
        self.bus: can.BusABC | None = None
        self.bus_state = "closed"
        self.reconnects = 0
        self.bus_errors = 0
        self.send_errors = 0
        self.received = 0
        self.down_since: float | None = None
        self._notifier: can.Notifier | None = None
        self._fd: int | None = None
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._reconnect_task: asyncio.Task | None = None
        self._filters_for: int | None = None
        self.recorder: RotatingCandump | None = None
        self.control = None
        self.exit_status = 0
        self.clock = TickClock()
        self._rx: tuple[float, float] | None = None     # (timestamp, wall time read) of the last frame
        self._line_checked = False

    # ---- bus
    def _open_bus(self) -> None:
        b = self.config.bus
        kw = dict(interface=b.interface, channel=b.channel, receive_own_messages=b.receive_own_messages)
        if b.interface not in ("socketcan", "virtual"):
            kw["bitrate"] = b.bitrate
        if b.kernel_filters:
            kw["can_filters"] = kernel_filters(self.config, self.pipeline.address)
            self._filters_for = self.pipeline.address
        bus = can.Bus(**kw)
        self.bus = bus
        loop = self._loop
        try:
            fd = bus.fileno()
        except (NotImplementedError, AttributeError, OSError):
            fd = -1
        if isinstance(fd, int) and fd >= 0:
            self._fd = fd
            loop.add_reader(fd, self._readable)
        else:
            # the notifier's thread hands each frame to the loop: one thread runs the pipeline
            self._notifier = can.Notifier(bus, [lambda m: loop.call_soon_threadsafe(self._on_message, m)],
                                          timeout=0.1, loop=loop)
        self.bus_state = "up"
        log.info("bus open: %s %s (%s)", b.interface, b.channel, "fd on the event loop" if self._fd is not None
                 else "notifier thread")

    def _close_bus(self) -> None:
        if self._fd is not None and self._loop is not None:
            try:
                self._loop.remove_reader(self._fd)
            except (ValueError, OSError):
                pass
            self._fd = None
        if self._notifier is not None:
            self._notifier.stop(timeout=0.2)
            self._notifier = None
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except Exception as exc:        # noqa: BLE001 - a broken bus must not stop the daemon
                log.debug("bus shutdown: %s", exc)
            self.bus = None

    def _bus_lost(self, exc: Exception) -> None:
        if self.bus_state != "up":
            return
        self.bus_errors += 1
        self.bus_state = "down"
        self.down_since = time.time()
        log.warning("bus %s lost: %s; reconnecting", self.config.bus.channel, exc)
        sd_notify(f"STATUS=bus {self.config.bus.channel} down: {exc}", self.env)
        self._close_bus()
        if self._reconnect_task is None or self._reconnect_task.done():
            self._reconnect_task = self._loop.create_task(self._reconnect())

    async def _reconnect(self) -> None:
        b = self.config.bus
        delay = b.reconnect_min
        while not self._stop.is_set():
            await asyncio.sleep(delay)
            try:
                self._open_bus()
                if not self._probe_up():
                    raise can.CanOperationError(f"{b.channel} is not up")
            except (can.CanError, OSError, ValueError) as exc:
                self._close_bus()
                self.bus_state = "down"
                problem = socketcan_problem(b.channel) if b.interface == "socketcan" else None
                if problem is not None and problem[0]:
                    log.error("cannot run on %s: %s", b.channel, problem[1])
                    self.exit_status = 1
                    self._stop.set()
                    return
                why = problem[1] if problem is not None else exc
                log.info("reconnect to %s failed: %s (next in %.1f s)", b.channel, why, min(2 * delay, b.reconnect_max))
                delay = min(2 * delay, b.reconnect_max)
                continue
            self.reconnects += 1
            gap = time.time() - (self.down_since or time.time())
            log.warning("bus %s back after %.1f s (reconnect %d)", b.channel, gap, self.reconnects)
            self.down_since = None
            return

    def _probe_up(self) -> bool:
        """SocketCAN: the interface's operstate; other interfaces: True."""
        if self.config.bus.interface != "socketcan":
            return True
        try:
            flags = int(Path(f"/sys/class/net/{self.config.bus.channel}/flags").read_text(), 16)
        except (OSError, ValueError):
            return True
        return bool(flags & 0x1)            # IFF_UP

    def _readable(self) -> int:
        """Drain up to 256 received frames (let the loop breathe under a flood);
        returns how many were read."""
        bus = self.bus
        n = 0
        try:
            for _ in range(256):
                msg = bus.recv(0.0)
                if msg is None:
                    return n
                n += 1
                self._on_message(msg)
        except (can.CanError, OSError) as exc:
            self._bus_lost(exc)
        return n

    def _on_message(self, msg: can.Message) -> None:
        self.received += 1
        if msg.is_error_frame:
            self.bus_errors += 1
            return
        # the pipeline computes with the time the recording keeps (candump -L: microseconds),
        # so that `canav replay` of the recording gives the frames sent here, byte for byte
        msg.timestamp = recorded_time(msg.timestamp)
        self._rx = (msg.timestamp, time.time())
        if self.recorder is not None:
            self.recorder.write(msg)
        p = self.pipeline
        for tick in self.clock.due(msg.timestamp):   # the ticks before this frame first
            self._send(p.tick(tick))
        self._send(p.process(msg, split=True))   # the navigation outputs first,
        if p.unfinished:
            self._send(p.finish())               # then guidance and the slower outputs

    def _send(self, frames: list[can.Message]) -> None:
        if not frames:
            return
        bus = self.bus
        if bus is None or self.bus_state != "up":
            self.send_errors += len(frames)
            return
        for m in frames:
            try:
                bus.send(m, timeout=0.0)
            except (can.CanError, OSError) as exc:
                self.send_errors += 1
                code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
                if code in (errno.ENETDOWN, errno.ENODEV, errno.ENXIO):
                    self._bus_lost(exc)
                    return
        if self.config.bus.kernel_filters and self._filters_for != self.pipeline.address:
            self._filters_for = self.pipeline.address
            try:
                bus.set_filters(kernel_filters(self.config, self.pipeline.address))
            except (can.CanError, OSError) as exc:
                log.warning("cannot update CAN filters: %s", exc)

    # ---- status
    def status_text(self) -> str:
        bus = self.config.bus.channel
        s = f"bus {bus} {self.bus_state}"
        if self.reconnects:
            s += f" (reconnects {self.reconnects})"
        if self.down_since is not None:
            s += f", down for {time.time() - self.down_since:.0f} s"
        return f"{s}; {self.pipeline.summary()}"

    def _receive_clock(self) -> float:
        """Now on the frames' clock: the last frame's timestamp plus the wall time
        since it was read (kernel timestamps are wall time; an adapter's or a test's
        clock may not be), minus TICK_LAG (a frame stamped just before may not be
        in the socket yet). Before the first frame, the wall clock."""
        if self._rx is None:
            return time.time() - TICK_LAG
        t_frame, wall = self._rx
        return t_frame + (time.time() - wall) - TICK_LAG

    async def _ticker(self) -> None:
        """Between frames, the pipeline's ticks on the receive clock (TickClock: the ticks
        `canav replay` runs on the recording), the watchdog and STATUS. A tick runs once
        the socket is drained: every frame stamped before it is read first."""
        wd = watchdog_interval(self.env) if self.config.service.watchdog else None
        next_wd = 0.0
        next_status = 0.0
        while not self._stop.is_set():
            nxt = self.clock.next_tick()
            if nxt is not None and self._receive_clock() >= nxt:
                drained = True
                if self._fd is not None and self.bus is not None:
                    drained = False
                    for _ in range(16):
                        if self.bus is None or self._readable() < 256:
                            drained = True
                            break
                if drained:      # else the frames still queued run the ticks they pass
                    for tick in self.clock.due(recorded_time(self._receive_clock())):
                        self._send(self.pipeline.tick(tick))
            mono = time.monotonic()
            if wd is not None and mono >= next_wd:
                sd_notify("WATCHDOG=1", self.env)
                next_wd = mono + wd
            if mono >= next_status:
                self._check_line()
                sd_notify(f"STATUS={self.status_text()}", self.env)
                next_status = mono + self.config.service.status_interval
                if self.recorder is not None:
                    self.recorder.flush()
            nxt = self.clock.next_tick()
            wait = TICK if nxt is None else nxt - self._receive_clock()
            try:
                await asyncio.wait_for(self._stop.wait(), min(max(wait, 0.001), TICK))
            except asyncio.TimeoutError:
                pass

    def _check_line(self) -> None:
        """Once per line, on the first valid solution: warn when the line is kilometres away."""
        p = self.pipeline
        if self._line_checked or p.last_valid_solution is None:
            return
        self._line_checked = True
        from canav.service.linecheck import far_line_warning
        w = far_line_warning(p.guidance.line, p.last_valid_solution)
        if w:
            log.warning("%s", w)

    def reload(self) -> None:
        """SIGHUP: re-read the guidance line (from a re-read configuration file)."""
        try:
            if self.config_path is not None:
                from canav.service.config import load_config
                fresh = load_config(self.config_path)
                self.pipeline.config.guidance = fresh.guidance
                self.pipeline.config.base_dir = fresh.base_dir
            name = self.pipeline.reload_line()
            self._line_checked = False
            log.info("SIGHUP: guidance line reloaded: %s", name)
        except (ConfigError, OSError, ValueError) as exc:
            log.error("SIGHUP: reload failed, keeping the current line: %s", exc)

    def stop(self) -> None:
        if self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)

    async def run(self) -> int:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        if self.install_signals:
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._loop.add_signal_handler(sig, self._stop.set)
            self._loop.add_signal_handler(signal.SIGHUP, self.reload)
        if self.config.bus.interface == "socketcan":
            problem = socketcan_problem(self.config.bus.channel)
            if problem is not None and problem[0]:
                log.error("cannot run on %s: %s", self.config.bus.channel, problem[1])
                sd_notify(f"STATUS=cannot run: {problem[1]}", self.env)
                if self.install_signals:
                    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                        self._loop.remove_signal_handler(sig)
                return 1
        rec = self.config.recording
        if rec.enabled:
            self.recorder = RotatingCandump(rec.path, rec.max_bytes, rec.backups, self.config.bus.channel)
        try:
            self._open_bus()
        except (can.CanError, OSError, ValueError) as exc:
            problem = socketcan_problem(self.config.bus.channel) if self.config.bus.interface == "socketcan" else None
            log.error("cannot open %s %s: %s; retrying", self.config.bus.interface, self.config.bus.channel,
                      problem[1] if problem is not None else exc)
            self.bus_state = "down"
            self.down_since = time.time()
            self._reconnect_task = self._loop.create_task(self._reconnect())
        sock = self.config.guidance.control_socket
        if sock:
            from canav.guidance.control import ControlServer
            self.control = ControlServer(self.pipeline.guidance, sock)
            try:
                await self.control.start()
            except OSError as exc:
                log.error("guidance control socket %s: %s", sock, exc)
                self.control = None
        t0 = recorded_time(time.time())
        start = self.pipeline.start(t0)
        self.clock.start(t0)
        if self.recorder is not None:       # the claim's start: `canav replay` starts there too
            for m in start:
                m.timestamp = t0
                self.recorder.write(m)
        self._send(start)
        sd_notify("READY=1\nSTATUS=" + self.status_text(), self.env)
        log.info("canav running: %s", self.status_text())
        ticker = self._loop.create_task(self._ticker())
        await self._stop.wait()
        sd_notify("STOPPING=1", self.env)
        log.info("stopping: %s", self.status_text())
        ticker.cancel()
        if self._reconnect_task is not None:
            self._reconnect_task.cancel()
        await asyncio.gather(ticker, *( [self._reconnect_task] if self._reconnect_task else []),
                             return_exceptions=True)
        if self.control is not None:
            await self.control.close()
        self._close_bus()
        if self.recorder is not None:
            self.recorder.close()
        if self.install_signals:
            for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                self._loop.remove_signal_handler(sig)
        return self.exit_status


def main_run(config_path: str | Path) -> int:
    from canav.service.config import load_config
    try:
        config = load_config(config_path)
    except ConfigError as exc:
        setup_logging("info")
        log.error("configuration %s: %s", config_path, exc)
        return 2
    setup_logging(config.service.log_level)
    return asyncio.run(Daemon(config, config_path).run())
