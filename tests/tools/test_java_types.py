"""tools/build_java_types.py: a jar of our types that LCM's own lcm-spy resolves by fingerprint."""

from __future__ import annotations

import shutil
import os
import signal
import subprocess
import threading
import time

import pytest
from toolhelpers import PYTHON, REPO, VENV_BIN, Publisher, child_env, load_tool, udpm_url

JDK = ("javac", "java", "jar")
MISSING = [tool for tool in JDK if shutil.which(tool) is None]
needs_jdk = pytest.mark.skipif(bool(MISSING), reason=f"no {', '.join(MISSING)} on PATH")


@needs_jdk
def test_jar_builds_and_lcm_spy_type_database_resolves_every_type(tmp_path):
    jar = tmp_path / "lexlcm_types.jar"
    proc = subprocess.run([PYTHON, str(REPO / "tools" / "build_java_types.py"), "--out", str(jar),
                           "--check"], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "12 of 12 resolved by fingerprint" in proc.stdout
    assert "0 mismatches" in proc.stdout
    listing = subprocess.run(["jar", "tf", str(jar)], capture_output=True, text=True).stdout
    assert "lexlcm/msgs/camera_frame_t.class" in listing.splitlines()


@needs_jdk
def test_headless_check_notices_a_type_missing_from_the_jar(tmp_path):
    """Pins that the check can fail: a jar built without label_t must not pass."""
    tool = load_tool("build_java_types")
    lcm_dir = tmp_path / "lcmtypes"
    lcm_dir.mkdir()
    for source in (REPO / "lcmtypes").glob("*.lcm"):
        if source.name != "label_t.lcm":
            shutil.copy(source, lcm_dir)
    jar = tool.build_jar(tmp_path / "partial.jar", lcm_dir=lcm_dir)
    problems, counts = tool.headless_check(jar)
    assert counts["resolved"] == 11
    assert any(p.startswith("label_t (fingerprint") and "resolved to '-'" in p for p in problems)


XVFB = shutil.which("xvfb-run")


@needs_jdk
@pytest.mark.skipif(XVFB is None, reason="no xvfb-run on PATH (apt-get install xvfb) for lcm-spy's window")
def test_real_lcm_spy_finds_our_types_under_xvfb(tmp_path, children):
    tool = load_tool("build_java_types")
    jar = tool.build_jar(tmp_path / "lexlcm_types.jar")
    url = udpm_url(7698)
    publisher = Publisher(url, duration_s=3.0, rates="STEP_RESULT=20,CAMERA=5")
    children.append(publisher)
    env = child_env()
    env["CLASSPATH"] = str(jar)
    # xvfb-run does not pass SIGTERM on to its Java child: stop the whole group.
    spy = subprocess.Popen([XVFB, "-a", str(VENV_BIN / "lcm-spy"), f"--lcm-url={url}"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                           start_new_session=True)
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:  # the JVM and Xvfb start in 2-10 s, longer on a loaded machine
        for line in spy.stdout:
            lines.append(line)
            if "LCM types" in line:
                ready.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        ready.wait(timeout=90)  # it has scanned the classpath: now it can hear the traffic
        publisher.go()
        publisher.result()
        time.sleep(1.0)
    finally:
        os.killpg(spy.pid, signal.SIGTERM)
        try:
            spy.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(spy.pid, signal.SIGKILL)
            spy.wait(timeout=30)
        reader.join(timeout=30)
    out = "".join(lines)
    assert "Found 12 LCM types" in out
    assert "HeadlessException" not in out
