"""Every PyBullet call in bullet_world names its physics client.

Regression guard: a call without ``physicsClientId`` goes to client 0, which
is whatever world was connected first in the process; test-image rendering
would then disturb the training world.
"""

import ast
from pathlib import Path

import bullet_world

PACKAGE = Path(bullet_world.__file__).resolve().parent
# calls that create or query connections rather than act on one
EXEMPT = {"connect"}


def _pybullet_calls():
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        aliases = {a.asname or a.name for node in ast.walk(tree)
                   if isinstance(node, ast.Import) for a in node.names if a.name == "pybullet"}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and isinstance(node.func.value, ast.Name) and node.func.value.id in aliases):
                yield path, node


def test_every_pybullet_call_passes_physics_client_id():
    calls = list(_pybullet_calls())
    assert len(calls) > 30  # the walk found the package's calls
    missing = [f"{path.name}:{node.lineno} p.{node.func.attr}" for path, node in calls
               if node.func.attr not in EXEMPT
               and not any(k.arg == "physicsClientId" for k in node.keywords)]
    assert missing == []
