"""Every file, parse and argument error of decode, replay, simulate, demo and
evaluate: one line naming the file (and line) and the problem, exit status 2,
no traceback, the input untouched."""

import os
import socket

import pytest

from canav.cli import build_parser, main
from canav.service.replay import format_candump


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:          # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture()
def log(tmp_path, short_frames):
    p = tmp_path / "in.log"
    p.write_text("".join(format_candump(m, "can0") + "\n" for m in short_frames[:400]))
    return p


@pytest.fixture()
def cfg(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("bus: {interface: virtual}\n")
    return p


def _npz_bytes() -> bytes:
    import io

    import numpy as np
    buf = io.BytesIO()
    np.savez_compressed(buf, t=np.arange(100.0))
    return buf.getvalue()


def _bad_files(tmp_path, log):
    text = log.read_text()
    lines = text.splitlines(keepends=True)
    files = {
        "cut": (text[: len(text) - 20], None),                       # cut mid-line at the end
        "text": ("hello\nthis is not a CAN log\n", ":1: not a candump frame: 'hello'"),
        "binary": (bytes(range(256)) * 4, "binary"),
        "npz": (_npz_bytes(), "binary"),
        "empty": ("", "empty"),
        "oneline": ("".join(lines[:50]) + "garbage here\n" + "".join(lines[50:]), ":51:"),
    }
    out = {}
    for name, (content, _) in files.items():
        p = tmp_path / (f"{name}.npz" if name == "npz" else f"{name}.log")
        (p.write_bytes if isinstance(content, bytes) else p.write_text)(content)
        out[name] = p
    return out, {k: v[1] for k, v in files.items()}


# ---------------------------------------------------------------- decode

def test_decode_bad_files(tmp_path, log, capsys):
    files, expect = _bad_files(tmp_path, log)
    for name in ("text", "binary", "npz", "empty"):
        before = files[name].read_bytes()
        code, out, err = run(capsys, "decode", str(files[name]))
        line = one_line(err)
        assert code == 2 and str(files[name]) in line and expect[name] in line, (name, err)
        assert out == "" and files[name].read_bytes() == before
    code, out, err = run(capsys, "decode", str(tmp_path / "missing.log"))
    assert code == 2 and "missing.log: no such file" in one_line(err)


def test_decode_cut_log_and_bad_line_reported_strict_fails(tmp_path, log, capsys):
    files, _ = _bad_files(tmp_path, log)
    code, out, err = run(capsys, "decode", str(files["cut"]))
    assert code == 0 and out.count("\n") > 100
    line = one_line(err)
    n_lines = files["cut"].read_text().count("\n") + 1
    assert f"line {n_lines}" in line and "incomplete last line" in line and "1 line(s) not parsed" in line
    code, _, err = run(capsys, "decode", "--strict", str(files["cut"]))
    assert code == 2 and "not parsed" in one_line(err)
    code, _, err = run(capsys, "decode", str(files["oneline"]))
    assert code == 0 and "line 51: not a candump frame: 'garbage here'" in one_line(err)


def test_decode_incomplete_fast_packet_at_the_end(tmp_path, log, capsys):
    lines = log.read_text().splitlines(keepends=True)
    # the log starts with a 129029 fast packet (7 frames): keep its first 3
    assert all("0DF8051C#" in ln for ln in lines[:7])
    p = tmp_path / "fp.log"
    p.write_text("".join(lines[:3]))
    code, out, err = run(capsys, "decode", str(p))
    assert code == 0 and "1 incomplete fast packet(s), at the end: PGN 129029 from 0x1C" in one_line(err)
    code, out, err = run(capsys, "decode", "--strict", str(p))
    assert code == 2


def test_decode_pgn_names(log, capsys):
    code, out, err = run(capsys, "decode", "--pgn", "ari", str(log))
    assert code == 0 and out and all("PGN  61482" in ln for ln in out.splitlines())
    code, out, err = run(capsys, "decode", "--pgn", "ARI", "--pgn", "0x1F805", str(log))
    assert code == 0 and {ln.split()[3] for ln in out.splitlines()} == {"61482", "129029"}
    code, out, err = run(capsys, "decode", "--pgn", "papr", str(log))
    line = one_line(err)
    assert code == 2 and "--pgn papr" in line and "ARI (61482)" in line


def test_decode_json_rounded_to_resolution_dates_as_dates(log, capsys):
    import json
    code, out, _ = run(capsys, "decode", "--json", "--pgn", "GnssPositionData", str(log))
    rec = json.loads(out.splitlines()[0])
    sig = rec["signals"]
    assert sig["Date"]["value"] == 20800 and sig["Date"]["text"] == "2026-12-13"    # 20800 days after 1970-01-01
    hdop = sig["Hdop"]["value"]            # resolution 0.01: no float noise
    assert hdop == round(hdop, 2) and len(repr(hdop)) <= 5
    code, out, _ = run(capsys, "decode", "--pgn", "GnssPositionData", str(log))
    assert "Date=2026-12-13" in out.splitlines()[0]


# ---------------------------------------------------------------- replay

def test_replay_refuses_its_input_as_output(tmp_path, log, cfg, capsys):
    before = log.read_bytes()
    link = tmp_path / "hardlink.log"
    os.link(log, link)
    for out in (log, tmp_path / "." / "in.log", link):
        code, _, err = run(capsys, "replay", str(log), "--config", str(cfg), "--out", str(out))
        assert code == 2 and "refusing to overwrite" in one_line(err)
        assert log.read_bytes() == before
    code, _, err = run(capsys, "replay", str(log), "--config", str(cfg), "--out", str(cfg))
    assert code == 2 and cfg.read_text() == "bus: {interface: virtual}\n"


def test_replay_bad_logs_name_the_line(tmp_path, log, cfg, capsys):
    files, expect = _bad_files(tmp_path, log)
    for name in ("oneline", "text", "binary", "npz", "empty"):
        out = tmp_path / f"out-{name}.log"
        before = files[name].read_bytes()
        code, _, err = run(capsys, "replay", str(files[name]), "--config", str(cfg), "--out", str(out))
        line = one_line(err)
        assert code == 2 and str(files[name]) in line and expect[name] in line, (name, err)
        assert not out.exists() and files[name].read_bytes() == before     # checked before any output
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_replay_bad_python_can_format(tmp_path, cfg, capsys):
    p = tmp_path / "bad.blf"
    p.write_bytes(b"junk\x00\x01\x02")
    code, _, err = run(capsys, "replay", str(p), "--config", str(cfg), "--out", str(tmp_path / "o.log"))
    assert code == 2 and "bad.blf: cannot read as a .blf log" in one_line(err)
    assert not (tmp_path / "o.log").exists() and p.read_bytes() == b"junk\x00\x01\x02"


def test_replay_missing_files_and_directories(tmp_path, log, cfg, capsys):
    code, _, err = run(capsys, "replay", str(tmp_path / "nope.log"), "--config", str(cfg), "--out",
                       str(tmp_path / "o.log"))
    assert code == 2 and "nope.log: no such file" in one_line(err)
    code, _, err = run(capsys, "replay", str(log), "--config", str(tmp_path / "nope.yaml"), "--out",
                       str(tmp_path / "o.log"))
    assert code == 2 and "nope.yaml" in one_line(err)
    code, _, err = run(capsys, "replay", str(log), "--config", str(cfg), "--out", str(tmp_path / "no" / "o.log"))
    assert code == 2 and "directory" in one_line(err) and "does not exist" in err


def test_replay_cut_last_line_is_skipped_and_said(tmp_path, log, cfg, capsys):
    files, _ = _bad_files(tmp_path, log)
    out = tmp_path / "o.log"
    code, _, err = run(capsys, "replay", str(files["cut"]), "--config", str(cfg), "--out", str(out))
    assert code == 0 and out.stat().st_size > 0
    assert "incomplete last line" in err and "skipped" in err


def test_replay_failure_keeps_the_previous_output(tmp_path, log, cfg, capsys):
    out = tmp_path / "o.log"
    out.write_text("previous\n")
    files, _ = _bad_files(tmp_path, log)
    code, _, _ = run(capsys, "replay", str(files["text"]), "--config", str(cfg), "--out", str(out))
    assert code == 2 and out.read_text() == "previous\n"


# ---------------------------------------------------------------- simulate, demo, evaluate

def test_simulate_arguments_and_outputs_checked_first(tmp_path, capsys):
    code, out, err = run(capsys, "simulate", "--imu-rate", "0", "--out", str(tmp_path / "x.npz"))
    assert code == 2 and "--imu-rate: must be > 0" in one_line(err)
    code, out, err = run(capsys, "simulate", "--out", str(tmp_path / "missing" / "x.npz"))
    assert code == 2 and "missing" in one_line(err) and out == ""        # before simulating
    code, out, err = run(capsys, "simulate", "--scenario", "papr", "--out", str(tmp_path / "x.npz"))
    assert code == 2 and "papr" in one_line(err) and "paper" in err
    code, out, err = run(capsys, "simulate", "--candump", str(tmp_path / "d"), "--out", str(tmp_path / "d"))
    assert code == 2


def test_demo_bad_scenario_and_output(capsys):
    code, out, err = run(capsys, "demo", "--scenario", "papr")
    assert code == 2 and "--scenario papr" in one_line(err) and out == ""
    code, out, err = run(capsys, "demo", "--out", "/proc/nope")
    assert code == 2 and "/proc/nope" in one_line(err) and out == ""


def test_evaluate_bad_seeds(capsys):
    code, out, err = run(capsys, "evaluate", "--seeds", "1-")
    assert code == 2 and "--seeds '1-'" in one_line(err)


# ---------------------------------------------------------------- run without SocketCAN

def _has_af_can() -> bool:
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
        return True
    except (OSError, AttributeError):
        return False


@pytest.mark.skipif(_has_af_can(), reason="this kernel has SocketCAN")
def test_run_without_socketcan_says_what_is_missing_and_exits(tmp_path):
    import subprocess
    import sys
    c = tmp_path / "sc.yaml"
    c.write_text("bus: {interface: socketcan, channel: can0}\n")
    r = subprocess.run([sys.executable, "-m", "canav.cli", "run", "--config", str(c)], capture_output=True,
                       text=True, timeout=120)       # in a process of its own: it sets up logging
    err = r.stderr
    assert r.returncode == 1 and "Traceback" not in err
    assert "no SocketCAN" in err and "modprobe vcan" in err and "ip link add dev can0 type vcan" in err


def test_socketcan_problem_fatal_or_waiting(tmp_path, monkeypatch):
    from canav.service import daemon
    if not _has_af_can():
        fatal, msg = daemon.socketcan_problem("can0")
        assert fatal and "modprobe" in msg
        return
    root = tmp_path
    (root / "sys/class/net/can0").mkdir(parents=True)
    (root / "sys/class/net/can0/flags").write_text("0x80\n")           # down
    fatal, msg = daemon.socketcan_problem("can0", str(root))
    assert not fatal and "is down" in msg
    fatal, msg = daemon.socketcan_problem("vcan7", str(root))           # no vcan module
    assert fatal and "modprobe vcan" in msg
    fatal, msg = daemon.socketcan_problem("can1", str(root))            # adapter unplugged: wait
    assert not fatal


# ---------------------------------------------------------------- readable

def test_version_and_help_for_every_option(capsys):
    from canav import __version__
    code, out, err = run(capsys, "--version")
    assert code == 0 and out.strip() == f"canav {__version__}"
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = []
    for name, p in sub.choices.items():
        for a in p._actions:
            if a.help is None and a.dest != "help" and a.__class__.__name__ != "_SubParsersAction":
                missing.append(f"{name} {'/'.join(a.option_strings) or a.dest}")
    assert not missing, missing


def test_python_dash_m_canav_is_the_command():
    import subprocess
    import sys
    from canav import __version__
    r = subprocess.run([sys.executable, "-m", "canav", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"canav {__version__}"
    r = subprocess.run([sys.executable, "-m", "canav", "decode", "/nonexistent.log"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "/nonexistent.log" in r.stderr and "Traceback" not in r.stderr


def test_simulate_list_is_a_table(capsys):
    from canav.sim.scenario import SCENARIOS
    code, out, _ = run(capsys, "simulate", "--list")
    lines = out.splitlines()
    assert code == 0 and lines[0].split()[:3] == ["scenario", "IMU", "passes"] and set(lines[1]) <= {"-", " "}
    assert [ln.split()[0] for ln in lines[2:]] == list(SCENARIOS)
    assert "=" not in out and "((" not in out          # no Python reprs
