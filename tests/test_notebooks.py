"""The notebooks read as a course: numbered in order, each opens with what it teaches and ends with what to try next.

(Their cells are run by nbval; this checks their shape, which nbval cannot.)
"""

import importlib
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))


def cells(path: Path) -> list[dict]:
    return json.loads(path.read_text(encoding="utf-8"))["cells"]


def text(cell: dict) -> str:
    return "".join(cell["source"])


def test_the_course_is_numbered_from_01_without_gaps():
    numbers = [int(p.name[:2]) for p in NOTEBOOKS]
    assert numbers == list(range(1, len(NOTEBOOKS) + 1)), [p.name for p in NOTEBOOKS]
    assert len(NOTEBOOKS) >= 10


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_each_notebook_opens_with_what_it_teaches_and_ends_with_what_to_try(path):
    all_cells = cells(path)
    first, last = all_cells[0], all_cells[-1]
    assert first["cell_type"] == "markdown" and "What this notebook teaches" in text(first), path.name
    assert re.match(rf"# {path.name[:2]} · ", text(first)), "the title carries the notebook's number"
    assert last["cell_type"] == "markdown" and "What to try next" in text(last), path.name
    code = "\n".join(text(c) for c in all_cells if c["cell_type"] == "code")
    assert "from singlib" in code, "a notebook imports its work from the library"


def test_the_course_page_lists_every_notebook():
    course = (ROOT / "docs" / "course.md").read_text(encoding="utf-8")
    missing = [p.stem for p in NOTEBOOKS if f"`{p.stem}`" not in course]
    assert not missing, f"docs/course.md's table lacks {missing}"
    assert "bash run.sh lab" in course


TIME_LINE = re.compile(r"\| \*\*Time\*\* \| running every cell: about (\d+) s \((\d+) s in fast mode\)")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_each_notebook_says_what_you_learn_what_you_need_and_how_long_it_takes(path):
    first = text(cells(path)[0])
    assert "| **You will learn** |" in first and "| **You need** |" in first, path.name
    times = TIME_LINE.search(first)
    assert times, f"{path.name}: no measured time (normal and fast mode) in its first cell"
    normal, fast = int(times[1]), int(times[2])
    # Fast mode never does more than normal mode (where both do the same work, their times differ by the noise of
    # a shared machine: up to 10 % + 3 s).
    assert fast <= 1.1 * normal + 3, f"{path.name}: fast mode ({fast} s) slower than normal mode ({normal} s)"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_each_notebook_cites_the_paper(path):
    references = [text(c) for c in cells(path) if c["cell_type"] == "markdown" and "## References" in text(c)]
    assert references and "arXiv:2111.11156" in references[0], path.name


def test_the_ddpg_primer_comes_before_the_exercises_and_names_the_library_functions():
    all_cells = [text(c) for c in cells(ROOT / "notebooks" / "06_training_an_agent.ipynb")]
    primer = next(i for i, t in enumerate(all_cells) if t.startswith("## How DDPG learns"))
    exercises = next(i for i, t in enumerate(all_cells) if t.startswith("## Exercises"))
    assert primer < exercises
    primer_text = "\n".join(all_cells[primer:exercises])
    for name in ("singlib.ddpg.critic_target", "singlib.ddpg.preactivation_penalty", "singlib.ddpg.soft_update",
                 "singlib.ddpg.update", "singlib.ddpg.Critic", "Terminated", "Truncated", "polyak", "pseudocode"):
        assert name in primer_text, name
    # every library name the primer links to exists (a refactoring of singlib.ddpg must keep them or update it)
    for dotted in set(re.findall(r"`(singlib(?:\.\w+)+)`", primer_text)):
        module, _, attribute = dotted.rpartition(".")
        try:
            target = importlib.import_module(dotted)
        except ModuleNotFoundError:
            target = getattr(importlib.import_module(module), attribute, None)
        assert target is not None, f"the primer names {dotted}, which does not exist"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_notebook_imports_what_it_does_not_use(path):
    code = "\n".join(text(c) for c in cells(path) if c["cell_type"] == "code")
    if "import EXERCISES" in code or "EXERCISES, check" in code:
        assert code.count("EXERCISES") > 1, f"{path.name} imports EXERCISES and never uses it"


MAX_NOTEBOOK_BYTES = 1_500_000
"""Notebooks are committed with their outputs (animations included); each stays below this size."""


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_each_notebook_stays_small(path):
    size = path.stat().st_size
    assert size < MAX_NOTEBOOK_BYTES, f"{path.name} is {size / 1e6:.2f} MB: show fewer frames or a smaller figure"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_cell_keeps_the_clock_times_it_was_run_at(path):
    stamped = [i for i, cell in enumerate(cells(path)) if "execution" in cell.get("metadata", {})]
    assert not stamped, (f"{path.name}: cells {stamped} record when they ran; execute with "
                         "jupyter nbconvert ... --ExecutePreprocessor.record_timing=False (docs/maintaining.md)")
