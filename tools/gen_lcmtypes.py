#!/usr/bin/env python3
"""Generate the Python message package ``lexlcm/msgs/`` from ``lcmtypes/*.lcm``.

The generated files are produced by ``lcm-gen`` only and never edited by hand.
``lcm-gen -p --ppath DIR`` writes ``DIR/lexlcm/msgs/*.py`` and also an empty
``DIR/lexlcm/__init__.py``; it runs into a temporary directory so that the
latter can never overwrite the project's own ``lexlcm/__init__.py``, and only
``lexlcm/msgs/`` is copied into the checkout.

Usage::

    python tools/gen_lcmtypes.py            # regenerate lexlcm/msgs/, remove stale files
    python tools/gen_lcmtypes.py --check    # exit 1 and list differences, change nothing

Options ``--lcm-dir`` and ``--out`` point at other directories (the drift test
uses them on copies); ``--lcm-gen`` names the executable (default: the one
next to the running Python, i.e. the venv's, else ``lcm-gen`` on ``PATH``).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DEFAULT_LCM_DIR = REPO / "lcmtypes"
DEFAULT_OUT_DIR = REPO / "lexlcm" / "msgs"
#: The package every .lcm file declares; lcm-gen turns it into this sub-path.
PACKAGE_PATH = Path("lexlcm") / "msgs"


class GenerationError(RuntimeError):
    """lcm-gen is missing or failed, or produced no package."""


def find_lcm_gen(explicit: str | None = None) -> str:
    """Return the lcm-gen executable to run.

    Args:
        explicit: a path given on the command line; used as is when set.

    Raises:
        GenerationError: no lcm-gen can be found.
    """
    if explicit:
        return explicit
    beside_python = Path(sys.executable).parent / "lcm-gen"
    if beside_python.exists():
        return str(beside_python)
    found = shutil.which("lcm-gen")
    if found is None:
        raise GenerationError("lcm-gen not found: install the lcm wheel in the venv "
                              "(pip install lcm) or pass --lcm-gen PATH")
    return found


def generate(lcm_dir: Path, lcm_gen: str | None = None) -> dict[str, bytes]:
    """Run lcm-gen on every ``*.lcm`` file of ``lcm_dir`` in a temporary directory.

    Args:
        lcm_dir: directory holding the ``.lcm`` files.
        lcm_gen: lcm-gen executable (see :func:`find_lcm_gen`).

    Returns:
        File name -> contents of every file lcm-gen wrote into ``lexlcm/msgs/``.

    Raises:
        GenerationError: no .lcm files, lcm-gen failed, or it wrote no package.
    """
    sources = sorted(Path(lcm_dir).glob("*.lcm"))  # sorted: __init__.py lists them in this order
    if not sources:
        raise GenerationError(f"no .lcm files in {lcm_dir}")
    executable = find_lcm_gen(lcm_gen)
    with tempfile.TemporaryDirectory(prefix="lexlcm_gen_") as tmp:
        cmd = [executable, "-p", "--ppath", tmp, *map(str, sources)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise GenerationError(f"lcm-gen failed (exit {proc.returncode}):\n"
                                  f"{proc.stdout}{proc.stderr}")
        package = Path(tmp) / PACKAGE_PATH
        if not package.is_dir():
            raise GenerationError(f"lcm-gen wrote no {PACKAGE_PATH}/: does every .lcm "
                                  f"file start with 'package lexlcm.msgs;'?")
        return {p.name: p.read_bytes() for p in sorted(package.iterdir()) if p.is_file()}


def differences(generated: dict[str, bytes], out_dir: Path) -> list[str]:
    """List how ``out_dir`` differs from freshly generated files.

    Returns:
        One line per difference (``missing``, ``differs``, ``stale``), sorted;
        empty when ``out_dir`` is up to date. ``__pycache__`` is ignored.
    """
    out_dir = Path(out_dir)
    present = {p.name: p for p in out_dir.iterdir() if p.is_file()} if out_dir.is_dir() else {}
    lines = []
    for name, content in generated.items():
        if name not in present:
            lines.append(f"missing: {out_dir / name}")
        elif present[name].read_bytes() != content:
            lines.append(f"differs: {out_dir / name}")
    for name in present:
        if name not in generated:
            lines.append(f"stale: {out_dir / name}")
    return sorted(lines)


def sync(generated: dict[str, bytes], out_dir: Path) -> list[str]:
    """Make ``out_dir`` hold exactly the generated files.

    Returns:
        The differences that were fixed (as :func:`differences` lists them).
    """
    out_dir = Path(out_dir)
    changes = differences(generated, out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, content in generated.items():
        target = out_dir / name
        if not target.exists() or target.read_bytes() != content:
            target.write_bytes(content)
    for path in out_dir.iterdir():
        if path.is_file() and path.name not in generated:
            path.unlink()
    stale_cache = out_dir / "__pycache__"
    if changes and stale_cache.is_dir():
        shutil.rmtree(stale_cache)
    return changes


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="only compare; exit 1 listing differences")
    parser.add_argument("--lcm-dir", type=Path, default=DEFAULT_LCM_DIR,
                        help=f"directory of .lcm files (default {DEFAULT_LCM_DIR})")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT_DIR,
                        help=f"generated package directory (default {DEFAULT_OUT_DIR})")
    parser.add_argument("--lcm-gen", default=None, help="lcm-gen executable")
    args = parser.parse_args(argv)
    try:
        generated = generate(args.lcm_dir, args.lcm_gen)
    except GenerationError as e:
        print(f"gen_lcmtypes: {e}", file=sys.stderr)
        return 2
    if args.check:
        diffs = differences(generated, args.out)
        for line in diffs:
            print(line)
        if diffs:
            print(f"{args.out} is out of date: run python tools/gen_lcmtypes.py",
                  file=sys.stderr)
            return 1
        return 0
    for line in sync(generated, args.out):
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
