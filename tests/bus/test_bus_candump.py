"""candump -L writing with python-can (canav.bus.candump): exact timestamps, direction
flags, read back by python-can's CanutilsLogReader; size rotation with backups."""

from __future__ import annotations

import can
import pytest

from canav.bus.candump import CandumpWriter, RotatingCandump, recorded_time


def msg(t, cid=0x18EEFF90, data=b"\x01\x02\x03", rx=True):
    return can.Message(timestamp=t, arbitration_id=cid, data=data, is_extended_id=True, is_rx=rx)


def test_lines_and_round_trip_keep_every_timestamp(tmp_path):
    f = tmp_path / "out.log"
    times = [1_700_000_000.123456, 1_700_000_000.2, 1_699_999_999.5, 5.000001]   # steps back twice
    w = CandumpWriter(f, channel="can1")
    for i, t in enumerate(times):
        w.on_message_received(msg(t, 0x0CF02A80 + i, bytes([i] * (i + 1)), rx=bool(i % 2)))
    w.on_message_received(can.Message(timestamp=6.0, arbitration_id=0x123, data=b"\xab", is_extended_id=False))
    w.stop()
    lines = f.read_text().splitlines()
    # can-utils' candump -L line and python-can's direction flag (T: sent, R: received)
    assert lines[0] == "(1700000000.123456) can1 0CF02A80#00 T"
    assert lines[1] == "(1700000000.200000) can1 0CF02A81#0101 R"
    assert lines[2] == "(1699999999.500000) can1 0CF02A82#020202 T"      # not raised to the previous time
    assert lines[3] == "(5.000001) can1 0CF02A83#03030303 R"
    assert lines[4] == "(6.000000) can1 123#AB R"
    back = list(can.CanutilsLogReader(str(f)))
    assert [m.timestamp for m in back[:4]] == [recorded_time(t) for t in times]
    assert [m.arbitration_id for m in back] == [0x0CF02A80, 0x0CF02A81, 0x0CF02A82, 0x0CF02A83, 0x123]
    assert [bytes(m.data) for m in back][:2] == [b"\x00", b"\x01\x01"]
    assert [m.is_rx for m in back[:2]] == [False, True]


def test_python_can_writer_alone_would_change_a_step_back(tmp_path):
    # why CandumpWriter exists: CanutilsLogWriter writes the previous time for a smaller one
    f = tmp_path / "plain.log"
    w = can.CanutilsLogWriter(str(f), channel="can0")
    w.on_message_received(msg(10.0))
    w.on_message_received(msg(9.5))
    w.stop()
    assert f.read_text().splitlines()[1].startswith("(10.000000)")


def test_recorded_time_is_what_the_reader_gives_back(tmp_path):
    # a kernel timestamp computed as seconds + microseconds * 1e-6 need not be the double the
    # log's text parses to; recorded_time is, and writing it again gives the same text
    for sec, usec in ((1_700_000_000, 123_457), (1_765_432_109, 999_999), (1_700_000_123, 1)):
        t = sec + usec * 1e-6
        r = recorded_time(t)
        assert f"{r:.6f}" == f"{sec}.{usec:06d}" == f"{t:.6f}"
        assert recorded_time(r) == r


def test_rotation_by_size_with_backups(tmp_path):
    f = tmp_path / "bus.log"
    f.write_text("(1.000000) can0 123#00\n")              # an earlier recording: appended to, not lost
    r = RotatingCandump(f, max_bytes=2000, backups=2, channel="can0")
    n = 0
    for k in range(200):                                 # ~40 bytes a line: about four rotations
        r.write(msg(100.0 + k, data=bytes(8)))
        n += 1
    r.close()
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["bus.log", "bus.log.1", "bus.log.2"]                  # two backups kept
    for name in ("bus.log.1", "bus.log.2"):            # rotated at the first line at or past 2000 bytes
        size = (tmp_path / name).stat().st_size
        assert 2000 <= size < 2000 + 60
    newest = [m.timestamp for m in can.CanutilsLogReader(str(f))]
    older = [m.timestamp for m in can.CanutilsLogReader(str(tmp_path / "bus.log.1"))]
    oldest = [m.timestamp for m in can.CanutilsLogReader(str(tmp_path / "bus.log.2"))]
    assert newest[-1] == 299.0 and older[-1] + 1 == newest[0] and oldest[-1] + 1 == older[0]


def test_first_file_continues_and_no_backups(tmp_path):
    f = tmp_path / "bus.log"
    f.write_text("(1.000000) can0 123#00\n")
    r = RotatingCandump(f, max_bytes=10**6, backups=0)
    r.write(msg(2.0))
    r.close()
    assert [m.timestamp for m in can.CanutilsLogReader(str(f))] == [1.0, 2.0]
    r = RotatingCandump(f, max_bytes=100, backups=0)
    for k in range(200):
        r.write(msg(10.0 + k))
    r.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bus.log"]
    with pytest.raises(ValueError):
        RotatingCandump(f, max_bytes=0, backups=1)


def test_the_direct_line_is_python_cans_line(tmp_path):
    """CandumpWriter writes the line of a 29-bit data frame itself: the same text as
    python-can's CanutilsLogWriter for every channel form, direction and length (and
    the other kinds of frame through python-can), on increasing timestamps where the
    parent changes none."""
    frames = []
    t = 1_700_000_000.0
    for i, chan in enumerate((None, 0, 3, "1", "vcan0", "can2")):
        for n in range(9):
            t += 0.0137 * (i + 1) + n * 1e-6
            frames.append(can.Message(timestamp=t, arbitration_id=(0x18EF0000 + 97 * n + i) & 0x1FFFFFFF,
                                      data=bytes(range(n)), is_extended_id=True, is_rx=bool(n % 2), channel=chan))
    t += 1.0
    frames += [can.Message(timestamp=t, arbitration_id=0x123, data=b"\x01", is_extended_id=False),
               can.Message(timestamp=t + 0.1, arbitration_id=0x18EEFF00, is_remote_frame=True, is_extended_id=True),
               can.Message(timestamp=t + 0.2, is_error_frame=True),
               can.Message(timestamp=t + 0.3, arbitration_id=0x0CF00400, data=bytes(12), is_fd=True, is_extended_id=True)]
    ours, ref = tmp_path / "ours.log", tmp_path / "ref.log"
    w, p = CandumpWriter(ours, channel="can7"), can.CanutilsLogWriter(str(ref), channel="can7")
    for m in frames:
        w.on_message_received(m)
        p.on_message_received(m)
    w.stop()
    p.stop()
    assert ours.read_text().splitlines() == ref.read_text().splitlines()
    assert len(ref.read_text().splitlines()) == len(frames)
