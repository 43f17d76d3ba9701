"""Navigation and guidance solutions -> the frames canav sends.

Every method returns a list of python-can Messages (a fast-packet message is
several frames). Layouts, scalings, rounding and saturation come from the DBC
via MessageCodec.encode(..., si=True): values are passed in SI units (rad, m,
m/s, 1/m, s) and a value that is missing (None, NaN, or invalid because the
navigator is not navigating) is sent as the field's "not available" code.

SID (NMEA 2000 sequence identifier): all frames encoded from one solution
(same `sol.t`) carry the same SID; the SID advances by one for each new solution
time and wraps 252 -> 0 (253..255 are reserved, 255 = not available).

Validity: position, velocity and heading fields are sent only when the solution
is valid (NAVIGATING or COASTING); roll and pitch also once levelled
(HEADING_PENDING). 129029 reports method 6 (dead reckoning) while COASTING,
and "no GNSS" with n/a position when the solution is not valid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from enum import IntFlag
from typing import Any

import can

from canav.bus import j1939 as J
from canav.bus.dbc import PgnIndex, default_index
from canav.bus.fastpacket import FastPacketSender
from canav.guidance.solution import Disengage, GuidanceSolution
from canav.nav.attitude import wrap_2pi, wrap_pi
from canav.nav.solution import NavSolution, NavState
from canav.samples import FixMethod

_TWO_PI = 2.0 * math.pi
_LEVELLED = (NavState.HEADING_PENDING, NavState.NAVIGATING, NavState.COASTING)
_DIFFERENTIAL = (FixMethod.DGNSS, FixMethod.PRECISE, FixMethod.RTK_FIXED, FixMethod.RTK_FLOAT)


class StatusFault(IntFlag):
    """Service-level fault bits of the status frame (above NavFlag's bits 0-9)."""

    NONE = 0
    GNSS_SILENT = 1 << 10      # no GNSS frames received for the configured time
    INPUT_ERRORS = 1 << 11     # received frames are failing to decode, or come from a second node as one of our sensors


def _finite(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None


class OutputEncoder:
    """Encodes NavSolution / GuidanceSolution into canav's output frames.

    source_address  canav's current address (settable: address claim may move it)
    priorities      optional PGN -> priority overrides (default: the DBC's)
    gnss_type       129029 GNSS type code (0 GPS; see the DBC value table)
    cog_min_speed   below this speed [m/s] course over ground is sent as n/a
    """

    def __init__(self, source_address: int, index: PgnIndex | None = None,
                 priorities: Mapping[int, int] | None = None, gnss_type: int = 0,
                 cog_min_speed: float = 0.05) -> None:
        self.index = idx = index or default_index()
        self.source_address = source_address
        self.gnss_type = gnss_type
        self.cog_min_speed = cog_min_speed
        self._prio = {pgn: idx.codec(pgn).priority for pgn in idx}
        self._prio.update(priorities or {})
        self._fp = FastPacketSender()
        self._sid = 252
        self._sid_t: float | None = None
        self._c = {pgn: idx.codec(pgn) for pgn in (
            J.PGN_POSITION_RAPID, J.PGN_COG_SOG, J.PGN_GNSS_POSITION, J.PGN_VESSEL_HEADING,
            J.PGN_RATE_OF_TURN, J.PGN_ATTITUDE, J.PGN_CROSS_TRACK, J.PGN_VEHICLE_DIRECTION_SPEED,
            J.PGN_VEHICLE_POSITION, J.PGN_GUIDANCE_COMMAND, J.PGN_CANAV_STATUS)}

    @property
    def source_address(self) -> int:
        return self._sa

    @source_address.setter
    def source_address(self, sa: int) -> None:
        if not 0 <= sa <= 0xFD:
            raise ValueError(f"source address {sa} not usable for sending (0..253)")
        self._sa = sa
        self._ids: dict[tuple[int, int], int] = {}

    # ------------------------------------------------------------------ helpers
    def sid(self, t: float) -> int:
        """SID of the solution at time t (advances once per new time)."""
        if t != self._sid_t:
            self._sid_t = t
            self._sid = (self._sid + 1) % 253
        return self._sid

    def _frame(self, pgn: int, data: bytes, t: float, dest: int = J.GLOBAL_ADDRESS) -> can.Message:
        cid = self._ids.get((pgn, dest))
        if cid is None:
            cid = self._ids[(pgn, dest)] = J.make_id(pgn, self._sa, self._prio[pgn], dest)
        return can.Message(timestamp=t, arbitration_id=cid, data=data, is_extended_id=True, check=False)

    def _single(self, pgn: int, values: dict[str, Any], t: float, dest: int = J.GLOBAL_ADDRESS) -> list[can.Message]:
        return [self._frame(pgn, self._c[pgn].encode(values, si=True), t, dest)]

    @staticmethod
    def _position(sol: NavSolution) -> tuple[float | None, float | None, float | None]:
        if not sol.valid or not (math.isfinite(sol.lat) and math.isfinite(sol.lon)):
            return None, None, None
        return sol.lat, sol.lon, _finite(sol.height)

    @staticmethod
    def _yaw(sol: NavSolution) -> float | None:
        return wrap_2pi(sol.yaw) if sol.valid and math.isfinite(sol.yaw) else None

    @staticmethod
    def _levelled(sol: NavSolution, x: float) -> float | None:
        return x if sol.state in _LEVELLED and math.isfinite(x) else None

    # ------------------------------------------------------------------ NMEA 2000
    def position_rapid(self, sol: NavSolution) -> list[can.Message]:
        """129025 Position Rapid Update."""
        lat, lon, _ = self._position(sol)
        return self._single(J.PGN_POSITION_RAPID, {"Latitude": lat, "Longitude": lon}, sol.t)

    def cog_sog(self, sol: NavSolution) -> list[can.Message]:
        """129026 COG & SOG Rapid Update (true course, speed over ground)."""
        cog = sog = None
        if sol.valid and math.isfinite(sol.vel_ned[0]) and math.isfinite(sol.vel_ned[1]):
            sog = math.hypot(sol.vel_ned[0], sol.vel_ned[1])
            if sog >= self.cog_min_speed:
                cog = math.atan2(sol.vel_ned[1], sol.vel_ned[0]) % _TWO_PI
        return self._single(J.PGN_COG_SOG, {"Sid": self.sid(sol.t), "CogReference": 0, "Cog": cog,
                                            "Sog": sog}, sol.t)

    def gnss_position(self, sol: NavSolution, utc_seconds: float | None = None,
                      date_days: int | None = None) -> list[can.Message]:
        """129029 GNSS Position Data (fast packet). utc_seconds: seconds since midnight
        UTC of the solution; or Unix time when date_days is None (split into both)."""
        if utc_seconds is not None and date_days is None and utc_seconds >= 86400.0:
            date_days, utc_seconds = divmod(utc_seconds, 86400.0)
            date_days = int(date_days)
        lat, lon, h = self._position(sol)
        if lat is None:
            method = FixMethod.NO_FIX
        elif sol.state is NavState.COASTING:
            method = FixMethod.DEAD_RECKONING
        else:
            method = sol.fix_method if sol.fix_method is not None else FixMethod.GNSS
        payload = self._c[J.PGN_GNSS_POSITION].encode({
            "Sid": self.sid(sol.t), "Date": date_days, "Time": utc_seconds,
            "Latitude": lat, "Longitude": lon, "Altitude": h, "GnssType": self.gnss_type,
            "Method": int(method), "Integrity": 0, "NumberOfSvs": None, "Hdop": None, "Pdop": None,
            "GeoidalSeparation": None, "ReferenceStations": 0}, si=True)
        return [self._frame(J.PGN_GNSS_POSITION, f, sol.t)
                for f in self._fp.frames(J.PGN_GNSS_POSITION, payload)]

    def heading(self, sol: NavSolution) -> list[can.Message]:
        """127250 Vessel Heading: vehicle heading, true; deviation and variation n/a."""
        return self._single(J.PGN_VESSEL_HEADING, {"Sid": self.sid(sol.t), "Heading": self._yaw(sol),
                                                   "Deviation": None, "Variation": None,
                                                   "Reference": 0}, sol.t)

    def rate_of_turn(self, sol: NavSolution) -> list[can.Message]:
        """127251 Rate of Turn: rate of change of heading, positive clockwise."""
        rate = None
        if sol.state in _LEVELLED and math.isfinite(sol.roll) and math.isfinite(sol.pitch):
            wy, wz = float(sol.rates[1]), float(sol.rates[2])
            # Euler kinematics: yaw_dot = (w_y sin(roll) + w_z cos(roll)) / cos(pitch)
            rate = _finite((wy * math.sin(sol.roll) + wz * math.cos(sol.roll)) / math.cos(sol.pitch))
        return self._single(J.PGN_RATE_OF_TURN, {"Sid": self.sid(sol.t), "Rate": rate}, sol.t)

    def attitude(self, sol: NavSolution) -> list[can.Message]:
        """127257 Attitude: yaw in [-pi, pi), pitch, roll."""
        yaw = self._yaw(sol)
        return self._single(J.PGN_ATTITUDE, {
            "Sid": self.sid(sol.t), "Yaw": wrap_pi(yaw) if yaw is not None else None,
            "Pitch": self._levelled(sol, sol.pitch), "Roll": self._levelled(sol, sol.roll)}, sol.t)

    def cross_track(self, g: GuidanceSolution, sol: NavSolution | None = None) -> list[can.Message]:
        """129283 Cross Track Error, canav's sign (docs/conventions.md). XTE mode from the
        solution when given: differential for DGNSS/RTK, estimated while coasting."""
        mode = 0
        if sol is not None:
            if sol.state is NavState.COASTING:
                mode = 2
            elif sol.fix_method in _DIFFERENTIAL:
                mode = 1
        xte = _finite(g.xte) if g.valid else None
        terminated = 1 if g.disengage == Disengage.END_OF_LINE else 0
        return self._single(J.PGN_CROSS_TRACK, {"Sid": self.sid(g.t), "XteMode": mode,
                                                "NavigationTerminated": terminated, "Xte": xte}, g.t)

    # ------------------------------------------------------------------ J1939 / ISO 11783
    def vehicle_direction_speed(self, sol: NavSolution) -> list[can.Message]:
        """65256 Vehicle Direction/Speed: bearing, speed, pitch, altitude (ellipsoidal)."""
        _, _, h = self._position(sol)
        speed = None
        if sol.valid and math.isfinite(sol.vel_ned[0]) and math.isfinite(sol.vel_ned[1]):
            speed = math.hypot(sol.vel_ned[0], sol.vel_ned[1])
        return self._single(J.PGN_VEHICLE_DIRECTION_SPEED, {
            "CompassBearing": self._yaw(sol), "NavigationBasedVehicleSpeed": speed,
            "Pitch": self._levelled(sol, sol.pitch), "Altitude": h}, sol.t)

    def vehicle_position(self, sol: NavSolution) -> list[can.Message]:
        """65267 Vehicle Position."""
        lat, lon, _ = self._position(sol)
        return self._single(J.PGN_VEHICLE_POSITION, {"Latitude": lat, "Longitude": lon}, sol.t)

    def guidance_command(self, g: GuidanceSolution, dest: int = J.GLOBAL_ADDRESS) -> list[can.Message]:
        """44288 Guidance System Command to the steering controller at `dest`:
        curvature [1/m] (positive right) and whether steering is intended."""
        curv = _finite(g.curvature_cmd)
        steer = 1 if (g.steer_intended and g.valid and curv is not None) else 0
        return self._single(J.PGN_GUIDANCE_COMMAND, {"Curvature": curv, "SteeringCommandStatus": steer},
                            g.t, dest)

    def status(self, sol: NavSolution, g: GuidanceSolution | None = None,
               faults: int | StatusFault = StatusFault.NONE) -> list[can.Message]:
        """canav status, proprietary PGN 65482 (layout in docs/can.md)."""
        var_h = float(sol.pos_cov_ned[0, 0] + sol.pos_cov_ned[1, 1])
        pos_std = math.sqrt(var_h) if math.isfinite(var_h) and var_h >= 0 else None
        return self._single(J.PGN_CANAV_STATUS, {
            "NavState": int(sol.state),
            "FixMethod": int(sol.fix_method) if sol.fix_method is not None else None,
            "GnssAge": _finite(sol.gnss_age),
            "PositionStd": pos_std,
            "HeadingStd": _finite(float(sol.euler_std[2])),
            "FadingFactor": _finite(sol.fading_factor),
            "FaultBits": (int(sol.flags) | int(faults)) & 0xFFF,
            "DisengageReason": int(g.disengage) if g is not None else None}, sol.t)
