"""Shared fixtures: LCM URLs and prefixes that cannot collide, helper processes, a fake clock.

Tests that use real UDP multicast (``udpm``) run on this host only (``ttl=0``)
and on a test port (:data:`TEST_UDPM_PORT`), and every test gets its own
channel prefix, so that concurrent test runs and a running experiment (on the
default port 7667) never see each other's messages.
"""

from __future__ import annotations

import importlib.util
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import uuid
from pathlib import Path

import pytest

TESTS_DIR = Path(__file__).resolve().parent
HELPERS_DIR = TESTS_DIR / "helpers"
REPO_DIR = TESTS_DIR.parent
#: Port of the multicast group used by tests (the default 7667 is the experiments').
TEST_UDPM_PORT = 7668

# Tests stop child processes with SIGINT (a clean stop: logs flushed, state kept). A
# shell without job control that starts the suite in the background (``cmd &`` in a
# script) ignores SIGINT in it, and an ignored signal is inherited across exec: every
# child would then ignore the tests' SIGINT and run until killed. Take SIGINT back for
# this process, so that its children start with the default disposition.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


def udpm_url(port: int = TEST_UDPM_PORT) -> str:
    """A host-local multicast URL with the 2 MB receive buffer large frames need."""
    return f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=2097152"


@pytest.fixture
def unique_prefix(request) -> str:
    """A channel prefix no other test (or test run) uses, e.g. ``t3f9a1c2e/``."""
    return f"t{uuid.uuid4().hex[:8]}/"


@pytest.fixture
def udpm_test_url() -> str:
    """The multicast URL for tests (combine with ``unique_prefix``)."""
    return udpm_url()


@pytest.fixture
def private_udpm_url() -> str:
    """A multicast URL on a port of its own, for tests that listen to every channel (``.*``)."""
    return udpm_url(7700 + os.getpid() % 250)


class FakeClock:
    """A monotonic clock that moves only when told to (inject as ``Node(clock=...)``)."""

    def __init__(self, start: float = 1000.0):
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


@pytest.fixture
def fake_clock() -> FakeClock:
    return FakeClock()


def load_helper(name: str):
    """Import ``tests/helpers/<name>.py`` as a module (the directory is not a package)."""
    path = HELPERS_DIR / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"lexlcm_test_helper_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def lcm_peer():
    """The ``tests/helpers/lcm_peer.py`` module (in-process use of the child script's logic)."""
    return load_helper("lcm_peer")


@pytest.fixture(scope="session")
def synthetic():
    """The ``tests/helpers/synthetic.py`` module: the four-object tabular world and the
    schedule runner of the behaviour learners' tests."""
    return load_helper("synthetic")


class ChildProcess:
    """A helper script run with the venv's Python, talking line by line on stdin/stdout.

    stdout is read by a thread into a queue so that waits have timeouts; stderr
    is kept for failure messages.
    """

    def __init__(self, script: str, *args: str):
        cmd = [sys.executable, str(HELPERS_DIR / script), *args]
        env = dict(os.environ)
        env.pop("LCM_DEFAULT_URL", None)  # children get their URL explicitly
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1, env=env,
                                     cwd=str(REPO_DIR))
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._stderr: list[str] = []
        threading.Thread(target=self._pump, args=(self.proc.stdout, self._lines.put),
                         daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, self._stderr.append),
                         daemon=True).start()

    @staticmethod
    def _pump(stream, put) -> None:
        for line in stream:
            put(line.rstrip("\n"))
        put(None)

    @property
    def stderr(self) -> str:
        return "\n".join(line for line in self._stderr if line is not None)

    def read_line(self, timeout_s: float = 20.0) -> str:
        """The next stdout line; fails the test on timeout or end of output."""
        try:
            line = self._lines.get(timeout=timeout_s)
        except queue.Empty:
            pytest.fail(f"helper gave no output within {timeout_s} s; stderr:\n{self.stderr}")
        if line is None:
            self.proc.wait(timeout=5)
            pytest.fail(f"helper exited (status {self.proc.returncode}); stderr:\n{self.stderr}")
        return line

    def expect(self, word: str, timeout_s: float = 20.0) -> str:
        """Read lines until one starts with ``word``; return it."""
        while True:
            line = self.read_line(timeout_s)
            if line.startswith(word):
                return line

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def request_json(self, command: str, timeout_s: float = 20.0) -> dict:
        """Send ``command``; return the JSON of the next ``json `` line."""
        self.send(command)
        return json.loads(self.expect("json ", timeout_s)[len("json "):])

    def signal(self, signum: int) -> None:
        self.proc.send_signal(signum)

    def wait(self, timeout_s: float = 20.0) -> int:
        return self.proc.wait(timeout=timeout_s)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for stream in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            try:
                stream.close()
            except OSError:
                pass


@pytest.fixture
def spawn():
    """``spawn(script, *args) -> ChildProcess``; every child is killed at teardown."""
    children: list[ChildProcess] = []

    def start(script: str, *args: str) -> ChildProcess:
        child = ChildProcess(script, *args)
        children.append(child)
        return child

    yield start
    for child in children:
        if child.proc.poll() is None:
            try:
                child.signal(signal.SIGTERM)
                child.wait(5)
            except subprocess.TimeoutExpired:
                pass
        child.kill()
