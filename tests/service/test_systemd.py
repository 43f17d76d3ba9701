"""systemd units: `systemd-analyze verify` and the security exposure (printed)."""

import configparser
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "canav.service"
NETWORK = ROOT / "systemd" / "80-can0.network"


def analyze():
    exe = shutil.which("systemd-analyze")
    if exe is None:
        pytest.fail("systemd-analyze not installed (apt-get install systemd)")
    return exe


@pytest.fixture()
def unit(tmp_path):
    canav = shutil.which("canav")
    assert canav, "canav not installed (pip install -e .)"
    p = tmp_path / "canav.service"
    p.write_text(UNIT.read_text().replace("/usr/local/bin/canav", canav))
    return p


def test_unit_verifies(unit):
    r = subprocess.run([analyze(), "verify", str(unit)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_unit_settings():
    text = UNIT.read_text()
    for line in ("Type=notify", "Restart=on-failure", "NoNewPrivileges=yes", "ProtectSystem=strict",
                 "DynamicUser=yes", "RestrictAddressFamilies=AF_CAN AF_UNIX", "IPAddressDeny=any",
                 "CapabilityBoundingSet=\n", "BindsTo=sys-subsystem-net-devices-can0.device"):
        assert line in text, line
    assert re.search(r"^WatchdogSec=\d+", text, re.M)


def test_security_exposure_is_low(unit, capsys):
    r = subprocess.run([analyze(), "security", "--offline=yes", str(unit)], capture_output=True, text=True,
                       timeout=120)
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", r.stdout + r.stderr)
    assert m, r.stdout + r.stderr
    score = float(m.group(1))
    with capsys.disabled():
        print(f"\nsystemd-analyze security: exposure {score}")
    assert score <= 2.0          # "OK" band of systemd's scale is < 2.0 ... 10 "UNSAFE"


def test_network_file():
    # systemd-analyze verify does not take .network files: check sections and keys
    cp = configparser.ConfigParser()
    cp.optionxform = str
    cp.read_string(NETWORK.read_text())
    assert cp["Match"]["Name"] == "can0"
    assert cp["CAN"]["BitRate"] == "250K"
    assert set(cp["CAN"]) <= {"BitRate", "RestartSec", "SamplePoint", "TripleSampling", "BusErrorReporting",
                              "ListenOnly", "Termination"}
