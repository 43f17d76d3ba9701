"""Frames from unexpected source addresses at the CAN input (issue 6): an
allow-list per sensor in canav.bus.InputDecoder; frames from other sources are
skipped and reported in stats (per PGN and source); a second node transmitting
as the IMU cannot corrupt the real IMU's epochs. Frames are built by
canav.bus.sensors_out.SensorEncoder (the DBC codecs) with the impostor's source
address; expected values are the samples that went in.

Not repeated here (tests/bus/test_bus_inputs.py has them): one foreign ARI and
129025 frame counted, own-address frames, pairing of sources without an
allow-list."""

import math

import numpy as np

from canav.bus.inputs import InputConfig, InputDecoder
from canav.bus.sensors_out import SensorEncoder
from canav.samples import (FixMethod, GnssFix, GnssVelocity, ImuFlag, ImuSample, SlopeSample, SpeedKind,
                           SpeedSample)

IMU, GNSS, ECU, SLOPE = 0x80, 0x1C, 0xF0, 0x81
ALLOW = InputConfig(imu_sources=(IMU,), gnss_sources=(GNSS,), speed_sources=(ECU,), slope_sources=(SLOPE,))


def _imu(k, sign=1.0):
    return ImuSample(0.01 * k, np.array([0.01, -0.02, 0.03]) * sign * (1 + 0.01 * k),
                     np.array([0.1, -0.2, -9.8]) * sign)


def test_second_node_as_the_imu_is_skipped_and_reported():
    """A second node (0x85) sends ARI and ACCS interleaved with the real IMU's,
    with other values, a few ms apart (inside the pairing window): every real
    epoch decodes whole and unflagged with its own values, the impostor's frames
    are counted per PGN and source, and none of its values come out."""
    real, fake = SensorEncoder(imu_source=IMU), SensorEncoder(imu_source=0x85)
    dec = InputDecoder(ALLOW)
    got = []
    for k in range(50):
        s, f = _imu(k), _imu(k, sign=-1.0)
        ari, accs = real.imu(s)
        fari, faccs = fake.imu(ImuSample(s.t + 0.001, f.gyro, f.accel))
        for m in (ari, fari, faccs, accs):
            got += dec.feed(m)
        got += dec.flush(s.t + 0.002)
    assert len(got) == 50
    for k, r in enumerate(got):
        s = _imu(k)
        assert r.source == IMU and r.flags == ImuFlag.NONE
        np.testing.assert_allclose(r.gyro, s.gyro, atol=math.radians(1 / 128))
        np.testing.assert_allclose(r.accel, s.accel, atol=0.01)
    assert dec.stats.foreign == {(61482, 0x85): 50, (61485, 0x85): 50}
    assert dec.stats.summary()["foreign"] == {"61482/0x85": 50, "61485/0x85": 50}
    assert dec.stats.half_epochs == 0


def _two_imus(dec, n=20):
    real, fake = SensorEncoder(imu_source=IMU), SensorEncoder(imu_source=0x85)
    got = []
    for k in range(n):
        s, f = _imu(k), _imu(k, sign=-1.0)
        ari, accs = real.imu(s)
        fari, faccs = fake.imu(ImuSample(s.t + 0.001, f.gyro, f.accel))
        for m in (ari, fari, accs, faccs):
            got += dec.feed(m)
    return got


def test_second_imu_without_allow_list_is_locked_out_and_reported():
    """Without an allow-list the decoder locks the IMU onto the first node that
    sends it: the second node's ARI/ACCS never reach the navigator, and every
    one of its frames is counted as foreign under its address (the service puts
    that in its status line and the status frame's INPUT_ERRORS bit)."""
    dec = InputDecoder()
    got = _two_imus(dec)
    assert [r.source for r in got] == [IMU] * 20
    for k, r in enumerate(got):
        assert np.sign(r.accel[2]) == -1 and r.flags == ImuFlag.NONE
    assert dec.stats.locked == {"imu": IMU}
    assert dec.stats.foreign[(61482, 0x85)] == 20 and dec.stats.foreign[(61485, 0x85)] == 20
    assert dec.stats.summary()["foreign"] == {"61482/0x85": 20, "61485/0x85": 20}


def test_second_imu_without_lock_is_kept_apart_by_source():
    """With lock_sources off both nodes' epochs come out, each paired with its
    own halves and marked with its source address; no epoch mixes two nodes."""
    dec = InputDecoder(InputConfig(lock_sources=False))
    got = _two_imus(dec)
    by = {IMU: [r for r in got if r.source == IMU], 0x85: [r for r in got if r.source == 0x85]}
    assert len(by[IMU]) == 20 and len(by[0x85]) == 20
    for k in range(20):
        assert np.sign(by[IMU][k].accel[2]) == -1 and np.sign(by[0x85][k].accel[2]) == 1
        assert by[IMU][k].flags == ImuFlag.NONE and by[0x85][k].flags == ImuFlag.NONE


def test_each_speed_pgn_locks_on_its_own_source():
    """Wheel speed from the tractor ECU and radar speed from another node: each
    PGN locks onto its own sender; a third node repeating 65096 is foreign."""
    dec = InputDecoder()
    tecu, radar, rogue = SensorEncoder(speed_source=0x20), SensorEncoder(speed_source=0x21), SensorEncoder(speed_source=0x22)
    out = []
    for enc, smp in ((tecu, SpeedSample(1.0, 3.0, 1, SpeedKind.WHEEL)), (radar, SpeedSample(1.0, 3.1, 1, SpeedKind.GROUND)),
                     (rogue, SpeedSample(1.0, 9.0, 1, SpeedKind.WHEEL))):
        for m in enc.speed(smp):
            out += dec.feed(m)
    assert [(o.kind, o.source) for o in out] == [(SpeedKind.WHEEL, 0x20), (SpeedKind.GROUND, 0x21)]
    assert dec.stats.locked == {"wheel_speed": 0x20, "ground_speed": 0x21}
    assert dec.stats.foreign[(65096, 0x22)] == 1


def test_allow_list_per_sensor():
    """Each sensor's frames from its allowed source decode; the same frames from
    another sensor's address (or any other) are skipped and counted."""
    fix = GnssFix(1.0, 0.9, 0.1, 10.0, FixMethod.RTK_FIXED, 12, 0.8, 1.2, 100.0, 19000)
    cases = [
        (lambda e: e.gnss(fix, rapid=False), "gnss_source", GnssFix, 129029),
        (lambda e: e.velocity(GnssVelocity(1.0, 1.0, 3.0)), "gnss_source", GnssVelocity, 129026),
        (lambda e: e.speed(SpeedSample(1.0, 3.0, 1, SpeedKind.WHEEL)), "speed_source", SpeedSample, 65096),
        (lambda e: e.speed(SpeedSample(1.0, 3.0, 1, SpeedKind.GROUND)), "speed_source", SpeedSample, 65097),
        (lambda e: e.slope(SlopeSample(1.0, 0.05, -0.02)), "slope_source", SlopeSample, 61481),
    ]
    allowed = {"gnss_source": GNSS, "speed_source": ECU, "slope_source": SLOPE}
    for make, key, kind, pgn in cases:
        dec = InputDecoder(ALLOW)
        good = [s for m in make(SensorEncoder(**{key: allowed[key]})) for s in dec.feed(m)]
        assert len(good) == 1 and isinstance(good[0], kind) and good[0].source == allowed[key]
        for wrong in (IMU, 0x33):                        # another sensor's address, a stranger
            frames = make(SensorEncoder(**{key: wrong}))
            assert [s for m in frames for s in dec.feed(m)] == []
            assert dec.stats.foreign[(pgn, wrong)] == len(frames)
    # the IMU's own allow-list: ARI and ACCS from the GNSS receiver's address are foreign
    dec = InputDecoder(ALLOW)
    assert [s for m in SensorEncoder(imu_source=GNSS).imu(_imu(1)) for s in dec.feed(m)] == []
    assert dec.stats.foreign == {(61482, GNSS): 1, (61485, GNSS): 1}
    assert dec.flush(10.0) == []


def test_foreign_frames_do_not_disturb_the_gnss_stream():
    """A foreign 129029 fast-packet stream interleaved frame by frame with the
    real one: the real fixes decode exactly, the foreign frames are counted."""
    real, fake = SensorEncoder(gnss_source=GNSS), SensorEncoder(gnss_source=0x2B)
    dec = InputDecoder(InputConfig(gnss_sources=(GNSS,), gnss_rapid="never"))
    got, n_fake = [], 0
    for k in range(10):
        f = GnssFix(1.0 + 0.1 * k, 0.9, 0.1 + 1e-7 * k, 10.0, FixMethod.RTK_FIXED, 12, 0.8, 1.2, 100.0, 19000)
        g = GnssFix(f.t, -0.5, 2.0, 99.0, FixMethod.GNSS, 4, 9.0, 9.0, 100.0, 19000)
        a, b = real.gnss_position(f), fake.gnss_position(g)
        n_fake += len(b)
        for x, y in zip(a, b):
            got += dec.feed(x)
            got += dec.feed(y)
    assert len(got) == 10
    for k, r in enumerate(got):
        assert r.source == GNSS and r.method == FixMethod.RTK_FIXED
        assert abs(r.lon - (0.1 + 1e-7 * k)) < 1e-14
    assert dec.stats.foreign == {(129029, 0x2B): n_fake}
