"""``lexlcm config``: show, check or list configs and plugins."""

from __future__ import annotations

from lexlcm import plugins
from lexlcm.config.loader import load_from_args, shipped_config_names

PLUGIN_KINDS = ("perception", "features", "behavior", "categorizer", "association", "label_policy")


def main(args) -> int:
    if args.action == "list":
        print("shipped configs: " + ", ".join(shipped_config_names()))
        for kind in PLUGIN_KINDS:
            for name, cls in sorted(plugins.registered(kind).items()):
                doc = (cls.__doc__ or "").strip().splitlines()
                print(f"{kind:13s} {name:22s} {doc[0] if doc else ''}")
        return 0
    config = load_from_args(args)
    if args.action == "show":
        print(config.to_yaml(), end="")
    else:
        print(f"{config.source}: ok")
    return 0
