"""lexlcm.tools.msgtypes: fingerprints, sequence-field offsets, field lines."""

from __future__ import annotations

import pytest

from lexlcm import msgs
from lexlcm.bus.transport import known_message_types
from lexlcm.tools.msgtypes import (
    bytes_summary,
    field_lines,
    fnv1a64,
    lookup,
    type_info,
    type_registry,
)
from lexlcm.tools.traffic import sample_message

# Worked out from the .lcm files: the first field named frame_seq/seq/query_id,
# after utime (8 bytes) which follows the 8-byte fingerprint: offset 16 for all.
EXPECTED_SEQ_FIELD = {
    "action_t": "seq", "camera_frame_t": "frame_seq", "heartbeat_t": "seq",
    "label_answer_t": "query_id", "label_batch_answer_t": "query_id",
    "label_batch_query_t": "query_id", "label_query_t": "query_id", "label_t": "seq",
    "learner_status_t": "seq", "step_result_t": "seq", "trial_event_t": "seq",
    "world_control_t": "seq",
}

TYPES = known_message_types()


def test_registry_holds_every_project_type_once():
    names = sorted(info.name for info in type_registry().values())
    assert names == sorted(EXPECTED_SEQ_FIELD)


@pytest.mark.parametrize("msg_type", TYPES, ids=lambda t: t.__name__)
def test_seq_field_and_offset(msg_type):
    info = type_info(msg_type)
    assert info.seq_field == EXPECTED_SEQ_FIELD[msg_type.__name__]
    assert info.seq_offset == 16


@pytest.mark.parametrize("msg_type", TYPES, ids=lambda t: t.__name__)
def test_seq_read_from_raw_bytes_equals_decoded_field(msg_type):
    msg = sample_message(msg_type, 5, seq_start=1_000_000_000_000)
    data = msg.encode()
    info = lookup(data)
    assert info is not None and info.msg_type is msg_type
    assert info.read_seq(data) == getattr(msg, info.seq_field) == 1_000_000_000_005


def test_seq_of_a_too_short_payload_is_none():
    data = sample_message(msgs.action_t, 1).encode()
    assert type_info(msgs.action_t).read_seq(data[:20]) is None  # needs bytes 16..24


def test_heartbeat_stream_key_is_the_node_name():
    hb = sample_message(msgs.heartbeat_t, 0)
    hb.node = "bullet_world"
    info = type_info(msgs.heartbeat_t)
    assert info.stream_field == "node" and info.stream_offset == 24  # fingerprint, utime, seq
    assert info.read_stream_key(hb.encode()) == "bullet_world"


def test_lookup_of_garbage_is_none():
    assert lookup(b"\x00" * 40) is None
    assert lookup(b"") is None


@pytest.mark.parametrize("data, expected", [
    (b"", 0xcbf29ce484222325),        # FNV-1a 64 offset basis
    (b"a", 0xaf63dc4c8601ec8c),       # published FNV test vectors
    (b"foobar", 0x85944171f73967e8),
], ids=["empty", "a", "foobar"])
def test_fnv1a64_test_vectors(data, expected):
    assert fnv1a64(data) == expected


def test_field_lines_of_a_step_result_by_hand():
    m = msgs.step_result_t()
    m.utime, m.seq, m.trial_id, m.action, m.status = 5, 6, -1, 2, 0
    m.reward, m.displacement_m = 1.0, -0.0
    m.object_lost, m.kicks_in_trial, m.steps_in_trial = True, 3, 4
    m.trial_done, m.done_reason, m.frame_seq = False, 0, 9
    assert field_lines(m) == {
        "utime": "5", "seq": "6", "trial_id": "-1", "action": "2", "status": "0",
        "reward": "3ff0000000000000",          # 1.0: sign 0, exponent 0x3ff, mantissa 0
        "displacement_m": "8000000000000000",  # -0.0: only the sign bit
        "object_lost": "1", "kicks_in_trial": "3", "steps_in_trial": "4",
        "trial_done": "0", "done_reason": "0", "frame_seq": "9",
    }


def test_field_lines_flatten_nested_structs_arrays_and_bytes():
    q = msgs.label_query_t()
    q.query_id = 3
    q.frame.width, q.frame.height, q.frame.stride, q.frame.encoding = 2, 1, 6, "rgb8"
    q.frame.data = b"a"
    q.frame.size = 1
    lines = field_lines(q)
    assert lines["frame.width"] == "2"
    assert lines["frame.encoding"] == "rgb8"
    assert lines["frame.data"] == "len=1 fnv1a64=af63dc4c8601ec8c" == bytes_summary(b"a")
    hb = msgs.heartbeat_t()
    hb.counter_names, hb.counter_values, hb.n_counters = ["A:x", "B:y"], [7, 8], 2
    lines = field_lines(hb)
    assert (lines["counter_names[1]"], lines["counter_values[0]"]) == ("B:y", "7")
