"""`canav demo`: a simulated tractor field run through the daemon's pipeline.

(Here, not in canav/service/: the daemon's package does not import the simulator.)

Simulates a run (canav.sim), encodes its sensor frames as the IMU, the GNSS
receiver and the tractor ECU would send them (canav.bus.sensors_out), feeds
them through exactly the daemon's Pipeline and prints the alignment timeline,
the accuracy table against the simulator's truth (canav.eval, the paper's
Table 2 layout) and where the plots and logs were written.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from canav.nav.solution import NavState
from canav.progress import Progress
from canav.service.config import Config, config_from_dict
from canav.service.pipeline import Pipeline
from canav.service.replay import format_candump, run_frames
from canav.sim.runconfig import run_config_dict, sensor_frames  # noqa: F401 (sensor_frames: API)
from canav.userfiles import AtomicOutput, CliError, check_output_dir


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("demo", help="simulated field run through the daemon's pipeline",
                              description="Simulate a tractor field run, put its sensor frames through "
                                          "the daemon's pipeline and report accuracy against truth.")
    p.add_argument("--scenario", default="short",
                   help="simulated scenario (canav simulate --list; default: short)")
    p.add_argument("--seed", type=int, default=1,
                   help="random seed of the simulated sensor errors (default 1; same seed, same run)")
    p.add_argument("--out", default="out/demo", help="directory for the plots and logs (default out/demo)")
    p.add_argument("--no-plots", action="store_true", help="do not draw the plots (no matplotlib needed)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: when stderr is a terminal)")
    p.set_defaults(func=lambda a: demo(a.scenario, seed=a.seed, out_dir=a.out, plots=not a.no_plots,
                                       progress=a.progress))


def config_for_run(run, **sections) -> Config:
    """A configuration matching a simulated run (lever arms, field line, sources)."""
    d = run_config_dict(run, channel="canav-demo")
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
         print_fn=print, progress: bool | None = None) -> int:
    from canav.eval.evaluate import compare, summarise, track_from_solutions
    from canav.eval.report import table2
    from canav.sim.scenario import SCENARIOS, scenario, simulate

    wall0 = time.perf_counter()
    if name not in SCENARIOS:
        raise CliError(f"--scenario {name}: unknown scenario; known: {', '.join(SCENARIOS)} "
                       "(canav simulate --list)")
    out = check_output_dir(out_dir)     # before the work: a bad --out fails now, not after it
    sc = scenario(name, seed=seed)
    print_fn(f"canav demo: scenario {name!r} (seed {seed}): {sc.passes} passes of {sc.pass_length:g} m, "
             f"{sc.imu_rate:g} Hz IMU; other runs: --scenario (canav simulate --list)")
    run = simulate(sc)
    t_sim = time.perf_counter() - wall0
    frames = sensor_frames(run)
    cfg = config_for_run(run)
    pipe = Pipeline(cfg)
    sols, sent = [], []
    epochs = 0

    bar = Progress(len(frames), enabled=progress, label="pipeline")

    def frames_with_capture():
        nonlocal epochs
        for i, m in enumerate(frames):
            yield m
            if pipe.stats.imu_epochs != epochs:
                epochs = pipe.stats.imu_epochs
                sols.append(pipe.last_solution)
            if i % 2048 == 0:
                bar.update(i)

    t1 = time.perf_counter()
    for m in run_frames(pipe, frames_with_capture()):
        sent.append(m)
    bar.update(len(frames))
    bar.close()
    t_pipe = time.perf_counter() - t1
    with AtomicOutput(out / "sensors.log") as fh:
        fh.write("".join(format_candump(m, "can0") + "\n" for m in frames))
    with AtomicOutput(out / "canav-out.log") as fh:
        fh.write("".join(format_candump(m, "can0") + "\n" for m in sent))

    span = run.truth.t[-1] - run.truth.t[0]
    print_fn(f"simulated {span:.0f} s at {run.config.imu_rate:g} Hz IMU in {t_sim:.1f} s")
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
    print_fn(f"done: scenario {name!r}, seed {seed}, in {time.perf_counter() - wall0:.1f} s")
    return 0
