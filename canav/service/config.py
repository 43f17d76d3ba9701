"""canav's configuration: one YAML file, validated on load into dataclasses.

`load_config(path)` (or `config_from_dict(d)`) returns a `Config`. Every error
names the key path and the problem, e.g.

    outputs.rates.position_rapid: expected a number >= 0 (Hz), got 'fast'

and a key that is not known is an error too (a typo must not silently fall back
to a default). config/canav.example.yaml documents every key.

Lever arms are body-frame FRD vectors [m] *from the control point* (the centre
of the rear axle on the ground, docs/conventions.md). The `navigation` section
maps generically onto canav.nav.config.NavConfig (any of its fields, nested
sections for its nested dataclasses); its lever arms are derived from
`vehicle` and may not be set there.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml

from canav.bus.inputs import InputConfig
from canav.nav.config import NavConfig
from canav.samples import FixMethod


class ConfigError(ValueError):
    """A configuration problem; `path` is the dotted key path ("" = the file)."""

    def __init__(self, path: str, problem: str) -> None:
        self.path = path
        self.problem = problem
        super().__init__(f"{path}: {problem}" if path else problem)


def _m(doc: str = "", **kw) -> dict:
    kw["doc"] = doc
    return kw


# ---------------------------------------------------------------------------- sections

@dataclass
class BusConfig:
    interface: str = field(default="socketcan", metadata=_m("python-can interface: socketcan, virtual, ..."))
    channel: str = field(default="can0", metadata=_m("interface channel (can0, vcan0, a virtual bus name)"))
    bitrate: int = field(default=250000, metadata=_m("bit rate [bit/s] (ISOBUS: 250000)", gt=0))
    receive_own_messages: bool = field(default=False, metadata=_m("receive the frames canav sends"))
    kernel_filters: bool = field(default=True, metadata=_m("set kernel CAN filters to the PGNs canav reads"))
    reconnect_min: float = field(default=0.5, metadata=_m("first reconnect delay [s]", gt=0))
    reconnect_max: float = field(default=10.0, metadata=_m("largest reconnect delay [s]", gt=0))


@dataclass
class NodeConfig:
    identity_number: int = field(default=1, metadata=_m("NAME identity number", ge=0, le=(1 << 21) - 1))
    manufacturer_code: int = field(default=0, metadata=_m("NAME manufacturer code", ge=0, le=2047))
    function: int = field(default=23, metadata=_m("NAME function", ge=0, le=255))
    function_instance: int = field(default=0, metadata=_m("NAME function instance", ge=0, le=31))
    ecu_instance: int = field(default=0, metadata=_m("NAME ECU instance", ge=0, le=7))
    device_class: int = field(default=0, metadata=_m("NAME device class", ge=0, le=127))
    device_class_instance: int = field(default=0, metadata=_m("NAME device class instance", ge=0, le=15))
    industry_group: int = field(default=2, metadata=_m("NAME industry group (2 agriculture)", ge=0, le=7))
    preferred_address: int = field(default=0x90, metadata=_m("address claimed first", ge=0, le=253))
    arbitrary_address_capable: bool = field(default=True, metadata=_m("may move to another address"))


# The decoder's defaults (canav.bus.inputs.InputConfig) are the YAML's: one value each
_IN = InputConfig()


@dataclass
class ImuSensorConfig:
    sources: list[int] | None = field(default=None, metadata=_m("allowed source addresses (null: any)",
                                                                  ge=0, le=253))
    gyro_axes: list[str] = field(default_factory=lambda: list(_IN.gyro_axes),
                                 metadata=_m("ARI slot (pitch, roll, yaw) with sign for body x, y, z", len=3))
    accel_axes: list[str] = field(default_factory=lambda: list(_IN.accel_axes),
                                  metadata=_m("ACCS slot with sign for body x, y, z", len=3))
    pairing_window: float = field(default=_IN.pair_window, metadata=_m("ARI/ACCS of one epoch at most this apart [s]",
                                                             gt=0))


@dataclass
class GnssSensorConfig:
    sources: list[int] | None = field(default=None, metadata=_m("allowed source addresses", ge=0, le=253))
    rapid: Literal["auto", "always", "never"] = field(
        default=_IN.gnss_rapid, metadata=_m("use 129025 as fixes (auto: only without 129029)"))
    latency: Literal["auto", "offset", "utc", "off"] = field(
        default="auto", metadata=_m("t_meas from 129029's time of fix: auto (offset, and the receiver's "
                                    "latency floor estimated by the navigator), offset (running minimum "
                                    "of receive time - time of fix, + latency_floor), utc (receive clock "
                                    "is UTC), off"))
    latency_floor: float = field(default=0.0, metadata=_m("smallest latency of the receiver [s]", ge=0))
    latency_window: float = field(default=60.0, metadata=_m("window of the running minimum [s]", gt=0))
    max_latency: float = field(default=_IN.max_fix_latency, metadata=_m("a larger apparent latency restarts the estimate [s]",
                                                        gt=0))


@dataclass
class SourcesConfig:
    sources: list[int] | None = field(default=None, metadata=_m("allowed source addresses", ge=0, le=253))


@dataclass
class SensorsConfig:
    imu: ImuSensorConfig = field(default_factory=ImuSensorConfig)
    gnss: GnssSensorConfig = field(default_factory=GnssSensorConfig)
    speed: SourcesConfig = field(default_factory=SourcesConfig)
    steering: SourcesConfig = field(default_factory=SourcesConfig)


@dataclass
class VehicleConfig:
    imu: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0],
                             metadata=_m("control point -> IMU, body FRD [m]", len=3))
    antenna: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0],
                                 metadata=_m("control point -> GNSS antenna, body FRD [m]", len=3))
    hitch: list[float] | None = field(default=None, metadata=_m("control point -> hitch, body FRD [m]", len=3))
    imu_rotation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0],
                                      metadata=_m("roll, pitch, yaw of the IMU axes (after gyro_axes/"
                                                  "accel_axes) in the vehicle frame [deg] (canav calibrate "
                                                  "--roll)", len=3, ge=-180.0, le=180.0))


@dataclass
class GuidanceServiceConfig:
    line: dict | None = field(default=None, metadata=_m("guidance line (canav.guidance.loaders)"))
    line_file: str | None = field(default=None, metadata=_m("GeoJSON/KML/ISOXML file with the line"))
    line_select: int | str = field(default=0, metadata=_m("which line of line_file (index or name)"))
    control_socket: str | None = field(default=None, metadata=_m("UNIX socket for `canav line` (null: off)"))
    engage_on_start: bool = field(default=False, metadata=_m(
        "armed at start: steering engages by itself as soon as every condition holds (once); after a "
        "fault or a disengage only the operator engages again"))
    steering_address: int = field(default=0xFF, metadata=_m("destination of 44288 (255: global)",
                                                            ge=0, le=255))
    settings: dict = field(default_factory=dict, metadata=_m("GuidanceConfig fields"))


OUTPUT_NAMES = ("position_rapid", "cog_sog", "gnss_position", "heading", "rate_of_turn", "attitude",
                "cross_track", "vehicle_direction_speed", "vehicle_position", "guidance_command", "status")


@dataclass
class RatesConfig:
    position_rapid: float = field(default=10.0, metadata=_m("129025 [Hz]", ge=0))
    cog_sog: float = field(default=4.0, metadata=_m("129026 [Hz]", ge=0))
    gnss_position: float = field(default=1.0, metadata=_m("129029 [Hz]", ge=0))
    heading: float = field(default=10.0, metadata=_m("127250 [Hz]", ge=0))
    rate_of_turn: float = field(default=10.0, metadata=_m("127251 [Hz]", ge=0))
    attitude: float = field(default=1.0, metadata=_m("127257 [Hz]", ge=0))
    cross_track: float = field(default=1.0, metadata=_m("129283 [Hz]", ge=0))
    vehicle_direction_speed: float = field(default=0.0, metadata=_m("65256 [Hz]", ge=0))
    vehicle_position: float = field(default=1.0, metadata=_m("65267 [Hz]", ge=0))
    guidance_command: float = field(default=10.0, metadata=_m("44288 [Hz]", ge=0))
    status: float = field(default=1.0, metadata=_m("canav status 65482 [Hz]", ge=0))


@dataclass
class OutputsConfig:
    rates: RatesConfig = field(default_factory=RatesConfig)
    priorities: dict = field(default_factory=dict, metadata=_m("PGN -> priority overrides"))
    xte_sign: Literal["signalk", "opencpn"] = field(
        default="signalk", metadata=_m("129283 sign: signalk (positive = right of the line, steer left; "
                                       "canav's own) or opencpn (negated: steer left is negative), docs/can.md"))


@dataclass
class SilenceConfig:
    imu: float = field(default=1.0, metadata=_m("no IMU epoch for this long -> solution INVALID [s]; "
                                                "before, the navigator's prediction (IMU_DEGRADED)", gt=0))
    gnss: float = field(default=2.0, metadata=_m("no GNSS frame for this long -> GNSS_SILENT [s]", gt=0))
    error_rate: float = field(default=10.0, metadata=_m("decode errors per second -> INPUT_ERRORS", gt=0))


@dataclass
class RecordingConfig:
    enabled: bool = field(default=False, metadata=_m("record the raw bus as candump -L"))
    path: str = field(default="/var/lib/canav/bus.log", metadata=_m("log file (rotated: .1, .2, ...)"))
    max_bytes: int = field(default=50_000_000, metadata=_m("rotate at this size [bytes]", gt=0))
    backups: int = field(default=5, metadata=_m("rotated files kept", ge=0))


@dataclass
class ServiceConfig:
    log_level: Literal["debug", "info", "warning", "error"] = field(default="info", metadata=_m("log level"))
    status_interval: float = field(default=5.0, metadata=_m("systemd STATUS= update period [s]", gt=0))
    watchdog: bool = field(default=True, metadata=_m("send WATCHDOG=1 when systemd asks for it"))


@dataclass
class Config:
    bus: BusConfig = field(default_factory=BusConfig)
    node: NodeConfig = field(default_factory=NodeConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    navigation: dict = field(default_factory=dict, metadata=_m("NavConfig fields"))
    guidance: GuidanceServiceConfig = field(default_factory=GuidanceServiceConfig)
    outputs: OutputsConfig = field(default_factory=OutputsConfig)
    silence: SilenceConfig = field(default_factory=SilenceConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    service: ServiceConfig = field(default_factory=ServiceConfig)
    base_dir: str = field(default=".", metadata=_m("(set by the loader) directory of the file"))
    # built on load
    nav_config: NavConfig | None = field(default=None, repr=False)
    guidance_config: Any = field(default=None, repr=False)
    input_config: InputConfig | None = field(default=None, repr=False)   # the decoder's (input_config())


_DERIVED = ("nav_config", "guidance_config", "input_config", "base_dir")   # not YAML keys


# ---------------------------------------------------------------------------- validation

def _desc(v: Any) -> str:
    return repr(v) if not isinstance(v, (dict, list)) else type(v).__name__


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _bounds(v: float, meta: dict) -> str | None:
    parts = []
    if "gt" in meta:
        parts.append(f"> {meta['gt']}")
    if "ge" in meta:
        parts.append(f">= {meta['ge']}")
    if "le" in meta:
        parts.append(f"<= {meta['le']}")
    ok = (("gt" not in meta or v > meta["gt"]) and ("ge" not in meta or v >= meta["ge"])
          and ("le" not in meta or v <= meta["le"]))
    return None if ok else " and ".join(parts)


def _scalar(tp: Any, v: Any, path: str, meta: dict) -> Any:
    if tp is bool:
        if isinstance(v, bool):
            return v
        raise ConfigError(path, f"expected true or false, got {_desc(v)}")
    if tp is int:
        if isinstance(v, int) and not isinstance(v, bool):
            b = _bounds(v, meta)
            if b:
                raise ConfigError(path, f"expected an integer {b}, got {v!r}")
            return v
        raise ConfigError(path, f"expected an integer, got {_desc(v)}")
    if tp is float:
        if not _is_number(v) or not math.isfinite(v) or _bounds(v, meta):
            cond = " and ".join(f"{op} {meta[k]}" for k, op in (("gt", ">"), ("ge", ">="), ("le", "<="))
                                if k in meta)
            raise ConfigError(path, f"expected a number{' ' + cond if cond else ''}, got {_desc(v)}")
        return float(v)
    if tp is str:
        if isinstance(v, str):
            return v
        raise ConfigError(path, f"expected a string, got {_desc(v)}")
    if get_origin(tp) is Literal:
        choices = get_args(tp)
        if v in choices:
            return v
        raise ConfigError(path, f"expected one of {', '.join(map(str, choices))}, got {_desc(v)}")
    if tp is dict:
        if isinstance(v, dict):
            return v
        raise ConfigError(path, f"expected a mapping, got {_desc(v)}")
    raise ConfigError(path, f"unsupported type {tp}")


def _value(tp: Any, v: Any, path: str, meta: dict) -> Any:
    origin = get_origin(tp)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        args = get_args(tp)
        if v is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _value(a, v, path, meta)
            except ConfigError as exc:
                errors.append(exc.problem)
        raise ConfigError(path, errors[0] if len(errors) == 1 else " or ".join(errors))
    if origin is list:
        (item,) = get_args(tp)
        if not isinstance(v, list):
            raise ConfigError(path, f"expected a list, got {_desc(v)}")
        if "len" in meta and len(v) != meta["len"]:
            raise ConfigError(path, f"expected {meta['len']} entries, got {len(v)}")
        return [_value(item, x, f"{path}[{i}]", meta) for i, x in enumerate(v)]
    if dataclasses.is_dataclass(tp):
        return _section(tp, v, path)
    return _scalar(tp, v, path, meta)


def _section(cls: type, data: Any, path: str) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, f"expected a mapping, got {_desc(data)}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in fields(cls) if f.name not in _DERIVED}
    kw = {}
    for key, v in data.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in known:
            raise ConfigError(where, f"unknown key (known: {', '.join(sorted(known))})")
        kw[key] = _value(hints[key], v, where, dict(known[key].metadata))
    return cls(**kw)


# ---- generic mapping onto a foreign dataclass (NavConfig, GuidanceConfig)

def _like(default: Any, v: Any, path: str) -> Any:
    """Validate v against the type of a default value."""
    if isinstance(default, bool):
        return _scalar(bool, v, path, {})
    if isinstance(default, int) and not isinstance(default, FixMethod):
        return _scalar(int, v, path, {})
    if isinstance(default, float):
        return _scalar(float, v, path, {})
    if isinstance(default, str):
        return _scalar(str, v, path, {})
    if isinstance(default, tuple):
        if not isinstance(v, list) or len(v) != len(default):
            raise ConfigError(path, f"expected a list of {len(default)} numbers, got {_desc(v)}")
        return tuple(_scalar(float, x, f"{path}[{i}]", {}) for i, x in enumerate(v))
    if isinstance(default, dict):
        if not isinstance(v, dict):
            raise ConfigError(path, f"expected a mapping, got {_desc(v)}")
        out = dict(default)
        keys = list(default)
        for k, x in v.items():
            key = k
            if keys and isinstance(keys[0], FixMethod):
                try:
                    key = FixMethod[str(k).upper()]
                except KeyError:
                    raise ConfigError(f"{path}.{k}", "unknown fix method (known: "
                                      + ", ".join(m.name.lower() for m in FixMethod) + ")") from None
            out[key] = _scalar(float, x, f"{path}.{k}", {"gt": 0})
        return out
    if default is None:
        if v is None or _is_number(v):
            return None if v is None else float(v)
        raise ConfigError(path, f"expected a number or null, got {_desc(v)}")
    if dataclasses.is_dataclass(default):
        return _foreign(type(default), v, path, default)
    raise ConfigError(path, f"cannot be set from the configuration ({type(default).__name__})")


def _foreign(cls: type, data: Any, path: str, base: Any = None, skip: tuple = ()) -> Any:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, f"expected a mapping, got {_desc(data)}")
    base = base if base is not None else cls()
    known = {f.name for f in fields(cls) if f.init and f.name not in skip}
    kw = {}
    for key, v in data.items():
        where = f"{path}.{key}"
        if key not in known:
            raise ConfigError(where, f"unknown key (known: {', '.join(sorted(known))})")
        kw[key] = _like(getattr(base, key), v, where)
    try:
        return dataclasses.replace(base, **kw)
    except (ValueError, TypeError) as exc:
        key, sep, problem = str(exc).partition(": ")
        if sep and key in known:            # "field: problem" from the dataclass's own checks
            raise ConfigError(f"{path}.{key}", problem) from None
        raise ConfigError(path, str(exc)) from None


def _sources(v: list[int] | None) -> tuple[int, ...] | None:
    return None if v is None else tuple(v)


# the decoder's setting (canav.bus.inputs.InputConfig) -> the YAML key it comes from
INPUT_KEYS = {"gyro_axes": "sensors.imu.gyro_axes", "accel_axes": "sensors.imu.accel_axes",
              "imu_sources": "sensors.imu.sources", "pair_window": "sensors.imu.pairing_window",
              "gnss_sources": "sensors.gnss.sources", "gnss_rapid": "sensors.gnss.rapid",
              "fix_time_latency": "sensors.gnss.latency", "max_fix_latency": "sensors.gnss.max_latency",
              "speed_sources": "sensors.speed.sources", "steering_sources": "sensors.steering.sources"}


def input_config(s: SensorsConfig) -> InputConfig:
    """The CAN decoder's input settings from the YAML's sensors section: the one
    mapping (the daemon's pipeline, replay and calibrate all use it, through
    Config.input_config). Raises ConfigError naming the YAML key."""
    try:
        return InputConfig(gyro_axes=tuple(s.imu.gyro_axes), accel_axes=tuple(s.imu.accel_axes),
                           imu_sources=_sources(s.imu.sources), pair_window=s.imu.pairing_window,
                           gnss_sources=_sources(s.gnss.sources), gnss_rapid=s.gnss.rapid,
                           fix_time_latency=(s.gnss.latency == "utc"), max_fix_latency=s.gnss.max_latency,
                           speed_sources=_sources(s.speed.sources), steering_sources=_sources(s.steering.sources))
    except ValueError as exc:
        name, _, problem = str(exc).partition(": ")
        raise ConfigError(INPUT_KEYS.get(name, "sensors"), problem or str(exc)) from None


def config_from_dict(data: Any, base_dir: str | Path = ".") -> Config:
    """Validate a parsed YAML document into a Config (raises ConfigError)."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError("", f"the configuration must be a mapping, got {_desc(data)}")
    cfg = _section(Config, data, "")
    cfg.base_dir = str(base_dir)
    if cfg.bus.reconnect_max < cfg.bus.reconnect_min:
        raise ConfigError("bus.reconnect_max", "must be >= bus.reconnect_min")
    # sensors -> the CAN decoder's InputConfig (its checks: the axis mapping, the addresses)
    cfg.input_config = input_config(cfg.sensors)
    # navigation -> NavConfig, lever arms from the vehicle section
    nav = _foreign(NavConfig, cfg.navigation, "navigation",
                   skip=("imu_to_antenna_b", "imu_to_control_b", "imu_rotation"))
    # the mount rotation comes from the vehicle section; the latency state runs with
    # `latency: auto` (with utc/offset/off the configured mapping is taken as the truth)
    auto = cfg.sensors.gnss.latency == "auto"
    nav = dataclasses.replace(nav, imu_rotation=tuple(cfg.vehicle.imu_rotation),
                              latency_state=auto and cfg.navigation.get("latency_state", True))
    cfg.nav_config = nav.with_control_point_levers(cfg.vehicle.imu, cfg.vehicle.antenna)
    # guidance
    from canav.guidance.guidance import GuidanceConfig
    from canav.guidance.steering import ControllerConfig
    g = cfg.guidance
    if g.line is not None and g.line_file is not None:
        raise ConfigError("guidance.line_file", "give either guidance.line or guidance.line_file, not both")
    settings = dict(g.settings)
    ctl = settings.pop("controller", None)
    gc = _foreign(GuidanceConfig, settings, "guidance.settings", skip=("controller",))
    if ctl is not None:
        gc.controller = _foreign(ControllerConfig, ctl, "guidance.settings.controller")
    cfg.guidance_config = gc
    if g.line is not None or g.line_file is not None:
        load_line(cfg)      # fail on load, not when the daemon is running
    for k, p in cfg.outputs.priorities.items():
        if not isinstance(k, int) or isinstance(k, bool):
            raise ConfigError(f"outputs.priorities.{k}", "expected a PGN number as key")
        _scalar(int, p, f"outputs.priorities.{k}", {"ge": 0, "le": 7})
    return cfg


def load_line(cfg: Config):
    """The configured guidance line (None when there is none); raises ConfigError."""
    from canav.guidance.loaders import LineLoadError, line_from_config
    g = cfg.guidance
    try:
        if g.line is not None:
            return line_from_config(g.line, base_dir=cfg.base_dir, where="guidance.line")
        if g.line_file is not None:
            return line_from_config({"file": g.line_file, "select": g.line_select},
                                    base_dir=cfg.base_dir, where="guidance.line_file")
    except (LineLoadError, ValueError) as exc:
        text = str(exc)
        where, _, problem = text.partition(": ")
        raise ConfigError(where if problem else "guidance", problem or text) from None
    return None


def load_config(path: str | Path) -> Config:
    """Read and validate a YAML configuration file (raises ConfigError)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError("", f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ConfigError("", f"{path}: not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
    return config_from_dict(data, base_dir=path.resolve().parent)


def name_of(node: NodeConfig) -> int:
    """The 64-bit ISO 11783-5 NAME of the node section."""
    from canav.bus.address_claim import make_name
    return make_name(node.identity_number, node.manufacturer_code, node.function,
                     ecu_instance=node.ecu_instance, function_instance=node.function_instance,
                     device_class=node.device_class, device_class_instance=node.device_class_instance,
                     industry_group=node.industry_group, arbitrary_capable=node.arbitrary_address_capable)


def documented_keys(cls: type = Config, prefix: str = "") -> list[str]:
    """Dotted paths of every key of the service's own sections (for the example's test)."""
    out = []
    for f in fields(cls):
        if f.name in _DERIVED:
            continue
        p = f"{prefix}.{f.name}" if prefix else f.name
        tp = typing.get_type_hints(cls)[f.name]
        if dataclasses.is_dataclass(tp):
            out += documented_keys(tp, p)
        else:
            out.append(p)
    return out
