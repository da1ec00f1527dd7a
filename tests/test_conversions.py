"""Round trips of every x_to_msg / x_from_msg pair, through real LCM encoding."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lexlcm.bus import conversions as conv
from lexlcm.core.learner import Answer
from lexlcm.errors import MessageError
from lexlcm.msgs import (
    camera_frame_t,
    label_answer_t,
    label_batch_answer_t,
    label_batch_query_t,
    label_query_t,
    learner_status_t,
)


def test_image_round_trip_through_encoding():
    rgb = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    msg = conv.image_to_msg(rgb, frame_seq=42, camera_utime=7, trial_id=3)
    back = camera_frame_t.decode(msg.encode())
    assert (back.width, back.height, back.stride, back.encoding) == (320, 240, 960, "rgb8")
    assert (back.frame_seq, back.camera_utime, back.trial_id) == (42, 7, 3)
    assert np.array_equal(conv.image_from_msg(back), rgb)


def test_padded_rows_are_cut():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    msg = conv.image_to_msg(rgb, frame_seq=0)
    rows = np.frombuffer(msg.data, np.uint8).reshape(2, 9)
    msg.stride = 12
    msg.data = np.hstack([rows, np.zeros((2, 3), np.uint8)]).tobytes()
    msg.size = len(msg.data)
    assert np.array_equal(conv.image_from_msg(msg), rgb)


def test_uyvy_frame_is_converted_like_opencv():
    rgb = np.full((4, 4, 3), (200, 40, 30), np.uint8)
    # the camera's byte order U Y0 V Y1 (BT.601, limited range), as opencv writes it
    uyvy = cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_UYVY).reshape(4, 8)
    assert uyvy[0, 1] == uyvy[0, 3]  # two Y samples of a uniform colour
    msg = camera_frame_t()
    msg.width, msg.height, msg.stride, msg.encoding = 4, 4, 8, "uyvy"
    msg.data = uyvy.tobytes()
    msg.size = len(msg.data)
    out = conv.image_from_msg(msg)
    assert out.shape == (4, 4, 3)
    assert np.abs(out.astype(int) - rgb.astype(int)).max() <= 3


@pytest.mark.parametrize("field,value", [("size", 5), ("stride", 2), ("width", 0)])
def test_inconsistent_frame_is_a_message_error_naming_the_channel(field, value):
    msg = conv.image_to_msg(np.zeros((2, 2, 3), np.uint8), frame_seq=9)
    setattr(msg, field, value)
    with pytest.raises(MessageError, match="robot1/CAMERA: frame 9"):
        conv.image_from_msg(msg, channel="robot1/CAMERA")


def test_unknown_encoding():
    msg = conv.image_to_msg(np.zeros((2, 2, 3), np.uint8), frame_seq=0)
    msg.encoding = "bgr16"
    with pytest.raises(MessageError, match="unknown encoding 'bgr16'"):
        conv.image_from_msg(msg)


def test_query_round_trip():
    rgb = np.random.default_rng(1).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    back = label_query_t.decode(conv.query_to_msg(rgb, 17).encode())
    qid, digest, img = conv.query_from_msg(back)
    assert qid == 17 and digest == "" and np.array_equal(img, rgb)


def test_image_digest_is_blake2b_128():
    # BLAKE2b with a 16-byte digest of the empty string (the published test value)
    assert conv.image_digest(b"") == "cae66941d9efbd404e4d88758ea67670"


def test_query_with_digest_and_by_reference():
    rgb = np.random.default_rng(2).integers(0, 256, (4, 6, 3), dtype=np.uint8)
    digest = conv.image_digest(rgb.tobytes())
    with_pixels = label_query_t.decode(conv.query_to_msg(rgb, 3, digest=digest).encode())
    assert conv.query_from_msg(with_pixels)[1] == digest
    by_reference = conv.query_to_msg(None, 4, digest=digest)
    assert len(by_reference.encode()) < 200  # no pixels cross the bus
    qid, back_digest, img = conv.query_from_msg(label_query_t.decode(by_reference.encode()))
    assert (qid, back_digest, img) == (4, digest, None)


@pytest.mark.parametrize("case", ["wrong digest", "not hex", "no pixels, no digest"])
def test_bad_queries_are_message_errors(case):
    """A query whose digest does not name its pixels is malformed, never perceived."""
    rgb = np.zeros((2, 2, 3), np.uint8)
    if case == "wrong digest":
        msg = conv.query_to_msg(rgb, 1, digest="0" * 32)
    elif case == "not hex":
        msg = conv.query_to_msg(rgb, 1, digest="X" * 32)
    else:
        msg = conv.query_to_msg(None, 1, digest="0" * 32)
        msg.image_digest = ""
    with pytest.raises(MessageError, match="LABEL_QUERY: query 1"):
        conv.query_from_msg(msg)


def test_unknown_image_answer_round_trip():
    back = conv.answer_from_msg(label_answer_t.decode(conv.unknown_image_to_msg(9).encode()))
    assert back["query_id"] == 9 and back["image_unknown"] and back["word"] is None


@pytest.mark.parametrize("path", ["behavior", "label", "none"])
def test_answer_round_trip(path):
    answer = Answer(word=None if path == "none" else "ball", path=path,
                    behavior=None if path == "none" else 2, behavior_output=1.5,
                    label=None if path == "none" else 0, label_output=0.25, hebbian_weight=0.3,
                    behavior_outputs=[0.1, 0.2, 1.5], label_outputs=[0.25])
    back = conv.answer_from_msg(label_answer_t.decode(conv.answer_to_msg(answer, 5).encode()))
    assert back["query_id"] == 5
    assert back["path"] == path
    assert back["word"] == answer.word
    assert back["behavior"] == answer.behavior and back["label"] == answer.label
    assert back["behavior_outputs"] == [0.1, 0.2, 1.5] and back["label_outputs"] == [0.25]
    assert (back["behavior_output"], back["label_output"], back["hebbian_weight"]) == \
        (1.5, 0.25, 0.3)


def test_batch_query_and_answer_round_trip():
    digests = ["0" * 32, "ab" * 16, "f" * 32]
    query = label_batch_query_t.decode(conv.batch_query_to_msg(digests, 12).encode())
    assert conv.batch_query_from_msg(query) == (12, digests)
    ball = Answer(word="ball", path="behavior", behavior=1, behavior_output=2.5, label=0,
                  label_output=0.5, hebbian_weight=0.75, behavior_outputs=[0.0, 2.5],
                  label_outputs=[0.5])
    sent = [conv.answer_to_msg(ball, 0), conv.unknown_image_to_msg(0),
            conv.answer_to_msg(ball, 0)]
    back = conv.batch_answer_from_msg(label_batch_answer_t.decode(
        conv.batch_answer_to_msg(sent, 12).encode()))
    assert [a["query_id"] for a in back] == [12, 12, 12]
    assert [a["word"] for a in back] == ["ball", None, "ball"]
    assert [a["image_unknown"] for a in back] == [False, True, False]
    assert back[0]["behavior_outputs"] == [0.0, 2.5] and back[2]["hebbian_weight"] == 0.75


@pytest.mark.parametrize("digests, match", [
    ([], "n_images 0 is not in 1..1024"),
    (["0" * 32] * 1025, "n_images 1025 is not in 1..1024"),
    (["0" * 32, "0" * 31 + "G"], r"image_digests\[1\] '0+G' is not 32 lowercase hex"),
])
def test_bad_batch_queries_are_message_errors_naming_the_channel(digests, match):
    msg = label_batch_query_t()
    msg.query_id, msg.image_digests, msg.n_images = 3, digests, len(digests)
    with pytest.raises(MessageError, match=f"^LABEL_BATCH_QUERY: query 3: {match}"):
        conv.batch_query_from_msg(label_batch_query_t.decode(msg.encode()))


@pytest.mark.parametrize("n", [0, 1025])
def test_a_batch_query_of_no_images_or_too_many_is_not_built(n):
    with pytest.raises(ValueError, match=f"1 to 1024 images, got {n}"):
        conv.batch_query_to_msg(["0" * 32] * n, 3)


def test_status_round_trip_pads_short_arrays():
    status = {"n_modules": 3, "selected_module": 1, "reliability": [0.5, -0.2],
              "action_value_error": [0.5, 1.2], "labels": ["ball", "box"],
              "hebbian": [[0.1, -0.1], [0.0, 0.2], [0.0, 0.0]], "trials_done": 9,
              "labels_given": 2}
    msg = conv.status_to_msg(status, seq=4, last_label_seq=2, last_trial_id=8, phase="1",
                             state="idle")
    back = conv.status_from_msg(learner_status_t.decode(msg.encode()))
    assert back["reliability"][:2] == [0.5, -0.2] and np.isnan(back["reliability"][2])
    assert back["hebbian"] == status["hebbian"]
    assert back["labels"] == ["ball", "box"]
    assert (back["trials_done"], back["labels_given"], back["last_label_seq"],
            back["last_trial_id"]) == (9, 2, 2, 8)


def test_status_with_no_labels_yet():
    status = {"n_modules": 2, "selected_module": 0, "reliability": [0.1, 0.2],
              "action_value_error": [0.9, 0.8], "labels": [], "hebbian": [[], []],
              "trials_done": 1, "labels_given": 0}
    back = conv.status_from_msg(conv.status_to_msg(status, seq=0, last_label_seq=-1,
                                                   last_trial_id=0))
    assert back["hebbian"] == [[], []]
