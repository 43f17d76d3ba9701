"""The daemon: sd_notify on a real socket, signals, silence, malformed frames."""

import asyncio
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import can
import pytest
import yaml

from canav.bus import j1939 as J
from canav.bus.dbc import default_index
from canav.nav.solution import NavFlag
from canav.service.daemon import Daemon, kernel_filters, sd_notify, watchdog_interval

IDX = default_index()


@pytest.fixture()
def notify_socket(tmp_path):
    path = str(tmp_path / "notify.sock")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(10.0)
    yield path, s
    s.close()


def recv_until(sock, predicate, limit=50):
    got = []
    for _ in range(limit):
        msg = sock.recv(65536).decode()
        got.append(msg)
        if predicate(msg):
            return got
    raise AssertionError(f"not received; got {got}")


def test_sd_notify_datagram_on_a_real_socket(notify_socket):
    path, s = notify_socket
    assert sd_notify("READY=1\nSTATUS=hello", {"NOTIFY_SOCKET": path})
    assert s.recv(100) == b"READY=1\nSTATUS=hello"
    assert not sd_notify("READY=1", {})
    assert watchdog_interval({"WATCHDOG_USEC": "4000000"}) == 2.0
    assert watchdog_interval({"WATCHDOG_USEC": "4000000", "WATCHDOG_PID": "1"}) is None


def test_kernel_filters_match_only_inputs():
    from canav.service.config import config_from_dict
    cfg = config_from_dict({"sensors": {"imu": {"sources": [0x80]}}})
    flt = kernel_filters(cfg, 0x90)

    def passes(can_id):
        return any((can_id & f["can_mask"]) == (f["can_id"] & f["can_mask"]) for f in flt)

    assert passes(J.make_id(J.PGN_ARI, 0x80, 3))
    assert not passes(J.make_id(J.PGN_ARI, 0x81, 3))           # IMU from another source
    assert passes(J.make_id(J.PGN_GNSS_POSITION, 0x33, 3))     # any GNSS source
    assert passes(J.make_id(J.PGN_REQUEST, 0x22, 6, 0x90))      # PDU1: any destination
    assert not passes(J.make_id(0xFEF1, 0x00, 6))              # cruise control: unrelated
    assert passes(J.make_id(0xFEF1, 0x90, 6))                  # someone using our address


def test_subprocess_ready_status_watchdog_sighup_sigterm(tmp_path, notify_socket):
    path, s = notify_socket
    cfg = tmp_path / "canav.yaml"
    cfg.write_text(yaml.safe_dump({
        "bus": {"interface": "virtual", "channel": "daemon-subprocess"},
        "guidance": {"line": {"type": "ab", "name": "first", "a": [52.0, 10.0], "b": [52.001, 10.0]}},
        "service": {"status_interval": 0.2}}).replace("guidance:", f"guidance:\n  control_socket: {tmp_path / 'g.sock'}"))
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="200000")
    proc = subprocess.Popen([sys.executable, "-m", "canav.cli", "run", "--config", str(cfg)], env=env,
                            stderr=subprocess.PIPE, text=True)
    try:
        got = recv_until(s, lambda m: "READY=1" in m)
        got += recv_until(s, lambda m: m == "WATCHDOG=1")
        got += recv_until(s, lambda m: m.startswith("STATUS=") and "address 0x90 claimed" in m)
        # the guidance control socket is hosted by the daemon
        from canav.guidance.control import send_command
        reply = send_command(tmp_path / "g.sock", {"cmd": "status"})
        assert reply["ok"] is True
        # SIGHUP: the line is re-read from the (changed) configuration file
        cfg.write_text(cfg.read_text().replace("name: first", "name: second"))
        proc.send_signal(signal.SIGHUP)
        time.sleep(0.5)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=1.0)          # behaviour: exits within a second
        assert time.monotonic() - t0 < 1.0
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 0, err
    assert "guidance line reloaded: second" in err
    rest = []
    s.settimeout(0.5)
    try:
        while True:
            rest.append(s.recv(65536).decode())
    except socket.timeout:
        pass
    assert "STOPPING=1" in rest


def test_bad_configuration_exits_with_the_key(tmp_path):
    cfg = tmp_path / "canav.yaml"
    cfg.write_text("bus: {interface: virtual, bitrate: fast}\n")
    r = subprocess.run([sys.executable, "-m", "canav.cli", "run", "--config", str(cfg)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "bus.bitrate" in r.stderr


class InProcess:
    """A Daemon on a virtual bus in a thread; a sensor bus and a listener bus."""

    def __init__(self, config):
        self.daemon = Daemon(config, install_signals=False, env={})
        self.thread = threading.Thread(target=lambda: asyncio.run(self.daemon.run()), daemon=True)
        ch = config.bus.channel
        self.sensors = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
        self.listener = can.Bus(interface="virtual", channel=ch)
        self.received = []

    def __enter__(self):
        self.thread.start()
        time.sleep(0.3)
        return self

    def drain(self):
        while (m := self.listener.recv(0.0)) is not None:
            self.received.append(m)

    def __exit__(self, *exc):
        self.daemon.stop()
        self.thread.join(2.0)
        self.sensors.shutdown()
        self.listener.shutdown()


def status_frames(msgs):
    c = IDX.codec(J.PGN_CANAV_STATUS)
    return [(m.timestamp, c.decode(m.data, si=True)) for m in msgs if J.pgn_of(m.arbitration_id) == J.PGN_CANAV_STATUS]


def test_in_process_silence_flagged_and_recovering_malformed_counted(short_run, short_frames, run_config):
    cfg = run_config(bus={"channel": "daemon-inproc"}, outputs={"rates": {"status": 10.0}})
    frames = short_frames
    t_first = frames[0].timestamp
    with InProcess(cfg) as d:
        base = time.time() - 25.0
        for m in frames:
            if m.timestamp - t_first >= 25.0:
                break
            d.sensors.send(can.Message(timestamp=base + m.timestamp - t_first, arbitration_id=m.arbitration_id,
                                       data=m.data, is_extended_id=True))
        # malformed: short ARI, standard id, unknown PGN
        now = time.time()
        for i in range(50):
            d.sensors.send(can.Message(timestamp=now, arbitration_id=J.make_id(J.PGN_ARI, 0x80, 3), data=b"\x00"))
            d.sensors.send(can.Message(timestamp=now, arbitration_id=0x7FF, data=b"", is_extended_id=False))
            d.sensors.send(can.Message(timestamp=now, arbitration_id=J.make_id(0xFF00, 0x33, 6), data=b"\x01" * 8))
        # wait until the daemon has worked through the backlog (frames sent faster than real time
        # carry past timestamps, so the backlog itself may show as late data)
        n = -1
        while d.daemon.pipeline.stats.frames != n:
            n = d.daemon.pipeline.stats.frames
            time.sleep(0.2)
        before = d.daemon.pipeline.stats.silence_events
        d.received.clear()
        d.drain()
        d.received.clear()
        time.sleep(1.5)                      # > silence.imu: flagged
        d.drain()
        silent_at = [t for t, s in status_frames(d.received) if s["FaultBits"] & int(NavFlag.IMU_SILENT)]
        assert silent_at, "silence not flagged"
        assert d.daemon.pipeline.silent
        # the sensors come back: the daemon recovers by itself
        base2 = time.time() - 25.0
        for m in frames:
            if m.timestamp - t_first < 25.0:
                continue
            if m.timestamp - t_first >= 27.0:
                break
            d.sensors.send(can.Message(timestamp=base2 + m.timestamp - t_first, arbitration_id=m.arbitration_id,
                                       data=m.data, is_extended_id=True))
        time.sleep(0.3)
        assert not d.daemon.pipeline.silent
        st = d.daemon.pipeline.stats
        assert st.decode_errors["short_frame"] == 50
        # the standard-id and unrelated frames were dropped by the CAN filters, before the pipeline
        assert st.decode_errors["bad_frame"] == 0
        assert 0xFF00 not in d.daemon.pipeline.decoder.stats.unknown
        assert st.silence_events - before <= 1 and st.silence_events >= 1   # one episode (maybe begun in the backlog)


def test_rotating_recording(tmp_path):
    from canav.service.daemon import RotatingCandump
    rec = RotatingCandump(tmp_path / "bus.log", max_bytes=400, backups=2, channel="can0")
    msgs = [can.Message(timestamp=1000.0 + i, arbitration_id=0x18FEF100 + i, data=bytes([i] * 8)) for i in range(30)]
    for m in msgs:
        rec.write(m)
    rec.close()
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["bus.log", "bus.log.1", "bus.log.2"]
    kept = []
    for name in ("bus.log.2", "bus.log.1", "bus.log"):
        kept += list(can.CanutilsLogReader(str(tmp_path / name)))
    # the newest frames are kept, in order, byte for byte
    assert [m.arbitration_id for m in kept] == [m.arbitration_id for m in msgs[-len(kept):]]
    assert all(bytes(a.data) == bytes(b.data) for a, b in zip(kept, msgs[-len(kept):]))
    assert all((tmp_path / n).stat().st_size <= 400 + 60 for n in files)
