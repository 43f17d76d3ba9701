"""InputDecoder: pairing of IMU halves, flags, n/a, sources, bad frames, round trips."""

from __future__ import annotations

import math
import struct

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bus_helpers import frame
from canav.bus.errors import DecodeError
from canav.bus.inputs import InputConfig, InputDecoder, MachineStatus
from canav.bus.sensors_out import SensorEncoder
from canav.samples import FixMethod, GnssFix, GnssVelocity, ImuFlag, ImuSample, SlopeSample, SpeedKind, SpeedSample

# pitch/roll/yaw 0 deg/s (raw 32000), FOMs normal, reserved 11; latency n/a
ARI0 = struct.pack("<HHHBB", 32000, 32000, 32000, 0xC0, 0xFF)
# lateral 0, longitudinal 0 (raw 32000), vertical -9.8 (raw 31020)
ACCS0 = struct.pack("<HHHBB", 32000, 32000, 31020, 0xC0, 0xFF)
ARI_ID, ACCS_ID = 0x0CF02A80, 0x08F02D80


def test_pairing_either_order_and_later_time():
    dec = InputDecoder()
    assert dec.feed(frame(ACCS_ID, ACCS0, 1.000)) == []
    [s] = dec.feed(frame(ARI_ID, ARI0, 1.002))
    assert s.t == 1.002 and s.flags == ImuFlag.NONE
    np.testing.assert_allclose(s.accel, [0, 0, -9.8], atol=1e-12)


def test_missing_halves_are_flagged_not_invented():
    dec = InputDecoder(InputConfig(pair_window=0.005))
    dec.feed(frame(ARI_ID, ARI0, 1.000))
    [half] = dec.feed(frame(ARI_ID, ARI0, 1.010))          # second ARI: the first had no ACCS
    assert half.t == 1.000 and half.flags & ImuFlag.ACCEL_MISSING
    assert np.isnan(half.accel).all() and not np.isnan(half.gyro).any()
    # ACCS too late for the window: the pending ARI is emitted alone, ACCS waits
    [half] = dec.feed(frame(ACCS_ID, ACCS0, 1.020))
    assert half.t == 1.010 and half.flags & ImuFlag.ACCEL_MISSING
    assert dec.flush(1.022) == []                            # still within its window
    [half] = dec.flush(1.030)
    assert half.flags & ImuFlag.GYRO_MISSING and np.isnan(half.gyro).all()
    assert dec.stats.half_epochs == 3


def test_sources_are_paired_separately():
    dec = InputDecoder()
    assert dec.feed(frame(0x0CF02A80, ARI0, 1.0)) == []
    assert dec.feed(frame(0x08F02D81, ACCS0, 1.001)) == []  # other source: not a partner
    [s] = dec.feed(frame(0x08F02D80, ACCS0, 1.002))
    assert s.source == 0x80 and s.flags == ImuFlag.NONE


def test_figure_of_merit_and_na_flags():
    dec = InputDecoder()
    # ARI yaw FOM = 2 (error): bits 52-53 = 10 -> byte 6 = 0b11_10_00_00 = 0xE0; roll rate n/a 0xFFFF
    ari = struct.pack("<HHHBB", 32000, 0xFFFF, 32000, 0xE0, 0xFF)
    # ACCS lateral FOM = 1 (degraded): byte 6 = 0xC1
    accs = struct.pack("<HHHBB", 32000, 32000, 31020, 0xC1, 0xFF)
    dec.feed(frame(ARI_ID, ari, 0.0))
    [s] = dec.feed(frame(ACCS_ID, accs, 0.0))
    assert s.flags == ImuFlag.GYRO_ERROR | ImuFlag.ACCEL_DEGRADED
    assert math.isnan(s.gyro[0]) and s.gyro[1] == 0.0       # roll slot -> body x is NaN
    # FOM n/a (3) is no information: no flag
    ari = struct.pack("<HHHBB", 32000, 32000, 32000, 0xFF, 0xFF)
    dec.feed(frame(ARI_ID, ari, 1.0))
    [s] = dec.feed(frame(ACCS_ID, ACCS0, 1.0))
    assert s.flags == ImuFlag.NONE


def test_saturation_flag_at_field_edge():
    dec = InputDecoder()
    ari = struct.pack("<HHHBB", 64255, 0, 32000, 0xC0, 0xFF)      # +251.99 deg/s and -250 deg/s
    dec.feed(frame(ARI_ID, ari, 0.0))
    [s] = dec.feed(frame(ACCS_ID, ACCS0, 0.0))
    assert s.flags & ImuFlag.SATURATED
    assert s.gyro[0] == pytest.approx(math.radians(-250.0)) and s.gyro[1] == pytest.approx(math.radians(251.9921875))


def test_foreign_and_own_sources_are_counted_and_skipped():
    dec = InputDecoder(InputConfig(imu_sources=(0x80,), gnss_sources=(0x1C,)), own_address=0x2A)
    assert dec.feed(frame(0x0CF02A55, ARI0, 0.0)) == []
    assert dec.feed(frame(0x09F80133, struct.pack("<ii", 1, 2), 0.0)) == []
    assert dec.feed(frame(0x09F8012A, struct.pack("<ii", 1, 2), 0.0)) == []
    assert dec.stats.foreign == {(61482, 0x55): 1, (129025, 0x33): 1}
    assert dec.stats.own == 1


def test_bad_frames_raise_decode_error_and_are_counted():
    dec = InputDecoder()
    with pytest.raises(DecodeError) as e:
        dec.feed(frame(ARI_ID, ARI0[:5], 0.0))
    assert e.value.kind == "short_frame" and e.value.pgn == 61482 and e.value.source == 0x80
    with pytest.raises(DecodeError) as e:
        dec.feed(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
    assert e.value.kind == "bad_frame"
    with pytest.raises(DecodeError):
        dec.feed(can.Message(arbitration_id=ARI_ID, is_extended_id=True, is_remote_frame=True, dlc=8))
    with pytest.raises(DecodeError) as e:
        dec.feed(frame(0x09F8011C, b"\x01\x02\x03", 0.0))
    assert e.value.kind == "short_frame"
    assert dec.stats.errors == {"short_frame": 2, "bad_frame": 2}
    # unknown PGN: counted and skipped, or raised in strict mode
    assert dec.feed(frame(0x18FEF100, bytes(8), 0.0)) == []
    assert dec.stats.unknown[65265] == 1
    with pytest.raises(DecodeError) as e:
        InputDecoder(InputConfig(strict=True)).feed(frame(0x18FEF100, bytes(8), 0.0))
    assert e.value.kind == "unknown_pgn"


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([0x0CF02A00, 0x08F02D00, 0x09F80100, 0x09F80200, 0x0DF80500, 0x19FA0300, 0x0CFE4800,
                        0x0CFE4900, 0x0CF02900, 0x1CEC0000 | 0xFF00, 0x1CEB0000 | 0xFF00, 0x18FEF100])
       | st.integers(0, (1 << 29) - 1),
       st.integers(0, 255), st.binary(max_size=8), st.floats(0, 1e6))
def test_garbage_never_crashes(base, sa, data, t):
    dec = InputDecoder(InputConfig(machine_status=True))
    for k in range(3):
        try:
            out = dec.feed(frame((base & ~0xFF) | sa, data, t + k * 1e-3))
        except DecodeError:
            continue
        for s in out:
            assert isinstance(s, (ImuSample, GnssFix, GnssVelocity, SpeedSample, SlopeSample, MachineStatus))
            if isinstance(s, ImuSample):
                # a decoded IMU value is finite or NaN-with-a-flag, never silently wrong
                bad = ~np.isfinite(np.concatenate([s.gyro, s.accel]))
                assert not bad.any() or s.flags & (ImuFlag.GYRO_ERROR | ImuFlag.ACCEL_ERROR
                                                   | ImuFlag.GYRO_MISSING | ImuFlag.ACCEL_MISSING)
            if isinstance(s, GnssFix):
                assert abs(s.lat) <= math.pi / 2 and abs(s.lon) <= math.pi
    for s in dec.flush(t + 10):
        assert isinstance(s, ImuSample) and s.flags & (ImuFlag.GYRO_MISSING | ImuFlag.ACCEL_MISSING)


def test_config_validation_names_the_key():
    with pytest.raises(ValueError, match="gyro_axes"):
        InputConfig(gyro_axes=("roll", "roll", "yaw"))
    with pytest.raises(ValueError, match="accel_axes"):
        InputConfig(accel_axes=("x", "lateral", "vertical"))
    with pytest.raises(ValueError, match="imu_sources"):
        InputConfig(imu_sources=(300,))
    with pytest.raises(ValueError, match="bogus"):
        InputConfig.from_dict({"bogus": 1})
    c = InputConfig.from_dict({"gyro_axes": ["-pitch", "roll", "yaw"], "imu_sources": [0x80]})
    assert c.gyro_map[0] == ("PitchRate", -1.0) and c.imu_sources == (0x80,)


def test_gnss_rapid_modes():
    enc = SensorEncoder()
    fix = GnssFix(1.0, 0.9, 0.1, 10.0, FixMethod.RTK_FIXED, 12, 0.8, 1.2, 100.0, 19000)
    # auto: 129025 used only while no 129029 from that source
    dec = InputDecoder()
    first = [s for m in enc.position_rapid(fix) for s in dec.feed(m)]
    assert len(first) == 1 and first[0].method is None and first[0].height is None
    full = [s for m in enc.gnss_position(fix) for s in dec.feed(m)]
    assert len(full) == 1 and full[0].method is FixMethod.RTK_FIXED
    later = GnssFix(1.1, 0.9, 0.1)
    assert [s for m in enc.position_rapid(later) for s in dec.feed(m)] == []
    assert dec.stats.rapid_suppressed == 1
    later = GnssFix(3.5, 0.9, 0.1)                                # 129029 silent for > 2 s
    assert len([s for m in enc.position_rapid(later) for s in dec.feed(m)]) == 1
    # always: rapid fixes carry the last full fix's method
    dec = InputDecoder(InputConfig(gnss_rapid="always"))
    for m in enc.gnss_position(fix):
        dec.feed(m)
    [r] = [s for m in enc.position_rapid(GnssFix(1.1, 0.9, 0.1)) for s in dec.feed(m)]
    assert r.method is FixMethod.RTK_FIXED and r.num_sats == 12
    dec = InputDecoder(InputConfig(gnss_rapid="never"))
    assert [s for m in enc.position_rapid(fix) for s in dec.feed(m)] == []


# ---------------------------------------------------------------- round trips through the encoder
_f = st.floats(-3.0, 3.0)


@settings(max_examples=100, deadline=None)
@given(st.tuples(_f, _f, _f), st.tuples(st.floats(-300, 300), st.floats(-300, 300), st.floats(-300, 300)),
       st.sampled_from([("+roll", "+pitch", "+yaw"), ("-pitch", "+roll", "-yaw"), ("yaw", "-roll", "pitch")]))
def test_imu_round_trip_within_quantisation(gyro, accel, axes):
    cfg = InputConfig(gyro_axes=axes, accel_axes=("-lateral", "vertical", "longitudinal"))
    s = ImuSample(2.0, np.array(gyro), np.array(accel), latency=0.0125)
    dec = InputDecoder(cfg)
    out = [o for m in SensorEncoder(config=cfg).imu(s) for o in dec.feed(m)]
    [r] = out
    np.testing.assert_allclose(r.gyro, s.gyro, atol=math.radians(1 / 128) / 2 + 1e-12)   # half a bit
    np.testing.assert_allclose(r.accel, s.accel, atol=0.005 + 1e-9)
    assert r.latency == pytest.approx(0.0125)


@settings(max_examples=100, deadline=None)
@given(st.floats(-math.pi / 2, math.pi / 2), st.floats(-math.pi, math.pi), st.floats(-500, 5000),
       st.sampled_from(list(FixMethod)[1:]), st.integers(0, 60), st.floats(0, 50), st.floats(0, 86400))
def test_gnss_round_trip(lat, lon, h, method, sats, hdop, tod):
    f = GnssFix(5.0, lat, lon, h, method, sats, hdop, hdop + 0.5, tod, 20100)
    dec = InputDecoder(InputConfig(gnss_rapid="never"))
    [r] = [o for m in SensorEncoder().gnss(f) for o in dec.feed(m)]
    assert r.lat == pytest.approx(lat, abs=1e-15) and r.lon == pytest.approx(lon, abs=1e-15)
    assert r.height == pytest.approx(h, abs=5e-7)
    assert (r.method, r.num_sats, r.date_days) == (method, sats, 20100)
    assert r.hdop == pytest.approx(hdop, abs=0.005 + 1e-9)
    assert r.time_of_fix == pytest.approx(tod, abs=5e-5 + 1e-9)


@given(st.floats(0, 64), st.sampled_from([-1, 0, 1]), st.sampled_from(list(SpeedKind)))
def test_speed_round_trip(v, d, kind):
    [r] = [o for m in SensorEncoder().speed(SpeedSample(1.0, v, d, kind)) for o in InputDecoder().feed(m)]
    assert r.speed == pytest.approx(v, abs=0.0005 + 1e-9) and r.direction == d and r.kind == kind


@given(st.floats(0, 2 * math.pi - 1e-3), st.floats(0, 600), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5))
def test_velocity_and_slope_round_trip(cog, sog, pitch, roll):
    [r] = [o for m in SensorEncoder().velocity(GnssVelocity(1.0, cog, sog)) for o in InputDecoder().feed(m)]
    assert r.cog == pytest.approx(cog, abs=5e-5 + 1e-12) and r.sog == pytest.approx(sog, abs=0.005 + 1e-9)
    [r] = [o for m in SensorEncoder().slope(SlopeSample(1.0, pitch, roll)) for o in InputDecoder().feed(m)]
    assert r.pitch == pytest.approx(pitch, abs=math.radians(1 / 32768)) and r.roll == pytest.approx(roll, abs=1e-6)


def test_imu_na_round_trip():
    s = ImuSample(1.0, np.array([np.nan, 0.1, 0.2]), np.array([0.0, np.nan, -9.8]), flags=ImuFlag.GYRO_DEGRADED)
    dec = InputDecoder()
    [r] = [o for m in SensorEncoder().imu(s) for o in dec.feed(m)]
    assert math.isnan(r.gyro[0]) and math.isnan(r.accel[1])
    assert r.flags == ImuFlag.GYRO_DEGRADED | ImuFlag.GYRO_ERROR | ImuFlag.ACCEL_ERROR


def test_sensor_gnss_frames_give_one_fix_per_fix_in_auto_mode():
    enc, dec = SensorEncoder(), InputDecoder()
    fixes = [GnssFix(0.1 * k, 0.9, 0.1 + 1e-7 * k, 5.0, FixMethod.RTK_FIXED, 10, 0.9, 1.5, 10.0 + 0.1 * k, 20000)
             for k in range(20)]
    out = [s for f in fixes for m in enc.gnss(f) for s in dec.feed(m)]
    assert len(out) == 20 and all(s.method is FixMethod.RTK_FIXED for s in out)
