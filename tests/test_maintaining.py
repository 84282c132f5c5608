"""docs/maintaining.md names only files, scripts and commands that exist, so that its recipes do not drift."""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GUIDE = (ROOT / "docs" / "maintaining.md").read_text(encoding="utf-8")
CODE = [" ".join(code.split()) for code in re.findall(r"`([^`]+)`", GUIDE)]
PATHS = sorted({c for c in CODE if re.fullmatch(r"[\w./-]+\.(py|md|sh|ipynb|toml)|[\w.-]+/[\w./-]*", c)
                and "NN" not in c and "<" not in c and not c.startswith(("runs/", ".venv"))})
COMMANDS = sorted({c for c in CODE if " " in c and c.startswith((".venv/bin/python -m pytest", "python ", "bash ",
                                                                 "OMP_NUM_THREADS=1 python", "SINGLIB_FAST=1 "))})


@pytest.mark.parametrize("path", PATHS)
def test_every_path_the_guide_names_exists(path):
    assert (ROOT / path.rstrip("/")).exists(), path


@pytest.mark.parametrize("command", COMMANDS)
def test_every_script_and_test_file_a_command_runs_exists(command):
    words = [w for w in shlex.split(command) if "=" not in w.split("/")[0]]
    targets = [w for w in words if re.search(r"\.(py|sh|ipynb)$", w)
               or w.startswith(("tests/", ".ci/", "experiments/", "benchmarks/", "notebooks/"))]
    modules = [words[i + 1] for i, w in enumerate(words[:-1]) if w == "-m" and words[i + 1].startswith("singlib")]
    assert targets or modules or words[:2] == ["bash", "run.sh"], command
    for target in targets:
        if "NN_" not in target:
            assert (ROOT / target).exists(), f"{command}: {target}"
    for module in modules:
        assert importlib.util.find_spec(module) is not None, f"{command}: {module}"


def test_the_guide_names_the_facts_it_asks_to_change():
    """The registries it sends a maintainer to are where it says."""
    import singlib.agents
    import singlib.config
    import singlib.exercises.framework
    import singlib.policies
    import singlib.shifts

    assert singlib.exercises.framework.CHAPTERS and singlib.shifts.SHIFTS and singlib.policies.HEURISTIC_POLICIES
    assert singlib.agents.AGENT_KINDS and singlib.agents.POLICY_LABELS and singlib.config.__version__
    assert len(PATHS) > 20 and len(COMMANDS) > 8


def test_the_site_lists_every_guide_once_in_reading_order():
    """docs/index.md names the guides one by one (a glob sorted them alphabetically: ablations before the course);
    a page left out would be missing from the site."""
    index = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    block = index.split(":caption: Guides and results", 1)[1].split("```", 1)[0]
    listed = [line.strip() for line in block.splitlines()[2:] if line.strip()]
    guides = {p.stem for p in (ROOT / "docs").glob("*.md") if p.stem != "index"}
    assert sorted(n for n in listed if "/" not in n) == sorted(guides)
    assert len(listed) == len(set(listed)) and listed[0] == "course" and "maintaining" in listed
