"""The one pipeline end to end against simulator truth, and its fault handling."""

import math

import can
import numpy as np
import pytest

from canav.bus import j1939 as J
from canav.bus.dbc import default_index
from canav.nav.earth import geodetic_difference_ned
from canav.nav.solution import NavFlag, NavState
from canav.service.fix_time import FixTimeMapper
from canav.sim.runconfig import GNSS_SOURCE, IMU_SOURCE, SPEED_SOURCE
from canav.service.pipeline import Pipeline
from canav.service.replay import run_frames

IDX = default_index()


def decode(out, pgn):
    c = IDX.codec(pgn)
    return [(m.timestamp, c.decode(m.data, si=True)) for m in out if J.pgn_of(m.arbitration_id) == pgn]


def horizontal_errors(run, positions, t0):
    err = []
    for t, d in positions:
        if d["Latitude"] is None:
            continue
        tr = run.truth.at(t - t0)
        e = geodetic_difference_ned(d["Latitude"], d["Longitude"], 0.0, float(tr.lat), float(tr.lon), 0.0)
        err.append(math.hypot(e[0], e[1]))
    return np.array(err)


def test_end_to_end_position_against_truth(short_run, short_frames, run_config):
    # the service default latency: auto on a receiver whose latency floor is zero: on
    # this 40 s straight start (no turn) the latency state is not observable and its
    # estimate stays at its prior 0; the consider update's gain is that of a filter
    # knowing it, so the position is as good as with `latency: offset` (before, with
    # the Schmidt gain, p95 7.0 cm against 1.9 cm; docs/derivations/noise-latency-mount.md)
    pipe = Pipeline(run_config(sensors={"imu": {"sources": [IMU_SOURCE]}, "speed": {"sources": [SPEED_SOURCE]},
                                        "gnss": {"sources": [GNSS_SOURCE]}}))
    out = list(run_frames(pipe, short_frames))
    pos = decode(out, J.PGN_POSITION_RAPID)
    err = horizontal_errors(short_run, pos, 1.7e9)
    # driving starts after 20 s: a valid position for most of the 40 s after heading init
    assert len(err) > 150
    assert np.percentile(err, 95) < 0.05          # RTK-grade: 5 cm (navigation issue threshold)
    heading = decode(out, J.PGN_VESSEL_HEADING)
    herr = [abs((d["Heading"] - float(short_run.truth.at(t - 1.7e9).yaw) + math.pi) % (2 * math.pi) - math.pi)
            for t, d in heading if d["Heading"] is not None]
    assert len(herr) > 150 and np.degrees(np.percentile(herr, 95)) < 0.5
    assert sum(pipe.stats.decode_errors.values()) == 0


def test_claim_before_anything_else_and_rates(short_frames, run_config):
    pipe = Pipeline(run_config(outputs={"rates": {"position_rapid": 5.0, "attitude": 1.0}}))
    out = list(run_frames(pipe, short_frames[:4000]))
    first = out[:2]
    assert [J.pgn_of(m.arbitration_id) for m in first] == [J.PGN_REQUEST, J.PGN_ADDRESS_CLAIMED]
    t_claim = first[1].timestamp
    others = [m for m in out[2:] if J.pgn_of(m.arbitration_id) not in (J.PGN_ADDRESS_CLAIMED, J.PGN_REQUEST)]
    assert others and min(m.timestamp for m in others) >= t_claim + 0.25
    assert all(J.source_of(m.arbitration_id) == 0x90 for m in others)
    t = np.array([m.timestamp for m in others if J.pgn_of(m.arbitration_id) == J.PGN_POSITION_RAPID])
    # scheduled on sensor time: 5 Hz from 10 Hz IMU epochs
    assert np.median(np.diff(t)) == pytest.approx(0.2, abs=0.01)
    ta = np.array([m.timestamp for m in others if J.pgn_of(m.arbitration_id) == J.PGN_ATTITUDE])
    assert np.median(np.diff(ta)) == pytest.approx(1.0, abs=0.01)


def test_sensor_silence_flagged_within_bound_and_recovers(short_frames, run_config):
    cfg = run_config()
    pipe = Pipeline(cfg)
    t0 = 1.7e9
    gap = (t0 + 40.0, t0 + 45.0)
    frames = [m for m in short_frames if not gap[0] <= m.timestamp < gap[1]]
    states = []
    for m in run_frames(pipe, frames):
        if J.pgn_of(m.arbitration_id) == J.PGN_CANAV_STATUS:
            d = IDX.codec(J.PGN_CANAV_STATUS).decode(m.data, si=True)
            states.append((m.timestamp, d["NavState"], d["FaultBits"]))
    silent = [s for s in states if s[2] & int(NavFlag.IMU_SILENT)]
    assert silent, "silence not flagged"
    assert silent[0][0] - gap[0] <= cfg.silence.imu + 1.0 + 0.1     # within the limit + one status period
    assert all(s[1] == int(NavState.INVALID) for s in silent)
    after = [s for s in states if s[0] > gap[1] + 2.0]
    assert after and all(not s[2] & int(NavFlag.IMU_SILENT) for s in after)
    assert pipe.stats.silence_events == 1
    assert pipe.last_solution.valid


def test_malformed_frames_are_counted_and_skipped(short_frames, run_config):
    pipe = Pipeline(run_config())
    bad = [
        can.Message(timestamp=0, arbitration_id=J.make_id(J.PGN_ARI, 0x80, 3), data=b"\x01\x02", is_extended_id=True),
        can.Message(timestamp=0, arbitration_id=0x123, data=b"\x00" * 8, is_extended_id=False),
        can.Message(timestamp=0, arbitration_id=J.make_id(J.PGN_WHEEL_SPEED, 0xF0, 3), data=b"\x00",
                    is_extended_id=True),
    ]
    frames = []
    for i, m in enumerate(short_frames[:3000]):
        frames.append(m)
        if i % 10 == 0:
            b = bad[(i // 10) % 3]
            frames.append(can.Message(timestamp=m.timestamp, arbitration_id=b.arbitration_id, data=b.data,
                                      is_extended_id=b.is_extended_id))
    out = list(run_frames(pipe, frames))
    errs = pipe.stats.decode_errors
    assert errs["short_frame"] == 200 and errs["bad_frame"] == 100
    assert decode(out, J.PGN_POSITION_RAPID)


def test_time_jump_backwards_keeps_outputs_going(short_frames, run_config):
    pipe = Pipeline(run_config())
    cut = 4500
    jumped = short_frames[:cut] + [can.Message(timestamp=m.timestamp - 3600.0, arbitration_id=m.arbitration_id,
                                               data=m.data, is_extended_id=True) for m in short_frames[cut:]]
    out = list(run_frames(pipe, jumped))
    t_jump = short_frames[cut].timestamp - 3600.0
    later = [t for t, d in decode(out, J.PGN_POSITION_RAPID) if t > t_jump + 1.0]
    assert pipe.stats.time_jumps == 1
    assert len(later) > 20            # the rate schedule restarted on the new clock


def test_fix_time_mapper_running_minimum():
    m = FixTimeMapper(window=100.0, floor=0.02, max_latency=1.0)
    offset = 1000.0                   # receive clock = UTC + 1000 s
    lat = [0.05, 0.03, 0.08, 0.03, 0.06]
    got = []
    for i, l in enumerate(lat):
        tof = 50000.0 + i
        t_rx = 86400.0 * 20000 + tof + offset + l
        got.append(t_rx - m.t_meas(t_rx, tof, 20000))
    # latency relative to the smallest one seen so far, plus the floor
    assert got == pytest.approx([0.02, 0.02, 0.07, 0.02, 0.05])
    # a clock step forward restarts the estimate
    t_rx = 86400.0 * 20000 + 50010.0 + offset + 30.0
    assert t_rx - m.t_meas(t_rx, 50010.0, 20000) == pytest.approx(0.02)
    assert m.restarts == 1


def test_fix_time_mapper_small_clock_step_restarts_after_a_few_fixes():
    """A forward step of the receive clock smaller than max_latency (0.4 s: an NTP step)
    looks like latency; after step_count fixes in a row above `step` it restarts."""
    m = FixTimeMapper(window=60.0, floor=0.0, max_latency=1.0, step=0.25, step_count=5)
    seen = []
    for i in range(30):
        tof = 1000.0 + 0.1 * i
        t_rx = tof + 0.03 + (0.4 if i >= 10 else 0.0)
        seen.append(t_rx - m.t_meas(t_rx, tof, 20000))
    assert seen[:10] == pytest.approx([0.0] * 10, abs=1e-6)
    assert seen[10:14] == pytest.approx([0.4] * 4, abs=1e-6)   # taken for latency for 4 fixes
    assert seen[14:] == pytest.approx([0.0] * 16, abs=1e-6)    # then the clock step is known
    assert m.restarts == 1
    # a latency that only wanders (tens of ms) never restarts
    m2 = FixTimeMapper()
    for i in range(600):
        tof = 2000.0 + 0.1 * i
        m2.t_meas(tof + 0.02 + 0.06 * ((i * 7919) % 13) / 13, tof, 20000)
    assert m2.restarts == 0


def test_second_node_sending_as_the_imu_is_locked_out_and_reported(short_run, short_frames, run_config):
    """No IMU allow-list: the decoder locks onto the first IMU node (0x80). A
    second node (0x85) then sends ARI/ACCS with other values (the real IMU's
    frames of 15 s earlier, mid-way between the real epochs) interleaved with the real ones: the navigation stays
    as accurate as without it, the status line names the intruder and the
    status frame carries INPUT_ERRORS while it sends."""
    pipe = Pipeline(run_config(sensors={"imu": {"sources": None}, "speed": {"sources": [SPEED_SOURCE]},
                                        "gnss": {"sources": [GNSS_SOURCE]}}))
    imu_pgns = (J.PGN_ARI, J.PGN_ACCS)
    real = [m for m in short_frames if J.pgn_of(m.arbitration_id) in imu_pgns]
    old = {}
    frames = []
    n_rogue, t_rogue = 0, None
    for m in short_frames:
        frames.append(m)
        pgn = J.pgn_of(m.arbitration_id)
        if pgn in imu_pgns:
            old.setdefault(pgn, []).append(m.data)
            if m.timestamp > 1.7e9 + 10.0 and len(old[pgn]) > 150:
                frames.append(can.Message(timestamp=m.timestamp + 0.05, data=old[pgn][-150],
                                          arbitration_id=J.make_id(pgn, 0x85, 3), is_extended_id=True))
                n_rogue += 1
                t_rogue = t_rogue or m.timestamp
    assert real and n_rogue > 400
    frames.sort(key=lambda m: m.timestamp)
    out = list(run_frames(pipe, frames))
    err = horizontal_errors(short_run, decode(out, J.PGN_POSITION_RAPID), 1.7e9)
    assert len(err) > 150 and np.percentile(err, 95) < 0.05
    st = pipe.decoder.stats
    assert st.locked["imu"] == 0x80 and st.foreign_frames == n_rogue
    assert "from 0x85" in pipe.summary()
    status = [(t, d["FaultBits"]) for t, d in decode(out, J.PGN_CANAV_STATUS)]
    from canav.bus.outputs import StatusFault
    late = [b for t, b in status if t > t_rogue + 1.5]
    early = [b for t, b in status if t < t_rogue - 0.5]
    assert late and all(b & int(StatusFault.INPUT_ERRORS) for b in late)
    assert early and not any(b & int(StatusFault.INPUT_ERRORS) for b in early)


def test_split_epochs_give_the_same_frames_with_the_navigation_outputs_first(short_frames, run_config):
    """The daemon takes an epoch's frames in two parts (process(split=True), then
    finish()); replay takes them whole. Same frames, same order; and in every epoch
    the position frame comes before guidance's cross-track and the status."""
    cfg = run_config(outputs={"rates": {"position_rapid": 10.0, "cross_track": 10.0, "status": 10.0}})
    whole, parts = Pipeline(cfg), Pipeline(run_config(outputs={"rates": {
        "position_rapid": 10.0, "cross_track": 10.0, "status": 10.0}}))
    a, b = [], []
    firsts = 0
    for m in short_frames[:6000]:
        a += whole.process(m)
        first = parts.process(m, split=True)
        rest = parts.finish() if parts.unfinished else []
        assert not parts.unfinished
        pgns_first = [J.pgn_of(x.arbitration_id) for x in first]
        pgns_rest = [J.pgn_of(x.arbitration_id) for x in rest]
        assert J.PGN_POSITION_RAPID not in pgns_rest
        if J.PGN_POSITION_RAPID in pgns_first and J.PGN_CROSS_TRACK in pgns_rest:
            firsts += 1
        b += first + rest
    assert firsts > 100
    assert [(x.timestamp, x.arbitration_id, bytes(x.data)) for x in a] == \
        [(x.timestamp, x.arbitration_id, bytes(x.data)) for x in b]


def test_receive_clock_step_under_the_jump_limit_recovers(short_run, short_frames, run_config):
    """The host clock steps forwards by 0.4 s mid-run (an NTP step; under the 5 s that
    counts as a time jump): every receive time from then on is 0.4 s later, the sensors'
    own times are not. The fix-time mapping must not take the step for GNSS latency
    (then every fix was compared with the INS 0.4 s in the past: 1.2 m off, silently,
    until the step left its 60 s window). Back under 5 cm within 3 s."""
    import copy
    t_step, step = 1.7e9 + 40.0, 0.4
    frames = []
    for m in short_frames:
        m2 = copy.copy(m)
        if m.timestamp >= t_step:
            m2.timestamp = m.timestamp + step
        frames.append(m2)
    pipe = Pipeline(run_config(sensors={"imu": {"sources": [IMU_SOURCE]}, "speed": {"sources": [SPEED_SOURCE]},
                                        "gnss": {"sources": [GNSS_SOURCE]}}))
    out = list(run_frames(pipe, frames))
    c = IDX.codec(J.PGN_POSITION_RAPID)
    err = []
    for m in out:
        if J.pgn_of(m.arbitration_id) != J.PGN_POSITION_RAPID or m.timestamp < t_step + step + 3.0:
            continue
        d = c.decode(m.data, si=True)
        if d["Latitude"] is not None:
            tr = short_run.truth.at(m.timestamp - step - 1.7e9)
            e = geodetic_difference_ned(d["Latitude"], d["Longitude"], 0.0, float(tr.lat), float(tr.lon), 0.0)
            err.append(math.hypot(e[0], e[1]))
    assert len(err) > 100
    assert np.percentile(err, 95) < 0.05
    assert pipe.fix_time.restarts == 1
