"""At 100 Hz the navigator defers an epoch's measurement work (Navigator.settle)
until after its solution; the daemon's split epoch (process(split=True), send,
then finish()) must send the position frame before that work is done, so the
frame's latency is the mechanisation's alone (docs/nav-ins.md)."""

from canav.bus import j1939 as J
from canav.demo import config_for_run, sensor_frames
from canav.service.pipeline import Pipeline
from canav.sim.scenario import scenario, simulate


def test_at_100_hz_the_position_frame_goes_out_before_the_navigators_measurement_work():
    run = simulate(scenario("short", duration=40.0, imu_rate=100.0))
    p = Pipeline(config_for_run(run, outputs={"rates": {"position_rapid": 100.0}}))
    whole = Pipeline(config_for_run(run, outputs={"rates": {"position_rapid": 100.0}}))
    n = 0
    a, b = [], []
    for m in sensor_frames(run, t0=1.7e9):
        a += whole.process(m)
        running = p.navigator.ins is not None     # (the INS's first epoch defers nothing)
        out = p.process(m, split=True)
        if running and any(J.pgn_of(x.arbitration_id) == J.PGN_POSITION_RAPID for x in out):
            assert p.navigator.unsettled      # this epoch's covariance work still waits
            n += 1
        rest = p.finish() if p.unfinished else []
        assert not p.navigator.unsettled
        b += out + rest
    assert n > 500
    # the same frames as the replay's whole epochs, in the same order
    assert [(x.timestamp, x.arbitration_id, bytes(x.data)) for x in a] == \
        [(x.timestamp, x.arbitration_id, bytes(x.data)) for x in b]
