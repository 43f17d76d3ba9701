"""ISO 11783-5 claim timing through the pipeline (what replay and the daemon send):
request first, the claim after the NAME's pseudo-random delay, nothing else from
our address until 250 ms after the claim."""

from canav.bus import j1939 as J
from canav.bus.address_claim import AddressClaimer
from canav.service.config import name_of
from canav.service.pipeline import Pipeline
from canav.service.pipeline import TICK
from canav.service.replay import run_frames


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
