#!/usr/bin/env python3
"""Speed-up of `canav batch` over one worker, and the byte-for-byte check.

    python tools/bench_batch.py [--logs 50] [--duration 40] [--workers 1,N] [--dask] [--repeat 3]

Simulates --logs short field runs ('short' scenario, seeds 1..N, cut to
--duration s, 10 Hz IMU and RTK) as candump logs, then runs the batch with each
worker count (1 = in this process, no pool; by default 1 and N = the CPUs this
process may use) and, with --dask, on a local Dask
cluster of the largest worker count (processes on 127.0.0.1). Prints the wall
time, logs/s, frames/s and the speed-up over one worker, and checks that every
output log of every run equals `canav replay` of that log alone, byte for byte.
The figures depend on the machine and its load: the CPUs this process may use
are printed with them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from canav.post.batch import find_logs, output_path, run_batch  # noqa: E402
from canav.service.config import load_config  # noqa: E402
from canav.service.replay import replay  # noqa: E402
from canav.sim.runconfig import run_config_dict  # noqa: E402
from canav.sim.runfile import write_candump  # noqa: E402
from canav.sim.scenario import scenario, simulate  # noqa: E402


def _config(run) -> dict:
    return run_config_dict(run, channel="can0")


def _cpu(client=None) -> float:
    """CPU seconds (user + system) of this process and its reaped children, or
    of the Dask workers' processes."""
    import resource
    if client is not None:
        def own():
            import resource as r
            u = r.getrusage(r.RUSAGE_SELF)
            return u.ru_utime + u.ru_stime
        return float(sum(client.run(own).values()))
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--logs", type=int, default=50)
    ap.add_argument("--duration", type=float, default=40.0, help="s of each simulated log")
    ap.add_argument("--workers", default=None,
                    help="worker counts to time, e.g. 1,2,4 (1 = in this process; default 1 and the available CPUs)")
    ap.add_argument("--dask", action="store_true", help="also on a local Dask cluster")
    ap.add_argument("--keep", help="keep the logs and outputs in this directory")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds (the median is printed)")
    args = ap.parse_args(argv)
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    counts = [int(x) for x in args.workers.split(",")] if args.workers else sorted({1, max(cpus, 2)})
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="canav-bench-batch-"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cfg_written = False
    for seed in range(1, args.logs + 1):
        run = simulate(scenario("short", seed=seed, duration=args.duration))
        d = work / "logs" / f"machine{seed % 5}"
        d.mkdir(parents=True, exist_ok=True)
        write_candump(run, d / f"log{seed:03d}.log", t_offset=1.7e9 + 3600.0 * seed)
        if not cfg_written:
            (work / "canav.yaml").write_text(yaml.safe_dump(_config(run)))
            cfg_written = True
    cfg = work / "canav.yaml"
    logs = find_logs(str(work / "logs" / "**" / "*.log"))
    print(f"{len(logs)} simulated logs of {args.duration:g} s in {time.perf_counter() - t0:.1f} s; "
          f"{cpus} CPUs available to this process (os.sched_getaffinity; {os.cpu_count()} on the host)")
    # the reference: each log alone through canav replay
    ref = {}
    for p, name in logs:
        o = work / "single" / (name.replace("/", "_") + ".out.log")
        o.parent.mkdir(parents=True, exist_ok=True)
        replay(p, load_config(cfg), o, show_progress=False)
        ref[name] = o.read_bytes()
    engines = [(f"{w} worker{'s' if w > 1 else ''}" + (" (in process)" if w == 1 else " (process pool)"),
                dict(workers=w)) for w in counts]
    nworkers = {label: kw["workers"] for label, kw in engines}
    if args.dask:
        engines.append((f"Dask LocalCluster, {max(counts)} worker processes", "dask"))
        nworkers[engines[-1][0]] = max(counts)
    walls = {label: [] for label, _ in engines}
    cpus_used = {label: [] for label, _ in engines}
    same = {label: 0 for label, _ in engines}
    frames = 0
    load0 = os.getloadavg()[0]
    client = None

    def one(i, label, kw):
        nonlocal frames
        out = work / f"out-{i}"
        shutil.rmtree(out, ignore_errors=True)
        c0 = _cpu(client if kw == "dask" else None)
        if kw == "dask":
            res = run_batch(logs, cfg, out, scheduler=client, overview=False)
        else:
            res = run_batch(logs, cfg, out, overview=False, **kw)
        cpus_used[label].append(_cpu(client if kw == "dask" else None) - c0)
        if res.errors:
            print(f"{label}: errors {res.errors}")
        same[label] += sum(output_path(out, n, ".out.log").read_bytes() == ref[n] for _, n in logs)
        frames = sum(int(r["frames"]) for r in res.rows)
        walls[label].append(res.wall_seconds)

    # the engines interleaved, --repeat rounds (the host's load changes over minutes). The
    # local pool's rounds first, while this process has one thread (its workers are forked);
    # then the Dask cluster's (its client runs threads here), each after a one-worker round
    local = [(i, lab, kw) for i, (lab, kw) in enumerate(engines) if kw != "dask"]
    for rep in range(args.repeat):
        for i, label, kw in local:
            one(i, label, kw)
    if args.dask:
        from distributed import Client, LocalCluster
        cluster = LocalCluster(n_workers=max(counts), threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
        client.run(lambda: __import__("canav.post.batch"))     # workers warm, as on a standing cluster
        i_d = len(engines) - 1
        for rep in range(args.repeat):
            one(0, engines[0][0], engines[0][1])
            one(i_d, engines[i_d][0], "dask")
        client.close()
        cluster.close()
    print(f"load average (1 min) {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end; "
          f"median of the interleaved rounds")
    print(f"{'engine':40s} {'wall s':>8s} {'CPU s':>7s} {'logs/s':>8s} {'frames/s':>10s} {'speed-up':>9s}  "
          f"identical  (wall of each round)")
    base = float(np.median(walls[engines[0][0]]))
    for label, _ in engines:
        w = float(np.median(walls[label]))
        c = float(np.median(cpus_used[label]))
        print(f"{label:40s} {w:8.2f} {c:7.1f} {len(logs) / w:8.2f} {frames / w:10,.0f} {base / w:8.2f}x  "
              f"{same[label]}/{len(logs) * len(walls[label])}  ({', '.join(f'{x:.1f}' for x in walls[label])})")
    print("CPU s: user + system time of this process and its workers (the Dask workers' own) during the batch")
    for label, _ in engines[1:]:
        w = float(np.median(walls[label]))
        print(f"speed-up: {label}: median {w:.2f} s against 1 worker's {base:.2f} s = {base / w:.2f}x "
              f"on {cpus} available CPUs (at most {min(cpus, nworkers[label])}x)")
    if os.path.exists("/proc/sys/kernel/sched_autogroup_enabled") and \
            open("/proc/sys/kernel/sched_autogroup_enabled").read().strip() == "1":
        print("note: the kernel's autogroup scheduling is on: all the processes of this session share one "
              "session's CPU share; on a host busy with other sessions more workers get no more CPU")
    print(f"{frames:,} input frames in all")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
