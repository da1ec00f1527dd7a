"""LABEL_QUERY by digest: the learner perceives each test image once (memq, real nodes).

The evaluation asks about the same 400 images at every evaluation. The caregiver
sends an image's pixels with its digest the first time and the digest alone after;
the learner keeps what it perceived under the digest it checked against the
pixels, and says ``image_unknown`` for a digest it does not hold (a restarted
learner), on which the caregiver sends the pixels again.
"""

from __future__ import annotations

import json

import cv2
import lcm
import numpy as np
import pytest

from lexlcm.bus import conversions as conv
from lexlcm.bus.node import Node
from lexlcm.config.loader import load_config
from lexlcm.nodes.caregiver import Caregiver
from lexlcm.nodes.learner import PERCEPT_MEMORY, LearnerNode

GREEN = (37, 131, 46)


def picture(colour: tuple[int, int, int], angle: float) -> np.ndarray:
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = GREEN
    cv2.ellipse(rgb, (160, 130), (60, 22), angle, 0, 360, colour, -1)
    return rgb


@pytest.fixture
def pair(tmp_path):
    """A learner that knows the word 'red thing', and a caregiver, on one memq bus."""
    config = load_config(None)
    lc = lcm.LCM("memq://")
    learner = LearnerNode(config, node=Node("learner", lc=lc, heartbeat_period_s=None))
    for angle in (0.0, 40.0, 80.0):
        learner.learner.teach_label("red thing", picture((200, 40, 30), angle))
    caregiver = Caregiver(config, tmp_path, node=Node("caregiver", lc=lc,
                                                       heartbeat_period_s=None))
    perceived = []
    perceive = learner.learner.perception.perceive
    learner.learner.perception.perceive = lambda rgb: perceived.append(1) or perceive(rgb)
    return learner, caregiver, perceived


def test_a_seen_image_is_named_by_digest_and_answered_the_same(pair):
    learner, caregiver, perceived = pair
    rgb = picture((200, 40, 30), 20.0)
    digest = conv.image_digest(rgb.tobytes())
    first = caregiver.ask_name(rgb, digest)
    assert first["word"] == "red thing" and len(perceived) == 1
    again = [caregiver.ask_name(rgb, digest) for _ in range(3)]
    assert len(perceived) == 1  # the pixels crossed the bus and were perceived once
    for reply in again:  # (json: a NaN output compares equal to itself)
        assert json.dumps({**reply, "query_id": 0}) == json.dumps({**first, "query_id": 0})
    assert learner.counters["queries"] == 4 and learner.counters["unknown_images"] == 0


def test_a_learner_that_lost_its_percepts_gets_the_pixels_again(pair):
    learner, caregiver, perceived = pair
    rgb = picture((200, 40, 30), 60.0)
    digest = conv.image_digest(rgb.tobytes())
    first = caregiver.ask_name(rgb, digest)
    learner.percepts.clear()  # what a restarted learner holds
    second = caregiver.ask_name(rgb, digest)
    assert learner.counters["unknown_images"] == 1 and len(perceived) == 2
    assert second["word"] == first["word"] == "red thing" and not second["image_unknown"]
    caregiver.ask_name(rgb, digest)
    assert len(perceived) == 2 and learner.counters["unknown_images"] == 1


def test_the_learner_answers_unknown_for_a_digest_it_never_saw(pair):
    learner, _, perceived = pair
    reply = learner._on_query(conv.query_to_msg(None, 5, digest="ab" * 16))
    assert reply.image_unknown and reply.query_id == 5 and reply.word == ""
    assert perceived == [] and learner.counters["unknown_images"] == 1


def test_pixels_whose_digest_lies_are_dropped_as_malformed(pair):
    learner, _, perceived = pair
    rgb = picture((200, 40, 30), 0.0)
    assert learner._on_query(conv.query_to_msg(rgb, 6, digest="cd" * 16)) is None
    assert learner.counters["bad_queries"] == 1 and perceived == [] and not learner.percepts


def test_the_percept_memory_is_bounded(pair):
    learner, _, _ = pair
    digests = []
    for i in range(PERCEPT_MEMORY + 3):
        rgb = np.zeros((4, 4, 3), np.uint8)
        rgb[0, 0] = (i % 256, i // 256, 7)
        digests.append(conv.image_digest(rgb.tobytes()))
        learner._on_query(conv.query_to_msg(rgb, i, digest=digests[-1]))
    assert len(learner.percepts) == PERCEPT_MEMORY
    assert digests[0] not in learner.percepts and digests[-1] in learner.percepts


def test_an_evaluation_names_the_images_seen_before_in_one_batch(pair):
    """Every image the learner was sent: one LABEL_BATCH_QUERY round trip, each answer
    the one a LABEL_QUERY of that image alone gets; an image never sent is left out."""
    learner, caregiver, perceived = pair
    images = [picture(colour, angle) for colour, angle in
              (((200, 40, 30), 10.0), ((30, 40, 200), 50.0), ((200, 40, 30), 120.0))]
    digests = [conv.image_digest(rgb.tobytes()) for rgb in images]
    singles = [caregiver.ask_name(rgb, d) for rgb, d in zip(images, digests)]
    never_sent = conv.image_digest(picture((200, 200, 30), 0.0).tobytes())
    batch = caregiver.ask_names_seen([digests[0], never_sent, digests[1], digests[2]])
    assert sorted(batch) == [0, 2, 3]
    assert [batch[i]["word"] for i in (0, 2, 3)] == [s["word"] for s in singles]
    assert singles[0]["word"] == "red thing"
    for i, single in zip((0, 2, 3), singles):
        assert json.dumps({**batch[i], "query_id": 0}) == json.dumps({**single, "query_id": 0})
    assert len(perceived) == 3  # the batch named the images by digest alone
    assert learner.batch_replier.stats["answered"] == 1
    assert learner.counters["queries"] == 6 and learner.counters["unknown_images"] == 0


def test_a_batch_to_a_learner_that_lost_its_percepts_sends_the_pixels_again(pair):
    learner, caregiver, perceived = pair
    rgb = picture((200, 40, 30), 30.0)
    digest = conv.image_digest(rgb.tobytes())
    first = caregiver.ask_name(rgb, digest)
    learner.percepts.clear()  # what a restarted learner holds
    assert caregiver.ask_names_seen([digest]) == {}
    assert learner.counters["unknown_images"] == 1
    assert digest not in caregiver.images_seen_by_learner  # so the pixels go again
    again = caregiver.ask_name(rgb, digest)
    assert again["word"] == first["word"] and len(perceived) == 2


def test_a_malformed_batch_query_is_counted_and_dropped(pair):
    learner, _, perceived = pair
    msg = conv.batch_query_to_msg(["ab" * 16, "not a digest"], 8)
    assert learner._on_batch_query(msg) is None
    assert learner.counters["bad_queries"] == 1 and learner.counters["queries"] == 0
    assert perceived == []


def test_a_batch_answer_of_the_wrong_length_makes_the_caregiver_ask_one_by_one(pair):
    learner, caregiver, _ = pair
    rgb = picture((200, 40, 30), 70.0)
    digest = conv.image_digest(rgb.tobytes())
    caregiver.ask_name(rgb, digest)
    answer = learner._on_batch_query
    learner.batch_replier.handler = lambda msg: conv.batch_answer_to_msg([], msg.query_id)
    assert caregiver.ask_names_seen([digest]) == {}
    assert caregiver.counters["bad_batch_answers"] == 1
    assert digest in caregiver.images_seen_by_learner  # the learner still holds it
    learner.batch_replier.handler = answer
    assert caregiver.ask_names_seen([digest])[0]["word"] == "red thing"
