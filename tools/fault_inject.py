#!/usr/bin/env python
"""Fault injection on a short experiment: kill, pause, lose, flood, corrupt; print what happened.

Each scenario runs ``lexlcm run`` on a short experiment (the TINY config of the
tests) while doing something bad to it, and a clean run of the same config and
seed; it reports how often the fault was injected, what the processes did about
it (from their heartbeats, states and logs), and whether anything was lost
(``summary.json``, ``events.jsonl`` and the learner's final checkpoint compared
with the clean run's). ``tests/test_faults.py`` runs these scenarios and asserts
on their reports; run this script to print the table of docs/reliability.md::

    python tools/fault_inject.py                 # every scenario, a Markdown table
    python tools/fault_inject.py kill_world lossy

Every run is on a host-only multicast URL (``ttl=0``) on a port of its own, with
a channel prefix of its own.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable

#: The short experiment of tests/test_run_e2e.py.
TINY = {"phase1_trials": 4, "phase1_blocks": [1], "phase2_repetitions": 1, "phase3_trials": 2,
        "test_images_per_object": 3}
#: Timeouts short enough for faults to be noticed within seconds (results do not depend
#: on them: only when things happen, never what).
FAST_LCM = {"heartbeat_period_s": 0.2, "peer_timeout_s": 1.0, "request_timeout_s": 0.3,
            "request_retries": 3, "peer_wait_s": 30.0}
FAST_CAREGIVER = {"query_timeout_s": 0.3}
#: Ports of the fault scenarios (tests/tools use 7690-7699, conftest 7668 and 7700-7949).
PORT_BASE = 7960
#: Summary keys that measure time or restarts, not learning.
TIMING_KEYS = ("wall_seconds", "caregiver_seconds", "restarts")


def udpm_url(port: int) -> str:
    return f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=2097152"


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("LCM_DEFAULT_URL", None)
    env["PYTHONUNBUFFERED"] = "1"
    return env


# ---------------------------------------------------------------------------- configs and runs

@dataclass
class RunSpec:
    """One run's config file, results directory and bus."""

    config: Path
    out: Path
    url: str
    prefix: str


def make_run(workdir: Path, name: str, *, port: int, experiment: dict | None = None,
             lcm: dict | None = None, seed: int = 0) -> RunSpec:
    """Write the config of one run (TINY, fast timeouts, its own bus) into ``workdir``."""
    prefix = f"f{uuid.uuid4().hex[:8]}/"
    url = udpm_url(port)
    data = {"extends": "default", "seed": seed,
            "experiment": {**TINY, **(experiment or {})},
            "lcm": {**FAST_LCM, "url": url, "prefix": prefix, **(lcm or {})},
            "caregiver": dict(FAST_CAREGIVER)}
    workdir.mkdir(parents=True, exist_ok=True)
    config = workdir / f"{name}.yaml"
    config.write_text(yaml.safe_dump(data, sort_keys=False))
    return RunSpec(config, workdir / name, url, prefix)


def start_run(spec: RunSpec, *args: str) -> subprocess.Popen:
    cmd = [PYTHON, "-m", "lexlcm", "run", str(spec.config), "--out", str(spec.out), "--quiet",
           *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(), cwd=REPO)


def resume_run(spec: RunSpec, *args: str) -> subprocess.Popen:
    cmd = [PYTHON, "-m", "lexlcm", "run", "--resume", str(spec.out), "--quiet", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(), cwd=REPO)


def finish(proc: subprocess.Popen, timeout_s: float = 120) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise RuntimeError(f"run did not finish within {timeout_s} s:\n{out}\n{err}") from None
    return proc.returncode, out, err


def comparable(out: Path) -> dict[str, Any]:
    """What a run learned and recorded: summary (timing dropped), events, the learner's state."""
    from lexlcm.core.learner import load_tree

    summary = json.loads((out / "summary.json").read_text())
    for key in TIMING_KEYS:
        summary.pop(key, None)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()
              if line.strip()]
    state = load_tree(out / "learner" / "checkpoint")
    return {"summary": summary, "events": events, "state": state}


def _canonical(tree: Any) -> Any:
    if isinstance(tree, np.ndarray):
        return {"dtype": str(tree.dtype), "shape": list(tree.shape),
                "data": [repr(v) for v in tree.ravel().tolist()]}
    if isinstance(tree, dict):
        return {str(k): _canonical(v) for k, v in sorted(tree.items())}
    if isinstance(tree, (list, tuple)):
        return [_canonical(v) for v in tree]
    if isinstance(tree, float):
        return repr(tree)  # NaN == NaN, and exact
    return tree


def differences(a: dict[str, Any], b: dict[str, Any],
                parts: tuple[str, ...] = ("summary", "events", "state")) -> list[str]:
    """Where two :func:`comparable` results differ (empty: nothing was lost or changed)."""
    out = []
    for part in parts:
        ca, cb = _canonical(a[part]), _canonical(b[part])
        if ca == cb:
            continue
        if part == "events":
            for i, (x, y) in enumerate(zip(ca, cb)):
                if x != y:
                    out.append(f"events[{i}]: {a['events'][i]} != {b['events'][i]}")
                    break
            if len(ca) != len(cb):
                out.append(f"events: {len(ca)} != {len(cb)}")
        elif part == "state":
            keys = [k for k in set(ca) | set(cb) if ca.get(k) != cb.get(k)]
            out.append(f"learner state differs in {sorted(keys)}")
        else:
            keys = [k for k in set(ca) | set(cb) if ca.get(k) != cb.get(k)]
            out.append(f"summary differs in {sorted(keys)}: "
                       f"{[(k, a[part].get(k), b[part].get(k)) for k in sorted(keys)]}")
    return out


# ---------------------------------------------------------------------------- watching the bus

class BusWatcher:
    """Listens to a run's bus in a thread: heartbeats, learner states, actions, step results.

    ``on_action(msg)`` / ``on_step(msg)`` / ``on_status(msg)`` callbacks run in the
    watcher's thread, right when the message is handled (to time a fault precisely).
    """

    def __init__(self, url: str, prefix: str):
        from lexlcm.bus.node import ACTION, HEARTBEAT, LEARNER_STATUS, STEP_RESULT, Node
        from lexlcm.msgs import action_t, heartbeat_t, learner_status_t, step_result_t

        self.node = Node("fault-watcher", url=url, prefix=prefix, heartbeat_period_s=None)
        self.lock = threading.Lock()
        self.heartbeats: dict[str, list[tuple[float, Any]]] = defaultdict(list)
        self.states: dict[str, list[str]] = defaultdict(list)
        self.actions = 0
        self.steps = 0
        self.last_status: Any = None
        self.on_action: Callable[[Any], None] | None = None
        self.on_step: Callable[[Any], None] | None = None
        self.on_status: Callable[[Any], None] | None = None
        self.node.subscribe(HEARTBEAT, heartbeat_t, self._heartbeat)
        self.node.subscribe(LEARNER_STATUS, learner_status_t, self._status)
        self.node.subscribe(ACTION, action_t, self._action)
        self.node.subscribe(STEP_RESULT, step_result_t, self._step)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.node.spin_once(0.02)

    def _note_state(self, name: str, state: str) -> None:
        states = self.states[name]
        if not states or states[-1] != state:
            states.append(state)

    def _heartbeat(self, channel: str, msg) -> None:
        with self.lock:
            self.heartbeats[msg.node].append((time.monotonic(), msg))
            self._note_state(msg.node, msg.state)

    def _status(self, channel: str, msg) -> None:
        with self.lock:
            self.last_status = msg
            self._note_state("learner_status", msg.state)
        if self.on_status:
            self.on_status(msg)

    def _action(self, channel: str, msg) -> None:
        self.actions += 1
        if self.on_action:
            self.on_action(msg)

    def _step(self, channel: str, msg) -> None:
        self.steps += 1
        if self.on_step:
            self.on_step(msg)

    def pid(self, name: str) -> int | None:
        with self.lock:
            beats = self.heartbeats.get(name)
            return int(beats[-1][1].pid) if beats else None

    def counters(self, name: str, after: float | None = None) -> dict[str, int]:
        """Counters of ``name``'s last heartbeat (or its first one received after ``after``)."""
        with self.lock:
            beats = list(self.heartbeats.get(name, []))
        if after is not None:
            beats = [b for b in beats if b[0] >= after][:1]
        if not beats:
            return {}
        msg = beats[-1][1]
        return dict(zip(msg.counter_names, msg.counter_values))

    def seen(self, name: str) -> list[str]:
        with self.lock:
            return list(self.states.get(name, []))

    def wait(self, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise RuntimeError(f"timed out after {timeout_s} s waiting for {what}")
            time.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.node.close()


def kill(pid: int | None, sig: int = signal.SIGKILL) -> None:
    if pid is None:
        raise RuntimeError("no pid to signal (the process never beat)")
    os.kill(pid, sig)


# ---------------------------------------------------------------------------- scenarios

@dataclass
class Report:
    """One scenario: what was injected, what happened, what was lost.

    Attributes:
        name: scenario name.
        fault: the fault in words.
        injected: how often (e.g. ``{"SIGKILL world": 1}``, ``{"payloads dropped": 57}``).
        observed: what the processes did (states, counters, restarts).
        lost: differences from the clean run (empty: nothing lost).
        returncodes: of the ``lexlcm run`` processes.
        wall_s: seconds the faulty run(s) took, clean_wall_s the clean run.
    """

    name: str
    fault: str
    injected: dict[str, int] = field(default_factory=dict)
    observed: dict[str, Any] = field(default_factory=dict)
    lost: list[str] = field(default_factory=list)
    returncodes: list[int] = field(default_factory=list)
    stderr: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    clean_wall_s: float = 0.0


_LIVE: list["CleanRun"] = []


def scenario(func: Callable[..., Report]) -> Callable[..., Report]:
    """A scenario function: any clean run it left going is stopped when it returns."""
    def run(*args, **kwargs) -> Report:
        try:
            return func(*args, **kwargs)
        finally:
            while _LIVE:
                _LIVE.pop().close()

    run.__name__, run.__doc__ = func.__name__, func.__doc__
    return run


class CleanRun:
    """The clean run a scenario is compared with: same config and seed, no fault.

    Started when the scenario starts (on a port of its own, so that the faults
    never reach it) and made in the same call, so that both runs use the same code.
    """

    def __init__(self, workdir: Path, *, port: int, experiment: dict | None = None,
                 seed: int = 0, start: bool = True):
        self.spec = make_run(workdir, "clean", port=port, experiment=experiment, seed=seed)
        self.proc: subprocess.Popen | None = None
        if start:
            self.start()

    def start(self) -> None:
        t0 = time.monotonic()
        self.proc = start_run(self.spec)
        self._outcome: tuple[int, str, str, float] | None = None

        def wait() -> None:  # to time the run alone, however late it is collected
            out, err = self.proc.communicate()
            self._outcome = (self.proc.returncode, out, err, time.monotonic() - t0)

        self._waiter = threading.Thread(target=wait, daemon=True)
        self._waiter.start()
        _LIVE.append(self)

    def close(self) -> None:
        """Stop the run if it is still going (the scenario failed before comparing)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self._waiter.join(20)
            if self.proc.poll() is None:
                self.proc.kill()
                self._waiter.join(10)

    def result(self) -> tuple[dict[str, Any], float]:
        if self.proc is None:
            self.start()
        self._waiter.join(180)
        if self._outcome is None:
            self.close()
            raise RuntimeError("clean run did not finish within 180 s")
        code, out, err, wall = self._outcome
        if code != 0:
            raise RuntimeError(f"clean run failed ({code}):\n{out}\n{err}")
        return comparable(self.spec.out), wall


def _compare(report: Report, clean: CleanRun, spec: RunSpec,
             parts: tuple[str, ...] = ("summary", "events", "state")) -> dict[str, Any]:
    result, wall = clean.result()
    report.clean_wall_s = round(wall, 2)
    faulty = comparable(spec.out)
    report.lost = differences(result, faulty, parts)
    return {"clean": result, "faulty": faulty}


def watched_run(report: "Report", spec: "RunSpec", watcher: "BusWatcher", *args: str) -> int:
    """Run ``spec`` to its end while ``watcher`` injects the fault; record the outcome
    (wall time, exit status, stderr) in ``report`` and return the exit status."""
    t0 = time.monotonic()
    try:
        code, _, err = finish(start_run(spec, *args))
    finally:
        watcher.close()
    report.wall_s = round(time.monotonic() - t0, 2)
    report.returncodes.append(code)
    report.stderr.append(err)
    return code


def _summary(spec: RunSpec) -> dict[str, Any]:
    return json.loads((spec.out / "summary.json").read_text())


@scenario
def kill_world(workdir: Path, at_action: int = 3) -> Report:
    """SIGKILL the world while it performs an action (trial 1); ``--restart-dead``."""
    report = Report("kill_world", "kill -9 the world in the middle of a trial")
    spec = make_run(workdir, "kill_world", port=PORT_BASE + 1)
    clean = CleanRun(workdir, port=PORT_BASE + 11)
    watcher = BusWatcher(spec.url, spec.prefix)
    killed: list[int] = []

    def on_action(msg) -> None:
        if watcher.actions == at_action and not killed:
            killed.append(int(msg.trial_id))
            kill(watcher.pid("world"))

    watcher.on_action = on_action
    code = watched_run(report, spec, watcher, "--restart-dead")
    report.injected["SIGKILL world"] = len(killed)
    if code == 0:
        report.observed = {"killed_in_trial": killed[0] if killed else None,
                           "restarts": _summary(spec)["restarts"],
                           "learner_states": [s for s in watcher.seen("learner_status")
                                              if "abandoned" in s or "waiting" in s],
                           "trials_started_again": watcher.counters("caregiver").get(
                               "caregiver:trials_started_again", 0)}
        _compare(report, clean, spec)
    return report


def mid_trial(msg, after_trial: int) -> bool:
    """A step that leaves its trial running, of a trial after ``after_trial`` (whose end
    wrote a checkpoint)."""
    return int(msg.trial_id) > after_trial and not msg.trial_done


@scenario
def kill_learner_resume(workdir: Path, after_trial: int = 0) -> Report:
    """SIGKILL the learner mid-trial; the run stops; ``lexlcm run --resume`` finishes it."""
    report = Report("kill_learner_resume",
                    "kill -9 the learner in the middle of a trial, then lexlcm run --resume")
    spec = make_run(workdir, "kill_learner_resume", port=PORT_BASE + 2)
    clean = CleanRun(workdir, port=PORT_BASE + 12)
    watcher = BusWatcher(spec.url, spec.prefix)
    killed: list[int] = []

    def on_step(msg) -> None:
        if mid_trial(msg, after_trial) and not killed:
            killed.append(int(msg.trial_id))
            kill(watcher.pid("learner"))

    watcher.on_step = on_step
    t0 = time.monotonic()
    try:
        code, _, err = finish(start_run(spec))
    finally:
        watcher.close()
    report.returncodes.append(code)
    report.stderr.append(err)
    report.injected["SIGKILL learner"] = len(killed)
    checkpoint = json.loads((spec.out / "learner" / "checkpoint" / "state.json").read_text())
    code2, _, err2 = finish(resume_run(spec))
    report.wall_s = round(time.monotonic() - t0, 2)
    report.returncodes.append(code2)
    report.stderr.append(err2)
    if code2 == 0:
        report.observed = {"killed_in_trial": killed[0] if killed else None,
                           "first_run_exit": code,
                           "checkpoint_at_kill": bool(checkpoint)}
        _compare(report, clean, spec)
    return report


@scenario
def kill_learner_restart(workdir: Path, at_label: int = 2, after_trial: int = 0) -> Report:
    """SIGKILL the learner twice (mid-trial, then during labels); ``--restart-dead``."""
    report = Report("kill_learner_restart",
                    "kill -9 the learner mid-trial and again while it is taught labels "
                    "(lexlcm run --restart-dead resumes it from its checkpoint)")
    spec = make_run(workdir, "kill_learner_restart", port=PORT_BASE + 3)
    clean = CleanRun(workdir, port=PORT_BASE + 13)
    watcher = BusWatcher(spec.url, spec.prefix)
    killed: list[str] = []

    def on_step(msg) -> None:
        if mid_trial(msg, after_trial) and not killed:
            killed.append(f"trial {msg.trial_id}")
            kill(watcher.pid("learner"))

    def on_status(msg) -> None:
        if len(killed) == 1 and msg.last_label_seq >= at_label:
            killed.append(f"after label {msg.last_label_seq}")
            kill(watcher.pid("learner"))

    watcher.on_step = on_step
    watcher.on_status = on_status
    code = watched_run(report, spec, watcher, "--restart-dead")
    report.injected["SIGKILL learner"] = len(killed)
    if code == 0:
        report.observed = {"killed": killed, "restarts": _summary(spec)["restarts"],
                           "caregiver": {k: v for k, v in watcher.counters("caregiver").items()
                                         if k.startswith("caregiver:")}}
        _compare(report, clean, spec)
    return report


@scenario
def kill_caregiver(workdir: Path, at_step: int = 5) -> Report:
    """SIGKILL the caregiver mid-trial; ``--restart-dead`` starts it again from its event log."""
    report = Report("kill_caregiver", "kill -9 the caregiver in the middle of a trial "
                                      "(lexlcm run --restart-dead)")
    spec = make_run(workdir, "kill_caregiver", port=PORT_BASE + 9)
    clean = CleanRun(workdir, port=PORT_BASE + 19)
    watcher = BusWatcher(spec.url, spec.prefix)
    killed: list[int] = []

    def on_step(msg) -> None:
        if watcher.steps == at_step and not killed:
            killed.append(int(msg.trial_id))
            kill(watcher.pid("caregiver"))

    watcher.on_step = on_step
    code = watched_run(report, spec, watcher, "--restart-dead")
    report.injected["SIGKILL caregiver"] = len(killed)
    if code == 0:
        # What was learned must be identical; the world's side of the one trial that
        # may have ended while no caregiver watched (its rewards, steps) is not known
        # to the new caregiver.
        both = _compare(report, clean, spec, parts=("summary", "state"))
        event_diffs = [i for i, (x, y) in enumerate(zip(both["clean"]["events"],
                                                         both["faulty"]["events"]))
                       if _canonical(x) != _canonical(y)]
        clean_events, faulty_events = both["clean"]["events"], both["faulty"]["events"]
        fields = sorted({k for i in event_diffs
                         for k in set(clean_events[i]) | set(faulty_events[i])
                         if _canonical(clean_events[i].get(k))
                         != _canonical(faulty_events[i].get(k))})
        report.observed = {"killed_in_trial": killed[0] if killed else None,
                           "restarts": _summary(spec)["restarts"],
                           "events": len(faulty_events),
                           "events_differing": [faulty_events[i].get("trial")
                                                for i in event_diffs],
                           "fields_differing": fields,
                           "same_event_count": len(clean_events) == len(faulty_events)}
    return report


@scenario
def pause(workdir: Path, pause_s: float = 2.5) -> Report:
    """SIGSTOP the world mid-trial, then the learner mid-trial, each for ``pause_s``."""
    report = Report("pause", f"the world, then the learner, stop answering for {pause_s} s "
                             "in the middle of a trial (SIGSTOP, SIGCONT)")
    spec = make_run(workdir, "pause", port=PORT_BASE + 4)
    clean = CleanRun(workdir, port=PORT_BASE + 14)
    watcher = BusWatcher(spec.url, spec.prefix)
    paused: list[str] = []
    resumed_at: list[float] = []

    def stop_and_continue(name: str) -> None:
        pid = watcher.pid(name)
        kill(pid, signal.SIGSTOP)

        def resume() -> None:
            os.kill(pid, signal.SIGCONT)
            resumed_at.append(time.monotonic())

        threading.Timer(pause_s, resume).start()

    def on_action(msg) -> None:
        if watcher.actions == 3 and not paused:  # every ACTION is in a trial
            paused.append("world")
            stop_and_continue("world")

    def on_step(msg) -> None:
        # the learner, while it handles a step result, once the world has been going again
        if len(paused) == 1 and resumed_at and time.monotonic() > resumed_at[0] + 0.5 \
                and not msg.trial_done:  # so that the world waits in the trial
            paused.append("learner")
            stop_and_continue("learner")

    watcher.on_action = on_action
    watcher.on_step = on_step
    code = watched_run(report, spec, watcher)
    report.injected = {f"SIGSTOP {name} {pause_s} s": 1 for name in paused}
    if code == 0:
        report.observed = {
            "learner": [s for s in watcher.seen("learner") if "waiting" in s],
            "world": [s for s in watcher.seen("world") if "waiting" in s],
            "caregiver": [s for s in watcher.seen("caregiver") if "waiting" in s],
            "restarts": _summary(spec)["restarts"]}
        _compare(report, clean, spec)
    return report


@scenario
def lossy(workdir: Path, fraction: float = 0.1, seed: int = 7, channels: str | None = None,
          name: str = "lossy") -> Report:
    """Every node loses ``fraction`` of what it publishes (``lcm.drop_fraction``)."""
    what = "all channels: requests, replies, frames, statuses" if channels is None \
        else f"channels {channels}"
    report = Report(name, f"every node loses {fraction:.0%} of the payloads it publishes "
                          f"(seeded, {what})")
    spec = make_run(workdir, name, port=PORT_BASE + (5 if channels is None else 8),
                    lcm={"drop_fraction": fraction, "drop_seed": seed,
                         "drop_channels": channels})
    clean = CleanRun(workdir, port=PORT_BASE + (15 if channels is None else 18))
    watcher = BusWatcher(spec.url, spec.prefix)
    t0 = time.monotonic()
    try:
        code, _, err = finish(start_run(spec), timeout_s=240)
    finally:
        watcher.close()
    report.wall_s = round(time.monotonic() - t0, 2)
    report.returncodes.append(code)
    report.stderr.append(err)
    dropped = {name: watcher.counters(name).get("faults:dropped", 0)
               for name in ("world", "learner", "caregiver")}
    passed = {name: watcher.counters(name).get("faults:passed", 0)
              for name in ("world", "learner", "caregiver")}
    report.injected = {f"payloads dropped by {k}": v for k, v in dropped.items()}
    if code == 0:
        keys = ("ACTION:requester_retries", "ACTION:replier_replayed",
                "WORLD_CONTROL:requester_retries", "WORLD_CONTROL:replier_replayed",
                "LABEL_QUERY:requester_retries", "LABEL_QUERY:replier_replayed",
                "learner:frames_asked_again", "caregiver:commands_repeated",
                "caregiver:labels_repeated", "caregiver:trials_started_again")
        seen: Counter = Counter()
        for name in ("world", "learner", "caregiver"):
            for k, v in watcher.counters(name).items():
                if k in keys:
                    seen[k] += v
        report.observed = {"published": sum(dropped.values()) + sum(passed.values()),
                           **dict(sorted(seen.items()))}
        _compare(report, clean, spec)
    return report


@scenario
def lossy_frames(workdir: Path, fraction: float = 0.3, seed: int = 3) -> Report:
    """The world loses ``fraction`` of its camera frames (trial starts, labels, steps)."""
    return lossy(workdir, fraction, seed, channels="CAMERA", name="lossy_frames")


#: The garbage scenario's experiment: long enough for a 10 000-payload flood to end
#: well before the caregiver does.
GARBAGE_EXPERIMENT = {"phase1_trials": 12, "phase3_trials": 2}


@scenario
def garbage(workdir: Path, n: int = 10_000, seed: int = 11, rate_hz: float = 8000.0) -> Report:
    """``n`` random, truncated, oversize and wrong-type payloads on every channel."""
    from lexlcm.bus import faults
    from lexlcm.bus.node import CHANNEL_TYPES, Node

    report = Report("garbage", f"{n} random, truncated, oversize and wrong-type payloads "
                               f"spread over all {len(CHANNEL_TYPES)} channels while the "
                               "experiment runs")
    spec = make_run(workdir, "garbage", port=PORT_BASE + 6, experiment=GARBAGE_EXPERIMENT)
    # made after the flood: the accounting must not depend on a second run's load
    clean = CleanRun(workdir, port=PORT_BASE + 16, experiment=GARBAGE_EXPERIMENT, start=False)
    watcher = BusWatcher(spec.url, spec.prefix)
    publisher = Node("garbage", url=spec.url, prefix=spec.prefix, heartbeat_period_s=None)
    t0 = time.monotonic()
    proc = start_run(spec)
    try:
        watcher.wait(lambda: watcher.actions >= 1, 60, "the first action")
        flood_report = faults.flood(publisher.publish_raw, CHANNEL_TYPES, n, seed,
                                    rate_hz=rate_hz)
        flood_end = time.monotonic()
        code, _, err = finish(proc)
        run_end = time.monotonic()
    finally:
        watcher.close()
        publisher.close()
    report.wall_s = round(time.monotonic() - t0, 2)
    report.returncodes.append(code)
    report.stderr.append(err)
    report.injected = {"payloads": flood_report.total, **{
        f"{kind}": v for kind, v in sorted(flood_report.kinds.items())}}
    # the first heartbeat of each node after it has surely handled the whole flood
    accounts = {name: watcher.counters(name, after=flood_end + 0.6)
                for name in ("world", "learner", "caregiver")}
    report.observed = {"flood_seconds": round(flood_report.seconds, 2),
                       "run_went_on_s": round(run_end - flood_end, 2),
                       "flood_bytes": flood_report.bytes_sent,
                       "accounting": account_for_garbage(flood_report, accounts),
                       "restarts": _summary(spec)["restarts"] if code == 0 else None}
    if code == 0:
        _compare(report, clean, spec)
    return report


def account_for_garbage(flood_report, accounts: dict[str, dict[str, int]]) -> dict[str, Any]:
    """Check every node's counters against what the flood sent.

    For each node and channel (heartbeat counters ``CHANNEL:name``):

    * ``received == delivered + decode_errors + truncated + wrong_type +
      dropped_latest`` (every payload handed over is accounted for);
    * on a channel with only deep subscriptions (no ``dropped_latest``), the
      refusals are exactly ``k`` times what was sent, counter by counter, ``k``
      the number of the node's subscriptions on the channel;
    * on a latest-only channel, each payload was refused or replaced:
      ``refused <= sent <= refused + dropped_latest``.

    Returns:
        ``{"problems": [...], "refused": {node: total}, "subscriptions": {node: {channel: k}}}``.
    """
    problems: list[str] = []
    refused: dict[str, int] = {}
    subscriptions: dict[str, dict[str, int]] = {}
    bad_names = ("decode_errors", "truncated", "wrong_type")
    for node, counters in accounts.items():
        if not counters:
            problems.append(f"{node}: no heartbeat after the flood")
            continue
        refused[node] = 0
        subscriptions[node] = {}
        for channel, sent in flood_report.sent.items():
            c = {k: counters.get(f"{channel}:{k}", 0) for k in
                 ("received", "delivered", "handler_errors", "dropped_latest", *bad_names)}
            bad = {k: c[k] for k in bad_names}
            total_bad = sum(bad.values())
            refused[node] += total_bad
            if c["received"] != c["delivered"] + total_bad + c["dropped_latest"]:
                problems.append(f"{node} {channel}: received {c['received']} != delivered "
                                f"{c['delivered']} + refused {total_bad} + replaced "
                                f"{c['dropped_latest']}")
            if c["handler_errors"]:
                problems.append(f"{node} {channel}: {c['handler_errors']} handler errors")
            if c["received"] == 0:
                continue  # not subscribed
            if c["dropped_latest"] == 0:
                k = bad["truncated"] // max(1, sent["truncated"])
                subscriptions[node][channel] = k
                if k < 1 or any(bad[name] != k * sent[name] for name in bad_names):
                    problems.append(f"{node} {channel}: refused {bad}, sent {dict(sent)}")
            else:
                subscriptions[node][channel] = 1
                total_sent = sum(sent.values())
                if not total_bad <= total_sent <= total_bad + c["dropped_latest"]:
                    problems.append(f"{node} {channel} (latest): refused {total_bad}, replaced "
                                    f"{c['dropped_latest']}, sent {total_sent}")
    return {"problems": problems, "refused": refused, "subscriptions": subscriptions}


@scenario
def corrupt_checkpoint(workdir: Path, at_label: int = 3) -> Report:
    """Kill the learner, damage its last checkpoint: refused; resume from the previous one."""
    report = Report("corrupt_checkpoint",
                    "the learner's last checkpoint is damaged (a flipped byte) after a kill -9; "
                    "lexlcm run --resume refuses it, then resumes from previous.json")
    spec = make_run(workdir, "corrupt_checkpoint", port=PORT_BASE + 7)
    clean = CleanRun(workdir, port=PORT_BASE + 17)
    watcher = BusWatcher(spec.url, spec.prefix)
    killed: list[int] = []

    def on_status(msg) -> None:  # right after the learner saved label ``at_label``
        if msg.last_label_seq >= at_label and not killed:
            killed.append(int(msg.last_label_seq))
            kill(watcher.pid("learner"))

    watcher.on_status = on_status
    t0 = time.monotonic()
    try:
        code, _, err = finish(start_run(spec))
    finally:
        watcher.close()
    report.returncodes.append(code)
    report.stderr.append(err)
    directory = spec.out / "learner" / "checkpoint"
    meta = json.loads((directory / "state.json").read_text())
    arrays = directory / meta["arrays"]
    blob = bytearray(arrays.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    arrays.write_bytes(bytes(blob))
    report.injected = {"SIGKILL learner": len(killed), "checkpoint bytes flipped": 1}
    code2, _, err2 = finish(resume_run(spec))
    report.returncodes.append(code2)
    report.stderr.append(err2)
    previous_kept = (directory / "previous.json").exists()
    (directory / "state.json").replace(directory / "state.json.refused")
    (directory / "previous.json").replace(directory / "state.json")
    code3, _, err3 = finish(resume_run(spec))
    report.wall_s = round(time.monotonic() - t0, 2)
    report.returncodes.append(code3)
    report.stderr.append(err3)
    report.observed = {"refusal": err2.strip(), "previous_kept": previous_kept,
                       "events_redone": (spec.out / "events.jsonl.before-resume").exists()}
    if code3 == 0:
        _compare(report, clean, spec)
    return report


SCENARIOS: dict[str, Callable[[Path], Report]] = {
    "kill_world": kill_world,
    "kill_learner_resume": kill_learner_resume,
    "kill_learner_restart": kill_learner_restart,
    "kill_caregiver": kill_caregiver,
    "pause": pause,
    "lossy": lossy,
    "lossy_frames": lossy_frames,
    "garbage": garbage,
    "corrupt_checkpoint": corrupt_checkpoint,
}


def markdown(reports: list[Report]) -> str:
    lines = ["| fault | injected | what happened | lost | wall (clean) |",
             "|---|---|---|---|---|"]
    for r in reports:
        injected = ", ".join(f"{k}: {v}" for k, v in r.injected.items())
        observed = "; ".join(f"{k}: {v}" for k, v in r.observed.items())
        lost = "nothing" if not r.lost and all(c in (0, 1, 2) for c in r.returncodes) \
            else "; ".join(r.lost) or "?"
        lines.append(f"| {r.fault} | {injected} | {observed} (exit codes "
                     f"{r.returncodes}) | {lost} | {r.wall_s} s ({r.clean_wall_s} s) |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(SCENARIOS),
                        help=f"scenarios to run (default: all of {', '.join(SCENARIOS)})")
    parser.add_argument("--keep", default=None, metavar="DIR",
                        help="run in DIR and keep the results (default: a temporary directory)")
    args = parser.parse_args(argv)
    import logging

    logging.getLogger("lexlcm.bus.node").setLevel(logging.ERROR)  # the flood's refusals
    workdir = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="lexlcm-faults-"))
    reports = []
    try:
        for name in args.scenarios:
            report = SCENARIOS[name](workdir / name)
            reports.append(report)
            print(f"{name}: injected {report.injected}; lost {report.lost or 'nothing'}; "
                  f"exit codes {report.returncodes}; {report.wall_s} s", flush=True)
        print()
        print(markdown(reports))
    finally:
        if not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
    return 0 if all(not r.lost for r in reports) else 1


if __name__ == "__main__":
    sys.exit(main())
