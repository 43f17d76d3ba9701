"""Kinematic bicycle model of a tractor, stepped by a curvature command.

State: control point (centre of the rear axle) at local north/east [m],
heading yaw [rad], signed speed v [m/s] along the heading, front-wheel
steering angle delta [rad]. Kinematics of the rear-axle reference:

    dN/dt = v cos(yaw),  dE/dt = v sin(yaw),  dyaw/dt = v tan(delta) / L

The steering actuator follows the commanded angle delta_cmd = atan(L kappa_cmd)
(clipped to the angle limit) as a first-order lag with time constant tau,
its rate clipped to the rate limit. The speed follows its command as a
first-order lag with an acceleration limit. The model runs on a fine grid
(substep dt, a few ms) and each step returns the truth of the step as a
TruthSeries from canav.sim.kinematics on the same terrain as the scripted
run, so the same sensor models (canav.sim.sensors) apply unchanged.
Positive curvature turns right when moving forward (docs/conventions.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from canav.sim.kinematics import Terrain, TruthSeries, build_truth


@dataclass
class VehicleConfig:
    wheelbase: float = 2.8                      # [m]
    steer_tau: float = 0.2                      # steering actuator time constant [s]
    max_steer: float = math.radians(40.0)       # steering angle limit [rad]
    max_steer_rate: float = math.radians(35.0)  # steering rate limit [rad/s]
    speed_tau: float = 1.0                      # speed response time constant [s]
    max_accel: float = 0.5                      # [m/s^2]
    dt: float = 0.002                           # internal substep [s]


@dataclass
class VehicleState:
    t: float
    north: float
    east: float
    yaw: float
    speed: float
    steer: float


class BicycleVehicle:
    """A tractor on the terrain. step() advances it and returns the truth."""

    def __init__(self, cfg: VehicleConfig, terrain: Terrain, lat0: float, lon0: float,
                 imu_lever, antenna_lever, north: float = 0.0, east: float = 0.0,
                 yaw: float = 0.0, speed: float = 0.0, steer: float = 0.0, t0: float = 0.0):
        self.cfg = cfg
        self.terrain = terrain
        self.imu_lever = np.asarray(imu_lever, dtype=float)
        self.antenna_lever = np.asarray(antenna_lever, dtype=float)
        self.lat0, self.lon0 = lat0, lon0
        self.t, self.north, self.east, self.yaw = t0, north, east, yaw
        self.speed, self.steer = speed, steer
        self._last: TruthSeries | None = None
        self._lat, self._lon = lat0, lon0

    @property
    def curvature(self) -> float:
        """Current path curvature tan(delta)/L [1/m]."""
        return math.tan(self.steer) / self.cfg.wheelbase

    @property
    def state(self) -> VehicleState:
        return VehicleState(self.t, self.north, self.east, self.yaw, self.speed, self.steer)

    def _rates(self, steer_cmd: float, speed_cmd: float, steer: float, speed: float):
        c = self.cfg
        sr = (steer_cmd - steer) / c.steer_tau
        sr = max(-c.max_steer_rate, min(c.max_steer_rate, sr))
        acc = (speed_cmd - speed) / c.speed_tau
        acc = max(-c.max_accel, min(c.max_accel, acc))
        return sr, acc

    def step(self, curvature_cmd: float, duration: float, speed_cmd: float | None = None) -> TruthSeries:
        """Advance by `duration` seconds holding the curvature and speed
        commands; return the truth on the substep grid, excluding the start
        instant (consecutive steps tile time without overlap)."""
        c = self.cfg
        if not math.isfinite(curvature_cmd):
            raise ValueError("curvature command must be finite")
        if speed_cmd is None:
            speed_cmd = self.speed
        n = max(1, int(round(duration / c.dt)))
        h = duration / n
        steer_cmd = math.atan(c.wheelbase * curvature_cmd)
        steer_cmd = max(-c.max_steer, min(c.max_steer, steer_cmd))
        t = self.t + h * np.arange(n + 1)
        north = np.empty(n + 1); east = np.empty(n + 1); yaw = np.empty(n + 1)
        v = np.empty(n + 1); vd = np.empty(n + 1); yr = np.empty(n + 1)
        north[0], east[0], yaw[0], v[0] = self.north, self.east, self.yaw, self.speed
        steer = self.steer
        sr, acc = self._rates(steer_cmd, speed_cmd, steer, v[0])
        vd[0] = acc
        yr[0] = v[0] * math.tan(steer) / c.wheelbase
        for i in range(n):
            # steering and speed: rates held over the substep (Euler on the
            # actuator), then the kinematics integrated by the trapezoid rule
            # so that position, heading and their rates are consistent
            steer = max(-c.max_steer, min(c.max_steer, steer + sr * h))
            v[i + 1] = v[i] + acc * h
            yr[i + 1] = v[i + 1] * math.tan(steer) / c.wheelbase
            yaw[i + 1] = yaw[i] + 0.5 * (yr[i] + yr[i + 1]) * h
            north[i + 1] = north[i] + 0.5 * (v[i] * math.cos(yaw[i]) + v[i + 1] * math.cos(yaw[i + 1])) * h
            east[i + 1] = east[i] + 0.5 * (v[i] * math.sin(yaw[i]) + v[i + 1] * math.sin(yaw[i + 1])) * h
            sr, acc = self._rates(steer_cmd, speed_cmd, steer, v[i + 1])
            vd[i + 1] = acc
        truth = build_truth(t, north, east, yaw, yr, v, vd, self.terrain, self._lat, self._lon,
                            self.imu_lever, self.antenna_lever)
        self.t, self.north, self.east, self.yaw = float(t[-1]), float(north[-1]), float(east[-1]), float(yaw[-1])
        self.speed, self.steer = float(v[-1]), steer
        self._lat, self._lon = float(truth.cp_lat[-1]), float(truth.cp_lon[-1])
        self._last = truth
        return truth.select(slice(1, None))
