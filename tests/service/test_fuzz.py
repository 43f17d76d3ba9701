"""Hypothesis: random and mutated frame streams through the whole pipeline.

No crash, and every frame canav sends decodes (with a second decoder, the DBC
codec + fast-packet reassembly) to fields that are either "not available" or
finite values inside the field's valid range.
"""

import copy
import math

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from canav.bus import j1939 as J
from canav.eval.output_check import out_of_range
from canav.service.pipeline import Pipeline
from canav.service.replay import run_frames

INPUT_IDS = [J.make_id(p, sa, 3) for p, sa in ((J.PGN_ARI, 0x80), (J.PGN_ACCS, 0x80), (J.PGN_GNSS_POSITION, 0x1C),
                                                 (J.PGN_POSITION_RAPID, 0x1C), (J.PGN_WHEEL_SPEED, 0xF0),
                                                 (J.PGN_COG_SOG, 0x1C), (J.PGN_GUIDANCE_MACHINE_STATUS, 0x13),
                                                 (J.PGN_REQUEST, 0x22), (J.PGN_ADDRESS_CLAIMED, 0x90),
                                                 (J.PGN_TP_CM, 0x1C), (J.PGN_TP_DT, 0x1C))]


def check_outputs(out):
    """Every frame well-formed, and every field decodes (with the DBC codecs, a
    second decoder beside the encoders) to a finite in-range value or n/a."""
    for m in out:
        assert m.is_extended_id and len(m.data) <= 8
        assert math.isfinite(m.timestamp)
    assert out_of_range(out) == []


@pytest.fixture(scope="module")
def warm(short_frames, short_run):
    """A pipeline that is navigating (after 30 s of the short run)."""
    from canav.demo import config_for_run
    pipe = Pipeline(config_for_run(short_run))
    cut = next(i for i, m in enumerate(short_frames) if m.timestamp - short_frames[0].timestamp > 30.0)
    list(run_frames(pipe, short_frames[:cut]))
    assert pipe.last_solution.valid
    return pipe, short_frames[cut:cut + 400]


mutation = st.tuples(st.integers(0, 399), st.sampled_from(["flip", "truncate", "extend", "id", "time", "dup",
                                                           "drop", "nan_like"]),
                     st.integers(0, 255), st.integers(0, 7), st.floats(-5.0, 5.0))


def mutate(frames, muts):
    out = [can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id, data=bytearray(m.data),
                       is_extended_id=True) for m in frames]
    for i, kind, byte, pos, dt in muts:
        m = out[i % len(out)]
        if kind == "flip" and len(m.data):
            m.data[pos % len(m.data)] ^= byte or 1
        elif kind == "truncate":
            m.data = m.data[:pos]
            m.dlc = len(m.data)
        elif kind == "extend":
            m.data = (m.data + bytes([byte] * 8))[:8]
            m.dlc = len(m.data)
        elif kind == "id":
            m.arbitration_id = INPUT_IDS[byte % len(INPUT_IDS)]
        elif kind == "time":
            m.timestamp += dt
        elif kind == "dup":
            out.insert(i % len(out), copy.copy(m))
        elif kind == "drop" and len(out) > 1:
            out.pop(i % len(out))
        elif kind == "nan_like":
            m.data = bytearray([0xFF if k % 2 else byte for k in range(8)])
            m.dlc = 8
    return out


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(mutation, min_size=1, max_size=40))
def test_mutated_streams(warm, muts):
    pipe, frames = warm
    p = copy.deepcopy(pipe)
    out = list(run_frames(p, mutate(frames, muts)))
    check_outputs(out)


raw_frame = st.tuples(st.sampled_from(INPUT_IDS + [0x18FEF100, 0x0CF00400]), st.binary(min_size=0, max_size=8),
                      st.floats(0.0, 0.05))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(raw_frame, min_size=1, max_size=300))
def test_random_streams(warm, frames):
    pipe, good = warm
    p = copy.deepcopy(pipe)
    t = good[0].timestamp
    stream = []
    for aid, data, dt in frames:
        t += dt
        stream.append(can.Message(timestamp=t, arbitration_id=aid, data=data, is_extended_id=True))
    out = list(run_frames(p, stream))
    check_outputs(out)
