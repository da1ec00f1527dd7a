"""``lexlcm run``: the paper's experiment as three supervised processes over LCM.

The run:

1. resolves the config (file, ``--set``, ``--seed``), gives the run a channel
   prefix of its own (unless the config sets one) so that runs on one host
   cannot hear each other, and writes the exact config to ``OUT/config.yaml``;
2. puts the test images of section 3.5 into ``OUT/test_images.npz``, rendered
   once per machine and object set and then taken from a cache
   (:func:`lexlcm.experiment.testimages.cached_test_images`), or uses
   ``experiment.test_images_file``;
3. starts ``lexlcm world`` (or ``lexlcm driver``), ``lexlcm learner`` and
   ``lexlcm caregiver`` as child processes on the config it wrote, and watches
   them: a child that dies stops the run with a message naming it (or, with
   ``--restart-dead``, is started again, up to ``run.max_restarts`` times: the
   learner from its last checkpoint, the caregiver from its event log, the world
   afresh; the others wait it out, see docs/reliability.md);
4. shows progress from the caregiver's heartbeats (phase, trial, modules,
   success rate);
5. when the caregiver has finished, stops the others, adds ``wall_seconds`` to
   ``summary.json`` and draws the plots.

``--seeds A-B`` runs several seeds one after another into ``OUT/seed<N>/`` and
writes ``OUT/sweep.json`` (mean and spread of the success curves) and its plot
(a sweep of one config: :mod:`lexlcm.experiment.sweep`, which is resumable).

``--resume OUT`` continues a run that stopped: it refuses a damaged learner
checkpoint with one line (and names the previous good one) before starting anything.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lexlcm.bus.process import RUN_PID_ENV
from lexlcm.bus.transport import resolve_url, udpm_ttl
from lexlcm.config.loader import Config, apply_override, load_from_args
from lexlcm.config.schema import config_warnings
from lexlcm.errors import CheckpointError, ConfigError, LexlcmError, shown
from lexlcm.plugins import imports_not_run

CHILD_NAMES = ("world", "learner", "caregiver")
#: ``run.world`` -> the ``lexlcm`` subcommand that runs the world: the PyBullet world,
#: the real robot's driver, or that driver with the PyBullet world as its robot
#: (hardware in the loop, hardware_driver/hil.py).
WORLD_COMMANDS = {"bullet": ("world",), "driver": ("driver",), "hil": ("driver", "hil")}


class ChildDied(LexlcmError):
    """A child process of the run exited before the caregiver finished."""

    exit_code = 1


@dataclass
class Child:
    name: str
    argv: list[str]
    log_path: Path
    proc: subprocess.Popen | None = None
    restarts: int = 0
    started: list[float] = field(default_factory=list)

    def start(self, env: dict[str, str]) -> None:
        log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(self.argv, stdout=log, stderr=subprocess.STDOUT, env=env,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()
        self.started.append(time.monotonic())

    def stop(self, timeout: float = 10.0) -> None:
        self.terminate()
        self.wait(timeout)

    def terminate(self) -> None:
        """Ask the process to stop (SIGTERM), if it runs."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)

    def wait(self, timeout: float = 10.0) -> None:
        """Wait for the process to end; kill it after ``timeout`` seconds."""
        if self.proc is None:
            return
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)

    def last_lines(self, n: int = 3) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return " | ".join(lines[-n:])


#: Most seeds one ``--seeds`` may name (each is a run of minutes).
MAX_SEEDS = 10_000


def parse_seeds(text: str, source: str = "--seeds") -> list[int]:
    """``0-4`` -> [0, 1, 2, 3, 4]; ``1,3,5`` -> [1, 3, 5] (errors name ``source``).

    At most :data:`MAX_SEEDS`, counted before any range is expanded.
    """
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = part.split("-", 1)
                if int(hi) - int(lo) + 1 > MAX_SEEDS - len(seeds):
                    raise ConfigError(f"more than {MAX_SEEDS} seeds in {shown(text)}",
                                      source=source)
                seeds.extend(range(int(lo), int(hi) + 1))
            elif part:
                seeds.append(int(part))
    except ValueError as e:
        raise ConfigError(f"expected seeds like 0-9 or 1,3,5, got {shown(text)}",
                          source=source) from e
    if not seeds or any(s < 0 for s in seeds):
        raise ConfigError(f"expected non-negative seeds, got {shown(text)}", source=source)
    if len(seeds) > MAX_SEEDS:
        raise ConfigError(f"more than {MAX_SEEDS} seeds in {shown(text)}", source=source)
    return seeds


#: Where results never go (kernel and device file systems).
NOT_FOR_RESULTS = (Path("/proc"), Path("/sys"), Path("/dev"))


def check_out(out: Path, option: str = "--out") -> None:
    """Refuse (one line) a results directory that cannot be one; create it.

    Raises:
        ConfigError: ``out`` is a file, lies under a file or under /proc, /sys or /dev,
            or cannot be created or written.
    """
    where = f"{option} {shown(str(out), 80)}"
    resolved = out.resolve()
    for special in NOT_FOR_RESULTS:
        if resolved == special or special in resolved.parents:
            raise ConfigError(f"under {special}: not a place for results", source=where)
    for path in (resolved, *resolved.parents):
        if path.exists() and not path.is_dir():
            what = "is a file" if path == resolved else f"{path} is a file"
            raise ConfigError(f"{what}, not a directory", source=where)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot create the directory: {e.strerror}", source=where) from e
    if not os.access(out, os.W_OK | os.X_OK):
        raise ConfigError("not writable", source=where)


def _default_out(config: Config, args) -> Path:
    name = Path(args.config).stem if args.config else "default"
    return Path("results") / f"{name}-seed{config.data['seed']}"


def prepare(config: Config, out: Path) -> Path:
    """Write the run's config (with its own channel prefix) into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    if not config.data["lcm"]["prefix"]:
        apply_override(config, "lcm.prefix", f"lexlcm{os.getpid()}/", source="lexlcm run")
    path = out / "config.yaml"
    config.save(path)
    return path


def ensure_test_images(config: Config, out: Path) -> Path:
    """The test images of section 3.5 in ``out``, rendered once per machine (a cache)."""
    given = config.data["experiment"]["test_images_file"]
    if given:
        path = Path(given)
        if not path.exists():
            raise ConfigError("no such file", source=config.origin("experiment.test_images_file"),
                              key_path="experiment.test_images_file")
        return path
    path = out / "test_images.npz"
    if not path.exists():
        from lexlcm.experiment.testimages import cached_test_images

        cached_test_images(config.data, path)
    return path


def check_resumable(learner_dir: Path) -> str | None:
    """Refuse (CheckpointError, one line) a damaged learner checkpoint; describe a good one.

    Returns:
        ``"after N trials and M labels"``, or None when there is no checkpoint yet
        (the learner starts afresh).
    """
    from lexlcm.core.learner import CURRENT, PREVIOUS, Learner, describe_checkpoint

    directory = learner_dir / "checkpoint"
    if not (directory / CURRENT).exists():
        if (directory / PREVIOUS).exists():
            # Starting afresh would make the caregiver drop every recorded trial.
            previous = describe_checkpoint(directory, PREVIOUS)
            raise CheckpointError(
                f"{directory / CURRENT} missing but {PREVIOUS} is there"
                + (f" ({previous}): to continue from it, rename it to {CURRENT}"
                   if previous else " (and damaged): remove the checkpoint directory to "
                   "start afresh"))
        return None
    Learner.load(directory)  # the checksums, then the content: refused here, not later
    return describe_checkpoint(directory)


def security_notes(config: Config, kinds: tuple[str, ...] = ("network", "import")
                   ) -> list[str]:
    """Warnings about choices that open the run to other hosts (``network``) or to other
    code (``import``)."""
    notes = []
    url = resolve_url(config.data["lcm"]["url"])
    if "network" in kinds and url.startswith("udpm://") and udpm_ttl(url) > 0:
        # the TTL read as LCM reads it (ttl=0x1, ttl=+1 and ttl=0&ttl=1 all mean 1)
        notes.append(f"LCM traffic leaves this host ({shown(url, 80)}): anyone on the network "
                     "can read it and publish on every channel, LCM has no authentication "
                     "(docs/security.md)")
    for key, section in config.data["learner"].items():
        if "import" in kinds and isinstance(section, dict) and "import" in section:
            notes.append(f"learner.{key}.import: the config imports {shown(section['import'])} "
                         "(code named by the config runs; docs/security.md)")
    return notes


#: With ``--record``, LABEL_QUERY messages larger than this (those that carry a test
#: image's pixels, about 230 kB each) stay out of the log unless ``--record-all``.
RECORD_MAX_QUERY_BYTES = 65_536


def _import_idly(module: str) -> None:
    """Import ``module`` in this thread at the lowest CPU priority (Linux, where nice is
    per thread), so that it takes only what the experiment's processes leave idle."""
    if sys.platform.startswith("linux"):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)
        except OSError:
            pass
    importlib.import_module(module)


def run_once(config: Config, out: Path, *, restart_dead: bool, record: bool,
             progress: bool, resume: bool = False, record_all: bool = False,
             plots: bool = True) -> dict[str, Any]:
    """Run the experiment once; return its summary (also in ``out/summary.json``).

    ``record`` writes ``run.lcmlog`` without the pixel-carrying label queries,
    ``record_all`` with every message. ``plots=False`` draws no figures (matplotlib is
    not even loaded); ``lexlcm plot OUT`` draws them from the event log at any time.
    """
    t0 = time.monotonic()
    if resume:
        check_resumable(out / "learner")
    for note in [*security_notes(config, ("network",)), *config_warnings(config)]:
        print(f"lexlcm run: warning: {note}", file=sys.stderr)
    config_path = prepare(config, out)
    images = ensure_test_images(config, out)
    exe = [sys.executable, "-m", "lexlcm"]
    world_cmd = WORLD_COMMANDS[config.data["run"]["world"]]
    learner_dir = out / "learner"

    def learner_argv(from_checkpoint: bool) -> list[str]:
        argv = [*exe, "learner", str(config_path), "--out", str(learner_dir)]
        # A learner started again continues from its last checkpoint (issue 7).
        if from_checkpoint and any((learner_dir / "checkpoint" / name).exists()
                                   for name in ("state.json", "previous.json")):
            argv += ["--resume", str(learner_dir)]
        return argv

    caregiver_argv = [*exe, "caregiver", str(config_path), "--out", str(out),
                      "--set", f"experiment.test_images_file={images}"]
    children = [
        Child("world", [*exe, *world_cmd, str(config_path)], out / "world.log"),
        Child("learner", learner_argv(resume), out / "learner.log"),
        Child("caregiver", caregiver_argv, out / "caregiver.log"),
    ]
    recorder = None
    if record or record_all or config.data["run"]["record_log"]:
        prefix = config.data["lcm"]["prefix"]
        record_argv = [*exe, "record", str(out / "run.lcmlog"), "--channels",
                       f"{re.escape(prefix)}.*"]
        if not record_all:
            record_argv += ["--max-size", str(RECORD_MAX_QUERY_BYTES), "--max-size-channels",
                            f"{re.escape(prefix)}LABEL_QUERY"]
        recorder = Child("recorder", record_argv, out / "recorder.log")
    env = dict(os.environ)
    env[RUN_PID_ENV] = str(os.getpid())  # the children die with this process
    if config.data["lcm"]["url"]:
        env["LCM_DEFAULT_URL"] = config.data["lcm"]["url"]
    max_restarts = int(config.data["run"]["max_restarts"])
    monitor = _ProgressMonitor(config, enabled=progress)
    plotting = None
    try:
        if recorder is not None:
            recorder.start(env)
            time.sleep(0.3)
        for child in children:
            child.start(env)
        # matplotlib takes half a second to load: it loads while this process waits
        if plots:
            plotting = threading.Thread(target=_import_idly, args=("lexlcm.experiment.plots",),
                                        daemon=True)
            plotting.start()
        caregiver = children[-1]
        drawing = None
        while True:
            monitor.poll(0.05)
            # One poll per child per pass: a caregiver that ends between two polls of its
            # own must read as finished, not as a child that died with status 0.
            codes = {child.name: child.proc.poll() for child in children}
            if codes[caregiver.name] == 0:
                monitor.close()
                if plotting is not None:
                    # the plots need only the event log: drawn while the others stop
                    plotting.join()
                    from lexlcm.experiment.plots import Drawing

                    drawing = Drawing(out)
                break
            for child in children:
                code = codes[child.name]
                if code is None:
                    continue
                if restart_dead and child.restarts < max_restarts:
                    # The others wait it out: the learner resumes from its checkpoint,
                    # the caregiver skips what its event log holds (issue 7).
                    child.restarts += 1
                    monitor.write(f"{child.name} exited with status {code}; restarting "
                                  f"({child.restarts}/{max_restarts})")
                    if child.name == "learner":
                        child.argv = learner_argv(True)
                    child.start(env)
                else:
                    raise ChildDied(f"{child.name} exited with status {code}: "
                                    f"{child.last_lines()} (log: {child.log_path})")
    finally:
        monitor.close()
        for child in reversed(children):  # all at once: each shuts down on its own
            child.terminate()
        for child in reversed(children):
            child.wait()
        if recorder is not None:
            recorder.stop()
        if plotting is not None:
            # A process that exits while a thread imports C extensions can abort in
            # exit() (SIGABRT): the import ends first, also when the run failed.
            plotting.join()
    summary_path = out / "summary.json"
    try:
        if not summary_path.exists():
            raise ChildDied(f"caregiver finished without writing {summary_path}")
        summary = json.loads(summary_path.read_text())
        summary["wall_seconds"] = round(time.monotonic() - t0, 3)
        summary["restarts"] = {c.name: c.restarts for c in children}
        summary_path.write_text(json.dumps(summary, indent=2) + "\n")
    finally:
        if drawing is not None:
            drawing.join()
    return summary


#: Seconds between the plain progress lines printed when stderr is not a terminal.
PLAIN_PROGRESS_PERIOD_S = 5.0


def format_elapsed(seconds: float) -> str:
    """``42 s``, ``3 min 05 s``, ``1 h 02 min``."""
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


class _ProgressMonitor:
    """Shows the caregiver's progress (sent in its heartbeat state).

    On a terminal it is a progress bar; otherwise (CI, nohup, a log file) a plain line
    on stderr every :data:`PLAIN_PROGRESS_PERIOD_S` seconds: the caregiver's state
    (phase, trial, modules), the steps done of all and the time elapsed.
    """

    def __init__(self, config: Config, enabled: bool, clock=time.monotonic):
        self.enabled = enabled and config.data["run"]["progress"]
        self.node = None
        self.bar = None
        self.last_state = ""
        self.steps = 0
        self.clock = clock
        self.started = self.last_line = clock()
        if not self.enabled:
            return
        from lexlcm.bus.node import Node
        from lexlcm.msgs import heartbeat_t

        self.node = Node("run-monitor", url=config.data["lcm"]["url"],
                         prefix=config.data["lcm"]["prefix"], heartbeat_period_s=None)
        self.node.subscribe("HEARTBEAT", heartbeat_t, self._on_heartbeat, queue="latest")
        from tqdm import tqdm

        exp = config.data["experiment"]
        total = exp["phase1_trials"] + exp["phase2_repetitions"] * len(exp["training_objects"]) \
            + exp["phase3_trials"]
        self.total = total
        if sys.stderr.isatty():
            self.bar = tqdm(total=total, unit="step", dynamic_ncols=True)

    def _on_heartbeat(self, channel: str, msg) -> None:
        if msg.node != "caregiver" or msg.state == self.last_state:
            return
        self.last_state = msg.state
        counters = dict(zip(msg.counter_names, msg.counter_values))
        self.steps = int(counters.get("progress", self.steps))
        if self.bar is not None:
            self.bar.n = self.steps
            self.bar.set_description_str(msg.state, refresh=True)

    def line(self) -> str:
        """The plain progress line."""
        return (f"lexlcm run: {self.last_state or 'starting'}, step {self.steps}/{self.total}, "
                f"elapsed {format_elapsed(self.clock() - self.started)}")

    def poll(self, timeout: float) -> None:
        if self.node is None:
            time.sleep(timeout)
            return
        self.node.spin_once(timeout)
        if self.bar is None and self.clock() - self.last_line >= PLAIN_PROGRESS_PERIOD_S:
            self.last_line = self.clock()
            print(self.line(), file=sys.stderr, flush=True)

    def write(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text)
        else:
            print(text, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.node is not None:
            self.node.close()


def _rounded(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _one_line(s: dict[str, Any]) -> str:
    """The run's result in one line, its figures rounded (``-``: not measured)."""
    cons = s.get("module_consistency") or {}
    worst = min((v for v in cons.values() if v is not None), default=None)
    return (f"modules={s['modules']} min_consistency={_rounded(worst)} "
            f"bijection={s['hebbian_bijection']} "
            f"success_before={_rounded(s.get('success_before'))} "
            f"success_at_12={_rounded(s.get('success_at_12'))} "
            f"trials_to_80={s['trials_to_80'] if s['trials_to_80'] is not None else '-'} "
            f"wall={_rounded(s.get('wall_seconds'), 0)} s")


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(args) -> int:
    # SIGTERM like Ctrl-C: unwind so that the children are stopped, never orphaned.
    signal.signal(signal.SIGTERM, _interrupt)
    with imports_not_run():  # say that a config imports code before that code runs
        for note in security_notes(load_from_args(args), ("import",)):
            print(f"lexlcm run: warning: {note}", file=sys.stderr)
    config = load_from_args(args)
    kwargs = dict(restart_dead=bool(args.restart_dead or config.data["run"]["restart_dead"]),
                  record=bool(args.record), progress=not args.quiet,
                  plots=not getattr(args, "no_plots", False))
    if getattr(args, "record_all", False):
        if args.seeds:
            raise ConfigError("--record-all records one run; with --seeds use --record",
                              key_path="--record-all")
        kwargs["record_all"] = True
    if args.seeds:
        from lexlcm.experiment.sweep import config_name, run_seeds

        seeds = parse_seeds(args.seeds)
        out = Path(args.out or "results/sweep")
        check_out(out)
        run_seeds(config, config_name(args.config), seeds, out, **kwargs)
        print(f"results: {out}")
        return 0
    if args.resume:
        out = Path(args.resume)
        if not (out / "config.yaml").exists():
            raise ConfigError("no config.yaml: not a results directory", source=str(out))
        from lexlcm.config.loader import load_config

        config = load_config(out / "config.yaml", args.overrides)
        summary = run_once(config, out, resume=True, **kwargs)
    else:
        out = Path(args.out) if args.out else _default_out(config, args)
        check_out(out)
        summary = run_once(config, out, **kwargs)
    print(_one_line(summary))
    print(f"results: {out}")
    # The run finished, but its result is not to be trusted as is (a label not learnt
    # as given, a checkpoint not written): say each, and exit 1.
    for error in summary.get("errors", []):
        print(f"lexlcm run: error: {error}", file=sys.stderr)
    return 1 if summary.get("errors") else 0
