"""Saving a simulated run: samples and truth to .npz, sensor frames to a
candump -L log.

The .npz holds one array per quantity: `imu_t, imu_gyro, imu_accel`,
`gnss_t, gnss_t_meas, gnss_lat, gnss_lon, gnss_height, gnss_method,
gnss_num_sats, gnss_hdop, gnss_time_of_fix`, `speed_t, speed_speed,
speed_direction`, `truth_<field>` for every Truth field, `line` (lat_a,
lon_a, lat_b, lon_b, heading, swath_width, height), `outages` (t_start,
duration rows) and `config` (the ScenarioConfig as JSON text).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from canav.samples import FixMethod, GnssFix, ImuSample, SpeedKind, SpeedSample
from canav.sim.scenario import SimRun, Truth


def _jsonable(x):
    if dataclasses.is_dataclass(x):
        return {f.name: _jsonable(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return x


def save_npz(run: SimRun, path) -> None:
    imu = run.of_type(ImuSample)
    gnss = run.of_type(GnssFix)
    spd = run.of_type(SpeedSample)
    arrays = {
        "imu_t": np.array([s.t for s in imu]),
        "imu_gyro": np.array([s.gyro for s in imu]).reshape(-1, 3),
        "imu_accel": np.array([s.accel for s in imu]).reshape(-1, 3),
        "gnss_t": np.array([f.t for f in gnss]),
        "gnss_t_meas": np.array([f.t_meas for f in gnss]),
        "gnss_lat": np.array([f.lat for f in gnss]),
        "gnss_lon": np.array([f.lon for f in gnss]),
        "gnss_height": np.array([f.height for f in gnss]),
        "gnss_method": np.array([int(f.method) for f in gnss], dtype=np.int16),
        "gnss_num_sats": np.array([f.num_sats for f in gnss], dtype=np.int16),
        "gnss_hdop": np.array([f.hdop for f in gnss]),
        "gnss_time_of_fix": np.array([f.time_of_fix for f in gnss]),
        "gnss_date_days": np.array([f.date_days for f in gnss], dtype=np.int32),
        "speed_t": np.array([s.t for s in spd]),
        "speed_speed": np.array([s.speed for s in spd]),
        "speed_direction": np.array([s.direction for s in spd], dtype=np.int8),
        "line": np.array([run.line.lat_a, run.line.lon_a, run.line.lat_b, run.line.lon_b,
                          run.line.heading, run.line.swath_width, run.line.height]),
        "outages": np.array(run.outages, dtype=float).reshape(-1, 2),
        "pass_times": np.array(run.pass_times, dtype=float).reshape(-1, 2),
        "config": np.array(json.dumps(_jsonable(run.config))),
    }
    for f in dataclasses.fields(Truth):
        arrays["truth_" + f.name] = np.asarray(getattr(run.truth, f.name))
    np.savez_compressed(path, **arrays)


def load_samples(path) -> list:
    """The time-ordered samples of a saved run (what the navigator sees)."""
    z = np.load(path, allow_pickle=False)
    out: list = []
    out += [ImuSample(t=float(t), gyro=g.copy(), accel=a.copy())
            for t, g, a in zip(z["imu_t"], z["imu_gyro"], z["imu_accel"])]
    for i in range(len(z["gnss_t"])):
        out.append(GnssFix(t=float(z["gnss_t"][i]), lat=float(z["gnss_lat"][i]), lon=float(z["gnss_lon"][i]),
                           height=float(z["gnss_height"][i]), method=FixMethod(int(z["gnss_method"][i])),
                           num_sats=int(z["gnss_num_sats"][i]), hdop=float(z["gnss_hdop"][i]),
                           time_of_fix=float(z["gnss_time_of_fix"][i]),
                           date_days=int(z["gnss_date_days"][i]), t_meas=float(z["gnss_t_meas"][i])))
    out += [SpeedSample(t=float(t), speed=float(v), direction=int(d), kind=SpeedKind.WHEEL)
            for t, v, d in zip(z["speed_t"], z["speed_speed"], z["speed_direction"])]
    out.sort(key=lambda s: s.t)
    return out


def load_truth(path) -> Truth:
    z = np.load(path, allow_pickle=False)
    return Truth(**{f.name: z["truth_" + f.name] for f in dataclasses.fields(Truth)})


def format_candump(msg, channel: str = "can0") -> str:
    """One frame as a candump -L line: (timestamp) channel ID#DATA."""
    cid = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    return f"({msg.timestamp:.6f}) {channel} {cid}#{bytes(msg.data).hex().upper()}"


def write_candump(run: SimRun, path, channel: str = "can0", encoder=None, t_offset: float = 0.0) -> int:
    """Write the run's sensor frames (ARI + ACCS per IMU sample, 129025 +
    129029 fast packets per fix, 65096 per speed sample) through
    canav.bus.sensors_out.SensorEncoder; returns the number of frames.
    t_offset is added to every timestamp (e.g. a Unix epoch start)."""
    if encoder is None:
        from canav.bus.sensors_out import SensorEncoder
        encoder = SensorEncoder()
    n = 0
    with Path(path).open("w") as fh:
        for s in run.samples:
            for msg in encoder.encode(s):
                msg.timestamp = float(msg.timestamp) + t_offset
                fh.write(format_candump(msg, channel) + "\n")
                n += 1
    return n
