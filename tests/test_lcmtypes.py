"""The message contract: .lcm conventions, generated code without drift, round trips, fingerprints."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import lexlcm.msgs as msgs
from lexlcm.bus.node import CHANNEL_TYPES
from lexlcm.bus.transport import decode_exact, fingerprint_of

pytestmark = pytest.mark.timeout(120)

REPO = Path(__file__).resolve().parent.parent
LCM_DIR = REPO / "lcmtypes"
MSGS_DIR = REPO / "lexlcm" / "msgs"
PROTOCOL = LCM_DIR / "PROTOCOL.md"
LCM_FILES = sorted(LCM_DIR.glob("*.lcm"))
TYPE_NAMES = [p.stem for p in LCM_FILES]


@pytest.fixture(scope="module")
def gen():
    spec = importlib.util.spec_from_file_location("gen_lcmtypes", REPO / "tools" / "gen_lcmtypes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ---------------------------------------------------------------------------- parsing .lcm files

MEMBER = re.compile(r"^(?P<type>[A-Za-z_][\w.]*)\s+(?P<name>\w+)\s*(\[(?P<dim>\w+)\])?\s*;$")
CONST = re.compile(r"^const\s+(?P<type>\w+)\s+(?P<name>\w+)\s*=\s*(?P<value>-?\w+)\s*;$")


def parse_lcm(path: Path) -> dict:
    """A small parser for our subset: one package, one struct, members and consts, /// comments."""
    lines = path.read_text().splitlines()
    result = {"package": None, "structs": [], "members": [], "consts": {},
              "undocumented": [], "trailing_comments": [], "struct_documented": False}
    previous = ""  # previous non-empty line
    for raw in lines:
        line = raw.strip()
        if not line:
            continue
        code = line.split("//", 1)[0].strip()
        if code and "//" in line:
            result["trailing_comments"].append(line)
        if line.startswith("package "):
            result["package"] = code[len("package "):].rstrip(";").strip()
        elif line.startswith("struct "):
            result["structs"].append(code.split()[1])
            result["struct_documented"] = previous.startswith("///")
        elif (m := CONST.match(code)):
            result["consts"][m["name"]] = (m["type"], int(m["value"]))
            if not previous.startswith("///"):
                result["undocumented"].append(m["name"])
        elif (m := MEMBER.match(code)):
            result["members"].append((m["type"], m["name"], m["dim"]))
            if not previous.startswith("///"):
                result["undocumented"].append(m["name"])
        previous = line
    return result


@pytest.mark.parametrize("path", LCM_FILES, ids=TYPE_NAMES)
def test_lcm_file_follows_the_conventions(path):
    parsed = parse_lcm(path)
    assert parsed["package"] == "lexlcm.msgs"
    assert parsed["structs"] == [path.stem], "one struct per file, named like the file"
    assert re.fullmatch(r"[a-z][a-z0-9_]*_t", path.stem)
    assert parsed["struct_documented"], "a /// comment above the struct"
    assert parsed["members"][0][:2] == ("int64_t", "utime"), "first field is int64_t utime"
    assert parsed["undocumented"] == [], "every field and const has a /// comment above it"
    assert parsed["trailing_comments"] == [], "lcm-gen attaches trailing comments to the next field"


@pytest.mark.parametrize("path", LCM_FILES, ids=TYPE_NAMES)
def test_parsed_fields_match_the_generated_class(path):
    parsed = parse_lcm(path)
    cls = getattr(msgs, path.stem)
    assert list(cls.__slots__) == [name for _, name, _ in parsed["members"]]
    for name, (_, value) in parsed["consts"].items():
        assert getattr(cls, name) == value


def test_every_field_has_a_docstring_in_generated_code():
    # lcm-gen copies /// comments into the generated __init__; a field documented in the
    # wrong place (trailing comment) would show up under its neighbour instead.
    source = (MSGS_DIR / "step_result_t.py").read_text()
    assert "Echo of the action_t.seq this result answers." in source.split("self.seq = 0", 1)[1][:200]


REQUIRED_FIELDS = {
    "camera_frame_t": ["utime", "frame_seq", "camera_utime", "width", "height", "stride",
                       "encoding", "trial_id", "size", "data"],
    "action_t": ["utime", "seq", "trial_id", "action"],
    "step_result_t": ["utime", "seq", "trial_id", "action", "reward", "displacement_m",
                      "object_lost", "kicks_in_trial", "trial_done", "frame_seq"],
    "world_control_t": ["utime", "seq", "command", "trial_id", "object_name", "phase",
                        "trial_index"],
    "trial_event_t": ["utime", "seq", "event", "trial_id", "object_name", "reason", "kicks",
                      "steps", "first_frame_seq"],
    "label_t": ["utime", "seq", "word", "frame_seq", "trial_id"],
    "label_query_t": ["utime", "query_id", "frame"],
    "label_answer_t": ["utime", "query_id", "word", "path", "behavior", "behavior_output",
                       "label", "label_output", "hebbian_weight", "n_behavior_outputs",
                       "behavior_outputs", "n_label_outputs", "label_outputs"],
    "learner_status_t": ["utime", "seq", "n_modules", "selected_module", "reliability",
                         "action_value_error", "n_labels", "labels", "hebbian_rows",
                         "hebbian_cols", "n_hebbian", "hebbian_weights", "trials_done",
                         "labels_given", "phase", "state"],
    "heartbeat_t": ["utime", "seq", "node", "pid", "state", "n_counters", "counter_names",
                    "counter_values"],
}


@pytest.mark.parametrize("name", sorted(REQUIRED_FIELDS), ids=sorted(REQUIRED_FIELDS))
def test_type_has_the_agreed_fields(name):
    assert set(REQUIRED_FIELDS[name]) <= set(getattr(msgs, name).__slots__)


def test_label_query_does_not_carry_the_truth():
    assert not any(word in field for field in msgs.label_query_t.__slots__
                   for word in ("truth", "word", "label", "object_name"))
    assert msgs.label_query_t.__typenames__[msgs.label_query_t.__slots__.index("frame")] == \
        "lexlcm.msgs.camera_frame_t"


CONSTANTS = {
    "action_t": {"KICK": 0, "CIRCLE_CW": 1, "CIRCLE_CCW": 2, "N_ACTIONS": 3},
    "world_control_t": {"START_TRIAL": 1, "END_TRIAL": 2, "PRESENT": 3, "RESET": 4, "SHUTDOWN": 5,
                        "PREPARE_TRIAL": 8, "PREPARE_PRESENT": 9},
    "trial_event_t": {"START": 1, "END": 2, "REASON_NONE": 0, "REASON_KICKS_DONE": 1,
                      "REASON_OBJECT_LOST": 2, "REASON_STEP_LIMIT": 3, "REASON_ABORTED": 4},
    "label_answer_t": {"PATH_NONE": 0, "PATH_BEHAVIOR": 1, "PATH_LABEL": 2},
}


@pytest.mark.parametrize("name", sorted(CONSTANTS), ids=sorted(CONSTANTS))
def test_enumeration_constants(name):
    cls = getattr(msgs, name)
    assert {k: getattr(cls, k) for k in CONSTANTS[name]} == CONSTANTS[name]


def test_action_constants_match_the_core_contract():
    # core_api.md: 0 = kick forward, 1 = move clockwise, 2 = move anticlockwise
    assert (msgs.action_t.KICK, msgs.action_t.CIRCLE_CW, msgs.action_t.CIRCLE_CCW) == (0, 1, 2)


# ---------------------------------------------------------------------------- generated code

def test_generated_package_has_no_drift(gen):
    generated = gen.generate(LCM_DIR)
    assert gen.differences(generated, MSGS_DIR) == []
    assert set(generated) == {"__init__.py"} | {f"{name}.py" for name in TYPE_NAMES}


def test_check_fails_when_a_lcm_file_changes_without_regeneration(gen, tmp_path, capsys):
    copy = tmp_path / "lcmtypes"
    shutil.copytree(LCM_DIR, copy)
    label = copy / "label_t.lcm"
    label.write_text(label.read_text().replace(
        "    int64_t trial_id;\n}", "    int64_t trial_id;\n\n    /// A new field.\n    int32_t extra;\n}"))

    status = gen.main(["--check", "--lcm-dir", str(copy), "--out", str(MSGS_DIR)])

    assert status == 1
    assert f"differs: {MSGS_DIR / 'label_t.py'}" in capsys.readouterr().out


def test_check_reports_missing_and_stale_files(gen, tmp_path, capsys):
    copy = tmp_path / "lcmtypes"
    shutil.copytree(LCM_DIR, copy)
    (copy / "heartbeat_t.lcm").unlink()

    status = gen.main(["--check", "--lcm-dir", str(copy), "--out", str(MSGS_DIR)])

    out = capsys.readouterr().out
    assert status == 1
    assert f"stale: {MSGS_DIR / 'heartbeat_t.py'}" in out
    assert f"differs: {MSGS_DIR / '__init__.py'}" in out


def test_sync_writes_only_the_msgs_package_and_removes_stale_files(gen, tmp_path):
    out = tmp_path / "pkg" / "msgs"
    out.mkdir(parents=True)
    (out / "old_type_t.py").write_text("# from a deleted .lcm file\n")
    own_init = REPO / "lexlcm" / "__init__.py"
    own_init_before = own_init.read_bytes()

    status = gen.main(["--lcm-dir", str(LCM_DIR), "--out", str(out)])

    assert status == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["__init__.py"] + [f"{name}.py" for name in TYPE_NAMES])
    assert not (tmp_path / "pkg" / "__init__.py").exists()  # lcm-gen's empty lexlcm/__init__.py
    assert own_init.read_bytes() == own_init_before
    assert gen.differences(gen.generate(LCM_DIR), out) == []


def test_check_command_line_passes_on_the_checkout():
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "gen_lcmtypes.py"), "--check"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_generated_files_say_they_are_generated():
    for path in MSGS_DIR.glob("*.py"):
        assert "DO NOT MODIFY BY HAND" in path.read_text(), path


# ---------------------------------------------------------------------------- fingerprints

def test_no_two_message_types_share_a_fingerprint():
    types = [getattr(msgs, name) for name in TYPE_NAMES]
    fingerprints = {fingerprint_of(t): t.__name__ for t in types}
    assert len(fingerprints) == len(types)


def test_identical_fields_would_collide(gen, tmp_path):
    """Why the uniqueness test matters: the fingerprint ignores struct and package names."""
    body = "{\n    /// t\n    int64_t utime;\n    /// s\n    int64_t seq;\n}\n"
    for name in ("first_t", "second_t"):
        (tmp_path / f"{name}.lcm").write_text(f"package lexlcm.msgs;\n/// x\nstruct {name}\n{body}")
    generated = gen.generate(tmp_path)
    hashes = [re.search(r"tmphash = \((0x[0-9a-f]+)\)", generated[f"{n}.py"].decode())[1]
              for n in ("first_t", "second_t")]
    assert hashes[0] == hashes[1]


# ---------------------------------------------------------------------------- round trips

def filled(cls, depth: int = 0):
    """An instance of ``cls`` with every field set to a non-default value (arrays of 3)."""
    msg = cls()
    sizes = {dims[0] for dims in cls.__dimensions__ if dims}
    for index, (name, typename, dims) in enumerate(
            zip(cls.__slots__, cls.__typenames__, cls.__dimensions__)):
        if name in sizes:
            setattr(msg, name, 3)
            continue
        count = 3 if dims else None

        def value(i: int):
            if typename == "int8_t":
                return -5 + i
            if typename in ("int16_t", "int32_t"):
                return -70_000 + index * 10 + i
            if typename == "int64_t":
                return 2**40 + index * 10 + i
            if typename in ("float", "double"):
                return 0.125 * (index + 1) + i
            if typename == "boolean":
                return True
            if typename == "string":
                return f"{name}-{i}-ü"
            if typename == "byte":
                return (index * 31 + i) % 256
            nested = getattr(msgs, typename.rsplit(".", 1)[1])
            return filled(nested, depth + 1)

        if count is None:
            setattr(msg, name, value(0))
        elif typename == "byte":
            setattr(msg, name, bytes(value(i) for i in range(count)))
        else:
            setattr(msg, name, [value(i) for i in range(count)])
    return msg


def plain(msg):
    """A message as nested dicts/lists, for equality."""
    if hasattr(msg, "__slots__"):
        return {name: plain(getattr(msg, name)) for name in msg.__slots__}
    if isinstance(msg, (list, tuple)):
        return [plain(x) for x in msg]
    return msg


@pytest.mark.parametrize("name", TYPE_NAMES, ids=TYPE_NAMES)
def test_round_trip_of_every_field(name):
    cls = getattr(msgs, name)
    original = filled(cls)
    data = original.encode()

    decoded = decode_exact(cls, data)

    assert plain(decoded) == plain(original)
    assert decoded.encode() == data


def test_round_trip_of_a_full_camera_frame():
    frame = msgs.camera_frame_t()
    frame.utime, frame.frame_seq, frame.camera_utime = 1_700_000_000_123_456, 41, 1_366_666
    frame.width, frame.height, frame.stride = 320, 240, 960
    frame.encoding, frame.trial_id = "rgb8", 12
    frame.data = bytes(range(256)) * 900  # 230 400 bytes = 320 * 240 * 3
    frame.size = len(frame.data)

    data = frame.encode()
    decoded = decode_exact(msgs.camera_frame_t, data)

    # 8 fingerprint + 3*8 + 3*4 + (4 + 5 "rgb8\0") + 8 trial_id + 4 size + 230400 pixels
    assert len(data) == 8 + 24 + 12 + 9 + 8 + 4 + 230_400
    assert decoded.data == frame.data and decoded.size == 230_400
    assert (decoded.width, decoded.height, decoded.stride, decoded.encoding) == (320, 240, 960, "rgb8")


def test_round_trip_of_a_label_query_with_its_image():
    query = msgs.label_query_t()
    query.query_id = 3
    query.frame.width, query.frame.height, query.frame.stride = 2, 1, 6
    query.frame.encoding = "rgb8"
    query.frame.data = b"\x01\x02\x03\x04\x05\x06"
    query.frame.size = 6

    decoded = decode_exact(msgs.label_query_t, query.encode())

    assert decoded.query_id == 3 and decoded.frame.data == b"\x01\x02\x03\x04\x05\x06"


# ---------------------------------------------------------------------------- channels and protocol

def test_every_type_travels_on_exactly_one_channel():
    assert sorted(t.__name__ for t in CHANNEL_TYPES.values()) == sorted(TYPE_NAMES)


@pytest.mark.parametrize("channel", sorted(CHANNEL_TYPES), ids=sorted(CHANNEL_TYPES))
def test_protocol_documents_every_channel_with_its_type(channel):
    text = PROTOCOL.read_text()
    heading = re.search(rf"^### `{channel}` — `{CHANNEL_TYPES[channel].__name__}`$", text, re.M)
    assert heading, f"PROTOCOL.md needs a heading: ### `{channel}` — `{CHANNEL_TYPES[channel].__name__}`"
