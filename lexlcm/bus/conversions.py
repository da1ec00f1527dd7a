"""Every conversion between LCM messages and core objects, as ``x_to_msg`` /
``x_from_msg`` pairs (style.md; pyrobosim's ``ros_conversions.py``).

Nodes call these and nothing else to build or read a message, so the meaning of
each field (PROTOCOL.md) is implemented once. Each pair has a round-trip test
(tests/test_conversions.py).
"""

from __future__ import annotations

import hashlib
import math
import re
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from lexlcm.errors import MessageError, shown
from lexlcm.msgs import (
    camera_frame_t,
    heartbeat_t,
    label_answer_t,
    label_batch_answer_t,
    label_batch_query_t,
    label_query_t,
    label_t,
    learner_status_t,
    step_result_t,
    trial_event_t,
)

ENCODINGS = {"rgb8": 3, "uyvy": 2}
PATHS = {"none": label_answer_t.PATH_NONE, "behavior": label_answer_t.PATH_BEHAVIOR,
         "label": label_answer_t.PATH_LABEL}
PATH_NAMES = {v: k for k, v in PATHS.items()}
_DIGEST = re.compile(r"[0-9a-f]{32}")


def now_utime() -> int:
    """Microseconds since the Unix epoch (the ``utime`` of every message)."""
    return int(time.time() * 1e6)


def image_to_msg(rgb: np.ndarray, *, frame_seq: int, camera_utime: int = 0,
                 trial_id: int = -1) -> camera_frame_t:
    """An (H, W, 3) uint8 RGB image as a ``camera_frame_t`` (encoding ``rgb8``)."""
    rgb = np.ascontiguousarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {rgb.dtype} {rgb.shape}")
    msg = camera_frame_t()
    msg.utime = now_utime()
    msg.frame_seq = int(frame_seq)
    msg.camera_utime = int(camera_utime)
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.stride = msg.width * 3
    msg.encoding = "rgb8"
    msg.trial_id = int(trial_id)
    msg.data = rgb.tobytes()
    msg.size = len(msg.data)
    return msg


def check_frame(msg: camera_frame_t, *, channel: str = "CAMERA") -> None:
    """Refuse a frame whose encoding, sizes and data disagree.

    A ``uyvy`` row holds whole pixel pairs (U Y0 V Y1), so its width must be even.

    Raises:
        MessageError: names the channel, the frame and what disagrees.
    """
    bpp = ENCODINGS.get(msg.encoding)
    if bpp is None:
        raise MessageError(f"{channel}: unknown encoding {shown(msg.encoding)} "
                           f"(known: {', '.join(ENCODINGS)})")
    if msg.width <= 0 or msg.height <= 0 or msg.stride < msg.width * bpp \
            or msg.size != msg.stride * msg.height or len(msg.data) != msg.size:
        raise MessageError(f"{channel}: frame {msg.frame_seq} has inconsistent sizes "
                           f"(width {msg.width}, height {msg.height}, stride {msg.stride}, "
                           f"size {msg.size}, {len(msg.data)} bytes of data)")
    if msg.encoding == "uyvy" and msg.width % 2:
        raise MessageError(f"{channel}: frame {msg.frame_seq}: uyvy needs an even width "
                           f"(pixel pairs), got {msg.width}")


def image_from_msg(msg: camera_frame_t, *, channel: str = "CAMERA") -> np.ndarray:
    """The RGB image in a ``camera_frame_t`` (rgb8 or uyvy), as (H, W, 3) uint8.

    Raises:
        MessageError: sizes that do not fit the encoding (names the channel).
    """
    check_frame(msg, channel=channel)
    bpp = ENCODINGS[msg.encoding]
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.stride)
    pixels = rows[:, : msg.width * bpp]
    if msg.encoding == "rgb8":
        return np.ascontiguousarray(pixels.reshape(msg.height, msg.width, 3))
    import cv2  # uyvy: the FireFly2's 320x240 YUV422 mode

    return cv2.cvtColor(np.ascontiguousarray(pixels.reshape(msg.height, msg.width, 2)),
                        cv2.COLOR_YUV2RGB_UYVY)


def image_digest(data: bytes | np.ndarray) -> str:
    """The digest a LABEL_QUERY names an image by: BLAKE2b-128 of its pixel bytes, in hex
    (``data``: the bytes, or a C-contiguous array of them, hashed without a copy)."""
    return hashlib.blake2b(data, digest_size=16).hexdigest()


def query_to_msg(rgb: np.ndarray | None, query_id: int, *, digest: str = "") -> label_query_t:
    """A LABEL_QUERY: the image's pixels (with their ``digest``, if given), or, with
    ``rgb=None``, only the digest of an image the learner was sent before."""
    msg = label_query_t()
    msg.utime = now_utime()
    msg.query_id = int(query_id)
    if rgb is None:
        if not digest:
            raise ValueError("a query without pixels needs the image's digest")
        msg.frame = camera_frame_t()
        msg.frame.frame_seq = msg.frame.trial_id = -1
        msg.frame.encoding = "rgb8"
    else:
        msg.frame = image_to_msg(rgb, frame_seq=-1)
    msg.image_digest = digest
    return msg


def names_by_digest(frame: camera_frame_t) -> bool:
    """The query's frame is empty: the query names an image sent before by its digest."""
    return frame.width == frame.height == frame.size == 0 and not frame.data


def query_from_msg(msg: label_query_t, *, channel: str = "LABEL_QUERY"
                   ) -> tuple[int, str, np.ndarray | None]:
    """``(query_id, digest, rgb)``; ``rgb`` is None when the query names an image by digest.

    Raises:
        MessageError: bad sizes, a malformed digest, an empty frame without a
            digest, or pixels whose digest is not the one given.
    """
    digest = msg.image_digest
    if digest and not _DIGEST.fullmatch(digest):
        raise MessageError(f"{channel}: query {msg.query_id}: image_digest {shown(digest)} "
                           "is not 32 lowercase hex characters")
    frame = msg.frame
    if names_by_digest(frame):
        if not digest:
            raise MessageError(f"{channel}: query {msg.query_id} has neither pixels nor a digest")
        return int(msg.query_id), digest, None
    rgb = image_from_msg(frame, channel=channel)
    if digest and image_digest(frame.data) != digest:
        raise MessageError(f"{channel}: query {msg.query_id}: image_digest does not match "
                           "the frame's pixels")
    return int(msg.query_id), digest, rgb


def answer_to_msg(answer: Any, query_id: int) -> label_answer_t:
    """A :class:`lexlcm.core.learner.Answer` as a ``label_answer_t``."""
    msg = label_answer_t()
    msg.utime = now_utime()
    msg.query_id = int(query_id)
    msg.word = answer.word or ""
    msg.path = PATHS[answer.path]
    msg.object_found = bool(answer.found)
    msg.behavior = -1 if answer.behavior is None else int(answer.behavior)
    msg.behavior_output = float(answer.behavior_output)
    msg.label = -1 if answer.label is None else int(answer.label)
    msg.label_output = float(answer.label_output)
    msg.hebbian_weight = float(answer.hebbian_weight)
    msg.behavior_outputs = [float(v) for v in answer.behavior_outputs]
    msg.n_behavior_outputs = len(msg.behavior_outputs)
    msg.label_outputs = [float(v) for v in answer.label_outputs]
    msg.n_label_outputs = len(msg.label_outputs)
    return msg


def unknown_image_to_msg(query_id: int) -> label_answer_t:
    """The answer to a query that named an image by a digest the learner does not hold."""
    msg = label_answer_t()
    msg.utime = now_utime()
    msg.query_id = int(query_id)
    msg.word = ""
    msg.path = label_answer_t.PATH_NONE
    msg.behavior = msg.label = -1
    msg.image_unknown = True
    return msg


def answer_from_msg(msg: label_answer_t) -> dict[str, Any]:
    return {"query_id": int(msg.query_id), "word": msg.word or None,
            "path": PATH_NAMES.get(msg.path, "none"), "found": bool(msg.object_found),
            "behavior": None if msg.behavior < 0 else int(msg.behavior),
            "behavior_output": float(msg.behavior_output),
            "label": None if msg.label < 0 else int(msg.label),
            "label_output": float(msg.label_output),
            "hebbian_weight": float(msg.hebbian_weight),
            "behavior_outputs": list(msg.behavior_outputs),
            "label_outputs": list(msg.label_outputs),
            "image_unknown": bool(msg.image_unknown)}


#: Most images one LABEL_BATCH_QUERY names (label_batch_query_t.n_images).
MAX_BATCH_IMAGES = 1024


def batch_query_to_msg(digests: list[str], query_id: int) -> label_batch_query_t:
    """A LABEL_BATCH_QUERY naming images the learner was sent before, by digest."""
    if not 1 <= len(digests) <= MAX_BATCH_IMAGES:
        raise ValueError(f"a batch query names 1 to {MAX_BATCH_IMAGES} images, got "
                         f"{len(digests)}")
    msg = label_batch_query_t()
    msg.utime = now_utime()
    msg.query_id = int(query_id)
    msg.image_digests = [str(d) for d in digests]
    msg.n_images = len(msg.image_digests)
    return msg


def batch_query_from_msg(msg: label_batch_query_t, *, channel: str = "LABEL_BATCH_QUERY"
                         ) -> tuple[int, list[str]]:
    """``(query_id, digests)``.

    Raises:
        MessageError: no images or more than :data:`MAX_BATCH_IMAGES`, or a digest
            that is not 32 lowercase hex characters (named by its index).
    """
    if not 1 <= msg.n_images <= MAX_BATCH_IMAGES:
        raise MessageError(f"{channel}: query {msg.query_id}: n_images {msg.n_images} is not "
                           f"in 1..{MAX_BATCH_IMAGES}")
    for i, digest in enumerate(msg.image_digests):
        if not _DIGEST.fullmatch(digest):
            raise MessageError(f"{channel}: query {msg.query_id}: image_digests[{i}] "
                               f"{shown(digest)} is not 32 lowercase hex characters")
    return int(msg.query_id), list(msg.image_digests)


def batch_answer_to_msg(answers: list[label_answer_t], query_id: int) -> label_batch_answer_t:
    """The answers to a LABEL_BATCH_QUERY (each from :func:`answer_to_msg` or
    :func:`unknown_image_to_msg`), in the query's order, all under its ``query_id``."""
    msg = label_batch_answer_t()
    msg.utime = now_utime()
    msg.query_id = int(query_id)
    for answer in answers:
        answer.query_id = msg.query_id
    msg.answers = list(answers)
    msg.n_answers = len(msg.answers)
    return msg


def batch_answer_from_msg(msg: label_batch_answer_t) -> list[dict[str, Any]]:
    """Each answer of a LABEL_BATCH_ANSWER as :func:`answer_from_msg` reads it."""
    return [answer_from_msg(a) for a in msg.answers]


def status_to_msg(status: dict[str, Any], *, seq: int, last_label_seq: int,
                  last_trial_id: int, phase: str = "", state: str = "") -> learner_status_t:
    """``Learner.status()`` as a ``learner_status_t`` (per-module arrays padded to n_modules)."""
    msg = learner_status_t()
    msg.utime = now_utime()
    msg.seq = int(seq)
    n = int(status["n_modules"])
    msg.n_modules = n
    msg.selected_module = int(status["selected_module"])

    def pad(values: list[float]) -> list[float]:
        values = [float(v) for v in values][:n]
        return values + [float("nan")] * (n - len(values))

    msg.reliability = pad(status["reliability"])
    msg.action_value_error = pad(status["action_value_error"])
    msg.labels = list(status["labels"])
    msg.n_labels = len(msg.labels)
    weights = np.asarray(status["hebbian"], dtype=np.float64).reshape(n, msg.n_labels) \
        if n * msg.n_labels else np.zeros((n, msg.n_labels))
    msg.hebbian_rows, msg.hebbian_cols = weights.shape
    msg.hebbian_weights = weights.ravel().tolist()
    msg.n_hebbian = len(msg.hebbian_weights)
    msg.trials_done = int(status["trials_done"])
    msg.labels_given = int(status["labels_given"])
    msg.last_label_seq = int(last_label_seq)
    msg.last_trial_id = int(last_trial_id)
    msg.phase = phase
    msg.state = state
    return msg


def status_from_msg(msg: learner_status_t) -> dict[str, Any]:
    weights = np.asarray(msg.hebbian_weights, dtype=np.float64)
    if msg.hebbian_rows * msg.hebbian_cols != weights.size:
        raise MessageError(f"LEARNER_STATUS: {weights.size} Hebbian weights for a "
                           f"{msg.hebbian_rows}x{msg.hebbian_cols} network")
    return {"n_modules": int(msg.n_modules), "selected_module": int(msg.selected_module),
            "reliability": list(msg.reliability),
            "action_value_error": list(msg.action_value_error),
            "labels": list(msg.labels),
            "hebbian": weights.reshape(msg.hebbian_rows, msg.hebbian_cols).tolist(),
            "trials_done": int(msg.trials_done), "labels_given": int(msg.labels_given),
            "last_label_seq": int(msg.last_label_seq), "last_trial_id": int(msg.last_trial_id),
            "phase": msg.phase, "state": msg.state}


def label_from_msg(msg: label_t, *, channel: str = "LABEL") -> tuple[int, str, int]:
    """``(seq, word, frame_seq)`` of a LABEL.

    Raises:
        MessageError: an empty (or blank) word; PROTOCOL.md: a word is never empty.
    """
    if not msg.word.strip():
        raise MessageError(f"{channel}: label {msg.seq}: empty word {shown(msg.word)}")
    return int(msg.seq), msg.word, int(msg.frame_seq)


# ------------------------------------------------------------------ value checks
def _finite(name: str, value: float) -> str | None:
    return None if math.isfinite(value) else f"{name} is {value!r}, not a finite number"


def _at_least(name: str, value: int, low: int = 0) -> str | None:
    return None if value >= low else f"{name} is {value}, below {low}"


def _one_of(name: str, value: int, allowed: set[int]) -> str | None:
    return None if value in allowed else \
        f"{name} is {value}, not one of {', '.join(map(str, sorted(allowed)))}"


def _constants(msg_type: type, prefix: str) -> set[int]:
    return {v for k, v in vars(msg_type).items() if k.startswith(prefix) and isinstance(v, int)}


_STEP_STATUSES = _constants(step_result_t, "STATUS_")
_REASONS = _constants(trial_event_t, "REASON_")
_EVENTS = {trial_event_t.START, trial_event_t.END, trial_event_t.PRESENTED,
           trial_event_t.RESET_DONE, trial_event_t.SHUTTING_DOWN, trial_event_t.REFUSED}


def _step_problems(msg: step_result_t) -> list[str | None]:
    return [_one_of("status", msg.status, _STEP_STATUSES), _finite("reward", msg.reward),
            _finite("displacement_m", msg.displacement_m),
            _at_least("kicks_in_trial", msg.kicks_in_trial),
            _at_least("steps_in_trial", msg.steps_in_trial),
            _one_of("done_reason", msg.done_reason, _REASONS)]


def _trial_event_problems(msg: trial_event_t) -> list[str | None]:
    return [_one_of("event", msg.event, _EVENTS), _one_of("reason", msg.reason, _REASONS),
            _at_least("kicks", msg.kicks), _at_least("steps", msg.steps)]


def _frame_problems(msg: camera_frame_t) -> list[str | None]:
    try:
        check_frame(msg, channel="frame")
    except MessageError as e:
        return [str(e).split(": ", 1)[1]]
    return []


def _query_problems(msg: label_query_t) -> list[str | None]:
    return [] if names_by_digest(msg.frame) else _frame_problems(msg.frame)


def _label_problems(msg: label_t) -> list[str | None]:
    return [None if msg.word.strip() else f"empty word {shown(msg.word)}"]


def _answer_problems(msg: label_answer_t) -> list[str | None]:
    return [_one_of("path", msg.path, set(PATH_NAMES))]


def _heartbeat_problems(msg: heartbeat_t) -> list[str | None]:
    period = msg.heartbeat_period_s
    return [_finite("heartbeat_period_s", period), _at_least("heartbeat_period_s", period)
            if math.isfinite(period) else None]


#: Per message type, the values it may not carry (what decoding alone lets through).
VALUE_CHECKS: dict[type, Callable[[Any], list[str | None]]] = {
    step_result_t: _step_problems, trial_event_t: _trial_event_problems,
    camera_frame_t: _frame_problems, label_query_t: _query_problems, label_t: _label_problems,
    label_answer_t: _answer_problems, heartbeat_t: _heartbeat_problems,
}


def value_problem(msg: Any) -> str | None:
    """What is wrong with a decoded message's values (None: nothing).

    Non-finite numbers, negative counts, enums outside their constants, frames whose
    encoding, sizes and data disagree, empty words. Nodes drop such a message and
    count it as malformed, like undecodable bytes (:func:`lexlcm.bus.transport.decode_exact`).
    """
    check = VALUE_CHECKS.get(type(msg))
    if check is None:
        return None
    problems = [p for p in check(msg) if p]
    return "; ".join(problems) if problems else None
