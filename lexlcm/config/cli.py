"""``lexlcm config``: show, check or list configs and plugins."""

from __future__ import annotations

import sys

from lexlcm import plugins
from lexlcm.config.loader import load_from_args, shipped_config_names
from lexlcm.config.schema import config_warnings

PLUGIN_KINDS = ("perception", "features", "behavior", "categorizer", "association", "label_policy")


def main(args) -> int:
    if args.action == "list":
        print("shipped configs: " + ", ".join(shipped_config_names()))
        for kind in PLUGIN_KINDS:
            for name, cls in sorted(plugins.registered(kind).items()):
                doc = (cls.__doc__ or "").strip().splitlines()
                print(f"{kind:13s} {name:22s} {doc[0] if doc else ''}")
        return 0
    with plugins.imports_not_run():  # code a config names is not run to show or check it
        config = load_from_args(args)
    for warning in config_warnings(config):
        print(f"lexlcm config: warning: {warning}", file=sys.stderr)
    if args.action == "show":
        print(config.to_yaml(), end="")
    else:
        print(f"{config.source}: ok")
    return 0
