"""Fixtures of the world tests."""

import lcm
import pytest

from bullet_world.node import WorldNode
from lexlcm.bus.node import Node
from lexlcm.config.loader import load_config


@pytest.fixture
def memq_world():
    """``make(peer, prefix, seed)``: a world node and a node named ``peer`` on one
    ``memq://`` LCM with channel prefix ``prefix``; both are closed after the test."""
    made = []

    def make(peer: str, prefix: str, seed: int = 7) -> tuple[Node, WorldNode]:
        config = load_config(None, ["lcm.url=memq://", f"lcm.prefix={prefix}", f"seed={seed}"])
        shared = lcm.LCM("memq://")
        node = Node(peer, lc=shared, url="memq://", prefix=prefix, heartbeat_period_s=None)
        world = WorldNode(config, node=Node("world", lc=shared, url="memq://", prefix=prefix,
                                            heartbeat_period_s=None))
        made.append((node, world))
        return node, world

    yield make
    for node, world in made:
        world.close()
        node.close()
