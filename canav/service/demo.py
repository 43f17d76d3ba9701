"""`canav demo`: a simulated tractor field run through the daemon's pipeline.

Simulates a run (canav.sim), encodes its sensor frames as the IMU, the GNSS
receiver and the tractor ECU would send them (canav.bus.sensors_out), feeds
them through exactly the daemon's Pipeline and prints the alignment timeline,
the accuracy table against the simulator's truth (canav.eval, the paper's
Table 2 layout) and where the plots and logs were written.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import can

from canav.bus.sensors_out import SensorEncoder
from canav.nav.solution import NavState
from canav.service.config import Config, config_from_dict
from canav.service.pipeline import Pipeline
from canav.service.replay import format_candump, run_frames


def sensor_frames(run, t0: float = 0.0, encoder: SensorEncoder | None = None) -> list[can.Message]:
    """The run's samples as the sensors' CAN frames (timestamps + t0)."""
    enc = encoder or SensorEncoder()
    out = []
    for s in run.samples:
        for m in enc.encode(s):
            m.timestamp = float(m.timestamp) + t0
            out.append(m)
    return out


def config_for_run(run, **sections) -> Config:
    """A configuration matching a simulated run (lever arms, field line, sources)."""
    c = run.config
    ln = run.line
    d = {
        "bus": {"interface": "virtual", "channel": "canav-demo"},
        "sensors": {"imu": {"sources": [0x80]}, "gnss": {"sources": [0x1C]}, "speed": {"sources": [0xF0]}},
        "vehicle": {"imu": list(map(float, c.imu_lever)), "antenna": list(map(float, c.antenna_lever))},
        "guidance": {"line": {"type": "ab", "name": "field",
                              "a": [math.degrees(ln.lat_a), math.degrees(ln.lon_a), float(ln.height)],
                              "b": [math.degrees(ln.lat_b), math.degrees(ln.lon_b), float(ln.height)]},
                     "settings": {"swath_width": float(ln.swath_width)}},
    }
    for k, v in sections.items():
        d.setdefault(k, {}).update(v) if isinstance(v, dict) else d.__setitem__(k, v)
    return config_from_dict(d)


def timeline(sols) -> list[tuple[float, str]]:
    """(time, state) at every change of the navigator's state."""
    out, last = [], None
    for s in sols:
        if s.state != last:
            out.append((s.t, NavState(s.state).name))
            last = s.state
    return out


def demo(name: str = "short", seed: int = 1, out_dir: str | Path = "out/demo", plots: bool = True,
         print_fn=print) -> int:
    from canav.eval.evaluate import compare, summarise, track_from_solutions
    from canav.eval.report import table2
    from canav.sim.scenario import scenario, simulate

    wall0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = simulate(scenario(name, seed=seed))
    t_sim = time.perf_counter() - wall0
    frames = sensor_frames(run)
    cfg = config_for_run(run)
    pipe = Pipeline(cfg)
    sols, sent = [], []
    epochs = 0

    def frames_with_capture():
        nonlocal epochs
        for m in frames:
            yield m
            if pipe.stats.imu_epochs != epochs:
                epochs = pipe.stats.imu_epochs
                sols.append(pipe.last_solution)

    t1 = time.perf_counter()
    for m in run_frames(pipe, frames_with_capture()):
        sent.append(m)
    t_pipe = time.perf_counter() - t1
    with open(out / "sensors.log", "w") as fh:
        fh.writelines(format_candump(m, "can0") + "\n" for m in frames)
    with open(out / "canav-out.log", "w") as fh:
        fh.writelines(format_candump(m, "can0") + "\n" for m in sent)

    span = run.truth.t[-1] - run.truth.t[0]
    print_fn(f"canav demo: scenario {name!r} (seed {seed}), {span:.0f} s simulated at "
             f"{run.config.imu_rate:g} Hz IMU in {t_sim:.1f} s")
    print_fn(f"pipeline: {len(frames)} sensor frames -> {len(sent)} frames sent in {t_pipe:.1f} s "
             f"({len(frames) / t_pipe:,.0f} frames/s, {span / t_pipe:.0f} x real time); {pipe.summary()}")
    print_fn("\nalignment timeline (navigator state):")
    for t, state in timeline(sols):
        print_fn(f"  t = {t:7.2f} s  {state}")

    nav_cfg = cfg.nav_config
    track = track_from_solutions(run, sols, nav_cfg)
    errs = compare(run, track)
    errs.seed = seed
    summary = summarise([errs])
    print_fn("\n" + table2(summary))
    if plots:
        try:
            from canav.eval.plots import plot_errors, plot_trajectory
            plot_trajectory(errs, out / "trajectory.png")
            plot_errors(errs, out / "errors.png")
            print_fn(f"\nplots: {out / 'trajectory.png'}, {out / 'errors.png'}")
        except Exception as exc:        # noqa: BLE001 - plots are optional (matplotlib)
            print_fn(f"\nplots not written: {exc}")
    print_fn(f"logs: {out / 'sensors.log'} (sensor frames), {out / 'canav-out.log'} (canav's output)")
    print_fn(f"done in {time.perf_counter() - wall0:.1f} s")
    return 0
