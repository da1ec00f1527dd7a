"""Config errors reach the user as one line naming file and key, with exit status 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lexlcm import plugins
from lexlcm.cli import COMMANDS, main
from lexlcm.config.loader import load_config, parse_override
from lexlcm.errors import ConfigError, PluginError


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lexlcm", *argv], capture_output=True,
                          text=True, timeout=120)


def write(tmp_path: Path, text: str, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_CONFIGS = {
    "unknown_plugin": ("extends: default\nlearner:\n  features: {type: uv_histgram}\n",
                       ["learner.features.type", "uv_histgram", "did you mean 'uv_histogram'"]),
    "unknown_key": ("extends: default\nlearner:\n  behavior: {type: multi_module_rl, gama: 0.3}\n",
                    ["learner.behavior.gama", "unknown key", "did you mean 'gamma'"]),
    "wrong_type": ("extends: default\nlearner:\n  behavior: {type: multi_module_rl, gamma: fast}\n",
                   ["learner.behavior.gamma", "expected a number", "'fast'"]),
    "out_of_range": ("extends: default\nlearner:\n  behavior: {type: multi_module_rl, gamma: 1.5}\n",
                     ["learner.behavior.gamma", "1.5"]),
    "yaml_syntax": ("extends: default\nlearner:\n  behavior: {type: multi_module_rl\n  x: [\n",
                    ["YAML syntax error", "bad.yaml:"]),
    "unknown_section": ("extends: default\nlerner: {}\n", ["lerner", "did you mean 'learner'"]),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_config_is_one_line_exit_2(tmp_path, case):
    text, needles = BAD_CONFIGS[case]
    path = write(tmp_path, text)
    proc = run_cli("config", "check", str(path))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert str(path) in lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_yaml_syntax_error_names_line(tmp_path):
    path = write(tmp_path, "seed: 1\nlearner:\n  behavior: [1, 2\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert err.value.line is not None and 3 <= err.value.line <= 4
    assert f"{path}:{err.value.line}:" in str(err.value)


def test_missing_file_is_one_line_exit_2(tmp_path):
    proc = run_cli("config", "check", str(tmp_path / "nope.yaml"))
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"lexlcm config: error: {tmp_path / 'nope.yaml'}: no such file"]


def test_set_override_error_names_set(tmp_path):
    proc = run_cli("config", "check", "--set", "learner.behavior.gamma=oops")
    assert proc.returncode == 2
    assert "--set: learner.behavior.gamma: expected a number" in proc.stderr


def test_set_override_applies_and_config_round_trips(tmp_path):
    config = load_config(None, ["learner.behavior.gamma=0.5", "seed=7"])
    assert config.data["learner"]["behavior"]["gamma"] == 0.5
    assert config.data["seed"] == 7
    # written back out, the YAML loads to the same resolved config
    saved = write(tmp_path, config.to_yaml(), "saved.yaml")
    again = load_config(saved)
    assert again.data == config.data


def test_error_names_the_file_the_value_came_from(tmp_path):
    base = write(tmp_path, "extends: default\nlearner:\n  behavior: {type: multi_module_rl, "
                 "gamma: 7}\n", "base.yaml")
    child = write(tmp_path, "extends: base.yaml\nseed: 3\n", "child.yaml")
    with pytest.raises(ConfigError) as err:
        load_config(child)
    assert err.value.source == str(base.resolve())
    assert err.value.key_path == "learner.behavior.gamma"


def test_parse_override_values():
    assert parse_override("a.b=0.5") == ("a.b", 0.5)
    assert parse_override("a=true") == ("a", True)
    assert parse_override("a=[1, 2]") == ("a", [1, 2])
    assert parse_override("a=null") == ("a", None)
    with pytest.raises(ConfigError):
        parse_override("novalue")


def test_duplicate_plugin_name_is_refused():
    registered = plugins.registered("features")
    assert "uv_histogram" in registered
    base = registered["uv_histogram"].__mro__[1]
    with pytest.raises(PluginError, match="duplicate features plugin name 'uv_histogram'"):
        type("Impostor", (base,), {"plugin_name": "uv_histogram"})


def test_every_shipped_config_validates():
    from lexlcm.config.loader import shipped_config_names
    names = shipped_config_names()
    assert "default" in names
    for name in names:
        load_config(name)


def test_yaml_is_loaded_safely(tmp_path):
    path = write(tmp_path, "seed: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(ConfigError, match="YAML"):
        load_config(path)


def test_help_of_every_subcommand():
    proc = run_cli("--help")
    assert proc.returncode == 0
    for name in COMMANDS:
        assert name in proc.stdout
        sub = run_cli(name, "--help")
        assert sub.returncode == 0, (name, sub.stderr)
        assert "usage: lexlcm " + name in sub.stdout


def test_main_without_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_default_config_is_table_1():
    data = load_config(None).data["learner"]
    assert data["behavior"]["gamma"] == 0.3
    paper = load_config("paper").data["learner"]["behavior"]
    assert (paper["type"], paper["gamma"], paper["dq_threshold"]) == ("multi_module_rl", 0.3, 1.0)
    for net in ("behavior_categorizer", "label_categorizer"):
        assert (data[net]["beta"], data[net]["alpha"], data[net]["w0"]) == (1.0, 0.99, 0.5)
    assert (data["association"]["delta_inc"], data["association"]["delta_dec"]) == (0.1, 0.1)
    assert data["label_policy"]["w_limit"] == 0.0
    assert yaml.safe_load(load_config(None).to_yaml())["seed"] == 0


def test_only_the_paper_config_makes_units_only_for_wrong_classifications():
    """``cover`` is not in the paper: ``paper`` sets it back to 0 over the default's."""
    from lexlcm.config.loader import shipped_config_names

    for name in shipped_config_names():
        learner = load_config(name).data["learner"]
        want = 0.0 if name == "paper" else 0.3
        assert learner["behavior_categorizer"].get("cover", 0.0) == want, name
        assert learner["label_categorizer"].get("cover", 0.0) == 0.0, name
