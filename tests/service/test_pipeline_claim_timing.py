"""ISO 11783-5 claim timing through the pipeline (what replay and the daemon send):
request first, the claim after the NAME's pseudo-random delay, nothing else from
our address until 250 ms after the claim."""

from canav.bus import j1939 as J
from canav.bus.address_claim import CLAIM_WAIT, AddressClaimer
from canav.service.config import name_of
from canav.service.daemon import TICK_LAG
from canav.service.pipeline import CLAIM_MARGIN, TICK, Pipeline
from canav.service.replay import run_frames
from canav.service.ticks import TickClock


def test_request_delay_claim_window(short_frames, run_config):
    cfg = run_config()
    pipe = Pipeline(cfg)
    out = list(run_frames(pipe, short_frames[:3000]))
    delay = AddressClaimer(name_of(cfg.node), cfg.node.preferred_address)
    delay.start(0.0)
    d = delay.claim_delay
    assert 0.0 <= d <= 0.153
    req, cl = out[0], out[1]
    assert J.pgn_of(req.arbitration_id) == J.PGN_REQUEST and J.source_of(req.arbitration_id) == J.NULL_ADDRESS
    assert J.pgn_of(cl.arbitration_id) == J.PGN_ADDRESS_CLAIMED
    assert int.from_bytes(cl.data, "little") == name_of(cfg.node)
    # the claim leaves at the first frame or tick at or after the delay: no earlier, and
    # no later than the next of them (10 Hz sensors: the ticks every TICK of log time)
    gap = cl.timestamp - req.timestamp
    assert d - 1e-9 <= gap <= d + TICK + 1e-9, (gap, d)
    rest = [m for m in out[2:] if J.pgn_of(m.arbitration_id) not in (J.PGN_ADDRESS_CLAIMED, J.PGN_REQUEST)]
    assert rest and min(m.timestamp for m in rest) >= cl.timestamp + 0.25


def test_claim_margin_covers_the_daemons_tick_lag():
    assert CLAIM_MARGIN >= TICK_LAG


def _daemon_wire(pipe, frames, t0):
    """(wire time, frame) of what the daemon sends on an idle machine: each frame read
    at its timestamp, the ticks its timestamp has passed run before it; between frames
    a tick runs TICK_LAG after its time on the receive clock (Daemon._ticker)."""
    clock = TickClock()
    sent = [(t0, m) for m in pipe.start(t0)]
    clock.start(t0)
    for msg in frames:
        t = msg.timestamp
        for tick in clock.due(t - TICK_LAG):       # the ticker, before the frame is read
            sent += [(tick + TICK_LAG, m) for m in pipe.tick(tick)]
        for tick in clock.due(t):                  # the frame's own ticks
            sent += [(t, m) for m in pipe.tick(tick)]
        sent += [(t, m) for m in pipe.process(msg)]
    return sent


def test_claim_sent_from_a_late_tick_keeps_250_ms_on_the_wire(short_frames, run_config):
    """A claim sent from a tick between frames leaves TICK_LAG after the tick's time,
    the `now` its contention window starts at. A window of 250 ms from that `now`
    let the outputs of an IMU frame stamped 230-250 ms after the claim left go out
    (tests/vcan saw 235 ms in one CI run). With CLAIM_MARGIN nothing else leaves
    within 250 ms of the claim on the wire, for starts spread over one IMU interval."""
    cfg = run_config()
    frames = [m for m in short_frames[:200] if m.timestamp < short_frames[0].timestamp + 1.0]
    from_ticker = 0
    for i in range(25):
        t0 = frames[0].timestamp - 0.25 + i * 0.004
        sent = _daemon_wire(Pipeline(cfg), frames, t0)
        [(wire_claim, cl)] = [(w, m) for w, m in sent if J.pgn_of(m.arbitration_id) == J.PGN_ADDRESS_CLAIMED]
        from_ticker += wire_claim > cl.timestamp
        rest = [w for w, m in sent if J.pgn_of(m.arbitration_id) not in (J.PGN_ADDRESS_CLAIMED, J.PGN_REQUEST)]
        assert rest
        gap = min(rest) - wire_claim
        assert gap >= CLAIM_WAIT - 1e-9, (i, gap)      # 0.234 s without CLAIM_MARGIN
    assert from_ticker >= 10          # the case of the test: claims sent from the ticker
