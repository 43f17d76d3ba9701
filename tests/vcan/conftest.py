"""Real kernel SocketCAN (vcan0): run inside User-Mode Linux with

    tools/uml-run python -m pytest tests/vcan -q

Outside (no AF_CAN in the kernel, or no vcan0) every test here is skipped with
the reason."""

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
    for item in items:
        if "tests/vcan" in str(item.fspath).replace(os.sep, "/"):
            item.add_marker(pytest.mark.vcan)
            if reason:
                item.add_marker(pytest.mark.skip(reason=reason))
