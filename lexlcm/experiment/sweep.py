"""``lexlcm sweep``: a grid of configs x object sets x seeds, on this host or on Ray.

Every run of the grid has a directory of its own, ``OUT/<config>/<objects>/seed<N>/``,
holding what ``lexlcm run --out`` writes there and ``sweep_run.json``
(``{"config": ..., "objects": ..., "seed": N}``, which ``lexlcm report`` groups by).
Every run gets a channel prefix of its own (``run_once`` gives a run whose config has
none ``lexlcm<pid>/``, and the sweep clears any prefix a config sets), so runs that share
a host's LCM bus cannot hear each other. ``OUT/sweep.json`` lists every run and its
status (``done``, ``failed`` with the error, ``pending``); each ``OUT/<config>/<objects>/``
gets a ``sweep.json`` with the mean and spread of its success curves over the seeds
and their plot, ``sweep_success.png``.

The sweep is resumable: a run whose directory holds a finished ``summary.json`` (one
with ``wall_seconds``, which ``run_once`` writes last) is not run again, once the
directory's ``config.yaml`` is checked to be the config the sweep would give it (else
the sweep stops with one line: two different sweeps never mix in one OUT). An
unfinished run's directory is emptied and the run started afresh; a run is
deterministic by seed, so a restart gives what an uninterrupted run gives. A sweep
killed, even by SIGKILL, and started again with the same arguments completes the rest.

Executors:

- ``local`` (the default): up to ``--jobs`` runs at once (default: the number of
  cores), each ``lexlcm run`` as a child process on this host. The children are told
  to stop (SIGTERM) when the sweep dies, and they hold the sweep's lock on OUT until
  they have stopped their own children, so a sweep started again on OUT waits for
  them instead of racing them.
- ``ray``: each run is a Ray task (:data:`CPUS_PER_RAY_RUN` CPUs) on a worker node of
  the cluster at ``--address`` (without one: a local cluster of this host's cores). The
  task calls ``run_once`` on the worker, which starts the run's three processes there,
  on that host's own LCM bus (``udpm`` with ``ttl=0`` never leaves the host), in a
  temporary directory; the task sends the directory's files back (not ``run.lcmlog``
  unless ``--record``, nor ``test_images.npz``, which the config renders again
  identically) and the driver writes them into OUT: no shared filesystem is assumed.
  Object set files and ``experiment.test_images_file`` travel with the task. Every
  node needs lexlcm installed with the ``cluster`` extra (``pip install lexlcm[cluster]``).

``--preset development`` and ``--preset evaluation`` run the grids of the evaluation
protocol (``docs/protocol.md``): :data:`PRESETS`.
"""

from __future__ import annotations

import copy
import fcntl
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lexlcm.bus.node import die_with_parent
from lexlcm.config.loader import Config, apply_override, load_config, load_config_text
from lexlcm.errors import ConfigError, LexlcmError
from lexlcm.experiment.run import (
    _interrupt,
    _one_line,
    format_elapsed,
    parse_seeds,
    run_once,
)

#: CPUs a Ray task of one run asks for. A run's three processes work in lockstep (the
#: world steps while the learner waits, and the other way round), so a run keeps about
#: one core busy; one CPU a task puts as many runs on a node as ``--jobs`` would locally.
CPUS_PER_RAY_RUN = 1

#: Seconds between the plain progress lines printed when stderr is not a terminal.
PLAIN_PROGRESS_PERIOD_S = 10.0

#: Config keys that name a file a run reads (a Ray task carries their contents).
INPUT_FILE_KEYS = ("world.objects", "experiment.test_images_file")

#: Files of a run directory a Ray task does not send back (see the module docstring).
NOT_SENT_BACK = ("test_images.npz",)
RECORDED_LOG = "run.lcmlog"

#: How long a sweep waits for another holder of OUT's lock (the stopping runs of a
#: sweep that was killed) before it gives up.
LOCK_WAIT_S = 60.0


class RunsFailed(LexlcmError):
    """Some runs of the sweep failed (the others are done; ``sweep.json`` says which)."""

    exit_code = 1


@dataclass(frozen=True)
class ObjectSource:
    """An object set of the grid: the shipped set, a file, or one drawn from a seed.

    Attributes:
        name: its directory name in OUT and ``sweep_run.json``'s ``objects``.
        file: the user's object file (None for the shipped and generated sets).
        generated_seed: the seed of ``lexlcm objects generate`` (None otherwise).
    """

    name: str
    file: Path | None = None
    generated_seed: int | None = None

    def path(self, out: Path) -> Path | None:
        """The file the world loads (None: the shipped set)."""
        if self.generated_seed is not None:
            return (out / "objects" / f"{self.name}.yaml").resolve()
        return self.file


SHIPPED = ObjectSource("shipped")


def generated(seed: int) -> ObjectSource:
    return ObjectSource(f"generated{seed}", generated_seed=seed)


@dataclass(frozen=True)
class Block:
    """Every object set of the block crossed with every seed of it."""

    objects: tuple[ObjectSource, ...]
    seeds: tuple[int, ...]


#: The grids of the evaluation protocol (docs/protocol.md): configs are chosen on
#: ``development`` and reported, once, on ``evaluation``.
PRESETS: dict[str, tuple[Block, ...]] = {
    "development": (Block((SHIPPED,), tuple(range(50))),
                    Block(tuple(generated(s) for s in range(10)), tuple(range(4)))),
    "evaluation": (Block((SHIPPED,), tuple(range(8000, 8020))),
                   Block(tuple(generated(s) for s in range(8000, 8005)),
                         tuple(range(8000, 8004)))),
}


@dataclass
class PlannedRun:
    """One run of the grid: its names, its resolved config and where it goes."""

    config_name: str
    objects: ObjectSource
    seed: int
    config: Config
    rel: str
    status: str = "pending"
    error: str | None = None
    summary: dict[str, Any] | None = field(default=None, repr=False)

    @property
    def tag(self) -> dict[str, Any]:
        """``sweep_run.json``."""
        return {"config": self.config_name, "objects": self.objects.name, "seed": self.seed}

    def entry(self) -> dict[str, Any]:
        """This run's line in ``OUT/sweep.json``."""
        entry = {**self.tag, "dir": self.rel, "status": self.status}
        if self.error:
            entry["error"] = self.error
        if self.summary is not None:
            entry["wall_seconds"] = self.summary.get("wall_seconds")
        return entry


@dataclass(frozen=True)
class RunOptions:
    """What every run of a sweep is started with (``lexlcm run``'s options).

    ``plots``: each run draws its figures. Off in ``lexlcm sweep`` unless ``--plots``:
    its runs write the data that ``lexlcm report`` reads and ``lexlcm plot DIR`` draws.
    On in ``lexlcm run --seeds`` unless ``--no-plots``.
    """

    restart_dead: bool = False
    record: bool = False
    plots: bool = False


# ------------------------------------------------------------------ planning
def config_name(source: str | None) -> str:
    """A config's name in OUT: the shipped name, or the file's stem."""
    return "default" if source is None else Path(source).stem


def own_objects(config: Config) -> ObjectSource:
    """The object set a config names itself (``world.objects``), as a grid entry."""
    given = (config.data.get("world") or {}).get("objects")
    return SHIPPED if not given else ObjectSource(Path(given).stem, file=Path(given).resolve())


def object_sources(files: Iterable[str] = (), generated_seeds: Iterable[int] = ()) \
        -> tuple[ObjectSource, ...]:
    """``--objects`` (files, or ``shipped``) and ``--generated`` as grid entries."""
    sources = []
    for text in files:
        if text == "shipped":
            sources.append(SHIPPED)
            continue
        path = Path(text)
        if not path.is_file():
            raise ConfigError("no such object file", source=f"--objects {text}")
        sources.append(ObjectSource(path.stem, file=path.resolve()))
    sources.extend(generated(s) for s in generated_seeds)
    _refuse_duplicates([s.name for s in sources], "--objects")
    return tuple(sources)


def _refuse_duplicates(names: list, option: str) -> None:
    seen = set()
    for name in names:
        if name in seen:
            raise ConfigError(f"{name!r} is given twice (each entry of the grid has a "
                              "directory of its own in OUT, named after it)", source=option)
        seen.add(name)


def plan(configs: list[str | None], overrides: list[str], blocks: Iterable[Block],
         *, layout: str = "{config}/{objects}/seed{seed}") -> list[PlannedRun]:
    """Resolve every config once and lay out the runs of the grid.

    Args:
        configs: config files or shipped names (None: the shipped default).
        overrides: ``--set`` strings, applied to every config.
        blocks: the grid; a block with no object sets uses each config's own.
        layout: a run's directory under OUT.

    Raises:
        ConfigError: a bad config, override, or a config that is not the PyBullet world.
    """
    bases = []
    for source in configs:
        config = load_config(source, overrides)
        if config.data["run"]["world"] != "bullet":
            raise ConfigError(f"a sweep runs the PyBullet world, the config's is "
                              f"{config.data['run']['world']!r}",
                              source=config.origin("run.world"), key_path="run.world")
        for key in INPUT_FILE_KEYS:
            given = config.get(key)
            if given and not Path(given).is_file():
                raise ConfigError("no such file", source=config.origin(key), key_path=key)
        bases.append((config_name(source), config))
    _refuse_duplicates([name for name, _ in bases], "CONFIG")
    runs = []
    for name, base in bases:
        for block in blocks:
            for objects in block.objects or (own_objects(base),):
                for seed in block.seeds:
                    config = Config(data=copy.deepcopy(base.data), source=base.source,
                                    origins=dict(base.origins))
                    apply_override(config, "seed", seed, source="sweep")
                    # run_once gives each run a prefix of its own (lexlcm<pid>/)
                    apply_override(config, "lcm.prefix", "", source="sweep")
                    rel = layout.format(config=name, objects=objects.name, seed=seed)
                    runs.append(PlannedRun(name, objects, seed, config, rel))
    return runs


def produce_generated(runs: list[PlannedRun], out: Path, say=print) -> None:
    """Write the generated object sets the runs use into ``OUT/objects/`` (once each)."""
    wanted = {r.objects for r in runs if r.objects.generated_seed is not None}
    if not wanted:
        return
    from bullet_world.generate import generate_object_set, object_set_yaml

    for source in sorted(wanted, key=lambda s: s.generated_seed):
        path = source.path(out)
        if path.exists():
            continue
        say(f"sweep: generating object set {source.generated_seed} into {path}")
        text = object_set_yaml(generate_object_set(source.generated_seed))
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_atomic(path, text)


def _bind_objects(runs: list[PlannedRun], out: Path) -> None:
    for run in runs:
        path = run.objects.path(out)
        apply_override(run.config, "world.objects", None if path is None else str(path),
                       source="--objects")


# ------------------------------------------------------------------ resuming
def finished_summary(directory: Path) -> dict[str, Any] | None:
    """The run's summary if it finished (``run_once`` adds ``wall_seconds`` last)."""
    try:
        summary = json.loads((directory / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) and "wall_seconds" in summary else None


#: Keys a run's saved config may differ in from the sweep's and still be its run: the
#: prefix run_once chose, and the paths of input files (a Ray worker's are its own; the
#: object set's name is in sweep_run.json).
_IGNORED_KEYS = (("lcm", "prefix"), ("world", "objects"), ("experiment", "test_images_file"))


def first_difference(a: Any, b: Any, path: str = "") -> str | None:
    """The first key path at which two nested mappings differ (None: they are equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            sub = f"{path}.{key}" if path else str(key)
            if key not in a or key not in b:
                return sub
            found = first_difference(a[key], b[key], sub)
            if found:
                return found
        return None
    return None if a == b else (path or "<top>")


def _comparable(data: dict[str, Any]) -> dict[str, Any]:
    data = copy.deepcopy(data)
    for section, key in _IGNORED_KEYS:
        if isinstance(data.get(section), dict):
            data[section].pop(key, None)
    return data


def classify(run: PlannedRun, directory: Path) -> str:
    """``done`` (finished by an earlier sweep), ``fresh`` (nothing there) or ``restart``.

    Raises:
        ConfigError: the directory holds another config's run, or files no sweep wrote.
    """
    tag_path = directory / "sweep_run.json"
    tag = None
    if tag_path.exists():
        try:
            tag = json.loads(tag_path.read_text())
        except ValueError as e:
            raise ConfigError("not valid JSON", source=str(tag_path)) from e
        if tag != run.tag:
            raise ConfigError(f"holds the run {tag}, not {run.tag}: use another --out",
                              source=str(tag_path))
    summary = finished_summary(directory)
    if summary is not None:
        saved_path = directory / "config.yaml"
        try:
            saved = yaml.safe_load(saved_path.read_text())
        except (OSError, yaml.YAMLError) as e:
            raise ConfigError("a finished run without a readable config.yaml",
                              source=str(saved_path)) from e
        differs = first_difference(_comparable(saved), _comparable(run.config.data))
        if differs:
            raise ConfigError(f"{differs}: this finished run has another value than the "
                              "sweep's config: use another --out", source=str(saved_path))
        run.summary = summary
        return "done"
    if not directory.exists() or not any(directory.iterdir()):
        return "fresh"
    if tag is None:
        raise ConfigError("holds files but no sweep_run.json: not a run this sweep started; "
                          "use another --out", source=str(directory))
    return "restart"


def _empty(directory: Path) -> None:
    for child in directory.iterdir():
        if child.is_dir() and not child.is_symlink():
            shutil.rmtree(child)
        else:
            child.unlink()


# ------------------------------------------------------------------ executors
#: First multicast port of the pool's slots (slot k: SLOT_PORT + k), off LCM's 7667 and
#: the tests' ports.
SLOT_PORT = 7670


def slot_url(slot: int) -> str:
    """The bus of pool slot ``slot``: host-local multicast on a port of its own.

    On one multicast port every process receives every run's packets and LCM
    drops the other runs' channels only after reassembling them; a camera frame is
    230 kB, so runs at once would each take in the other's frames.
    """
    return f"udpm://239.255.76.67:{SLOT_PORT + slot}?ttl=0&recv_buf_size=2097152"


def slot_cpus(slot: int, jobs: int, cpus: Sequence[int]) -> list[int]:
    """The CPUs the run in pool slot ``slot`` of ``jobs`` is kept on.

    A run's processes take turns (lockstep), so one run keeps about one CPU busy;
    runs at once are spread over the CPUs this sweep may use, each on its own share
    (one CPU each when there are at least as many runs as CPUs), so that no two
    runs fight over a core while another idles. One run at a time is not pinned.
    """
    cpus = sorted(cpus)
    if jobs <= 1:
        return cpus
    if jobs >= len(cpus):
        return [cpus[slot % len(cpus)]]
    share = len(cpus) // jobs
    return cpus[slot * share:(slot + 1) * share]


def _children() -> dict[int, list[int]]:
    """Each process's children, from ``/proc`` (empty where there is no ``/proc``)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").glob("[0-9]*/stat"):
        try:
            # the command name in parentheses may hold spaces: the fields follow its ")"
            ppid = int(entry.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry.parent.name))
    return children


def _descendants(pid: int, children: dict[int, list[int]] | None = None) -> list[int]:
    """The processes below ``pid`` (``children``: :func:`_children`, read now if None)."""
    children = _children() if children is None else children
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _threads(pids: Iterable[int]) -> list[int]:
    """The thread ids of ``pids`` (each pid itself where ``/proc`` does not list them)."""
    tids = []
    for pid in pids:
        listed = [int(t.name) for t in Path(f"/proc/{pid}/task").glob("[0-9]*")]
        tids.extend(listed or [pid])
    return tids


def _last_error(log_path: Path, code: int) -> str:
    try:
        lines = [ln for ln in log_path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        lines = []
    for line in reversed(lines):
        if ": error: " in line:
            return line.split(": error: ", 1)[1]
    tail = lines[-1] if lines else "no output"
    return f"lexlcm run exited with status {code}: {tail} (log: {log_path})"


class LocalPool:
    """Runs as ``lexlcm run`` child processes on this host, ``jobs`` at once.

    Args:
        jobs: runs at once.
        options: what every run is started with.
        inherited_fd: a file descriptor every child keeps open until it exits (the
            sweep's lock on OUT).
    """

    def __init__(self, jobs: int, options: RunOptions, inherited_fd: int | None = None):
        self.capacity = jobs
        self.options = options
        self.inherited = () if inherited_fd is None else (inherited_fd,)
        self.active: dict[int, tuple[PlannedRun, subprocess.Popen, Path]] = {}
        self.cpus = sorted(os.sched_getaffinity(0))
        self.slots: dict[int, int] = {}  # pid -> pool slot

    def start(self, run: PlannedRun, directory: Path) -> None:
        config_path = directory / "config.yaml"
        run.config.save(config_path)
        argv = [sys.executable, "-m", "lexlcm", "run", str(config_path), "--out",
                str(directory), "--quiet"]
        if self.options.record:
            argv.append("--record")
        if self.options.restart_dead:
            argv.append("--restart-dead")
        if not self.options.plots:
            argv.append("--no-plots")
        log_path = directory / "run.log"
        slot = min(set(range(self.capacity)) - set(self.slots.values()))
        cpus = slot_cpus(slot, self.capacity, self.cpus)

        def before_exec() -> None:
            die_with_parent(signal.SIGTERM)  # the run ends when the sweep dies
            os.sched_setaffinity(0, cpus)

        env = dict(os.environ)
        if self.capacity > 1 and not env.get("LCM_DEFAULT_URL") \
                and not run.config.data["lcm"]["url"]:
            env["LCM_DEFAULT_URL"] = slot_url(slot)
        with open(log_path, "wb") as log:
            # A session of its own: a Ctrl-C at the terminal reaches the sweep only,
            # which stops every run in order (stop()). The sweep starts runs from its
            # one thread, where preexec_fn is safe.
            proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True,
                                    preexec_fn=before_exec,  # noqa: PLW1509
                                    pass_fds=self.inherited, env=env)
        self.active[proc.pid] = (run, proc, log_path)
        self.slots[proc.pid] = slot

    @property
    def running(self) -> int:
        return len(self.active)

    def widen(self) -> None:
        """Give the runs still going the CPUs of the slots that have ended (no run is left
        to start): each run's processes, threads included, move to its share of this
        sweep's CPUs among the runs now, so the last run of a sweep has them all. A
        run's results do not depend on its CPUs (tests/world/test_split_render.py)."""
        children = _children()  # one read of /proc for every run
        for slot, pid in enumerate(sorted(self.slots, key=self.slots.get)):
            self.slots[pid] = slot
            cpus = slot_cpus(slot, len(self.slots), self.cpus)
            for tid in _threads([pid, *_descendants(pid, children)]):
                try:
                    os.sched_setaffinity(tid, cpus)
                except OSError:  # ended meanwhile
                    pass

    def wait(self, timeout: float) -> list[tuple[PlannedRun, str | None]]:
        """The runs that ended within ``timeout`` seconds, each with its error or None."""
        deadline = time.monotonic() + timeout
        while True:
            ended = []
            for pid, (run, proc, log_path) in list(self.active.items()):
                code = proc.poll()
                if code is not None:
                    del self.active[pid]
                    self.slots.pop(pid, None)
                    ended.append((run, None if code == 0 else _last_error(log_path, code)))
            if ended or time.monotonic() >= deadline:
                return ended
            time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))

    def stop(self, timeout: float = 30.0) -> None:
        """Stop every running run (each stops its own processes first)."""
        for _, proc, _ in self.active.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for _, proc, _ in self.active.values():
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)
        self.active.clear()
        self.slots.clear()

    def close(self) -> None:
        self.stop()


def run_on_worker(config_yaml: str, inputs: dict[str, bytes], restart_dead: bool,
                  record: bool, plots: bool = False) -> dict[str, Any]:
    """A Ray task: one run in a temporary directory of the worker; its files back.

    Args:
        config_yaml: the run's resolved config.
        inputs: files the config names, by config key (``world.objects``,
            ``experiment.test_images_file``): their bytes.
        restart_dead, record, plots: as ``lexlcm run``'s options.

    Returns:
        ``{"host", "error" (None or one line), "files": {relative path: bytes}}``.
    """
    import socket

    with tempfile.TemporaryDirectory(prefix="lexlcm-sweep-") as tmp:
        config = load_config_text(config_yaml, source="<sweep run>")
        for key, data in inputs.items():
            path = Path(tmp) / "inputs" / key
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
            apply_override(config, key, str(path), source="sweep")
        out = Path(tmp) / "run"
        error = None
        try:
            run_once(config, out, restart_dead=restart_dead, record=record, progress=False,
                     plots=plots)
        except LexlcmError as e:
            error = str(e)
        skipped = set(NOT_SENT_BACK) | (set() if record else {RECORDED_LOG})
        files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
                 if p.is_file() and p.name not in skipped}
        return {"host": socket.gethostname(), "error": error, "files": files}


def _import_ray():
    try:
        import ray
    except ImportError as e:
        raise ConfigError("the ray executor needs Ray: pip install lexlcm[cluster]",
                          source="--executor ray") from e
    return ray


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Refuse in one line a cluster address where nothing answers (Ray itself retries
    for minutes). ``ray://`` addresses and names Ray resolves itself are left to Ray."""
    import socket

    host, _, port = address.rpartition(":")
    if address.startswith("ray://") or not host or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise ConfigError(f"nothing answers there ({e.strerror or e}): is the cluster's head "
                          "up (ray start --head) and is this its GCS port?",
                          source=f"--address {address}") from e


class RayPool:
    """Runs as Ray tasks (:func:`run_on_worker`) on the cluster at ``address``.

    Args:
        address: ``HOST:PORT`` of a cluster's head (or ``ray://HOST:PORT`` for Ray
            Client); None starts a local cluster of this host's cores.
        jobs: runs at once (default: the cluster's CPUs / :data:`CPUS_PER_RAY_RUN`).
        options: what every run is started with.
    """

    def __init__(self, address: str | None, jobs: int | None, options: RunOptions):
        ray = self.ray = _import_ray()
        self.options = options
        try:
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False,
                         logging_level=logging.WARNING)
            else:
                ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False,
                         log_to_driver=False, logging_level=logging.WARNING)
        except (ConnectionError, ValueError, RuntimeError) as e:
            raise ConfigError(f"cannot reach a Ray cluster: {str(e).splitlines()[0]}",
                              source=f"--address {address}") from e
        # ray.init installs a SIGTERM handler of its own; the sweep's stops runs first.
        signal.signal(signal.SIGTERM, _interrupt)
        self.task = ray.remote(num_cpus=CPUS_PER_RAY_RUN)(run_on_worker)
        cpus = float(ray.cluster_resources().get("CPU", 1))
        self.capacity = jobs or max(1, int(cpus // CPUS_PER_RAY_RUN))
        self.active: dict[Any, tuple[PlannedRun, Path]] = {}

    def start(self, run: PlannedRun, directory: Path) -> None:
        config = Config(data=copy.deepcopy(run.config.data), source=run.config.source)
        inputs = {}
        for key in INPUT_FILE_KEYS:
            given = config.get(key)
            if given:
                inputs[key] = Path(given).read_bytes()
                apply_override(config, key, None, source="sweep")
        ref = self.task.remote(config.to_yaml(), inputs, self.options.restart_dead,
                               self.options.record, self.options.plots)
        self.active[ref] = (run, directory)

    @property
    def running(self) -> int:
        return len(self.active)

    def widen(self) -> None:
        """Nothing: Ray places its tasks on the cluster's CPUs itself."""

    def wait(self, timeout: float) -> list[tuple[PlannedRun, str | None]]:
        if not self.active:
            return []
        refs = list(self.active)
        ready, _ = self.ray.wait(refs, num_returns=1, timeout=timeout)
        if ready:
            ready, _ = self.ray.wait(refs, num_returns=len(refs), timeout=0)
        ended = []
        for ref in ready:
            run, directory = self.active.pop(ref)
            try:
                result = self.ray.get(ref)
            except self.ray.exceptions.RayError as e:  # a worker or node lost: one line
                ended.append((run, f"ray task failed: {str(e).strip().splitlines()[-1]}"))
                continue
            for rel, data in result["files"].items():
                target = directory / rel
                if Path(rel).is_absolute() or ".." in Path(rel).parts:
                    continue  # never outside the run's directory
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            ended.append((run, result["error"] and f"{result['error']} (on {result['host']})"))
        return ended

    def stop(self, timeout: float = 30.0) -> None:
        """Cancel every running task (each stops its run's processes first)."""
        for ref in self.active:
            self.ray.cancel(ref)
        if self.active:
            self.ray.wait(list(self.active), num_returns=len(self.active), timeout=timeout)
        self.active.clear()

    def close(self) -> None:
        self.stop()
        self.ray.shutdown()


# ------------------------------------------------------------------ progress
class SweepProgress:
    """One progress bar over the sweep on a terminal, else a plain line now and then.

    Args:
        total: runs in the grid.
        done: runs finished before this call.
        enabled: False: only the final line.
        clock: seconds, monotonic (injected by tests).
    """

    def __init__(self, total: int, done: int, enabled: bool, clock=time.monotonic):
        self.total, self.done, self.failed, self.running = total, done, 0, 0
        self.enabled = enabled
        self.clock = clock
        self.started = self.last_line = clock()
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="run", dynamic_ncols=True)

    def line(self) -> str:
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"sweep: {self.done}/{self.total} runs done, {self.running} running{failed}, "
                f"elapsed {format_elapsed(self.clock() - self.started)}")

    def update(self, running: int, finished: int = 0, failed: int = 0) -> None:
        self.running = running
        self.done += finished
        self.failed += failed
        if self.bar is not None:
            self.bar.update(finished + failed)
            self.bar.set_postfix_str(f"{running} running" + (f", {self.failed} failed"
                                                              if self.failed else ""))
        elif self.enabled and self.clock() - self.last_line >= PLAIN_PROGRESS_PERIOD_S:
            self.last_line = self.clock()
            print(self.line(), file=sys.stderr, flush=True)

    def write(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text)
        else:
            print(text, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ------------------------------------------------------------------ the sweep
class _Lock:
    """An exclusive lock on OUT (``OUT/.sweep.lock``), waited for up to LOCK_WAIT_S."""

    def __init__(self, out: Path):
        self.path = out / ".sweep.lock"
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + LOCK_WAIT_S
        while True:
            try:
                fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError as e:
                if time.monotonic() > deadline:
                    os.close(self.fd)
                    raise ConfigError(f"in use by another sweep (or its runs, still "
                                      f"stopping) for over {LOCK_WAIT_S:.0f} s",
                                      source=str(out)) from e
                time.sleep(0.5)
        os.ftruncate(self.fd, 0)
        os.write(self.fd, f"{os.getpid()}\n".encode())

    def release(self) -> None:
        os.close(self.fd)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def spread(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, std, min and max of the success curves, trial by trial, over the runs."""
    trials = sorted({e["trial"] for s in summaries for e in s["success"]})
    table = np.full((len(summaries), len(trials)), np.nan)
    for i, s in enumerate(summaries):
        for e in s["success"]:
            table[i, trials.index(e["trial"])] = e["mean"]
    return {"seeds": [s["seed"] for s in summaries], "trial": trials,
            "mean": np.nanmean(table, 0).tolist(), "std": np.nanstd(table, 0).tolist(),
            "min": np.nanmin(table, 0).tolist(), "max": np.nanmax(table, 0).tolist()}


def _write_sweep_json(runs: list[PlannedRun], out: Path, extra: dict[str, Any]) -> None:
    counts = {status: sum(r.status == status for r in runs)
              for status in ("done", "failed", "pending")}
    _write_atomic(out / "sweep.json", json.dumps({"total": len(runs), **counts,
                                                  "runs": [r.entry() for r in runs],
                                                  **extra}, indent=2) + "\n")


def _write_groups(runs: list[PlannedRun], out: Path) -> dict[str, Any]:
    """Each group's spread of success into its directory; what OUT/sweep.json adds."""
    from lexlcm.experiment.plots import plot_results

    groups: dict[tuple[str, str], list[PlannedRun]] = {}
    for run in runs:
        groups.setdefault((run.config_name, run.objects.name), []).append(run)
    extra: dict[str, Any] = {}
    for (config, objects), members in groups.items():
        summaries = [r.summary for r in members if r.status == "done"]
        if not summaries:
            continue
        group_dir = (out / members[0].rel).parent
        content = {"config": config, "objects": objects, "success": spread(summaries)}
        if group_dir.resolve() == out.resolve():
            extra.update(content)  # one group directly under OUT (lexlcm run --seeds)
            extra["seeds"] = content["success"]["seeds"]
            continue
        _write_atomic(group_dir / "sweep.json", json.dumps(content, indent=2) + "\n")
        plot_results(group_dir)
    return extra


def execute(runs: list[PlannedRun], out: Path, pool_factory, *, progress: bool = True,
            report_each=None) -> list[PlannedRun]:
    """Run what is not done yet, ``pool.capacity`` at once; write OUT/sweep.json.

    Args:
        runs: the planned grid.
        out: the sweep's directory.
        pool_factory: ``factory(lock_fd) -> pool`` (:class:`LocalPool` or :class:`RayPool`).
        progress: show the progress bar (or the plain lines).
        report_each: ``f(run, text)`` prints a run's line when it ends (default: the
            progress's writer).

    Raises:
        ConfigError: OUT holds runs of another sweep.
        RunsFailed: a run failed (all the others were run).
    """
    out.mkdir(parents=True, exist_ok=True)
    lock = _Lock(out)
    try:
        _bind_objects(runs, out)
        todo = []
        for run in runs:
            state = classify(run, out / run.rel)
            if state == "done":
                run.status = "done"
                tag_path = out / run.rel / "sweep_run.json"
                if not tag_path.exists():  # a run of lexlcm run --seeds
                    tag_path.write_text(json.dumps(run.tag) + "\n")
            else:
                todo.append((run, state))
        _write_sweep_json(runs, out, {})
        pool = pool_factory(lock.fd) if todo else None
        meter = SweepProgress(len(runs), len(runs) - len(todo), progress)
        say = report_each or (lambda run, text: meter.write(text))
        try:
            queue = list(todo)
            while queue or (pool and pool.running):
                while queue and pool.running < pool.capacity:
                    run, state = queue.pop(0)
                    directory = out / run.rel
                    directory.mkdir(parents=True, exist_ok=True)
                    if state == "restart":
                        _empty(directory)
                    (directory / "sweep_run.json").write_text(json.dumps(run.tag) + "\n")
                    pool.start(run, directory)
                ended = pool.wait(0.5)
                if ended and not queue and pool.running:
                    pool.widen()
                failures = 0
                for run, error in ended:
                    run.summary = None if error else finished_summary(out / run.rel)
                    if error is None and run.summary is None:
                        error = "ended without a finished summary.json"
                    run.status, run.error = ("failed", error) if error else ("done", None)
                    failures += error is not None
                    say(run, f"{run.rel}: " + (f"failed: {error}" if error
                                               else _one_line(run.summary)))
                if ended:
                    _write_sweep_json(runs, out, {})
                meter.update(pool.running, len(ended) - failures, failures)
        finally:
            if pool is not None:
                pool.close()
            meter.close()
            _write_sweep_json(runs, out, {})
        extra = _write_groups(runs, out)
        _write_sweep_json(runs, out, extra)
        print(meter.line(), file=sys.stderr, flush=True)
    finally:
        lock.release()
    failed = [r for r in runs if r.status == "failed"]
    if failed:
        raise RunsFailed(f"{len(failed)} of {len(runs)} runs failed, e.g. {failed[0].rel}: "
                         f"{failed[0].error} (all: {out / 'sweep.json'})")
    return runs


def run_seeds(config: Config, name: str, seeds: list[int], out: Path, *,
              restart_dead: bool, record: bool, progress: bool,
              plots: bool = True) -> dict[str, Any]:
    """``lexlcm run --seeds``: the seeds one after another into ``out/seed<N>``, each
    with its figures, and the spread of the success curves in ``out`` (``plots=False``:
    no figures)."""
    runs = []
    objects = own_objects(config)
    for seed in seeds:
        run_config = Config(data=copy.deepcopy(config.data), source=config.source,
                            origins=dict(config.origins))
        apply_override(run_config, "seed", seed, source="--seeds")
        apply_override(run_config, "lcm.prefix", "", source="--seeds")
        runs.append(PlannedRun(name, objects, seed, run_config, f"seed{seed}"))
    options = RunOptions(restart_dead=restart_dead, record=record, plots=plots)
    execute(runs, out, lambda fd: LocalPool(1, options, fd), progress=progress,
            report_each=lambda run, text: print(text, flush=True))
    if plots:
        from lexlcm.experiment.plots import plot_results

        plot_results(out)
    return json.loads((out / "sweep.json").read_text())


def _positive_int(text: str | int | None, option: str) -> int | None:
    if text is None:
        return None
    try:
        value = int(text)
    except ValueError as e:
        raise ConfigError(f"expected a whole number of runs, got {text!r}", source=option) \
            from e
    if value < 1:
        raise ConfigError(f"expected at least 1, got {value}", source=option)
    return value


def blocks_from_args(args) -> tuple[Block, ...]:
    """The grid named by ``--preset``, or by ``--seeds``, ``--objects`` and ``--generated``."""
    if args.preset:
        given = [opt for opt, value in (("--seeds", args.seeds), ("--objects", args.objects),
                                        ("--generated", args.generated)) if value]
        if given:
            raise ConfigError(f"the preset fixes the seeds and object sets: drop "
                              f"{', '.join(given)}", source=f"--preset {args.preset}")
        return PRESETS[args.preset]
    if not args.seeds:
        raise ConfigError("which seeds? e.g. --seeds 0-7 (or --preset evaluation)",
                          source="lexlcm sweep")
    seeds = tuple(parse_seeds(args.seeds))
    _refuse_duplicates(list(seeds), "--seeds")
    generated_seeds = parse_seeds(args.generated, source="--generated") if args.generated \
        else []
    return (Block(object_sources(args.objects or (), generated_seeds), seeds),)


def main(args) -> int:
    signal.signal(signal.SIGTERM, _interrupt)
    jobs = _positive_int(args.jobs, "--jobs")
    if args.address and args.executor != "ray":
        raise ConfigError("a cluster's address needs --executor ray", source="--address")
    blocks = blocks_from_args(args)
    if args.executor == "ray":
        _import_ray()  # before anything is written: one line if Ray is missing
        if args.address:
            check_reachable(args.address)
    out = Path(args.out or f"results/{args.preset or 'sweep'}")
    runs = plan(args.configs or [None], args.overrides, blocks)
    produce_generated(runs, out, say=lambda text: print(text, file=sys.stderr, flush=True))
    options = RunOptions(restart_dead=args.restart_dead, record=args.record,
                         plots=bool(getattr(args, "plots", False)))
    if args.executor == "ray":
        def factory(lock_fd):
            return RayPool(args.address, jobs, options)
    else:
        def factory(lock_fd):
            return LocalPool(jobs or os.cpu_count() or 1, options, lock_fd)
    execute(runs, out, factory, progress=not args.quiet)
    print(f"results: {out}")
    return 0
