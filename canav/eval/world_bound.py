"""What any filter could achieve in the mismatched world (canav.sim.world) of a seed:
the road's 15 s GNSS gaps and the tractor's heading std, beside issue 10's targets.

    python -m canav.eval.world_bound [--seeds 1-3]

The world's IMU carries, besides its white noise (3-10 x the datasheet), engine
vibration (canav.sim.vibration) that the sensor's 100 Hz anti-aliasing low-pass
barely attenuates at the 100 Hz output rate: the broadband part above 50 Hz folds
down to every frequency, 0 Hz included, and there it is indistinguishable from
white noise; an engine harmonic close to a multiple of the output rate shows as a
slow tone. Below the filter's bandwidth (~0.02-1 Hz) the output is therefore a
white noise of density

    N_lf^2 = N_white^2 + S_vib(f -> 0) / 2        (canav's one-sided convention N = sigma sqrt(dt))

per axis, measured here from the world's own vibration model at working engine
load (`world_noise`: Welch periodogram of a long simulated record at
constant speed, the mean over `band`). This is the density that integrates into
attitude and velocity: no filter can tell it from motion.

With it, the ideal observer of canav.eval.outage_bound (constant sensor errors
known exactly, NHC exact, GNSS with only its white part: strictly more than any
navigator has, so its figures are LOWER bounds) gives
* road: the 1-sigma along-track (pitch channel: gyro y and accelerometer x) and
  cross-track (heading channel: gyro z) error at the end of a 15 s gap at the
  profile's cruise speed, and from them the median of |e| of a 2-D Gaussian with
  those sigmas (Monte Carlo): the expected median over gaps of the end-of-gap
  error, which the largest error in a gap is at least;
* tractor: the steady-state heading sigma with GNSS at the seed's rate and the
  pass speed (heading channel at the outage start);
* tractor burst: 2 s of rejected fixes are, for a filter that rejects them, a
  2 s gap: the ideal observer's along/cross-track sigma at its end and the
  median |e|. This one is an estimate, not a bound: the control point's measured move
  (`canav evaluate-real`, 18 Dec 2026) is below this median on 8 of the 10 seeds. Not
  traced. One candidate is that the band mean counts a line (an aliased harmonic) as
  white power spread over 0.02-1 Hz. An estimator that used the outliers' ring
  geometry (0.5 m from the truth in a random direction) is outside the model too.
Derivation: docs/derivations/noise-latency-mount.md, "What the vibration allows".
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

DEG = math.pi / 180.0
ROAD_SPEED = 13.0         # m/s, the middle of the road profile's cruise speeds (10-16)
TRACTOR_SPEED = 2.75      # m/s, the middle of the field's pass speeds (2-3.5)
GAP = 15.0


def density_of(x: np.ndarray, fs: float, band=(0.02, 1.0), nperseg: int = 8192) -> np.ndarray:
    """Per-axis white-noise density [unit/sqrt(Hz)] (canav's N = sigma sqrt(dt),
    i.e. sqrt(one-sided PSD / 2)) of x (n, k) sampled at fs, from the Welch
    periodogram averaged over the frequency band."""
    from scipy.signal import welch
    x = np.asarray(x, float)
    if x.ndim == 1:
        x = x[:, None]
    f, S = welch(x, fs=fs, nperseg=min(nperseg, len(x)), axis=0, detrend="constant")
    sel = (f >= band[0]) & (f <= band[1])
    if not sel.any():
        raise ValueError(f"no periodogram bin in the band {band} Hz (record too short)")
    return np.sqrt(np.mean(S[sel], axis=0) / 2.0)


def vibration_record(vib_cfg, rate: float, speed: float, seconds: float, seed: int = 0,
                     tone_free: bool = False) -> np.ndarray:
    """(n, 6) vibration at the sensor output at constant speed (engine load settled);
    `tone_free`: the engine's harmonics left out, the broadband part as it is."""
    from canav.sim.vibration import VibrationModel
    vm = VibrationModel(vib_cfg, np.random.default_rng(seed))
    if tone_free:
        vm.tone_amp = np.zeros_like(vm.tone_amp)
    settle = 5.0 * vib_cfg.load_tau
    t = np.arange(int((seconds + settle) * rate)) / rate
    tt = np.array([0.0, t[-1] + 1.0])
    vv = np.array([speed, speed])
    y = np.concatenate([vm.at(t[i:i + 2000], tt, vv) for i in range(0, len(t), 2000)])
    return y[int(settle * rate):]


@dataclasses.dataclass
class WorldNoise:
    """Low-frequency densities of one world's IMU at a speed (per axis)."""

    seed: int
    speed: float
    gyro_white: float            # rad/s/sqrt(Hz)
    accel_white: float           # m/s^2/sqrt(Hz)
    gyro_vibration: np.ndarray   # (3,) low-frequency density of the vibration alone
    accel_vibration: np.ndarray

    @property
    def gyro(self) -> np.ndarray:
        return np.sqrt(self.gyro_white ** 2 + self.gyro_vibration ** 2)

    @property
    def accel(self) -> np.ndarray:
        return np.sqrt(self.accel_white ** 2 + self.accel_vibration ** 2)


def world_noise(seed: int, profile: str, speed: float, rate: float = 100.0, seconds: float = 600.0,
                tone_free: bool = False) -> WorldNoise:
    """The low-frequency noise of the world of `seed` (canav.sim.world) at `speed`;
    `tone_free`: without the engine's harmonics (what is left for an observer that
    knows every harmonic and subtracts it, as a tone canceller at its best does)."""
    from canav.sim.sensors import ImuConfig
    from canav.sim.world import draw_world, imu_config
    ic = imu_config(ImuConfig(), draw_world(seed, profile))
    y = vibration_record(ic.vibration, rate, speed, seconds, seed, tone_free)
    d = density_of(y, rate)
    return WorldNoise(seed, speed, ic.gyro_noise_density, ic.accel_noise_density, d[:3], d[3:])


def median_norm(sa: float, sc: float, n: int = 200_000) -> float:
    """Median of |e| for e ~ N(0, diag(sa^2, sc^2)) (Monte Carlo, fixed stream)."""
    rng = np.random.default_rng(12345)
    return float(np.median(np.hypot(sa * rng.standard_normal(n), sc * rng.standard_normal(n))))


def _gap_bound(wn: WorldNoise, gnss, speed: float, gap: float) -> tuple[float, float]:
    """The ideal observer's 1-sigma (along-track, cross-track) error at the end of a
    `gap` s GNSS gap at `speed`, with the world's low-frequency densities: the pitch
    channel (gyro y, accelerometer x/z) along, the heading channel (gyro z,
    accelerometer y) across."""
    from canav.eval.outage_bound import outage_bound
    from canav.sim.sensors import ImuConfig
    pitch = dataclasses.replace(ImuConfig(), gyro_noise_density=float(wn.gyro[1]),
                                accel_noise_density=float(max(wn.accel[0], wn.accel[2])))
    yaw = dataclasses.replace(ImuConfig(), gyro_noise_density=float(wn.gyro[2]),
                              accel_noise_density=float(wn.accel[1]))
    a = outage_bound((gap,), speed, None, 600.0, 0.001, pitch, gnss).along_track[gap]
    c = outage_bound((gap,), speed, None, 600.0, 0.001, yaw, gnss).cross_track[gap]
    return a, c


def road_bound(seed: int, speed: float = ROAD_SPEED, gap: float = GAP, gnss_rate: float = 4.0) -> dict:
    from canav.sim.sensors import GnssConfig
    wn = world_noise(seed, "road", speed)
    gnss = dataclasses.replace(GnssConfig(), rate=gnss_rate, white_std=0.005)
    a, c = _gap_bound(wn, gnss, speed, gap)
    return {"noise": wn, "along": a, "cross": c, "median": median_norm(a, c)}


def burst_bound(seed: int, speed: float = TRACTOR_SPEED, length: float = 2.0) -> dict:
    """The tractor coasting through `length` s of rejected fixes (issue 10's burst:
    every 0.5 m outlier rejected, so for a filter that rejects them the burst is a
    GNSS gap): the ideal observer's 1-sigma along- and cross-track error at its end
    and the median |e| (an estimate of the control point's move against the same
    run without the burst; not a bound: module doc)."""
    from canav.sim.sensors import GnssConfig
    from canav.sim.world import draw_world
    w = draw_world(seed, "field")
    wn = world_noise(seed, "field", speed)
    gnss = dataclasses.replace(GnssConfig(), rate=w.gnss_rate, white_std=w.gnss_white_std)
    a, c = _gap_bound(wn, gnss, speed, length)
    return {"noise": wn, "along": a, "cross": c, "median": median_norm(a, c), "gnss_rate": w.gnss_rate}


def tractor_bound(seed: int, speed: float = TRACTOR_SPEED, tone_free: bool = False) -> dict:
    from canav.eval.outage_bound import outage_bound
    from canav.sim.sensors import GnssConfig, ImuConfig
    from canav.sim.world import draw_world
    w = draw_world(seed, "field")
    wn = world_noise(seed, "field", speed, tone_free=tone_free)
    gnss = dataclasses.replace(GnssConfig(), rate=w.gnss_rate, white_std=w.gnss_white_std)
    yaw = dataclasses.replace(ImuConfig(), gyro_noise_density=float(wn.gyro[2]))
    b = outage_bound((1.0,), speed, None, 600.0, 0.001, yaw, gnss)
    return {"noise": wn, "heading": b.heading_start, "gnss_rate": w.gnss_rate}


def pass_speeds() -> tuple:
    """The tractor scenario's pass speeds [m/s], one per pass (its pass speeds
    cycled over its passes, as canav.sim.trajectory drives them)."""
    from canav.sim.scenario import scenario
    c = scenario("tractor", seed=1)
    return tuple(float(c.pass_speeds[i % len(c.pass_speeds)]) for i in range(c.passes))


def pooled_heading_bound(seeds, speeds=None) -> tuple[dict, float]:
    """The tractor's heading std over seeds as the evaluation pools it, for the
    ideal observer on the straights: per seed the steady-state heading sigma at
    each pass speed (tractor_bound, the harmonics left out: `tone_free`), its
    variance weighted by the time the pass takes (equal lengths: 1 / speed); the
    pooled value is the root of the seeds' mean variance. Returns ({seed: sigma},
    pooled) [rad]."""
    speeds = pass_speeds() if speeds is None else speeds
    w = [1.0 / v for v in speeds]
    per = {}
    for s in seeds:
        var = [tractor_bound(s, v, tone_free=True)["heading"] ** 2 for v in speeds]
        per[s] = math.sqrt(sum(a * b for a, b in zip(w, var)) / sum(w))
    return per, math.sqrt(sum(x * x for x in per.values()) / len(per))


def main(argv=None) -> int:
    from canav.eval.evaluate import parse_seeds
    ap = argparse.ArgumentParser(prog="python -m canav.eval.world_bound", description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-3")
    ap.add_argument("--pooled-heading", action="store_true",
                    help="only the tractor's heading std pooled over the seeds (pooled_heading_bound)")
    a = ap.parse_args(argv)
    try:
        seeds = parse_seeds(a.seeds)
    except ValueError as exc:
        print(f"world_bound: {exc}", file=sys.stderr)
        return 2
    if a.pooled_heading:
        per, pooled = pooled_heading_bound(seeds)
        print("tractor heading std of the ideal observer on the straights, the engine's harmonics left out,")
        print(f"pass speeds {pass_speeds()} m/s weighted by their time:")
        print("  per seed: " + " ".join(f"{s}:{v / DEG:.3f}" for s, v in per.items()) + " deg")
        print(f"  pooled over the seeds: {pooled / DEG:.3f} deg   (target <= 0.15 deg)")
        return 0
    print("lower bounds of the ideal observer (constant errors known, NHC exact, GNSS white part only)")
    print("with the world's low-frequency IMU noise (white + aliased vibration at working load)\n")
    for s in seeds:
        r = road_bound(s)
        wn = r["noise"]
        print(f"road seed {s} at {wn.speed:g} m/s: gyro x/y/z {np.round(wn.gyro / DEG, 3)} deg/s/sqrt(Hz) "
              f"(white {wn.gyro_white / DEG:.3f}), accel {np.round(wn.accel, 4)} m/s^2/sqrt(Hz)")
        print(f"  {GAP:g} s gap, 1 sigma: along-track {r['along']:.2f} m, cross-track {r['cross']:.2f} m; "
              f"median |e| at the gap's end {r['median']:.2f} m   (target: median of the largest <= 2 m)")
        t = tractor_bound(s)
        wn = t["noise"]
        print(f"tractor seed {s} at {wn.speed:g} m/s, GNSS {t['gnss_rate']:g} Hz: gyro z "
              f"{wn.gyro[2] / DEG:.3f} deg/s/sqrt(Hz): heading std >= {t['heading'] / DEG:.3f} deg   "
              f"(target <= 0.15 deg)")
        b = burst_bound(s)
        print(f"tractor seed {s}, 2 s of rejected fixes (the burst): 1 sigma along-track {100 * b['along']:.2f} cm, "
              f"cross-track {100 * b['cross']:.2f} cm; median |e| at its end {100 * b['median']:.2f} cm   "
              f"(target: the control point moves < 5 cm)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
