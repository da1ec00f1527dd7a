"""The learning core stays pure: no lcm, pybullet or serial import anywhere in it,
directly or through the project modules it imports (style.md: functional core)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import lexlcm

FORBIDDEN = {"lcm", "pybullet", "pybullet_data", "serial"}
CORE = Path(lexlcm.__file__).parent / "core"


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_core_sources_import_nothing_forbidden():
    files = sorted(CORE.glob("*.py"))
    assert len(files) >= 6, files
    for path in files:
        bad = {m for m in imported_modules(path) if m.split(".")[0] in FORBIDDEN}
        assert not bad, f"{path.name} imports {sorted(bad)}"


def test_importing_the_core_loads_no_forbidden_module():
    code = ("import sys, lexlcm.core.learner, lexlcm.core.features, lexlcm.core.mmrl, "
            "lexlcm.core.categorize, lexlcm.core.hebbian, lexlcm.core.label_policy; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in %r))" % (FORBIDDEN,))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.strip()
    assert out == "[]"


def test_the_check_would_catch_an_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import os\nfrom pybullet import connect\n")
    assert "pybullet" in imported_modules(bad)
