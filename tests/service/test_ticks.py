"""The tick rule the daemon and `canav replay` share (canav.service.ticks): a tick
runs after every frame stamped before it and before every frame stamped at or
after it; the daemon follows it for frames its loop reads late."""

import math

import can

from canav.bus.candump import recorded_time
from canav.service.config import config_from_dict
from canav.service.daemon import Daemon
from canav.service.pipeline import TICK
from canav.service.replay import run_frames
from canav.service.ticks import BACK_JUMP, MAX_GAP_TICKS, TickClock


def test_ticks_at_or_before_a_frame_run_once_in_order():
    c = TickClock()
    assert c.due(10.01) == ()                      # the first time starts the ticks after it
    assert c.next_tick() == 10.05
    assert c.due(10.049) == ()
    assert c.due(10.05) == [10.05]                 # a frame stamped at the tick: the tick first
    assert c.due(10.05) == ()                      # once
    got = c.due(10.26)
    assert got == [10.10, 10.15, 10.20, 10.25] or all(math.isclose(a, b) for a, b in
                                                     zip(got, [10.10, 10.15, 10.20, 10.25]))
    assert len(got) == 4
    assert math.isclose(c.next_tick(), 10.30)


def test_clock_going_back_restarts_and_a_long_gap_resumes():
    c = TickClock()
    c.start(100.0)
    c.due(101.0)
    assert c.due(101.0 - BACK_JUMP - 0.1) == ()    # back by more than BACK_JUMP: restart after it
    assert math.isclose(c.next_tick(), math.floor((101.0 - BACK_JUMP - 0.1) / TICK) * TICK + TICK)
    c.start(0.0)
    got = c.due(1000.0)                            # 20000 ticks of gap
    assert len(got) == MAX_GAP_TICKS and math.isclose(got[0], TICK)
    assert 1000.0 < c.next_tick() <= 1000.0 + TICK + 1e-9   # then time resumes after the frame


class _Calls:
    """A pipeline that notes what it is asked to do."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, float]] = []
        self.claimer = type("Claimer", (), {"name": 0})()
        self.started = True
        self.unfinished = False

    def tick(self, t):
        self.calls.append(("tick", round(t, 6)))
        return []

    def process(self, msg, split=False):
        self.calls.append(("frame", msg.timestamp))
        return []


def test_daemon_runs_the_ticks_a_late_frame_passes_before_it_as_replay_does():
    """Frames read late (a busy loop) and in bursts: the daemon, before each frame,
    runs the ticks its timestamp has passed, so it asks the pipeline for exactly
    what `canav replay` asks on the recorded frames."""
    frames = []
    t = 5000.0
    for i in range(60):        # a 10 Hz sensor with jitter and one 0.4 s hole
        t += 0.1 + (0.03 if i % 7 == 3 else 0.0) + (0.4 if i == 30 else 0.0)
        # stamped as the recording keeps them (microseconds), which replay reads
        frames += [can.Message(timestamp=recorded_time(t), arbitration_id=0x0CF02A80),
                   can.Message(timestamp=recorded_time(t + 0.0004), arbitration_id=0x08F02D80)]
    daemon = Daemon(config_from_dict({"bus": {"interface": "virtual", "channel": "ticks-test"}}),
                    install_signals=False)
    daemon.pipeline = live = _Calls()
    for m in frames:
        daemon._on_message(can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id))
    replayed = _Calls()
    list(run_frames(replayed, frames))
    # replay ticks once more after its last frame
    assert live.calls == replayed.calls[:len(live.calls)]
    assert len(replayed.calls) - len(live.calls) == 1
    assert sum(1 for c in live.calls if c[0] == "tick") >= 60
