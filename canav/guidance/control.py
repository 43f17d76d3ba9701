"""Operator control of guidance over a local UNIX-domain socket (JSON lines).

The service hosts `ControlServer(guidance, path)`; there is no network
listener. Each request is one JSON object on one line, each reply likewise:

  {"cmd": "set_a"}                      A at the control point's current position
  {"cmd": "set_b"}                      B there too: the AB line becomes active
  {"cmd": "aplus", "heading_deg": 12.5} A+ line through A (or here) with a true heading
  {"cmd": "shift", "metres": -0.05}     move the line sideways (+ right as seen from the cab)
  {"cmd": "swath", "n": 3}              lock swath 3 ("n": "auto" -> nearest again)
  {"cmd": "engage"} / {"cmd": "disengage"}
  {"cmd": "status"}

Replies: {"ok": true, ...} or {"ok": false, "error": "..."}. Changes take
effect at once (the next navigation solution uses them) and are logged.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import socket
import stat
from pathlib import Path

from canav.guidance.guidance import Guidance
from canav.guidance.lines import LineError

log = logging.getLogger(__name__)

MAX_LINE = 64 * 1024
DEFAULT_SOCKET = os.environ.get("CANAV_GUIDANCE_SOCKET", "/run/canav/guidance.sock")


class CommandError(ValueError):
    pass


def _number(req: dict, key: str) -> float:
    if key not in req:
        raise CommandError(f"'{key}' missing")
    v = req[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CommandError(f"'{key}' must be a finite number, got {v!r}")
    return float(v)


def execute(guidance: Guidance, req: dict) -> dict:
    """Run one command against a Guidance object; returns the reply dict."""
    if not isinstance(req, dict):
        return {"ok": False, "error": "request must be a JSON object"}
    cmd = req.get("cmd")
    try:
        if cmd == "set_a":
            lat, lon, _ = guidance.set_a()
            reply = {"a_deg": [math.degrees(lat), math.degrees(lon)]}
        elif cmd == "set_b":
            reply = {"line": guidance.set_b().describe()}
        elif cmd == "aplus":
            reply = {"line": guidance.set_aplus(math.radians(_number(req, "heading_deg"))).describe()}
        elif cmd == "shift":
            reply = {"shift_m": guidance.shift(_number(req, "metres"))}
        elif cmd == "swath":
            n = req.get("n")
            if n == "auto" or n is None:
                guidance.pick_swath(None)
            elif isinstance(n, int) and not isinstance(n, bool):
                guidance.pick_swath(n)
            else:
                raise CommandError(f"'n' must be an integer or 'auto', got {n!r}")
            reply = {"swath": n if n is not None else "auto"}
        elif cmd == "engage":
            guidance.engage(True)
            reply = {}
        elif cmd == "disengage":
            guidance.engage(False)
            reply = {}
        elif cmd == "status":
            reply = {}
        else:
            raise CommandError(f"unknown command {cmd!r}")
    except (CommandError, LineError) as exc:
        log.info("operator command %r refused: %s", cmd, exc)
        return {"ok": False, "error": str(exc)}
    if cmd != "status":
        log.info("operator command %s: %s", cmd, {k: v for k, v in req.items() if k != "cmd"})
    return {"ok": True, **reply, "status": guidance.status()}


class ControlServer:
    def __init__(self, guidance: Guidance, path: str | os.PathLike):
        self.guidance = guidance
        self.path = Path(path)
        self._server: asyncio.base_events.Server | None = None
        self._clients: set[asyncio.Task] = set()

    async def start(self) -> None:
        self._remove_stale()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        old = os.umask(0o177)          # socket file rw for the owner only
        try:
            self._server = await asyncio.start_unix_server(self._client, path=str(self.path),
                                                           limit=MAX_LINE)
        finally:
            os.umask(old)
        log.info("guidance control socket listening at %s", self.path)

    def _remove_stale(self) -> None:
        try:
            st = self.path.lstat()
        except FileNotFoundError:
            return
        if not stat.S_ISSOCK(st.st_mode):
            raise FileExistsError(f"{self.path} exists and is not a socket")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(self.path))
        except OSError:
            self.path.unlink()   # nobody listening: a stale socket file
            return
        finally:
            probe.close()
        raise FileExistsError(f"{self.path}: another process is listening")

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            for task in list(self._clients):
                task.cancel()
            await asyncio.gather(*self._clients, return_exceptions=True)
            await self._server.wait_closed()
            self._server = None
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass

    async def __aenter__(self) -> "ControlServer":
        await self.start()
        return self

    async def __aexit__(self, *exc) -> None:
        await self.close()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        self._clients.add(task)
        try:
            while True:
                try:
                    raw = await reader.readline()
                except (asyncio.LimitOverrunError, ValueError):
                    writer.write(b'{"ok": false, "error": "request line too long"}\n')
                    await writer.drain()
                    break
                if not raw:
                    break
                if not raw.strip():
                    continue
                try:
                    req = json.loads(raw)
                    reply = execute(self.guidance, req)
                except json.JSONDecodeError as exc:
                    reply = {"ok": False, "error": f"not JSON: {exc.msg}"}
                writer.write(json.dumps(reply, default=_jsonable).encode() + b"\n")
                await writer.drain()
        except ConnectionError:
            pass
        except asyncio.CancelledError:
            pass   # server closing: end this connection quietly (top of the handler task)
        finally:
            self._clients.discard(task)
            writer.close()


def _jsonable(v):
    if hasattr(v, "item"):
        return v.item()
    if hasattr(v, "tolist"):
        return v.tolist()
    return str(v)


def send_command(path: str | os.PathLike, req: dict, timeout: float = 3.0) -> dict:
    """Client side (used by `canav line`): one request, one reply."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        s.connect(str(path))
        s.sendall(json.dumps(req).encode() + b"\n")
        buf = b""
        while not buf.endswith(b"\n"):
            chunk = s.recv(65536)
            if not chunk:
                break
            buf += chunk
    if not buf:
        raise ConnectionError(f"{path}: no reply")
    return json.loads(buf)
