"""Real kernel SocketCAN (vcan0): run inside User-Mode Linux with

    tools/uml-run python -m pytest tests/vcan -q

Outside (no AF_CAN in the kernel, or no vcan0) every test here is skipped with
the reason, unless CANAV_REQUIRE_VCAN=1 (as tools/run-tests sets it): then the run
stops with the reason and exit status 1, so a CI run that lost its kernel stack cannot
pass by skipping."""

import os
import shutil
import socket

import pytest

CHANNEL = os.environ.get("CANAV_VCAN", "vcan0")


def _why_not() -> str | None:
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (AttributeError, OSError) as exc:
        return f"no SocketCAN in this kernel ({exc}); run tests/vcan with tools/uml-run"
    try:
        s.bind((CHANNEL,))
    except OSError as exc:
        return f"{CHANNEL} not available ({exc}); run tests/vcan with tools/uml-run"
    finally:
        s.close()
    for tool in ("candump", "canplayer", "cangen", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} not installed (apt-get install can-utils iproute2)"
    return None


def pytest_collection_modifyitems(config, items):
    reason = _why_not()
    if reason and os.environ.get("CANAV_REQUIRE_VCAN") == "1" and any(
            "tests/vcan" in str(i.fspath).replace(os.sep, "/") for i in items):
        pytest.exit(f"CANAV_REQUIRE_VCAN=1 but {reason}", returncode=1)
    for item in items:
        if "tests/vcan" in str(item.fspath).replace(os.sep, "/"):
            item.add_marker(pytest.mark.vcan)
            if reason:
                item.add_marker(pytest.mark.skip(reason=reason))
