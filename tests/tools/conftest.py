"""Fixtures of the tool tests (helpers live in toolhelpers.py)."""

from __future__ import annotations

from typing import Any

import pytest


@pytest.fixture
def children():
    """Collects child processes and kills whatever is still running at the end of the test."""
    started: list[Any] = []
    yield started
    for child in started:
        child.kill()
