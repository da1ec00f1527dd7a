"""Process checks the tests share (Linux ``/proc``)."""

from __future__ import annotations


def alive(pid: int) -> bool:
    """A process that runs (not gone, not a zombie awaiting its reaper)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False
