"""What a replay of a simulated run needs beside its log: the sensor frames,
the field's guidance line as files (GeoJSON and ISO 11783-10 ISOXML, degrees)
and a ready YAML configuration (sources, lever arms, the line file), in the
formats canav.guidance.loaders and canav.service.config read."""

from __future__ import annotations

import json
import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

import can

# the simulated sensors' source addresses (canav.bus.sensors_out.SensorEncoder)
IMU_SOURCE, GNSS_SOURCE, SPEED_SOURCE = 0x80, 0x1C, 0xF0


def sensor_frames(run, t0: float = 0.0, encoder=None) -> list[can.Message]:
    """The run's samples as the sensors' CAN frames (timestamps + t0)."""
    from canav.bus.sensors_out import SensorEncoder
    enc = encoder or SensorEncoder()
    out = []
    for s in run.samples:
        for m in enc.encode(s):
            m.timestamp = float(m.timestamp) + t0
            out.append(m)
    return out


def line_degrees(run) -> tuple[list[float], list[float]]:
    """A and B of the field's line as [lat_deg, lon_deg, h_m]."""
    ln = run.line
    return ([math.degrees(ln.lat_a), math.degrees(ln.lon_a), float(ln.height)],
            [math.degrees(ln.lat_b), math.degrees(ln.lon_b), float(ln.height)])


def run_config_dict(run, line_file: str | None = None, line_name: str = "field",
                    channel: str = "canav-sim") -> dict:
    """The configuration (as a YAML-ready dict) that matches a simulated run:
    the sensors' sources, the lever arms and the field's line (inline, or the
    file `line_file`, relative to the configuration's directory)."""
    c = run.config
    a, b = line_degrees(run)
    guidance: dict = {"settings": {"swath_width": float(run.line.swath_width)}}
    if line_file is None:
        guidance["line"] = {"type": "ab", "name": line_name, "a": a, "b": b}
    else:
        guidance["line_file"] = str(line_file)
        guidance["line_select"] = line_name
    return {
        "bus": {"interface": "virtual", "channel": channel},
        "sensors": {"imu": {"sources": [IMU_SOURCE]}, "gnss": {"sources": [GNSS_SOURCE]},
                    "speed": {"sources": [SPEED_SOURCE]}},
        "vehicle": {"imu": [float(x) for x in c.imu_lever], "antenna": [float(x) for x in c.antenna_lever]},
        "guidance": guidance,
    }


def line_geojson(run, name: str = "field") -> str:
    """The field's AB line as a GeoJSON FeatureCollection (RFC 7946: [lon, lat, h])."""
    a, b = line_degrees(run)
    feat = {"type": "Feature",
            "properties": {"name": name, "type": "ab", "swath_width_m": float(run.line.swath_width)},
            "geometry": {"type": "LineString",
                         "coordinates": [[round(a[1], 9), round(a[0], 9), round(a[2], 3)],
                                         [round(b[1], 9), round(b[0], 9), round(b[2], 3)]]}}
    return json.dumps({"type": "FeatureCollection", "features": [feat]}, indent=1) + "\n"


def line_isoxml(run, name: str = "field") -> str:
    """The field's AB line as ISO 11783-10 task data (TASKDATA.XML): a partfield
    (PFD) with a guidance group (GGP) holding one AB guidance pattern (GPN C=1)
    whose LineString (LSG A=5, guidance pattern) has the points A (PNT A=6) and
    B (PNT A=7): C north = latitude, D east = longitude [deg], E up [mm]."""
    from canav import __version__
    a, b = line_degrees(run)
    ln = run.line
    c = run.config
    area = int(round(float(ln.swath_width) * c.passes * c.pass_length))   # PFD D [m^2], required
    n = quoteattr(name)

    def pnt(kind: int, p: list[float]) -> str:
        return f'          <PNT A="{kind}" C="{p[0]:.9f}" D="{p[1]:.9f}" E="{int(round(p[2] * 1000))}"/>'

    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<ISO11783_TaskData VersionMajor="4" VersionMinor="3" ManagementSoftwareManufacturer="canav" '
        f'ManagementSoftwareVersion="{__version__}" DataTransferOrigin="1">',
        f'  <PFD A="PFD1" C={quoteattr("simulated field " + c.name)} D="{area}">',
        f'    <GGP A="GGP1" B={n}>',
        f'      <GPN A="GPN1" B={n} C="1" F="1">',
        '        <LSG A="5">',
        pnt(6, a),
        pnt(7, b),
        '        </LSG>',
        '      </GPN>',
        '    </GGP>',
        '  </PFD>',
        '</ISO11783_TaskData>',
        ""])


def beside(log_path: str | Path) -> dict[str, Path]:
    """The files written beside a simulated log `run.log`: run.geojson,
    run.TASKDATA.XML (ISOXML) and run.yaml (the configuration)."""
    p = Path(log_path)
    stem = p.with_suffix("") if p.suffix else p
    return {"geojson": Path(f"{stem}.geojson"), "isoxml": Path(f"{stem}.TASKDATA.XML"),
            "config": Path(f"{stem}.yaml")}
