"""pytest plugin of mutation_score.py: each test's own time limit (pytest-timeout's marker),
read from the JSON file named by MUTATION_TIMEOUTS ({node id: seconds}), so that a mutant
which makes one test hang is caught after that test's limit, not the whole run's."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    path = os.environ.get("MUTATION_TIMEOUTS")
    limits = json.loads(Path(path).read_text(encoding="utf-8")) if path else {}
    for item in items:
        if item.nodeid in limits:
            item.add_marker(pytest.mark.timeout(limits[item.nodeid], method="signal"))
