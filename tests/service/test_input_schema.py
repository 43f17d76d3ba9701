"""One input-settings schema: the YAML's sensors section is the only description
of the CAN inputs (sources, IMU axes, pairing window, GNSS rapid/latency); the
decoder's InputConfig is built from it once, on load (Config.input_config), and
the daemon's pipeline and calibrate both use that one object."""

import dataclasses

import pytest

from canav.bus.inputs import InputConfig
from canav.service.config import INPUT_KEYS, ConfigError, config_from_dict, documented_keys
from canav.service.pipeline import Pipeline


def test_every_decoder_setting_comes_from_a_documented_yaml_key():
    keys = set(documented_keys())
    decoder = {f.name for f in dataclasses.fields(InputConfig)}
    for name, key in INPUT_KEYS.items():
        assert name in decoder, name
        assert key in keys, key


def test_defaults_are_the_decoders_own():
    cfg = config_from_dict({})
    ref = InputConfig(fix_time_latency=False)    # latency "auto": t_meas from the fix-time mapper
    assert cfg.input_config == ref
    assert cfg.sensors.imu.pairing_window == InputConfig.pair_window
    assert tuple(cfg.sensors.imu.gyro_axes) == InputConfig.gyro_axes


def test_settings_reach_the_decoder_and_the_pipeline_uses_the_loaded_object():
    cfg = config_from_dict({"sensors": {"imu": {"sources": [0x80], "pairing_window": 0.004,
                                                "gyro_axes": ["-pitch", "+roll", "+yaw"]},
                                        "gnss": {"sources": [28], "rapid": "never", "latency": "utc",
                                                 "max_latency": 0.5},
                                        "speed": {"sources": [240]}, "steering": {"sources": [19]}}})
    ic = cfg.input_config
    assert (ic.imu_sources, ic.gnss_sources, ic.speed_sources, ic.steering_sources) == ((0x80,), (28,), (240,), (19,))
    assert ic.pair_window == 0.004 and ic.gnss_rapid == "never" and ic.fix_time_latency and ic.max_fix_latency == 0.5
    assert ic.gyro_axes == ("-pitch", "+roll", "+yaw")
    p = Pipeline(cfg)
    assert p.decoder.config == dataclasses.replace(ic, machine_status=True)


@pytest.mark.parametrize("sensors, key", [
    ({"imu": {"gyro_axes": ["+roll", "+roll", "+yaw"]}}, "sensors.imu.gyro_axes"),
    ({"imu": {"accel_axes": ["+lateral", "+sideways", "+vertical"]}}, "sensors.imu.accel_axes"),
    ({"imu": {"pairing_window": 0.0}}, "sensors.imu.pairing_window"),
    ({"gnss": {"rapid": "sometimes"}}, "sensors.gnss.rapid"),
    ({"gnss": {"sources": [254]}}, "sensors.gnss.sources"),
])
def test_a_bad_setting_fails_on_load_naming_its_key(sensors, key):
    with pytest.raises(ConfigError) as e:
        config_from_dict({"sensors": sensors})
    assert e.value.path == key
