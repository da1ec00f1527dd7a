"""The package's layers import downwards only (issue 23).

Every ``import`` in a layer's modules, at module level or inside a function, is
read from the source (AST), so a lazy import cannot hide an upward arrow. The
layers, top to bottom: ``cli``; ``nodes`` (the processes); ``experiment`` (the
paper's experiment, which starts the nodes by command, never by import);
``tools``; ``bus`` and ``config``; ``core``; ``plugins``, ``msgs``, ``errors``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import lexlcm

PACKAGE = Path(lexlcm.__file__).parent

# layer -> the layers it must never import
FORBIDDEN = {
    "core": {"bus", "config", "nodes", "experiment", "tools", "cli"},
    "config": {"bus", "nodes", "experiment", "tools", "cli"},
    "bus": {"config", "nodes", "experiment", "tools", "cli"},
    "tools": {"nodes", "experiment", "cli"},
    "experiment": {"nodes", "cli"},
}


def lexlcm_imports(path: Path) -> set[str]:
    """Every ``lexlcm.X`` module a source file imports, anywhere in it."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.startswith("lexlcm."))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "lexlcm":
                names.update(f"lexlcm.{a.name}" for a in node.names)
            elif node.module.startswith("lexlcm."):
                names.add(node.module)
    return names


def layer_of(module: str) -> str:
    return module.split(".")[1]


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_point_down(layer):
    files = sorted((PACKAGE / layer).glob("*.py"))
    assert files, f"lexlcm/{layer}/ has no modules"
    for path in files:
        upward = {m for m in lexlcm_imports(path) if layer_of(m) in FORBIDDEN[layer]}
        assert not upward, f"lexlcm/{layer}/{path.name} imports {sorted(upward)}"


@pytest.mark.parametrize("layer", ["config", "bus", "nodes", "experiment"])
def test_layer_init_is_one_docstring(layer):
    tree = ast.parse((PACKAGE / layer / "__init__.py").read_text())
    assert len(tree.body) == 1 and isinstance(tree.body[0], ast.Expr)
    doc = ast.get_docstring(tree)
    assert doc and "\n" not in doc and "import" in doc


def test_the_check_would_catch_an_upward_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from lexlcm.nodes.learner import main\n"
                   "from lexlcm import experiment\nimport lexlcm.errors\n")
    found = lexlcm_imports(bad)
    assert found == {"lexlcm.nodes.learner", "lexlcm.experiment", "lexlcm.errors"}
    assert {layer_of(m) for m in found} & FORBIDDEN["config"] == {"nodes", "experiment"}
