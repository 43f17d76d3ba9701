"""`canav run` on the real kernel SocketCAN stack (vcan0, inside User-Mode Linux).

Sensor frames of a simulated run are played onto vcan0 with can-utils'
canplayer, canav's output is captured with candump -L and decoded against the
simulator's truth. Behaviour only; UML is far too slow for timings."""

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np
import pytest
import yaml

from canav.bus import j1939 as J
from canav.bus.dbc import default_index
from canav.nav.earth import geodetic_difference_ned
from canav.nav.solution import NavFlag, NavState
from canav.service.config import load_config, name_of
from canav.demo import config_for_run, sensor_frames
from canav.service.replay import format_candump

CHANNEL = os.environ.get("CANAV_VCAN", "vcan0")

IDX = default_index()
ADDR = 0x90


@pytest.fixture(scope="module")
def sim():
    from canav.sim.scenario import scenario, simulate
    return simulate(scenario("short", duration=45.0, stationary_time=15.0))


def write_config(path: Path, run, **sections):
    cfg = config_for_run(run)
    d = {"bus": {"interface": "socketcan", "channel": CHANNEL},
         "sensors": {"imu": {"sources": [0x80]}, "gnss": {"sources": [0x1C]},
                     "speed": {"sources": [0xF0]}},
         "vehicle": {"imu": cfg.vehicle.imu, "antenna": cfg.vehicle.antenna},
         "guidance": {"line": cfg.guidance.line, "settings": {"swath_width": 6.0}},
         "bus_extra": None}
    d.pop("bus_extra")
    for k, v in sections.items():
        d.setdefault(k, {}).update(v)
    path.write_text(yaml.safe_dump(d))
    return path


class Daemon:
    def __init__(self, cfg: Path, tmp: Path, watchdog_usec: int | None = None):
        self.notify_path = str(tmp / "notify.sock")
        self.notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.notify.bind(self.notify_path)
        self.notify.settimeout(30.0)
        env = dict(os.environ, NOTIFY_SOCKET=self.notify_path)
        if watchdog_usec:
            env["WATCHDOG_USEC"] = str(watchdog_usec)
        self.err = open(tmp / "daemon.err", "w+")
        self.proc = subprocess.Popen([sys.executable, "-m", "canav.cli", "run", "--config", str(cfg)], env=env,
                                     stderr=self.err)
        self.messages = []
        self.wait_for(lambda m: "READY=1" in m)

    def wait_for(self, pred, timeout=60.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.notify.settimeout(max(0.1, end - time.monotonic()))
            try:
                m = self.notify.recv(65536).decode()
            except socket.timeout:
                break
            self.messages.append(m)
            if pred(m):
                return m
        raise AssertionError(f"not notified; got {self.messages[-5:]}; log: {self.log()[-2000:]}")

    def log(self):
        self.err.flush()
        self.err.seek(0)
        return self.err.read()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.notify.close()
        return self.proc.returncode


def candump(path: Path, filters: str = ""):
    """candump -L of vcan0; `filters` (",id:mask,...") are kernel filters: under the
    flood an unfiltered candump inside UML hits ENOBUFS and exits."""
    return subprocess.Popen(["candump", "-L", CHANNEL + filters], stdout=open(path, "w"),
                            stderr=subprocess.DEVNULL)


# the IMU's ARI and ACCS (source 0x80), 129025 and address claims (60928) from any source,
# any priority. The flood's random identifiers can carry a claim of canav's address with a
# lower NAME; canav then rightly moves to another address, so the test follows canav's own
# claims (those carrying its NAME) to know which source is canav at each moment
SCORE_FILTER = ",00F02A80:03FFFFFF,00F02D80:03FFFFFF,01F80100:03FFFF00,00EE0000:03FF0000"


def read_capture(path: Path):
    return list(can.CanutilsLogReader(str(path)))


def ours(frames, pgn, addr=ADDR):
    c = IDX.codec(pgn)
    return [(m.timestamp, c.decode(m.data, si=True)) for m in frames
            if J.pgn_of(m.arbitration_id) == pgn and J.source_of(m.arbitration_id) == addr]


def play(log: Path):
    return subprocess.run(["canplayer", "-I", str(log), f"{CHANNEL}=can0"], check=True, timeout=300)


def sim_log(run, path: Path, t_from=0.0, t_to=math.inf):
    frames = [m for m in sensor_frames(run) if t_from <= m.timestamp < t_to]
    path.write_text("".join(format_candump(m, "can0") + "\n" for m in frames))
    return frames


def test_end_to_end_against_truth_with_flood(sim, tmp_path):
    """canplayer -> vcan0 -> canav run -> vcan0 -> candump; a flood of unrelated and
    garbage frames at full rate for 5 s while navigating does not stop the output."""
    cfg = write_config(tmp_path / "canav.yaml", sim)
    log = tmp_path / "sensors.log"
    frames = sim_log(sim, log)
    cap = tmp_path / "capture.log"
    d = Daemon(cfg, tmp_path)
    dump = candump(cap, SCORE_FILTER)
    flood_on = flood_off = math.inf
    try:
        player = subprocess.Popen(["canplayer", "-I", str(log), f"{CHANNEL}=can0"])
        time.sleep(30.0)
        flood_on = time.time()
        flood = subprocess.Popen(["cangen", CHANNEL, "-g", "0", "-e", "-I", "r", "-L", "r", "-D", "r"],
                                 stderr=subprocess.DEVNULL)
        time.sleep(5.0)
        flood.send_signal(signal.SIGTERM)
        flood.wait(5)
        flood_off = time.time()
        player.wait(120)
        time.sleep(0.5)
    finally:
        rc = d.stop()
        dump.send_signal(signal.SIGTERM)
        dump.wait(5)
    assert rc == 0, d.log()
    capture = read_capture(cap)
    # each output is scored at the simulation time it stands for: that of the latest IMU
    # frame captured before it (found by its identifier and data) plus the capture time
    # elapsed since that frame. candump may drop frames under the flood (no counting), and
    # when it drops the epoch that caused an output, the elapsed time still maps the output
    # onto its own epoch instead of the one before (0.1 s = 30 cm at 3 m/s)
    sim_times, repeated = {}, set()
    for m in frames:
        if J.pgn_of(m.arbitration_id) in (J.PGN_ARI, J.PGN_ACCS):
            key = (m.arbitration_id, bytes(m.data))
            if key in sim_times:
                repeated.add(key)
            sim_times[key] = m.timestamp
    for key in repeated:              # only frames whose content is unique in the log
        del sim_times[key]
    # Accuracy is scored outside the flood and the 2 s after it: during the flood the
    # sensor simulator itself (canplayer, on the same CPU in UML) is starved and sends
    # its frames in late bursts, so their receive stamps are not the sensor's times; what
    # the flood must not do to canav is stop its output, checked below.
    c = IDX.codec(J.PGN_POSITION_RAPID)
    our_name = name_of(load_config(cfg).node)
    err, flood_t, addresses = [], [], [ADDR]
    t_cause = None
    for m in capture:
        aid = m.arbitration_id
        key = (aid, bytes(m.data))
        if J.pgn_of(aid) == J.PGN_ADDRESS_CLAIMED:
            if len(m.data) == 8 and int.from_bytes(m.data, "little") == our_name:
                if J.source_of(aid) != addresses[-1]:
                    addresses.append(J.source_of(aid))
            continue
        if J.pgn_of(aid) in (J.PGN_ARI, J.PGN_ACCS) and J.source_of(aid) == 0x80:
            ts = sim_times.get(key)           # None: not unique, do not score its output
            t_cause = None if ts is None else (ts, m.timestamp)
            continue
        if J.pgn_of(aid) != J.PGN_POSITION_RAPID or J.source_of(aid) != addresses[-1] or t_cause is None:
            continue
        v = c.decode(m.data, si=True)
        if v["Latitude"] is None:
            continue
        t_sim = t_cause[0] + (m.timestamp - t_cause[1])
        if t_sim > sim.truth.t[-1]:
            # after the last IMU frame canav predicts for up to silence.imu; the truth
            # ends with the input (Truth.at would hold its last point: a false error)
            continue
        if flood_on <= m.timestamp <= flood_off + 2.0:
            flood_t.append(t_sim)
            continue
        tr = sim.truth.at(t_sim)
        e = geodetic_difference_ned(v["Latitude"], v["Longitude"], 0.0, float(tr.lat), float(tr.lon), 0.0)
        err.append(math.hypot(e[0], e[1]))
    err = np.array(err)
    assert len(err) > 100, (addresses, d.log()[-3000:])
    assert np.percentile(err, 95) < 0.05
    # output during the flood (sim time ~30..35 s) continues
    during = [t for t in flood_t if 31.0 <= t <= 34.0]
    assert len(during) >= 5


def test_interface_down_up_recovers_and_flags_the_gap(sim, tmp_path):
    cfg = write_config(tmp_path / "canav.yaml", sim, service={"status_interval": 0.5},
                       outputs={"rates": {"status": 5.0}})
    log = tmp_path / "sensors.log"
    sim_log(sim, log, 0.0, 8.0)
    cap = tmp_path / "capture.log"
    d = Daemon(cfg, tmp_path)
    try:
        play(log)
        subprocess.run(["ip", "link", "set", CHANNEL, "down"], check=True)
        d.wait_for(lambda m: "down" in m and m.startswith("STATUS="), timeout=30)
        time.sleep(1.0)
        subprocess.run(["ip", "link", "set", CHANNEL, "up"], check=True)
        d.wait_for(lambda m: m.startswith("STATUS=") and "reconnects 1" in m, timeout=60)
        dump = candump(cap)
        time.sleep(1.5)                    # no sensors: silence is flagged
        dump.send_signal(signal.SIGTERM)
        dump.wait(5)
    finally:
        subprocess.run(["ip", "link", "set", CHANNEL, "up"])
        rc = d.stop()
    assert rc == 0, d.log()
    assert "back after" in d.log()
    st = ours(read_capture(cap), J.PGN_CANAV_STATUS)
    assert st, "no status frames after the reconnect"
    assert st[-1][1]["FaultBits"] & int(NavFlag.IMU_SILENT)
    assert st[-1][1]["NavState"] == int(NavState.INVALID)


def test_address_claim_against_a_contending_node(sim, tmp_path):
    """A second node claims canav's address with a lower NAME: canav moves to
    another address (arbitrary-address capable) and keeps sending from there."""
    cfg = write_config(tmp_path / "canav.yaml", sim)
    cap = tmp_path / "capture.log"
    dump = candump(cap)
    d = Daemon(cfg, tmp_path)
    try:
        d.wait_for(lambda m: "address 0x90 claimed" in m, timeout=30)
        with can.Bus(interface="socketcan", channel=CHANNEL) as bus:
            bus.send(can.Message(arbitration_id=J.make_id(J.PGN_ADDRESS_CLAIMED, ADDR, 6),
                                 data=(1).to_bytes(8, "little"), is_extended_id=True))
        moved = d.wait_for(lambda m: m.startswith("STATUS=") and "claimed" in m and "0x90" not in m, timeout=30)
    finally:
        rc = d.stop()
        dump.send_signal(signal.SIGTERM)
        dump.wait(5)
    assert rc == 0
    claims = [m for m in read_capture(cap) if J.pgn_of(m.arbitration_id) == J.PGN_ADDRESS_CLAIMED
              and int.from_bytes(m.data, "little") != 1]
    addrs = [J.source_of(m.arbitration_id) for m in claims]
    assert addrs[0] == ADDR and addrs[-1] != ADDR, (addrs, moved)


def test_watchdog_and_sigterm(sim, tmp_path):
    cfg = write_config(tmp_path / "canav.yaml", sim)
    d = Daemon(cfg, tmp_path, watchdog_usec=500_000)
    try:
        d.wait_for(lambda m: m == "WATCHDOG=1", timeout=10)
        d.wait_for(lambda m: m == "WATCHDOG=1", timeout=10)
        t0 = time.monotonic()
        d.proc.send_signal(signal.SIGTERM)
        d.proc.wait(5.0)
        elapsed = time.monotonic() - t0
    finally:
        rc = d.stop()
    assert rc == 0
    assert elapsed < 1.0, elapsed


def test_recording_replays_to_the_frames_sent_live(sim, tmp_path):
    """recording.enabled: every frame the daemon received is recorded from the first
    one, with the times it computed with; `canav replay` of the recording gives the
    frames the daemon sent on vcan0, byte for byte."""
    from canav.service.replay import replay
    rec = tmp_path / "bus.log"
    cfg = write_config(tmp_path / "canav.yaml", sim, recording={"enabled": True, "path": str(rec)})
    log = tmp_path / "sensors.log"
    frames = sim_log(sim, log)
    cap = tmp_path / "capture.log"
    d = Daemon(cfg, tmp_path)
    # canav's frames (source 0x90) and the IMU's ARI, to know where the input ended
    dump = candump(cap, ",00000090:000000FF,00F02A80:03FFFFFF")
    try:
        time.sleep(0.5)
        play(log)
        time.sleep(0.1)
    finally:
        rc = d.stop()
        dump.send_signal(signal.SIGTERM)
        dump.wait(5)
    assert rc == 0, d.log()
    recorded = list(can.CanutilsLogReader(str(rec)))
    sensors = [m for m in recorded if J.source_of(m.arbitration_id) in (0x80, 0x1C, 0xF0)]
    assert len(sensors) == len(frames)                        # every frame, from the first one
    assert [bytes(m.data) for m in sensors[:50]] == [bytes(m.data) for m in frames[:50]]
    out = tmp_path / "replayed.log"
    replay(rec, load_config(cfg), out, show_progress=False)
    skip = (J.PGN_ADDRESS_CLAIMED, J.PGN_REQUEST)

    def ours(msgs):
        return [(m.arbitration_id, bytes(m.data)) for m in msgs
                if J.source_of(m.arbitration_id) == ADDR and J.pgn_of(m.arbitration_id) not in skip]

    replayed = ours(can.CanutilsLogReader(str(out)))
    capture = read_capture(cap)
    if os.environ.get("CANAV_KEEP"):
        import shutil
        shutil.copytree(tmp_path, os.environ["CANAV_KEEP"], dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("*.sock"))   # to look at a failure
    live = ours(capture)
    assert len(replayed) > 2000
    for pgn in (J.PGN_RATE_OF_TURN, J.PGN_GNSS_POSITION, J.PGN_POSITION_RAPID, J.PGN_CANAV_STATUS):
        a = [x for x in live if J.pgn_of(x[0]) == pgn][:sum(1 for x in replayed if J.pgn_of(x[0]) == pgn)]
        b = [x for x in replayed if J.pgn_of(x[0]) == pgn]
        differ = sum(1 for x, y in zip(a, b) if x != y)
        assert len(a) == len(b) and differ == 0, f"PGN {pgn}: {differ} of {len(b)} frames differ"
    assert live[:len(replayed)] == replayed
    # what canav sent after that came after the last sensor frame (silence until SIGTERM)
    i_last_imu = max(i for i, m in enumerate(capture) if J.pgn_of(m.arbitration_id) == J.PGN_ARI)
    assert len(ours(capture[:i_last_imu + 1])) <= len(replayed)
