"""Measured test durations and the quick tier (a pytest plugin that tests/conftest.py loads).

    pytest tests --record-durations      # runs the tests and writes tests/durations.json
    pytest tests --quick                 # only the tests that took at most QUICK_MAX_S when last recorded

``tests/durations.json`` holds, for every test that passed, its seconds (set-up, call and tear-down), and the
machine it was measured on (cores, load average before and after). The quick tier is read from it: a test measured
above ``QUICK_MAX_S`` is left out, a test not yet measured is kept (a new test runs until the next recording).
``tests/test_quick_tier.py`` checks that the quick tier still reaches every module of singlib.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

DURATIONS_FILE = Path(__file__).with_name("durations.json")
QUICK_MAX_S = 1.0
"""The longest a quick test may have taken (seconds, when last recorded)."""


def read_durations(path: Path = DURATIONS_FILE) -> dict:
    """The recorded file: {"machine": {...}, "seconds": {node id: seconds}}; empty if none was recorded yet."""
    if not path.is_file():
        return {"machine": {}, "seconds": {}}
    return json.loads(path.read_text(encoding="utf-8"))


def pytest_addoption(parser):
    group = parser.getgroup("singlib")
    group.addoption("--quick", action="store_true", help=f"only the tests that took at most {QUICK_MAX_S:g} s when "
                    "tests/durations.json was recorded (the edit-test loop)")
    group.addoption("--record-durations", action="store_true",
                    help="write every passed test's seconds into tests/durations.json")


_RUN: dict = {}
"""This session's config and the seconds of its tests so far: {node id: [seconds, passed]}."""


def pytest_configure(config):
    _RUN.update(config=config, seconds={}, load_before=os.getloadavg() if hasattr(os, "getloadavg") else None)


def pytest_collection_modifyitems(config, items):
    if not config.getoption("--quick"):
        return
    seconds = read_durations()["seconds"]
    kept, left = [], []
    for item in items:
        (left if seconds.get(item.nodeid, 0.0) > QUICK_MAX_S else kept).append(item)
    items[:] = kept
    config.hook.pytest_deselected(items=left)


def pytest_runtest_logreport(report):
    config = _RUN.get("config")
    if config is None or not config.getoption("--record-durations"):
        return
    spent = _RUN["seconds"].setdefault(report.nodeid, [0.0, True])
    spent[0] += report.duration                   # set-up, call and tear-down each report their part
    if report.failed or report.skipped:
        spent[1] = False


def pytest_sessionfinish(session):
    if not session.config.getoption("--record-durations"):
        return
    recorded = read_durations()["seconds"]        # a partial run updates its own tests and keeps the others
    recorded.update({node: round(seconds, 2) for node, (seconds, passed) in _RUN["seconds"].items() if passed})
    load_after = os.getloadavg() if hasattr(os, "getloadavg") else None
    machine = {"cores": os.cpu_count(), "python": platform.python_version(),
               "load_average_before": [round(x, 2) for x in _RUN["load_before"] or []],
               "load_average_after": [round(x, 2) for x in load_after or []]}
    text = json.dumps({"machine": machine, "seconds": dict(sorted(recorded.items()))}, indent=1) + "\n"
    DURATIONS_FILE.write_text(text, encoding="utf-8")
