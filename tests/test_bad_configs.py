"""Issue 7: every broken config of ``tests/bad_configs/`` is one line naming file and key,
exit status 2, no traceback, from ``lexlcm config check`` and from ``lexlcm run``.

Each file's first line is ``# expect: FRAGMENT | FRAGMENT ...``: text the error
line must contain (the key path, what was wrong). Object files the configs point
at are in ``tests/bad_configs/objects/``; paths are relative to the repository,
where the commands run.
"""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CORPUS = REPO / "tests" / "bad_configs"
FILES = sorted(CORPUS.glob("*.yaml"))

pytestmark = pytest.mark.timeout(120)


def expected(path: Path) -> list[str]:
    first = path.read_bytes().split(b"\n")[0].decode()  # the rest may not be UTF-8
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    return [part.strip() for part in first[len("# expect: "):].split(" | ")]


def lexlcm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lexlcm", *args], capture_output=True,
                          text=True, timeout=60, cwd=REPO)


@pytest.fixture(scope="module")
def checked() -> dict[str, subprocess.CompletedProcess]:
    """``lexlcm config check`` of every file, two at a time (one interpreter each)."""
    relative = [str(p.relative_to(REPO)) for p in FILES]
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = pool.map(lambda name: lexlcm("config", "check", name), relative)
    return dict(zip(relative, results))


def test_the_corpus_is_large_and_covers_the_issue():
    names = {p.stem for p in FILES}
    assert len(names) >= 20
    for case in ("yaml_unclosed_mapping", "unknown_plugin_features", "gamma_wrong_type",
                 "gamma_out_of_range", "negative_sigma", "missing_object_file",
                 "duplicate_object_names"):
        assert case in names


def assert_one_line_error(proc: subprocess.CompletedProcess, command: str, path: str,
                          fragments: list[str]) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith(f"lexlcm {command}: error: ")
    # names the file: the config itself, or the file it extends when that is missing
    assert path in line or "no such file" in line, line
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_config_check_refuses_in_one_line(checked, path):
    name = str(path.relative_to(REPO))
    assert_one_line_error(checked[name], "config", name, expected(path))


@pytest.mark.parametrize("case", ["yaml_unclosed_mapping", "unknown_plugin_features",
                                  "gamma_out_of_range", "missing_object_file",
                                  "duplicate_object_names", "drop_fraction_out_of_range"])
def test_run_refuses_before_starting_anything(tmp_path, case):
    path = CORPUS / f"{case}.yaml"
    name = str(path.relative_to(REPO))
    proc = lexlcm("run", name, "--out", str(tmp_path / "out"), "--quiet")
    assert_one_line_error(proc, "run", name, expected(path))
    assert not (tmp_path / "out").exists()  # no results directory, no process started


# ---------------------------------------------------------------------------- security defaults

def test_the_default_config_keeps_lcm_on_this_host():
    from lexlcm.bus.transport import resolve_url
    from lexlcm.config.loader import load_config
    from lexlcm.experiment.run import security_notes

    config = load_config(None)
    assert "ttl=0" in resolve_url(config.data["lcm"]["url"], environ={})
    assert security_notes(config) == []


def test_run_warns_when_the_config_opens_the_bus_or_imports_code():
    from lexlcm.config.loader import load_config
    from lexlcm.experiment.run import security_notes

    config = load_config(None, ["lcm.url=udpm://239.255.76.67:7667?ttl=1",
                                "learner.association={type: hebbian, import: json}"])
    notes = security_notes(config)
    assert len(notes) == 2
    assert "leaves this host" in notes[0] and "no authentication" in notes[0]
    assert notes[1].startswith("learner.association.import: the config imports 'json'")


def test_a_plugin_type_is_a_registered_name_never_an_import_path(tmp_path, monkeypatch):
    """``type:`` is looked up in the registry only; ``import:`` is the explicit opt-in."""
    from lexlcm import plugins
    from lexlcm.errors import ConfigError

    marker = tmp_path / "imported"
    (tmp_path / "sneaky_plugin.py").write_text(
        f"open({str(marker)!r}, 'w').write('ran')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigError, match="unknown association plugin type 'sneaky_plugin'"):
        plugins.validate("association", {"type": "sneaky_plugin"}, key_path="learner.association")
    with pytest.raises(ConfigError, match="unknown association plugin type"):
        plugins.validate("association", {"type": "sneaky_plugin.Anything"},
                         key_path="learner.association")
    assert not marker.exists()  # nothing named by type: was imported
    # the opt-in runs the module (here it registers nothing, so the type stays unknown)
    with pytest.raises(ConfigError, match="unknown association plugin type"):
        plugins.validate("association", {"type": "sneaky", "import": "sneaky_plugin"},
                         key_path="learner.association")
    assert marker.read_text() == "ran"
