"""Path-tracking controllers: cross-track and heading error -> curvature command.

Signs (docs/conventions.md): xte e > 0 right of the line in the direction of
travel, heading error psi > 0 pointing right of the line, curvature > 0
turning right. The control point is the rear axle, where the kinematic
(bicycle) model's velocity is along the heading, so per metre travelled

    de/ds = sin(psi),   dpsi/ds = kappa - kappa_p cos(psi) / (1 - kappa_p e)

with kappa_p the swath's curvature (Frenet frame of the path).

Two controllers:

* ``lookahead`` (default): feedback linearisation of the model above in the
  distance domain. The command makes  d2e/ds2 = -e/L^2 - (2 zeta/L) sin(psi)
  (the error decays like a second-order system in *distance*, natural length
  L, damping zeta; zeta = 1 is critically damped: no overshoot in theory), i.e.

      kappa = kappa_p cos(psi) / (1 - kappa_p e) - (e_s / L^2 + 2 zeta sin(psi) / L) / cos(psi)

  with e saturated at e_s = clip(e, +-e_max) so the approach angle to a far
  line is limited (sin psi_approach = e_max / (2 zeta L)).
* ``pure_pursuit``: the classic geometric law: aim at the point of the swath
  L ahead of the foot point; kappa = 2 y_g / D^2 with y_g the goal's lateral
  position in the vehicle frame and D its distance (+ the path curvature as
  feed-forward). Its linearisation has damping 1/sqrt(2) (about 4 % overshoot).

Latency: the command acts only after the command delay and the steering
actuator's lag (together `latency`, 0.2 s by default). Given the vehicle's present
curvature (the navigator's yaw rate over speed), the errors are first
predicted `latency * speed` metres ahead along the present arc, and the law is
applied to the predicted errors (a Smith-predictor-like compensation).

In both the look-ahead grows with speed, L = clip(L0 + T v, L_min, L_max),
so that the steering actuator's lag (a fixed time, hence a distance growing
with speed) stays small against L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(slots=True)
class ControllerConfig:
    kind: str = "lookahead"      # "lookahead" | "pure_pursuit"
    lookahead_base: float = 1.75  # L0 [m]
    lookahead_time: float = 0.2  # T [s]: L = L0 + T * speed
    lookahead_min: float = 1.5   # [m]
    lookahead_max: float = 8.0   # [m]
    damping: float = 1.0         # zeta (lookahead controller)
    approach_angle_deg: float = 30.0  # largest approach angle to a far line
    curvature_max: float = 0.25  # |kappa| limit [1/m] (vehicle's tightest turn)
    latency: float = 0.2         # [s] command delay + steering lag, predicted over (0: off)

    def __post_init__(self) -> None:
        if self.kind not in ("lookahead", "pure_pursuit"):
            raise ValueError(f"controller kind {self.kind!r}: use 'lookahead' or 'pure_pursuit'")
        if not (0 < self.lookahead_min <= self.lookahead_max):
            raise ValueError("controller lookahead_min/lookahead_max must satisfy 0 < min <= max")
        if not (self.damping > 0 and self.curvature_max > 0 and 0 < self.approach_angle_deg < 90):
            raise ValueError("controller damping, curvature_max and approach_angle_deg must be positive"
                             " (approach angle below 90 deg)")


class PathController:
    def __init__(self, cfg: ControllerConfig | None = None):
        self.cfg = cfg or ControllerConfig()

    def lookahead(self, speed: float) -> float:
        c = self.cfg
        return min(max(c.lookahead_base + c.lookahead_time * abs(speed), c.lookahead_min), c.lookahead_max)

    def predict(self, xte: float, heading_error: float, path_curvature: float, speed: float,
                vehicle_curvature: float) -> tuple[float, float]:
        """Errors after `latency` seconds at the current (measured) curvature:
        what the command will meet when the actuator has followed it."""
        ell = abs(speed) * self.cfg.latency
        dk = vehicle_curvature - path_curvature
        psi = heading_error + dk * ell
        return xte + ell * math.sin(heading_error + 0.5 * dk * ell), psi

    def curvature(self, xte: float, heading_error: float, path_curvature: float, speed: float,
                  vehicle_curvature: float | None = None) -> float:
        """Curvature command [1/m], + right, limited to +-curvature_max.
        With the vehicle's present curvature (yaw rate / speed) the errors are
        first predicted over the latency."""
        c = self.cfg
        L = self.lookahead(speed)
        if vehicle_curvature is not None and c.latency > 0 and math.isfinite(vehicle_curvature):
            xte, heading_error = self.predict(xte, heading_error, path_curvature, speed, vehicle_curvature)
        psi = heading_error
        cp = max(math.cos(psi), 0.2)   # beyond ~78 deg: steer at the limit
        kp = path_curvature
        denom = 1.0 - kp * xte
        ff = kp * math.cos(psi) / denom if denom > 0.1 else 0.0
        if c.kind == "lookahead":
            zeta = c.damping
            e_max = 2.0 * zeta * L * math.sin(math.radians(c.approach_angle_deg))
            e_s = min(max(xte, -e_max), e_max)
            kappa = ff - (e_s / L ** 2 + 2.0 * zeta * math.sin(psi) / L) / cp
        else:
            # goal on the line L ahead of the foot point, in line coordinates
            # (x along, y right): vehicle at (0, e) heading psi
            dx, dy = L, -xte
            # goal in the vehicle frame (x forward, y right)
            yg = -math.sin(psi) * dx + math.cos(psi) * dy
            d2 = dx * dx + dy * dy
            kappa = ff + 2.0 * yg / d2
        return min(max(kappa, -c.curvature_max), c.curvature_max)
