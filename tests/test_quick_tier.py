"""The quick tier (``bash run.sh test quick``: ``pytest tests --quick``) reaches every module of singlib and fits in
three minutes, as measured in tests/durations.json (``pytest tests --record-durations``; see tests/durations.py)."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

from durations import QUICK_MAX_S, read_durations

ROOT = Path(__file__).resolve().parents[1]
MODULES = sorted([p.stem for p in (ROOT / "singlib").glob("*.py") if p.stem != "__init__"]
                 + [p.name for p in (ROOT / "singlib").iterdir() if (p / "__init__.py").is_file()])
QUICK_TIER_MAX_S = 180
"""The quick tier's budget: three minutes of measured test time."""


def modules_reached(test_file: Path) -> set[str]:
    """The singlib modules a test file imports, or names as a file or a dotted module (a script it starts)."""
    text = test_file.read_text(encoding="utf-8")
    reached = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "singlib":
            parts = node.module.split(".")
            reached.update(parts[1:2] or [alias.name for alias in node.names])
        elif isinstance(node, ast.Import):
            reached.update(a.name.split(".")[1] for a in node.names if a.name.startswith("singlib."))
    reached.update(re.findall(r"singlib[./](\w+)", text))
    return reached


def quick_seconds() -> dict[str, float]:
    seconds = read_durations()["seconds"]
    assert seconds, "tests/durations.json holds no recording: run `pytest tests --record-durations`"
    return {node: s for node, s in seconds.items() if s <= QUICK_MAX_S}


def test_the_quick_tier_reaches_every_module():
    files = {ROOT / node.split("::")[0] for node in quick_seconds() if node.split("::")[0].endswith(".py")}
    reached = set().union(*(modules_reached(f) for f in files if f.is_file()))
    missing = [m for m in MODULES if m not in reached]
    assert not missing, f"no quick test reaches {missing}: add a test under {QUICK_MAX_S:g} s that does"


def test_the_quick_tier_fits_in_three_minutes_as_measured():
    total = sum(quick_seconds().values())
    print(f"quick tier: {len(quick_seconds())} tests, {total:.0f} s measured")
    assert total <= QUICK_TIER_MAX_S


def test_the_recording_is_of_this_suite():
    """Tests renamed or removed since the recording would make the tier silently smaller."""
    seconds = read_durations()["seconds"]
    files = {node.split("::")[0] for node in seconds}
    assert all((ROOT / f).is_file() for f in files), sorted(f for f in files if not (ROOT / f).is_file())


def test_the_testing_page_states_the_measured_suite_times():
    times = json.loads((ROOT / "tests" / "suite_times.json").read_text(encoding="utf-8"))
    page = " ".join((ROOT / "docs" / "testing.md").read_text(encoding="utf-8").split())
    minutes = {k: times[k]["seconds"] / 60 for k in ("ci_run_s", "ci_suite_s", "tests_s", "quick_s")}
    assert (f"`CI=true bash .ci/run` from a fresh clone takes {round(minutes['ci_run_s'])} min, of which the tests "
            f"and the notebooks (fast mode) are {round(minutes['ci_suite_s'])} min") in page
    assert f"`pytest tests` takes {round(minutes['tests_s'])} min" in page
    assert (f"`bash run.sh test quick` takes {round(minutes['quick_s'], 1):g} min for {times['quick_s']['tests']} "
            "tests") in page
