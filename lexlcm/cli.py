"""The ``lexlcm`` command: one subcommand per process and tool.

Each subcommand's implementation is imported only when it runs, so ``--help`` is
fast and works without a display, a bus or a simulator. Any
:class:`~lexlcm.errors.LexlcmError` becomes one line on stderr and exit status 2;
``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import faulthandler
import importlib
import os
import sys
from collections.abc import Callable

from lexlcm import __version__
from lexlcm.bus.process import die_with_run
from lexlcm.errors import LexlcmError


def _config_args(parser: argparse.ArgumentParser, *, positional: bool = True) -> None:
    if positional:
        parser.add_argument("config", nargs="?", default=None, metavar="CONFIG",
                            help="YAML config file or shipped config name (default: the shipped "
                                 "'default', the paper's experiment in the PyBullet world)")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the run (overrides the config's 'seed')")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE",
                        help="override one config value, e.g. --set learner.behavior.gamma=0.5 "
                             "(repeatable; VALUE is parsed as YAML)")


def _out_arg(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("--out", default=None, metavar="DIR", help=help_text)


def _add_run(p: argparse.ArgumentParser) -> None:
    _config_args(p)
    _out_arg(p, "results directory (default: results/<config>-seed<N>)")
    p.add_argument("--seeds", default=None, metavar="A-B|A,B,..",
                   help="run several seeds one after another and write the mean and spread of "
                        "the curves into OUT")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its last checkpoint")
    p.add_argument("--restart-dead", action="store_true",
                   help="restart a child process that dies instead of stopping the run")
    p.add_argument("--record", action="store_true",
                   help="record the run as an LCM log in OUT (without the evaluation's "
                        "pixel-carrying label queries; see --record-all)")
    p.add_argument("--record-all", action="store_true",
                   help="record the run with every message, the evaluation images included")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true",
                   help="draw no figures (lexlcm plot OUT draws them later)")


def _add_sweep(p: argparse.ArgumentParser) -> None:
    p.add_argument("configs", nargs="*", default=[], metavar="CONFIG",
                   help="YAML config files or shipped config names (default: the shipped "
                        "'default'); each is one axis value of the grid")
    p.add_argument("--seeds", default=None, metavar="A-B|A,B,..", help="seeds of the grid")
    p.add_argument("--objects", nargs="+", default=None, metavar="FILE",
                   help="object set files (the format of bullet_world/objects/default.yaml), "
                        "or 'shipped' (default: each config's own set)")
    p.add_argument("--generated", default=None, metavar="A-B|A,B,..",
                   help="object sets drawn by 'lexlcm objects generate' from these seeds, "
                        "written into OUT/objects/")
    p.add_argument("--preset", default=None, choices=["development", "evaluation"],
                   help="the grid of seeds and object sets of docs/protocol.md")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override one config value in every run "
                                             "(repeatable; VALUE is parsed as YAML)")
    _out_arg(p, "sweep directory: OUT/<config>/<objects>/seed<N>/ and OUT/sweep.json "
                "(default: results/<preset> or results/sweep)")
    p.add_argument("--jobs", default=None, metavar="N",
                   help="runs at once (default: the number of cores; with --executor ray, "
                        "the cluster's CPUs)")
    p.add_argument("--executor", default="local", choices=["local", "ray"],
                   help="local: child processes on this host; ray: one Ray task a run "
                        "(pip install lexlcm[cluster])")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="the Ray cluster to use (default: start a local one)")
    p.add_argument("--restart-dead", action="store_true",
                   help="restart a child process of a run that dies instead of failing the run")
    p.add_argument("--record", action="store_true", help="record every run as an LCM log")
    p.add_argument("--plots", action="store_true",
                   help="draw each run's figures (Figs. 11-13) in its directory; without it "
                        "a run writes only data, and lexlcm plot DIR draws them later")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_world(p: argparse.ArgumentParser) -> None:
    _config_args(p)


def _add_learner(p: argparse.ArgumentParser) -> None:
    _config_args(p)
    _out_arg(p, "directory for checkpoints and the learner's event log")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="load the last checkpoint in DIR and continue")


def _add_caregiver(p: argparse.ArgumentParser) -> None:
    _config_args(p)
    _out_arg(p, "results directory (event log, summary.json, plots)")
    p.add_argument("--interactive", action="store_true",
                   help="a human plays the caregiver: asks on the terminal for the object in view "
                        "and the word (for the real robot)")


def _add_driver(p: argparse.ArgumentParser) -> None:
    p.add_argument("words", nargs="*", metavar="[probe|calibrate|hil] [CONFIG]",
                   help="'probe': list the IEEE 1394 cameras, grab one frame to a PNG, ping the "
                        "kicker; 'calibrate': intrinsics, distortion and floor homography from "
                        "chessboard images; 'hil': the driver with the PyBullet world as its "
                        "robot (what lexlcm run --set run.world=hil starts); then the YAML "
                        "config file or shipped config name")
    _config_args(p, positional=False)
    p.add_argument("--out", default=None, metavar="FILE",
                   help="probe: the PNG of one frame (default probe.png); calibrate: the "
                        "calibration file to write")
    p.add_argument("--views", default=None, metavar="GLOB",
                   help="calibrate: images of the chessboard in several poses")
    p.add_argument("--floor", default=None, metavar="IMAGE",
                   help="calibrate: the board lying at object-centre height at --floor-origin")
    p.add_argument("--board", default="7x5", metavar="CxR",
                   help="calibrate: inner corners per row x per column (default 7x5)")
    p.add_argument("--square-m", type=float, default=0.03, metavar="M",
                   help="calibrate: side of one square in metres (default 0.03)")
    p.add_argument("--floor-origin", default=None, metavar="X,Y",
                   help="calibrate: robot-frame position of the board's first inner corner, m")
    p.add_argument("--floor-yaw", type=float, default=0.0, metavar="DEG",
                   help="calibrate: angle of the board's rows from the robot's x axis")
    p.add_argument("--camera", default=None,
                   help="camera source: 'firefly2' (libdc1394), 'images:GLOB' (an image sequence) "
                        "or 'v4l2:N'; overrides driver.camera")
    p.add_argument("--kicker", default=None,
                   help="kicker serial port (e.g. /dev/ttyUSB0, or 'emulator'); overrides "
                        "driver.kicker_port")


def _prefix_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--prefix", default=None, metavar="P",
                   help="run prefix of the channels, e.g. lexlcm8652/ (default: detected when "
                        "exactly one run is on the bus or in the log)")


def _add_spy(p: argparse.ArgumentParser) -> None:
    p.add_argument("--url", default=None, help="LCM URL (default: $LCM_DEFAULT_URL or udpm ttl=0)")
    _prefix_arg(p)
    p.add_argument("--channels", default=None, metavar="REGEX",
                   help="only channels matching this regular expression (whole name, or the "
                        "name after a run prefix)")
    p.add_argument("--nodes", action="store_true",
                   help="list the processes from their heartbeats: role, pid, state, uptime, "
                        "counters")
    p.add_argument("--window", type=float, default=None, metavar="S",
                   help="seconds of traffic the rates are measured over (default 5)")
    p.add_argument("--log", default=None, metavar="FILE", help="read an LCM log file instead of the bus")
    p.add_argument("--json", action="store_true", help="print JSON lines instead of a table")
    p.add_argument("--echo", default=None, metavar="CHANNEL", help="print decoded messages of CHANNEL")
    p.add_argument("-n", type=int, default=None, help="stop after N messages (with --echo)")
    p.add_argument("--field", action="append", default=[], help="only these fields (with --echo)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--period", type=float, default=1.0, help="seconds between table refreshes")


def _add_record(p: argparse.ArgumentParser) -> None:
    p.add_argument("output", metavar="FILE", help="LCM log file to write")
    p.add_argument("--url", default=None, help="LCM URL")
    p.add_argument("--channels", default=".*", help="regular expression of channels to record")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--prefix", default=None, metavar="P",
                   help="record only the channels of this run prefix (e.g. lexlcm8652/); "
                        "--channels then matches the name after it")
    p.add_argument("--max-size", type=int, default=None, metavar="BYTES",
                   help="leave out messages larger than BYTES (on --max-size-channels)")
    p.add_argument("--max-size-channels", default=".*", metavar="REGEX",
                   help="channels --max-size applies to (default: all)")


def _add_replay(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="FILE", help="LCM log file to play")
    p.add_argument("--url", default=None, help="LCM URL to publish on")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed; 0 = as fast as possible")
    p.add_argument("--channels", default=".*",
                   help="regular expression of channels to play (under the log's run prefix "
                        "when the log holds one run)")
    _prefix_arg(p)
    p.add_argument("--as-world", action="store_true",
                   help="re-run a fresh learner against the recorded run (its trials, labels "
                        "and queries) and print the divergences; exit 1 if any")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="with --as-world: the recorded run's config (default: config.yaml "
                        "next to the log)")


def _add_log(p: argparse.ArgumentParser) -> None:
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    info = actions.add_parser("info", help="start, end, duration; per channel type, count, "
                              "mean rate, bytes (like 'ros2 bag info')")
    info.add_argument("file", metavar="FILE", help="LCM log file")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    frames = actions.add_parser("frames", help="write the camera or label-query frames of a "
                                "log (or of the live bus) as PNG files")
    frames.add_argument("file", metavar="FILE", nargs="?", default=None,
                        help="LCM log file (default: the live bus, with -n)")
    frames.add_argument("--channel", default="CAMERA", metavar="C",
                        help="channel of camera_frame_t or label_query_t messages "
                             "(default CAMERA)")
    frames.add_argument("--out", required=True, metavar="DIR", help="directory for the PNGs")
    frames.add_argument("-n", type=int, default=None,
                        help="stop after N frames (required on the live bus)")
    frames.add_argument("--url", default=None, help="LCM URL (live bus)")
    _prefix_arg(frames)


def _add_export(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="LCM log file")
    p.add_argument("output", metavar="OUT.mcap", help="MCAP file to write (Foxglove opens it)")
    p.add_argument("--channels", default=".*", help="regular expression of channels to export")
    p.add_argument("--force", action="store_true", help="overwrite OUT.mcap")


def _add_foxglove(p: argparse.ArgumentParser) -> None:
    p.add_argument("--url", default=None, help="LCM URL (default: $LCM_DEFAULT_URL or udpm ttl=0)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765; 0: any)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")


def _add_pub(p: argparse.ArgumentParser) -> None:
    p.add_argument("channel", metavar="CHANNEL", help="channel to publish on (after --prefix)")
    p.add_argument("type", metavar="TYPE", help="message type, e.g. world_control_t")
    p.add_argument("fields", metavar="YAML", nargs="?", default="{}",
                   help="the fields as a YAML mapping, e.g. '{command: 5}' (unset fields are "
                        "zero or empty; utime is now; array lengths follow the arrays)")
    p.add_argument("--url", default=None, help="LCM URL")
    p.add_argument("--prefix", default="", metavar="P", help="prepended to CHANNEL")
    p.add_argument("-n", type=int, default=1, help="publish N times (default 1)")
    p.add_argument("--rate", type=float, default=1.0, help="messages per second with -n > 1")


def _add_plot(p: argparse.ArgumentParser) -> None:
    p.add_argument("results", metavar="DIR", help="results directory written by 'lexlcm run'")


def _add_report(p: argparse.ArgumentParser) -> None:
    p.add_argument("dirs", nargs="+", metavar="DIR",
                   help="run directories written by 'lexlcm run' or 'lexlcm sweep', or "
                        "directories holding them (searched recursively)")
    p.add_argument("--out", default=None, metavar="PREFIX",
                   help="write PREFIX.md, PREFIX.json and the plot PREFIX_fig13.png "
                        "(default: DIR/report for the first DIR)")
    p.add_argument("--note", default=None, metavar="TEXT",
                   help="a paragraph under the title: where the runs came from (commit, command)")


def _add_bench(p: argparse.ArgumentParser) -> None:
    p.add_argument("what", choices=["core", "world", "lcm", "spy", "run"],
                   help="core: features and categoriser speed; world: physics and rendering; "
                        "lcm: transport round trips; spy: messages/s accounted; run: a full run")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the benchmark")


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=["show", "check", "list"],
                   help="show: print the resolved config as YAML; check: validate only; "
                        "list: the shipped configs and the registered plugins")
    _config_args(p)


def _add_testimages(p: argparse.ArgumentParser) -> None:
    p.add_argument("output", metavar="FILE", help=".npz file to write")
    _config_args(p)
    p.add_argument("--objects", nargs="+", default=None,
                   help="object names (default: the experiment's new objects)")
    p.add_argument("--per-object", type=int, default=None, help="views per object")


def _add_objects(p: argparse.ArgumentParser) -> None:
    def check_args(q: argparse.ArgumentParser) -> None:
        # the defaults live in bullet_world.checks (not imported here: it loads pybullet)
        q.add_argument("--trials", type=int, default=None, metavar="N",
                       help="kicks per object in the physics check (default 4: along and "
                            "across its axis, from both ends)")
        q.add_argument("--views", type=int, default=None, metavar="N",
                       help="views per object in the difficulty check (default 6)")

    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    gen = actions.add_parser("generate", help="draw an object set from a seed, redrawn until "
                             "it passes both checks, and write it",
                             description="draw an object set from a seed (four training and "
                             "four new objects, one of each rolling class), redraw until it "
                             "passes both checks, write it as YAML")
    gen.add_argument("--seed", type=int, default=0, help="seed of the draw (default 0)")
    gen.add_argument("--out", required=True, metavar="FILE", help="object file to write")
    gen.add_argument("--quiet", action="store_true", help="no line per check while drawing")
    check_args(gen)
    check = actions.add_parser("check", help="run the physics and difficulty checks on an "
                               "object file; exit 0 if both pass, 1 if one fails",
                               description="run the physics (kick table) and difficulty "
                               "(colour alone) checks on an object file; exit 0 if both pass, "
                               "1 if one fails, 2 if the file is not a valid object set")
    check.add_argument("file", metavar="FILE", help="object file (YAML)")
    check_args(check)


#: name -> (module:function, one-line help, argument builder)
COMMANDS: dict[str, tuple[str, str, Callable[[argparse.ArgumentParser], None]]] = {
    "run": ("lexlcm.experiment.run:main", "run the paper's experiment: world, learner and caregiver as "
            "separate processes over LCM, with results and plots", _add_run),
    "sweep": ("lexlcm.experiment.sweep:main", "run a grid of configs x object sets x seeds, "
              "several at once, resumable, on this host or on Ray", _add_sweep),
    "world": ("bullet_world.node:main", "the PyBullet world node (headless, lockstep)", _add_world),
    "learner": ("lexlcm.nodes.learner:main", "the learner node (perception, behaviour learning, "
                "categorisation, association)", _add_learner),
    "caregiver": ("lexlcm.nodes.caregiver:main", "the caregiver / experiment conductor (scripted, or "
                  "a human on the terminal)", _add_caregiver),
    "driver": ("hardware_driver.node:main", "the real robot's driver: FireFly2 camera and kicker "
               "on the same channels as the world", _add_driver),
    "spy": ("lexlcm.tools.spy:main", "list channels with type, rate, bandwidth, gaps, errors; "
            "or echo one; or list the nodes (--nodes)", _add_spy),
    "record": ("lexlcm.tools.logtools:record_main", "record channels to a standard LCM log",
               _add_record),
    "replay": ("lexlcm.nodes.replay_world:replay_main", "play an LCM log back onto the bus, "
               "or (--as-world) re-run a learner against a recorded run", _add_replay),
    "log": ("lexlcm.tools.loginfo:main", "summarise an LCM log (info) or write its camera "
            "frames as PNG (frames)", _add_log),
    "pub": ("lexlcm.tools.pub:main", "publish one typed message given as YAML", _add_pub),
    "export": ("lexlcm.tools.foxglove_bridge:export_main", "write an LCM log as an MCAP file "
               "for Foxglove (pip install lexlcm[foxglove])", _add_export),
    "foxglove": ("lexlcm.tools.foxglove_bridge:serve_main", "serve the live bus to Foxglove on "
                 "a WebSocket (pip install lexlcm[foxglove])", _add_foxglove),
    "plot": ("lexlcm.experiment.plots:main", "redraw the plots (Figs. 11-13) of a results directory", _add_plot),
    "report": ("lexlcm.experiment.report:main", "the criteria and success of many runs, per "
               "config and object set, as Markdown, JSON and a plot", _add_report),
    "bench": ("lexlcm.tools.bench:main", "run a benchmark from tools/ and print its figures", _add_bench),
    "config": ("lexlcm.config.cli:main", "show, check or list configs and plugins", _add_config),
    "testimages": ("lexlcm.experiment.testimages:main", "render the labelled test images of "
                   "section 3.5 to an .npz file", _add_testimages),
    "objects": ("lexlcm.experiment.objects:main", "generate an object set from a seed, or check "
                "one: rolling preferences and the paper's colour difficulty", _add_objects),
}


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lexlcm",
        description="Lexicon acquisition through object-oriented behaviour learning "
                    "(Takamuku, Takahashi, Asada 2006) on LCM. Run 'lexlcm run' for the "
                    "paper's experiment in the PyBullet world, headless.")
    parser.add_argument("--version", action="version", version=f"lexlcm {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text, add) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        add(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    if not faulthandler.is_enabled():
        # A crash in a C library (SIGSEGV, SIGABRT) shows the Python stack of every thread.
        try:
            faulthandler.enable()
        except (AttributeError, ValueError, OSError):  # stderr is not a file
            pass
    die_with_run()
    parser = make_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    target = COMMANDS[args.command][0]
    module_name, _, func_name = target.partition(":")
    try:
        func = getattr(importlib.import_module(module_name), func_name)
        return int(func(args) or 0)
    except LexlcmError as e:
        if args.debug or os.environ.get("LEXLCM_DEBUG"):
            raise
        print(f"lexlcm {args.command}: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print(f"lexlcm {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of stdout went away (`lexlcm spy --echo CAMERA | head -3`): stop
        # quietly. stdout goes to /dev/null so that the flush at exit cannot fail again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
