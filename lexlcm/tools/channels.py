"""Channel names and run prefixes, for the tools (``--prefix``, auto-detection, hints).

Every ``lexlcm run`` puts its channels under a prefix of its own
(``lexlcm8652/CAMERA``), so that runs on one host do not mix. A user who
types a protocol name (``CAMERA``) means that run's channel. The rule every
tool follows:

1. ``--prefix P`` given: the channel is ``P + NAME``;
2. otherwise a channel named exactly ``NAME`` is taken if it exists;
3. otherwise, if the channels seen belong to exactly one run prefix, ``P + NAME``
   of that prefix (auto-detection);
4. otherwise nothing matches, and the error says which prefixed names exist
   ("no channel matches CAMERA; did you mean lexlcm8652/CAMERA?").

A *run prefix* is what comes before a protocol channel name
(:data:`lexlcm.bus.node.CHANNEL_TYPES`) after the last ``/``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from lexlcm.errors import ConfigError


def protocol_channels() -> frozenset[str]:
    """The protocol's channel names without prefix (``CAMERA``, ``HEARTBEAT``, ...)."""
    from lexlcm.bus.node import CHANNEL_TYPES

    return frozenset(CHANNEL_TYPES)


def split_prefix(channel: str) -> tuple[str, str] | None:
    """``(prefix, name)`` of a protocol channel with a prefix (``("lexlcm8652/", "CAMERA")``).

    ``None`` for a name without prefix or one that is no protocol channel.
    """
    prefix, slash, name = channel.rpartition("/")
    if not slash or name not in protocol_channels():
        return None
    return prefix + slash, name


def run_prefixes(channels: Iterable[str]) -> list[str]:
    """The distinct run prefixes among ``channels``, sorted."""
    found = set()
    for channel in channels:
        split = split_prefix(channel)
        if split is not None:
            found.add(split[0])
    return sorted(found)


def auto_prefix(channels: Iterable[str]) -> str | None:
    """The run prefix when ``channels`` hold exactly one run and no unprefixed protocol channel."""
    channels = list(channels)
    protocol = protocol_channels()
    if any(c in protocol for c in channels):
        return None
    prefixes = run_prefixes(channels)
    return prefixes[0] if len(prefixes) == 1 else None


def suggestion(name: str, channels: Iterable[str]) -> str:
    """``"; did you mean A/NAME or B/NAME?"`` for the prefixed channels that end in ``/NAME``."""
    near = sorted(c for c in set(channels) if c.endswith("/" + name))
    if not near:
        return ""
    if len(near) > 1:
        return f"; did you mean {', '.join(near[:-1])} or {near[-1]}? (choose with --prefix)"
    return f"; did you mean {near[0]}?"


def resolve_channel(name: str, channels: Iterable[str], prefix: str | None) -> str:
    """The full channel that ``name`` stands for among ``channels`` (the module's rule).

    Raises:
        ConfigError: no channel matches; the message suggests the prefixed names.
    """
    channels = set(channels)
    if prefix is not None:
        full = prefix + name
        if full in channels:
            return full
        raise ConfigError(f"no channel matches {full}{suggestion(name, channels)}",
                          key_path="--prefix")
    if name in channels:
        return name
    found = auto_prefix(channels)
    if found is not None and found + name in channels:
        return found + name
    raise ConfigError(f"no channel matches {name}{suggestion(name, channels)}",
                      key_path="CHANNEL")


def resolve_pattern(pattern: str, channels: Iterable[str], prefix: str | None,
                    option: str = "--channels") -> tuple[re.Pattern[str], str]:
    """A channel regex as the tools apply it: ``(compiled, prefix applied)``.

    The regex must match a whole channel name. With ``prefix`` (given, or
    detected because ``channels`` hold one run and the bare regex matches none
    of them) it is matched against the name after that prefix.

    Returns:
        The regex over full channel names, and the prefix it was put under ("" for none).

    Raises:
        ConfigError: a bad regular expression.
    """
    try:
        bare = re.compile(pattern)
    except re.error as e:
        raise ConfigError(f"bad channel regular expression {pattern!r}: {e}",
                          key_path=option) from e
    channels = set(channels)
    if prefix is None and not any(bare.fullmatch(c) for c in channels):
        prefix = auto_prefix(channels)
    if not prefix:
        return bare, ""
    return re.compile(re.escape(prefix) + "(?:" + pattern + ")"), prefix
