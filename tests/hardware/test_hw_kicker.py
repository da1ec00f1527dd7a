"""The kicker line protocol: framing, the firmware emulator, and KickerLink over a real pty."""

from __future__ import annotations

import time

import pytest

from hardware_driver.emulator import Executed, Firmware, KickerEmulator
from hardware_driver.kicker import (MAX_LINE_BYTES, KickerLink, KickerRefused, Line,
                                    ProtocolError, checksum, encode_line, parse_line)
from lexlcm.errors import HardwareError

pytestmark = pytest.mark.timeout(60)


# ---------------------------------------------------------------------- framing

@pytest.mark.parametrize("verb, seq, args, line", [
    # 'P' 0x50 ^ ' ' 0x20 ^ '1' 0x31 = 0x41
    pytest.param("P", 1, (), b"P 1*41\n", id="ping"),
    # 'O' 0x4F ^ 'K' 0x4B = 0x04; ^ ' ' = 0x24; ^ '1' 0x31 = 0x15; ^ '2' 0x32 = 0x27
    pytest.param("OK", 12, (), b"OK 12*27\n", id="ok"),
    # K 0x4B ^ 0x20 = 0x6B; ^ '7' 0x37 = 0x5C; ^ 0x20 = 0x7C; ^ '1' = 0x4D; ^ '0' = 0x7D; ^ '0' = 0x4D
    pytest.param("K", 7, (100,), b"K 7 100*4D\n", id="kick"),
])
def test_encode_line_matches_hand_checksums(verb, seq, args, line):
    assert encode_line(verb, seq, *args) == line
    assert parse_line(line) == Line(verb, seq, tuple(str(a) for a in args))


def test_checksum_of_nothing_is_zero():
    assert checksum(b"") == "00"


def test_seq_dash_round_trips():
    assert parse_line(encode_line("ERR", None, "CHECKSUM")) == Line("ERR", None, ("CHECKSUM",))


@pytest.mark.parametrize("raw", [
    pytest.param(b"P 1*42\n", id="wrong-checksum"),
    pytest.param(b"P 1\n", id="no-checksum"),
    pytest.param(b"P*50\n", id="no-seq"),
    pytest.param(b"P x*08\n", id="seq-not-a-number"),
    pytest.param(b"K 1 \xff*00\n", id="not-ascii"),
    pytest.param(b"K " + b"1" * MAX_LINE_BYTES + b"*00\n", id="too-long"),
])
def test_parse_line_refuses_bad_lines(raw):
    with pytest.raises(ProtocolError):
        parse_line(raw)


def test_parse_line_tolerates_crlf_and_lower_case_hex():
    assert parse_line(b"R 3 -4000 310*" + checksum(b"R 3 -4000 310").lower().encode() + b"\r\n") \
        == Line("R", 3, ("-4000", "310"))


@pytest.mark.parametrize("token", ["a b", "x*y", "", "\u00e9"], ids=["space", "star", "empty",
                                                                     "non-ascii"])
def test_encode_line_refuses_bad_tokens(token):
    with pytest.raises(ValueError):
        encode_line("K", 1, token)


# ---------------------------------------------------------------------- the firmware (no I/O)

class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def replies(data: bytes) -> list[Line]:
    return [parse_line(line + b"\n") for line in data.split(b"\n") if line]


def test_firmware_kick_acks_then_reports_done_after_the_motion():
    clock = Clock()
    fw = Firmware(motion_s=0.5, clock=clock)
    assert replies(fw.feed(encode_line("K", 1, 80))) == [Line("OK", 1)]
    clock.now = 0.49
    assert fw.poll() == b""
    clock.now = 0.5
    assert replies(fw.poll()) == [Line("DONE", 1)]
    assert fw.executed == [Executed("K", 1, (80,))]


def test_firmware_answers_a_resend_from_memory_without_acting_again():
    clock = Clock()
    fw = Firmware(motion_s=0.5, watchdog_s=5.0, clock=clock)
    line = encode_line("K", 4, 100)
    fw.feed(line)
    assert replies(fw.feed(line)) == [Line("OK", 4)]          # still moving: OK again
    clock.now = 1.0
    fw.poll()
    assert replies(fw.feed(line)) == [Line("OK", 4), Line("DONE", 4)]  # finished: both
    assert len(fw.executed) == 1


def test_firmware_refuses_a_second_motion_while_busy():
    fw = Firmware(motion_s=1.0, clock=Clock())
    fw.feed(encode_line("K", 1, 100))
    assert replies(fw.feed(encode_line("R", 2, 4000, 310))) == [Line("ERR", 2, ("BUSY",))]


def test_firmware_stop_aborts_the_running_motion():
    fw = Firmware(motion_s=1.0, clock=Clock())
    fw.feed(encode_line("M", 1, 100, 0, 0))
    assert replies(fw.feed(encode_line("S", 2))) == [Line("ERR", 1, ("STOPPED",)),
                                                     Line("OK", 2), Line("DONE", 2)]


@pytest.mark.parametrize("line, reason", [
    pytest.param(encode_line("K", 1, 101), "RANGE", id="kick-too-fast"),
    pytest.param(encode_line("R", 1, 4000, 10), "RANGE", id="radius-too-small"),
    pytest.param(encode_line("M", 1, 1, 2), "SYNTAX", id="move-missing-arg"),
    pytest.param(encode_line("K", 1, "fast"), "SYNTAX", id="not-a-number"),
    pytest.param(encode_line("Z", 1), "SYNTAX", id="unknown-verb"),
])
def test_firmware_refuses_bad_commands(line, reason):
    fw = Firmware(clock=Clock())
    assert replies(fw.feed(line)) == [Line("ERR", 1, (reason,))]
    assert fw.executed == []


def test_firmware_reports_checksum_errors_without_a_seq():
    fw = Firmware(clock=Clock())
    assert replies(fw.feed(b"K 1 100*00\n")) == [Line("ERR", None, ("CHECKSUM",))]


def test_ping_clears_the_duplicate_memory():
    """A restarted host reuses seqs: after its P, 'K 2 100' must act again."""
    clock = Clock()
    fw = Firmware(motion_s=0.0, clock=clock)
    fw.feed(encode_line("K", 2, 100))
    assert replies(fw.feed(encode_line("P", 1))) == [Line("OK", 1, ("LEXKICK", "2", "250", "15000", "READY"))]
    fw.feed(encode_line("K", 2, 100))
    assert [e.seq for e in fw.executed] == [2, 2]


def test_firmware_reads_lines_split_across_reads():
    fw = Firmware(motion_s=1.0, clock=Clock())
    line = encode_line("K", 9, 50)
    assert fw.feed(line[:4]) == b""
    assert replies(fw.feed(line[4:])) == [Line("OK", 9)]


# ---------------------------------------------------------------------- KickerLink over a pty

@pytest.fixture
def slow_emulator():
    """Motions of 0.3 s, longer than the link's 0.1 s ack timeout (so resends happen)."""
    emu = KickerEmulator(motion_s=0.3)
    emu.start()
    yield emu
    emu.stop()


def link_to(emu: KickerEmulator, **kw) -> KickerLink:
    kw.setdefault("ack_timeout_s", 0.1)
    kw.setdefault("motion_timeout_s", 3.0)
    link = KickerLink(emu.port, **kw)
    link.open()
    return link


def test_open_checks_the_firmware_version(emulator):
    link = link_to(emulator)
    try:
        assert link.firmware == "LEXKICK 2"
        assert (link.watchdog_s, link.motion_cap_s, link.estopped) == (0.25, 15.0, False)
    finally:
        link.close()
    assert not link.is_open


def test_commands_reach_the_firmware_in_its_units(emulator):
    with KickerLink(emulator.port, ack_timeout_s=0.2) as link:
        link.kick(80)
        link.circle(-40.0, 0.31)
        link.move(0.12, -0.16, -53.13)
        link.stop()
    # circle: -40 deg = -4000 centidegrees, 0.31 m = 310 mm; move: mm, mm, centidegrees
    assert [(e.verb, e.args) for e in emulator.firmware.executed] == [
        ("K", (80,)), ("R", (-4000, 310)), ("M", (120, -160, -5313)), ("S", ())]
    assert [e.seq for e in emulator.firmware.executed] == [2, 3, 4, 5]  # P was seq 1


def test_a_dropped_ok_is_resent_and_the_kick_happens_once(slow_emulator):
    link = link_to(slow_emulator)
    try:
        slow_emulator.firmware.drop_replies(1)  # the OK of the kick is lost
        link.kick(100)
        assert link.stats["resends"] >= 1
    finally:
        link.close()
    assert [e.verb for e in slow_emulator.firmware.executed] == ["K"]


def test_lost_ok_and_done_are_both_replayed_for_a_resend(emulator):
    link = link_to(emulator)
    try:
        emulator.firmware.drop_replies(2)  # OK and DONE: the resend gets both from memory
        link.kick(100)
        assert link.stats["resends"] >= 1
    finally:
        link.close()
    assert [e.verb for e in emulator.firmware.executed] == ["K"]


def test_a_lost_done_is_learnt_from_a_status_answer_not_waited_out(emulator):
    """A dropped DONE: the next watchdog heartbeat's answer says the motion is done."""
    link = link_to(emulator, motion_timeout_s=5.0)
    try:
        emulator.firmware.drop_replies(1, verb="DONE")
        started = time.monotonic()
        link.kick(100)
        waited = time.monotonic() - started
        assert link.stats["heartbeats"] >= 1
        assert link.stats["resends"] == 0 and link.stats["timeouts"] == 0
        assert waited < 5.0  # not the motion timeout
    finally:
        link.close()
    assert [e.verb for e in emulator.firmware.executed] == ["K"]


def test_a_corrupt_reply_is_ignored_and_resent(slow_emulator):
    link = link_to(slow_emulator)
    try:
        slow_emulator.firmware.corrupt_replies(1)
        link.circle(40.0, 0.31)
        assert link.stats["bad_lines"] == 1
        assert link.stats["resends"] >= 1
    finally:
        link.close()
    assert [e.verb for e in slow_emulator.firmware.executed] == ["R"]


def test_a_garbled_command_is_sent_again_at_once(emulator):
    """The firmware's 'ERR - CHECKSUM' makes the host resend without waiting for the timeout."""
    link = link_to(emulator, ack_timeout_s=5.0)
    try:
        link._serial.write(b"K 99 100*00\n")  # line noise, as if a command had been garbled
        link.kick(60)
        assert link.stats["bad_lines"] == 1
        assert link.stats["resends"] == 1
    finally:
        link.close()
    assert [(e.verb, e.args) for e in emulator.firmware.executed] == [("K", (60,))]


def test_a_silent_firmware_gives_a_hardware_error_naming_the_port(emulator):
    link = link_to(emulator, retries=2)
    emulator.firmware.mute = True
    try:
        with pytest.raises(HardwareError) as info:
            link.kick(100)
    finally:
        link.close()
    message = str(info.value)
    assert emulator.port in message
    assert "after 3 attempts" in message
    assert "\n" not in message


def test_open_against_a_dead_line_times_out_naming_the_port():
    emu = KickerEmulator()
    emu.firmware.mute = True
    emu.start()
    try:
        link = KickerLink(emu.port, ack_timeout_s=0.05, retries=1)
        with pytest.raises(HardwareError, match=f"kicker on {emu.port}: no answer to 'P 1"):
            link.open()
        link.close()
    finally:
        emu.stop()


def test_a_motion_that_never_finishes_is_stopped(emulator):
    emulator.firmware.motion_s = 10.0
    link = link_to(emulator, motion_timeout_s=0.2)
    try:
        with pytest.raises(HardwareError, match="did not finish within 0.2 s"):
            link.kick(100)
    finally:
        link.close()
    assert [e.verb for e in emulator.firmware.executed] == ["K", "S"]


def test_an_err_reply_raises_kicker_refused_with_the_reason(emulator):
    link = link_to(emulator)
    emulator.firmware.fail_next("STALL")
    try:
        with pytest.raises(KickerRefused) as info:
            link.kick(100)
    finally:
        link.close()
    assert info.value.reason == "STALL"
    assert emulator.port in str(info.value)


def test_opening_a_missing_port_is_a_hardware_error():
    with pytest.raises(HardwareError, match="cannot open the kicker serial port '/dev/nonexistent"):
        KickerLink("/dev/nonexistent-kicker").open()


def test_idle_is_called_while_waiting_for_done(emulator):
    emulator.firmware.motion_s = 0.2
    calls = []
    link = link_to(emulator)
    try:
        link.kick(100, idle=lambda: calls.append(1))
    finally:
        link.close()
    assert calls  # the driver publishes camera frames from here


def test_seqs_wrap_to_one_after_the_largest():
    class Port:  # records writes, answers nothing
        in_waiting = 0

        def __init__(self):
            self.written = []

        def write(self, data):
            self.written.append(data)

        def read(self, n):
            return b""

        def close(self):
            pass

    port = Port()
    link = KickerLink("fake", serial_port=port, ack_timeout_s=0.01, retries=0)
    link._seq = 65535
    with pytest.raises(HardwareError):
        link.stop()
    assert port.written == [encode_line("S", 1)]


# ---------------------------------------------------------------------- the document

DOC = __import__("pathlib").Path(__file__).resolve().parents[2] / "docs" / "hardware.md"


def test_the_documented_example_exchange_is_valid_protocol():
    """docs/hardware.md is what firmware writers copy: its example lines must be exact."""
    text = DOC.read_text()
    block = text.split("```serial\n", 1)[1].split("```", 1)[0]
    lines = [line[2:] for line in block.splitlines() if line[:2] in ("> ", "< ")]
    assert len(lines) >= 10
    for line in lines:
        parsed = parse_line(line.encode("ascii") + b"\n")
        assert encode_line(parsed.verb, parsed.seq, *parsed.args) == line.encode("ascii") + b"\n"


def test_the_documented_exchange_is_what_the_firmware_does():
    clock = Clock()
    fw = Firmware(motion_s=0.3, clock=clock)
    out = fw.feed(encode_line("P", 1)) + fw.feed(encode_line("K", 2, 100))
    clock.now = 0.125
    out += fw.feed(encode_line("H", 3))
    clock.now = 0.3
    out += fw.poll()
    text = DOC.read_text()
    for line in out.decode("ascii").splitlines():
        assert f"< {line}\n" in text
