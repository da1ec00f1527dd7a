"""Issue 22, items 8-13: files that are not configs, and command lines out of bounds.

Each gets one line naming the file (or option) and what was wrong, exit status 2, no
traceback, in bounded time and memory. Big and binary files are made here from code;
the small ones are in ``tests/bad_configs/`` (checked by tests/test_bad_configs.py).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from lexlcm.config.loader import MAX_YAML_BYTES, MAX_YAML_DEPTH, load_config
from lexlcm.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.timeout(120)


def lexlcm(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lexlcm", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, check=False)


def one_line(proc: subprocess.CompletedProcess, command: str, *fragments: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr[-2000:]
    assert lines[0].startswith(f"lexlcm {command}: error: ")
    assert len(lines[0]) < 300, lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def refused(path: Path, *fragments: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(path)
    line = str(info.value)
    assert "\n" not in line and len(line) < 300, line
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


CONTENTS = {
    "binary": (bytes(range(256)) * 8, "binary data"),
    "utf16": ("extends: default\nseed: 3\n".encode("utf-16"), "UTF-16"),
    "utf16-no-bom": ("extends: default\nseed: 3\n".encode("utf-16-le"), "UTF-16"),
    "latin1": ("extends: default\nexperiment: {training_objects: [caf\xe9]}\n"
               .encode("latin-1"), "not UTF-8"),
    "deep-lists": (b"seed: " + b"[" * 10_000 + b"]" * 10_000 + b"\n",
                   f"nested more than {MAX_YAML_DEPTH} deep"),
    "deep-blocks": (b"seed:\n  " + b"- " * 5_000 + b"x\n", "nested more than"),
}


@pytest.mark.parametrize("case", list(CONTENTS), ids=list(CONTENTS))
def test_a_config_that_is_not_utf8_yaml_is_one_line(tmp_path, case):
    """Item 8: non-UTF-8 text gave a UnicodeDecodeError, 10 000-deep lists a RecursionError."""
    data, fragment = CONTENTS[case]
    path = tmp_path / "config.yaml"
    path.write_bytes(data)
    refused(path, str(path), fragment)


@pytest.mark.parametrize("case", ["binary", "latin1", "utf16"])
def test_an_extended_or_object_file_that_is_not_utf8_is_one_line(tmp_path, case):
    data, fragment = CONTENTS[case]
    (tmp_path / "base.yaml").write_bytes(data)
    child = tmp_path / "child.yaml"
    child.write_text("extends: base.yaml\n")
    refused(child, "base.yaml", fragment)
    (tmp_path / "objects.yaml").write_bytes(data)
    config = tmp_path / "objects_config.yaml"
    config.write_text(f"extends: default\nworld: {{objects: {tmp_path / 'objects.yaml'}}}\n")
    refused(config, "world.objects", "objects.yaml", fragment)


def test_a_fifo_is_refused_without_opening_it(tmp_path):
    """Item 8: a FIFO as config hung for ever (open blocks until a writer comes)."""
    fifo = tmp_path / "config.yaml"
    os.mkfifo(fifo)
    one_line(lexlcm("config", "check", str(fifo), timeout=20), "config", "is a FIFO")
    child = tmp_path / "child.yaml"
    child.write_text("extends: config.yaml\n")
    refused(child, "is a FIFO")


def test_a_device_is_refused_before_reading(tmp_path):
    """Item 8: /dev/zero as config grew until memory ran out."""
    one_line(lexlcm("config", "check", "/dev/zero", timeout=20), "config", "/dev/zero",
             "is a device")
    link = tmp_path / "zero.yaml"
    link.symlink_to("/dev/zero")
    refused(link, "is a device")


def test_a_big_file_is_refused_before_parsing(tmp_path):
    """Item 8: a 50 MB YAML was not done after 120 s; refused by its size, unread."""
    path = tmp_path / "big.yaml"
    with open(path, "wb") as f:
        f.truncate(50 * 1024 * 1024)  # sparse: 50 MB of NUL bytes without writing them
    one_line(lexlcm("config", "check", str(path), timeout=20), "config",
             f"larger than a YAML config may be ({MAX_YAML_BYTES} bytes)")
    path.write_bytes(b"seed: 1\n" + b"# padding\n" * (MAX_YAML_BYTES // 10))
    refused(path, "larger than")


def test_the_alias_bomb_and_deep_nesting_are_one_line_in_bounded_time(tmp_path):
    """Item 8: the alias bomb hung over 30 s (its error built a 10^9-element repr)."""
    one_line(lexlcm("config", "check", "tests/bad_configs/yaml_alias_bomb.yaml", timeout=20),
             "config", "alias bomb")
    path = tmp_path / "deep.yaml"
    path.write_bytes(CONTENTS["deep-lists"][0])
    one_line(lexlcm("config", "check", str(path), timeout=20), "config", "nested more than")


def test_an_echoed_value_is_cut_to_a_few_dozen_characters(tmp_path):
    path = tmp_path / "long.yaml"
    path.write_text("extends: default\nseed: '" + "9" * 100_000 + "'\n")
    line = refused(path, "seed", "expected an integer")
    assert "9" * 40 not in line and "..." in line
    path.write_text("extends: default\nexperiment: {training_objects: [" +
                    ", ".join(["x" * 50] * 3000) + "]}\n")
    refused(path, "experiment.training_objects")
