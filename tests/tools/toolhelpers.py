"""Shared helpers of the tool tests: test-specific LCM URLs, child processes, log files.

Imported by the test modules of this directory (pytest puts it on ``sys.path``).
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
PYTHON = sys.executable
VENV_BIN = Path(PYTHON).parent


def udpm_url(port: int) -> str:
    """A URL of its own for each test (port), host-only (ttl=0), with the 2 MB receive buffer."""
    return f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=2097152"


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("LCM_DEFAULT_URL", None)  # every child gets its URL explicitly
    env["PYTHONUNBUFFERED"] = "1"
    return env


def lexlcm_cmd(*args: str) -> list[str]:
    return [PYTHON, "-m", "lexlcm", *args]


def run_lexlcm(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(lexlcm_cmd(*args), capture_output=True, text=True, timeout=timeout,
                          env=child_env(), cwd=REPO)


def json_lines(text: str) -> list[dict[str, Any]]:
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def load_tool(name: str) -> Any:
    """Import a script of ``tools/`` as a module (they are not a package)."""
    path = REPO / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"tools_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Publisher:
    """``python -m lexlcm.tools.traffic`` in a child process, started on ``go()``."""

    def __init__(self, url: str, *, duration_s: float, rates: str | None = None,
                 prefix: str = ""):
        cmd = [PYTHON, "-m", "lexlcm.tools.traffic", "--url", url, "--duration", str(duration_s),
               "--wait-go"]
        if rates:
            cmd += ["--rates", rates]
        if prefix:
            cmd += ["--prefix", prefix]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=child_env(), cwd=REPO)
        line = self.proc.stdout.readline()
        if line.strip() != "ready":
            self.proc.kill()
            raise RuntimeError(f"publisher did not start: {line!r} {self.proc.stderr.read()}")

    def go(self) -> None:
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def result(self, timeout: float = 60) -> dict[str, Any]:
        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


class Listener:
    """A lexlcm subcommand in a child process that announces on stderr when it listens."""

    def __init__(self, *args: str, ready_text: str):
        self.proc = subprocess.Popen(lexlcm_cmd(*args), stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=child_env(), cwd=REPO)
        self.first_stderr = self.proc.stderr.readline()
        if ready_text not in self.first_stderr:
            self.proc.kill()
            out, err = self.proc.communicate()
            raise RuntimeError(f"{args[0]} did not start: {self.first_stderr!r} {out} {err}")

    def finish(self, timeout: float = 60) -> tuple[str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, self.first_stderr + err
        return out, self.first_stderr + err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


def write_log(path: Path, events: list[tuple[int, str, bytes]]) -> Path:
    """Write ``(utime, channel, data)`` events to a standard LCM log."""
    import lcm

    log = lcm.EventLog(str(path), "w", overwrite=True)
    for utime, channel, data in events:
        log.write_event(utime, channel, data)
    log.close()
    return path


def read_log(path: Path) -> list[tuple[int, str, bytes]]:
    import lcm

    log = lcm.EventLog(str(path), "r")
    try:
        return [(e.timestamp, e.channel, e.data) for e in log]
    finally:
        log.close()
