"""The operator control socket (a real UNIX socket in a temp dir) and `canav line`."""

import asyncio
import json
import logging
import math
import os
import shutil
import stat
import tempfile
import threading

import numpy as np
import pytest

from canav.cli import main as canav_main
from canav.guidance.control import ControlServer
from canav.guidance.guidance import Guidance, GuidanceConfig
from canav.guidance.solution import Disengage
from guidance_geo import nav_at


@pytest.fixture
def sock_dir():
    d = tempfile.mkdtemp(prefix="canav-", dir="/tmp")   # short: sun_path is 108 bytes
    yield d
    shutil.rmtree(d, ignore_errors=True)


async def ask(reader, writer, req):
    writer.write((json.dumps(req) + "\n").encode())
    await writer.drain()
    return json.loads(await reader.readline())


def test_socket_commands_take_effect_at_once(sock_dir, caplog):
    caplog.set_level(logging.INFO, logger="canav.guidance")
    path = os.path.join(sock_dir, "g.sock")
    g = Guidance(GuidanceConfig(swath_width=6.0), np.zeros(3))

    async def scenario():
        async with ControlServer(g, path):
            assert stat.S_ISSOCK(os.stat(path).st_mode)
            assert stat.S_IMODE(os.stat(path).st_mode) & 0o077 == 0
            r, w = await asyncio.open_unix_connection(path)
            rep = await ask(r, w, {"cmd": "set_a"})
            assert not rep["ok"] and "no valid control point" in rep["error"]
            g.update(nav_at(0.0, 0.0, t=0.0))
            rep = await ask(r, w, {"cmd": "set_a"})
            assert rep["ok"]
            g.update(nav_at(0.0, 40.0, t=10.0))
            rep = await ask(r, w, {"cmd": "set_b"})
            assert rep["ok"] and rep["line"]["type"] == "ab"
            assert rep["line"]["heading_deg"] == pytest.approx(0.0, abs=1e-6)
            # at once: the next solution uses the new line
            out = g.update(nav_at(0.5, 60.0, t=10.1))
            assert out.xte == pytest.approx(0.5, abs=1e-3) and out.line_name == "AB"
            rep = await ask(r, w, {"cmd": "shift", "metres": 0.2})
            assert rep["ok"] and rep["shift_m"] == pytest.approx(0.2)
            assert g.update(nav_at(0.5, 60.0, t=10.2)).xte == pytest.approx(0.3, abs=1e-3)
            rep = await ask(r, w, {"cmd": "swath", "n": 2})
            assert rep["ok"]
            assert g.update(nav_at(0.5, 60.0, t=10.3)).swath == 2
            assert (await ask(r, w, {"cmd": "swath", "n": "auto"}))["ok"]
            assert g.update(nav_at(0.5, 60.0, t=10.4)).swath == 0
            assert (await ask(r, w, {"cmd": "engage"}))["ok"]
            out = g.update(nav_at(0.5, 60.0, t=10.5))
            assert out.steer_intended
            rep = await ask(r, w, {"cmd": "status"})
            assert rep["status"]["engaged"] and rep["status"]["steer_intended"]
            assert rep["status"]["xte_m"] == pytest.approx(0.3, abs=1e-3)
            assert (await ask(r, w, {"cmd": "disengage"}))["ok"]
            assert g.update(nav_at(0.5, 60.0, t=10.6)).disengage == Disengage.NOT_ENGAGED
            # shift is seen from the cab: driving against the line, + right is the line's left
            assert g.update(nav_at(0.5, 60.0, t=10.61, yaw_deg=180.0)).xte == pytest.approx(-0.3, abs=1e-3)
            rep = await ask(r, w, {"cmd": "shift", "metres": 0.1})
            assert rep["shift_m"] == pytest.approx(0.1)
            assert g.update(nav_at(0.5, 60.0, t=10.62, yaw_deg=180.0)).xte == pytest.approx(-0.4, abs=1e-3)
            g.update(nav_at(0.0, 0.0, t=10.63))
            assert (await ask(r, w, {"cmd": "set_a"}))["ok"]
            rep = await ask(r, w, {"cmd": "aplus", "heading_deg": 90.0})
            assert rep["ok"] and rep["line"]["type"] == "aplus"
            out = g.update(nav_at(10.0, -1.0, t=10.7, yaw_deg=90.0))
            assert out.xte == pytest.approx(1.0, abs=1e-3)   # A at the origin; south = right
            # bad requests get an error and the connection stays usable
            for bad in ({"cmd": "shift"}, {"cmd": "shift", "metres": "x"}, {"cmd": "fly"},
                        {"cmd": "swath", "n": 1.5}, [1, 2]):
                rep = await ask(r, w, bad)
                assert not rep["ok"] and rep["error"]
            w.write(b"{not json\n")
            await w.drain()
            rep = json.loads(await r.readline())
            assert not rep["ok"] and "not JSON" in rep["error"]
            w.close()
            await w.wait_closed()
        assert not os.path.exists(path)

    asyncio.run(scenario())
    logged = " ".join(rec.getMessage() for rec in caplog.records)
    assert "point A set" in logged and "guidance line set" in logged
    assert "shifted by +0.200 m to the right" in logged and "swath 2 picked" in logged
    assert "engaged by the operator" in logged


def test_stale_socket_replaced_and_live_one_refused(sock_dir):
    path = os.path.join(sock_dir, "g.sock")
    g = Guidance(GuidanceConfig(), np.zeros(3))

    async def scenario():
        # a stale socket file (nobody listening) is replaced
        import socket
        s = socket.socket(socket.AF_UNIX)
        s.bind(path)
        s.close()
        async with ControlServer(g, path):
            with pytest.raises(FileExistsError, match="another process"):
                await ControlServer(g, path).start()

    asyncio.run(scenario())


def test_canav_line_cli(sock_dir, capsys):
    path = os.path.join(sock_dir, "g.sock")
    g = Guidance(GuidanceConfig(), np.zeros(3))
    g.update(nav_at(0.0, 0.0, t=0.0))
    ready = threading.Event()
    stop = None
    loop_box = {}

    def serve():
        async def main():
            nonlocal stop
            stop = asyncio.Event()
            loop_box["loop"] = asyncio.get_running_loop()
            async with ControlServer(g, path):
                ready.set()
                await stop.wait()
        asyncio.run(main())

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    assert ready.wait(5.0)
    try:
        assert canav_main(["line", "--socket", path, "set-a"]) == 0
        assert canav_main(["line", "--socket", path, "aplus", "45"]) == 0
        assert math.degrees(g.line.heading) == pytest.approx(45.0)
        assert canav_main(["line", "--socket", path, "shift", "-0.5"]) == 0
        assert g.tracker.shift == pytest.approx(-0.5)
        assert canav_main(["line", "--socket", path, "swath", "-3"]) == 0
        assert g.tracker.locked == -3
        assert canav_main(["line", "--socket", path, "engage"]) == 0 and g.engaged
        assert canav_main(["line", "--socket", path, "disengage"]) == 0 and not g.engaged
        capsys.readouterr()
        assert canav_main(["line", "--socket", path, "status"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["ok"] and out["status"]["line"]["type"] == "aplus"
        assert canav_main(["line", "--socket", path, "set-b"]) == 1        # B at the same place as A
        assert canav_main(["line", "--socket", os.path.join(sock_dir, "none.sock"), "status"]) == 2
    finally:
        loop_box["loop"].call_soon_threadsafe(stop.set)
        th.join(5.0)
