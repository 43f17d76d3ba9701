"""`canav line`: operator control of the running service's guidance line.

  canav line [--socket PATH] set-a | set-b | aplus HEADING_DEG | shift METRES |
             swath N|auto | engage | disengage | status
"""

from __future__ import annotations

import argparse
import json
import sys

from canav.guidance.control import DEFAULT_SOCKET, send_command


def _swath(v: str):
    if v == "auto":
        return "auto"
    try:
        return int(v)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"swath must be an integer or 'auto', got {v!r}") from exc


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("line", help="set A/B, A+, shift, swath, engage; query guidance status",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--socket", default=DEFAULT_SOCKET, help=f"control socket (default {DEFAULT_SOCKET})")
    p.add_argument("--timeout", type=float, default=3.0, help="reply timeout [s]")
    sub = p.add_subparsers(dest="action", required=True)
    sub.add_parser("set-a", help="point A at the current control point position")
    sub.add_parser("set-b", help="point B here; the AB line becomes active")
    a = sub.add_parser("aplus", help="A+ line through A (or here) with a true heading")
    a.add_argument("heading_deg", type=float)
    s = sub.add_parser("shift", help="shift the line sideways [m], + to the right as seen from the cab")
    s.add_argument("metres", type=float)
    w = sub.add_parser("swath", help="lock swath N, or 'auto' for the nearest")
    w.add_argument("n", type=_swath)
    sub.add_parser("engage", help="engage steering")
    sub.add_parser("disengage", help="disengage steering")
    sub.add_parser("status", help="print the guidance status (JSON)")
    p.set_defaults(func=run)
    return p


def request_of(args) -> dict:
    act = args.action
    if act == "aplus":
        return {"cmd": "aplus", "heading_deg": args.heading_deg}
    if act == "shift":
        return {"cmd": "shift", "metres": args.metres}
    if act == "swath":
        return {"cmd": "swath", "n": args.n}
    return {"cmd": act.replace("-", "_")}


def run(args) -> int:
    try:
        reply = send_command(args.socket, request_of(args), timeout=args.timeout)
    except (OSError, ValueError) as exc:
        print(f"canav line: cannot talk to {args.socket}: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(reply, indent=2, sort_keys=True))
    if not reply.get("ok"):
        print(f"canav line: {reply.get('error')}", file=sys.stderr)
        return 1
    return 0
