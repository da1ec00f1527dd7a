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


# ---------------------------------------------------------------- item 9: the command line
@pytest.mark.parametrize("seeds, fragment", [
    ("0-100000000000", "more than 10000 seeds"),
    ("0-5000,6000-12000", "more than 10000 seeds"),
    ("1,x", "expected seeds like 0-9"),
], ids=["huge-range", "two-ranges", "not-a-number"])
def test_seeds_are_bounded_before_a_range_is_expanded(seeds, fragment):
    """Item 9: --seeds 0-100000000000 ended in a MemoryError."""
    from lexlcm.experiment.run import parse_seeds

    with pytest.raises(ConfigError, match=fragment):
        parse_seeds(seeds)
    assert parse_seeds("0-9999") == list(range(10_000))


def test_out_must_be_a_directory_that_can_be_made(tmp_path):
    """Item 9: --out an existing file, a path under a file or under /proc gave tracebacks."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for out, fragment in ((a_file, "is a file, not a directory"),
                          (a_file / "sub", f"{a_file} is a file"),
                          (Path("/proc/lexlcm-results"), "under /proc"),
                          (Path("/sys/x"), "under /sys")):
        one_line(lexlcm("run", "--out", str(out), "--quiet", timeout=30), "run", "--out",
                 fragment)
    one_line(lexlcm("run", "--seeds", "0-100000000000", "--out", str(tmp_path / "s"),
                    timeout=30), "run", "--seeds", "more than 10000 seeds")


# ---------------------------------------------------------------- item 10: warnings
def test_carpet_coloured_objects_and_shared_labels_are_warned_not_refused(tmp_path):
    """Item 10: warn for an object coloured like the carpet and for two objects of one label."""
    from lexlcm.config.schema import config_warnings

    objects = (REPO / "bullet_world" / "objects" / "default.yaml").read_text()
    assert "[0.15, 0.25, 0.85]" in objects  # the cylinder's side, turned carpet green below
    (tmp_path / "objects.yaml").write_text(objects.replace("[0.15, 0.25, 0.85]",
                                                           "[0.18, 0.52, 0.22]"))
    config = tmp_path / "c.yaml"
    config.write_text(f"extends: default\nworld: {{objects: {tmp_path / 'objects.yaml'}}}\n"
                      "experiment: {training_objects: [ball, new_ball, cylinder]}\n")
    warnings = config_warnings(load_config(config))
    assert any("cylinder.colors.side" in w and "carpet_color" in w for w in warnings), warnings
    assert any("ball, new_ball all have the label 'ball'" in w for w in warnings), warnings
    assert config_warnings(load_config(None)) == []
    proc = lexlcm("config", "check", str(config))
    assert proc.returncode == 0 and proc.stdout.strip().endswith(": ok")
    assert proc.stderr.count("lexlcm config: warning: ") == 2, proc.stderr


def test_the_longest_channel_name_is_the_one_the_prefix_check_assumes():
    from lexlcm.bus import node
    from lexlcm.config.schema import LONGEST_CHANNEL_CHARS

    names = [v for k, v in vars(node).items() if k.isupper() and isinstance(v, str)
             and v.isupper() and "_" in v or k in ("CAMERA", "ACTION", "LABEL", "HEARTBEAT")]
    assert max(len(n) for n in names) == LONGEST_CHANNEL_CHARS


# ---------------------------------------------------------------- item 12: import:
@pytest.fixture
def importing_config(tmp_path):
    """A config whose association section imports a module that leaves a mark."""
    mark = tmp_path / "imported"
    (tmp_path / "marking_module.py").write_text(
        f"import sys\nopen({str(mark)!r}, 'a').write('x')\n"
        "print('MODULE RAN', file=sys.stderr)\n")
    config = tmp_path / "imports.yaml"
    config.write_text("extends: default\nlearner:\n"
                      "  association: {type: hebbian, import: marking_module}\n")
    return config, mark


def with_path(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(tmp))
    return subprocess.run([sys.executable, "-m", "lexlcm", *args], capture_output=True,
                          text=True, timeout=60, cwd=REPO, env=env, check=False)


def test_config_check_and_show_do_not_run_an_import(importing_config):
    """Item 12: `import:` ran the named module during config check and config show."""
    config, mark = importing_config
    for action in ("check", "show"):
        proc = with_path(config.parent, "config", action, str(config))
        assert proc.returncode == 0, proc.stderr
        assert "MODULE RAN" not in proc.stderr
    assert not mark.exists()
    assert "import: marking_module" in proc.stdout


def test_run_warns_before_the_import_runs(importing_config, tmp_path):
    config, _ = importing_config
    a_file = tmp_path / "a_file"
    a_file.write_text("x")  # --out refused: the run stops after the config is loaded
    proc = with_path(config.parent, "run", str(config), "--out", str(a_file), "--quiet")
    assert proc.returncode == 2
    lines = proc.stderr.splitlines()
    warning = next(i for i, line in enumerate(lines) if "imports 'marking_module'" in line)
    assert warning < lines.index("MODULE RAN"), lines


# ---------------------------------------------------------------- item 13: the TTL
@pytest.mark.parametrize("url, ttl", [
    ("udpm://239.255.76.67:7667?ttl=0", 0),
    ("udpm://239.255.76.67:7667?ttl=1", 1),
    ("udpm://239.255.76.67:7667?ttl=0x1", 1),
    ("udpm://239.255.76.67:7667?ttl=+1", 1),
    ("udpm://239.255.76.67:7667?ttl=0&ttl=1", 1),
    ("udpm://239.255.76.67:7667?ttl=1&ttl=0", 0),
    ("udpm://239.255.76.67:7667?ttl=010", 8),  # octal, as strtol(.., 0) reads it
    ("udpm://239.255.76.67:7667?ttl=257", 1),  # into a uint8_t
    ("udpm://239.255.76.67:7667?ttl=-1", 255),
    ("udpm://239.255.76.67:7667?ttl=%201", 0),  # no digits read: the default
    ("udpm://239.255.76.67:7667?ttl= 2abc", 2),
    ("udpm://239.255.76.67:7667?recv_buf_size=2097152", 0),
], ids=lambda v: str(v))
def test_the_ttl_is_read_as_lcm_reads_it(url, ttl):
    """Item 13: the TTL warning missed ttl=0x1, ttl=+1 and ttl=0&ttl=1 (all TTL 1 to LCM)."""
    from lexlcm.bus.transport import udpm_ttl
    from lexlcm.config.loader import load_config as load
    from lexlcm.experiment.run import security_notes

    assert udpm_ttl(url) == ttl
    notes = security_notes(load(None, [f"lcm.url={url}"]))
    assert any("leaves this host" in n for n in notes) == (ttl > 0)
