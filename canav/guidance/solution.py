"""The guidance solution: what guidance computes from each navigation solution."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Disengage(IntEnum):
    """Why steering is not intended (sent in canav's status frame)."""

    NONE = 0             # steering intended
    NOT_ENGAGED = 1      # operator has not engaged
    NO_LINE = 2          # no active guidance line
    NAV_INVALID = 3      # navigator not navigating
    NAV_DEGRADED = 4     # solution standard deviation above the limit
    GNSS_LOST = 5        # coasting longer than the steering limit
    SPEED_LOW = 6        # below the configured speed window
    SPEED_HIGH = 7       # above the configured speed window
    END_OF_LINE = 8      # beyond the end of a bounded line
    STEERING_FAULT = 9   # the steering controller reports a fault/lockout
    REVERSING = 10       # driving backwards (steering paused)


@dataclass(slots=True)
class GuidanceSolution:
    """Guidance of the control point against the active swath line.

    xte            signed cross-track error [m]: positive when the control point is
                   right of the line looking in the direction of travel
    heading_error  vehicle heading minus line heading in the travel direction [rad]
    curvature_cmd  commanded path curvature [1/m], positive = turning right
    """

    t: float
    valid: bool
    xte: float = float("nan")
    xte_std: float = float("nan")
    heading_error: float = float("nan")
    along_track: float = float("nan")
    distance_to_end: float = float("inf")
    swath: int = 0
    reverse: bool = False
    control_lat: float = float("nan")
    control_lon: float = float("nan")
    control_height: float = float("nan")
    curvature_cmd: float = 0.0
    steer_intended: bool = False
    disengage: Disengage = Disengage.NO_LINE
    line_name: str = ""
