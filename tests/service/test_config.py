"""Configuration: the example loads, every key is documented, errors name the key."""

from pathlib import Path

import pytest
import yaml

from canav.service.config import ConfigError, config_from_dict, documented_keys, load_config

EXAMPLE = Path(__file__).resolve().parents[2] / "config" / "canav.example.yaml"


def test_example_loads_and_lever_arms_are_relative_to_the_imu():
    cfg = load_config(EXAMPLE)
    # antenna - imu = (1.5, 0, -3) - (0.5, 0, -1)
    assert cfg.nav_config.imu_to_antenna_b == (1.0, 0.0, -2.0)
    assert cfg.nav_config.imu_to_control_b == (-0.5, -0.0, 1.0)
    assert cfg.guidance_config.swath_width == 6.0


def test_example_documents_every_key():
    data = yaml.safe_load(EXAMPLE.read_text())
    for path in documented_keys():
        node = data
        for part in path.split("."):
            assert isinstance(node, dict) and part in node, f"{path} missing from the example"
            node = node[part]


@pytest.mark.parametrize("doc, path, words", [
    ({"outputs": {"rates": {"position_rapid": "fast"}}}, "outputs.rates.position_rapid", "number >= 0"),
    ({"silence": {"imu": 0}}, "silence.imu", "> 0"),
    ({"bus": {"bitrat": 250000}}, "bus.bitrat", "unknown key"),
    ({"navigation": {"imu": {"gyro_nois": 1.0}}}, "navigation.imu.gyro_nois", "unknown key"),
    ({"navigation": {"imu_to_antenna_b": [1, 2, 3]}}, "navigation.imu_to_antenna_b", "unknown key"),
    ({"vehicle": {"imu": [0.5, 0.0]}}, "vehicle.imu", "3 entries"),
    ({"node": {"preferred_address": 300}}, "node.preferred_address", "<= 253"),
    ({"sensors": {"imu": {"gyro_axes": ["+roll", "+roll", "+yaw"]}}}, "sensors.imu.gyro_axes", "once"),
    ({"sensors": {"gnss": {"latency": "sometimes"}}}, "sensors.gnss.latency", "offset"),
    ({"guidance": {"line": {"type": "ab", "a": [52.0, 10.0]}}}, "guidance.line.b", "missing"),
    ({"navigation": {"gnss": {"sigma_by_method": {"rtk": 0.1}}}}, "navigation.gnss.sigma_by_method.rtk",
     "unknown fix method"),
    ({"bus": {"receive_own_messages": "no"}}, "bus.receive_own_messages", "true or false"),
    ({"navigation": {"alignment": {"window": -1.0}}}, "navigation.alignment.window", "> 0"),
    ({"navigation": {"alignment": {"min_level_samples": 0}}}, "navigation.alignment.min_level_samples", ">= 1"),
    ({"navigation": {"alignment": {"windw": 1.0}}}, "navigation.alignment.windw", "unknown key"),
    ({"navigation": {"gnss_filter": {"fading_confidence": 1.5}}}, "navigation.gnss_filter.fading_confidence",
     "(0, 1)"),
    ({"navigation": {"gnss_filter": {"jerk_rate_psd_h": 0.0}}}, "navigation.gnss_filter.jerk_rate_psd_h", "> 0"),
    ({"navigation": {"reacquire_hold": -1.0}}, "navigation.reacquire_hold", ">= 0"),
    ({"navigation": {"gate_position_in_run": 30.0}}, "navigation.gate_position_in_run", "<= gate_position"),
    ({"navigation": {"latency_turn_window": 0.0}}, "navigation.latency_turn_window", "> 0"),
    ({"navigation": {"latency_turn_window": 2.0}}, "navigation.latency_turn_window", "<= history_length"),
    ([1, 2], "", "mapping"),
])
def test_errors_name_the_key_path(doc, path, words):
    with pytest.raises(ConfigError) as exc:
        config_from_dict(doc)
    assert exc.value.path == path
    assert words in str(exc.value)
    if path:
        assert str(exc.value).startswith(path + ":")


def test_alignment_and_gnss_filter_settings_reach_the_navigator():
    from canav.nav.config import NavConfig
    from canav.nav.navigator import Navigator
    assert load_config(EXAMPLE).nav_config.alignment == NavConfig().alignment   # the example shows the defaults
    cfg = config_from_dict({"navigation": {"alignment": {"min_heading_speed": 1.5, "accel_std_max": 0.2},
                                           "gnss_filter": {"jerk_rate_psd_h": 0.3, "adaptive": False}}})
    nav = Navigator(cfg.nav_config)
    assert nav.aligner.cfg.min_heading_speed == 1.5 and nav.detector.cfg.accel_std_max == 0.2
    assert nav.gnss_filter.cfg.jerk_rate_psd_h == 0.3 and nav.gnss_filter.cfg.adaptive is False


def test_navigation_section_reaches_navconfig():
    cfg = config_from_dict({"navigation": {"nhc": False, "coast_limit": 12.5, "imu": {"gyro_noise": 0.002},
                                           "gnss": {"sigma_by_method": {"rtk_float": 0.3}}}})
    from canav.samples import FixMethod
    assert cfg.nav_config.nhc is False
    assert cfg.nav_config.coast_limit == 12.5
    assert cfg.nav_config.imu.gyro_noise == 0.002
    assert cfg.nav_config.gnss.sigma_by_method[FixMethod.RTK_FLOAT] == 0.3
    assert cfg.nav_config.gnss.sigma_by_method[FixMethod.RTK_FIXED] == 0.01   # default kept


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("bus: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
