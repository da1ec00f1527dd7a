"""Foxglove: ``lexlcm export LOG OUT.mcap`` read back with the ``mcap`` library, and
``lexlcm foxglove`` seen by a WebSocket client that speaks the Foxglove protocol (issue 20,
item 10)."""

from __future__ import annotations

import asyncio
import json
import struct

import numpy as np
import pytest
from toolhelpers import Listener, Publisher, read_log, run_lexlcm, udpm_url, write_log

from lexlcm import msgs
from lexlcm.bus.conversions import query_to_msg
from lexlcm.tools.msgtypes import lookup
from lexlcm.tools.spy import to_jsonable
from lexlcm.tools.traffic import SAMPLE_UTIME0, sample_message

pytest.importorskip("foxglove", reason="foxglove-sdk is in the test extra")
mcap_reader = pytest.importorskip("mcap.reader")

T0 = 1_700_000_000_000_000
RUN = "lexlcm8652/"


def _protobuf_class(schema_name: str, schema_data: bytes):
    """The protobuf message class of a schema as the Foxglove protocol sends it."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema_data).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def test_export_writes_every_message_with_its_log_time(tmp_path):
    events = []
    for k in range(6):
        events.append((T0 + k * 100_000, RUN + "CAMERA",
                       sample_message(msgs.camera_frame_t, k).encode()))
    for name in ("STEP_RESULT", "LEARNER_STATUS", "HEARTBEAT", "TRIAL_EVENT"):
        msg_type = {"STEP_RESULT": msgs.step_result_t, "LEARNER_STATUS": msgs.learner_status_t,
                    "HEARTBEAT": msgs.heartbeat_t, "TRIAL_EVENT": msgs.trial_event_t}[name]
        for k in range(3):
            events.append((T0 + 50_000 + k * 100_000, RUN + name,
                           sample_message(msg_type, k).encode()))
    rgb = np.arange(48 * 64 * 3, dtype=np.uint8).reshape(48, 64, 3)
    events.append((T0 + 70_000, RUN + "LABEL_QUERY", query_to_msg(rgb, 1).encode()))
    events.append((T0 + 80_000, "NOISE", b"not an lcm message"))
    events.sort(key=lambda e: e[0])
    log = write_log(tmp_path / "run.lcmlog", events)
    out = tmp_path / "run.mcap"
    proc = run_lexlcm("export", str(log), str(out))
    assert proc.returncode == 0, proc.stderr
    assert "wrote 7 images and 13 JSON messages" in proc.stderr  # 6 frames + 1 query image
    assert "1 of unknown type left out" in proc.stderr
    with open(out, "rb") as f:
        read = [(channel.topic, schema, message)
                for schema, channel, message in mcap_reader.make_reader(f).iter_messages()]
    expected = [(utime, channel, data) for utime, channel, data in read_log(log)
                if channel != "NOISE"]
    # one MCAP message per LCM event, the query twice (its JSON and its image), log times kept
    json_read = [r for r in read if r[1].encoding == "jsonschema"]
    image_read = [r for r in read if r[1].name == "foxglove.RawImage"]
    assert len(json_read) + len(image_read) == len(expected) + 1
    by_time = {}
    for topic, schema, message in read:
        by_time.setdefault((message.log_time, topic), []).append((schema, message))
    image_class = _protobuf_class("foxglove.RawImage", image_read[0][1].data)
    for utime, channel, data in expected:
        info = lookup(data)
        decoded = info.msg_type.decode(data)
        if info.name == "camera_frame_t":
            ((schema, message),) = by_time[(utime * 1000, channel)]
            image = image_class.FromString(message.data)
            assert (image.width, image.height, image.encoding, image.step) == \
                (decoded.width, decoded.height, decoded.encoding, decoded.stride)
            assert image.data == decoded.data
            assert image.timestamp.seconds * 10**6 + image.timestamp.nanos // 1000 == \
                decoded.utime
            continue
        (schema, message), = [m for m in by_time[(utime * 1000, channel)]
                              if m[0].encoding == "jsonschema"]
        assert schema.name == f"lexlcm.msgs.{info.name}"
        assert json.loads(message.data) == to_jsonable(decoded)
        properties = json.loads(schema.data)["properties"]
        assert list(properties) == list(decoded.__slots__)
    query_image = image_class.FromString(by_time[(T0 * 1000 + 70_000_000,
                                                  RUN + "LABEL_QUERY/image")][0][1].data)
    assert query_image.data == rgb.tobytes()
    status_schema = json.loads([s for _, s, _ in json_read
                                if s.name == "lexlcm.msgs.learner_status_t"][0].data)
    weights = status_schema["properties"]["hebbian_weights"]
    assert (weights["type"], weights["items"]) == ("array", {"type": "number"})
    assert "Hebbian" in weights["description"]


def test_json_schemas_carry_every_field_comment_of_lcmtypes():
    """Each field's `///` comment in lcmtypes/ is its description in the JSON schema."""
    from lexlcm.tools.foxglove_bridge import LCMTYPES_DIR, json_schema
    from lexlcm.tools.msgtypes import type_registry

    assert LCMTYPES_DIR.is_dir()
    for info in type_registry().values():
        schema = json_schema(info.msg_type)
        assert schema["description"], info.name
        for name, prop in schema["properties"].items():
            assert prop.get("description"), (info.name, name)
    step = json_schema(msgs.step_result_t)["properties"]
    assert step["displacement_m"]["description"] == \
        "Distance the object's centre moved on the floor during this step, metres."


def test_export_refuses_to_overwrite(tmp_path):
    log = write_log(tmp_path / "a.lcmlog", [(T0, "LABEL", sample_message(msgs.label_t).encode())])
    (tmp_path / "a.mcap").write_bytes(b"x")
    proc = run_lexlcm("export", str(log), str(tmp_path / "a.mcap"))
    assert proc.returncode == 2 and "exists" in proc.stderr


async def _first_messages(port: int, topics: list[str], timeout_s: float
                          ) -> dict[str, tuple[dict, bytes]]:
    """Connect as Foxglove does, subscribe to ``topics``, return each one's channel and
    first payload."""
    import websockets

    async with websockets.connect(f"ws://127.0.0.1:{port}",
                                  subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                  max_size=None) as ws:
        channels: dict[int, dict] = {}   # subscription id -> advertised channel
        got: dict[str, tuple[dict, bytes]] = {}
        async with asyncio.timeout(timeout_s):
            while len(got) < len(topics):
                frame = await ws.recv()
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message.get("op") != "advertise":
                        continue
                    for advertised in message["channels"]:
                        known = {c["topic"] for c in channels.values()}
                        if advertised["topic"] in topics and advertised["topic"] not in known:
                            sub_id = len(channels) + 1
                            channels[sub_id] = advertised
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": sub_id, "channelId": advertised["id"]}]}))
                    continue
                opcode, subscription = frame[0], struct.unpack_from("<I", frame, 1)[0]
                if opcode == 1 and subscription in channels:
                    topic = channels[subscription]["topic"]
                    got.setdefault(topic, (channels[subscription], frame[1 + 4 + 8:]))
        return got


@pytest.mark.udpm
def test_live_server_sends_the_camera_frame_published_on_lcm(children):
    pytest.importorskip("websockets", reason="websockets is in the test extra")
    url = udpm_url(7688)
    port = 18765
    server = Listener("foxglove", "--url", url, "--port", str(port), "--duration", "25",
                      ready_text="serving the bus")
    children.append(server)
    publisher = Publisher(url, duration_s=15.0, rates="CAMERA=5,LEARNER_STATUS=5", prefix=RUN)
    children.append(publisher)
    publisher.go()
    got = asyncio.run(_first_messages(port, [RUN + "CAMERA", RUN + "LEARNER_STATUS"], 20.0))
    channel, payload = got[RUN + "CAMERA"]
    assert channel["schemaName"] == "foxglove.RawImage"
    assert channel["encoding"] == "protobuf"
    schema_data = channel["schema"]
    import base64

    image = _protobuf_class("foxglove.RawImage", base64.b64decode(schema_data)
                            if channel.get("schemaEncoding") == "protobuf" else schema_data
                            ).FromString(payload)
    # sample frame k has utime SAMPLE_UTIME0 + k * 33 333 us: find k, compare with what was sent
    utime = image.timestamp.seconds * 10**6 + image.timestamp.nanos // 1000
    k, rest = divmod(utime - SAMPLE_UTIME0, 33_333)
    assert rest == 0
    sent = sample_message(msgs.camera_frame_t, k)
    assert (image.width, image.height, image.encoding) == (320, 240, "rgb8")
    assert image.data == sent.data
    # the learner's reliabilities and Hebbian weights, as JSON with the type's schema
    status_channel, status_payload = got[RUN + "LEARNER_STATUS"]
    assert (status_channel["encoding"], status_channel["schemaName"]) == \
        ("json", "lexlcm.msgs.learner_status_t")
    status = json.loads(status_payload)
    expected = to_jsonable(sample_message(msgs.learner_status_t, status["seq"]))
    assert status == expected
    assert status["reliability"] == [0.9, 0.05, 1.0 / 3.0]
    server.kill()
