"""The times a learner reads are the measured ones: notebooks/times.json (benchmarks/notebook_times.py), each
notebook's opening table, docs/course.md's table and the README's set-up line all say the same."""

import json
import re
from pathlib import Path

import pytest

from conftest import load_experiment

ROOT = Path(__file__).resolve().parents[1]
notebook_times = load_experiment("notebook_times", folder="benchmarks")

RECORD = json.loads(notebook_times.TIMES_FILE.read_text(encoding="utf-8"))


@pytest.mark.parametrize("seconds, text", [(0.4, "5 s"), (7.4, "5 s"), (7.6, "10 s"), (57.4, "55 s"), (59.9, "60 s"),
                                           (64.9, "60 s"), (65.1, "70 s"), (143.0, "140 s")])
def test_a_time_is_stated_to_5_s_below_a_minute_and_to_10_s_above(seconds, text):
    assert notebook_times.stated(seconds) == text


def test_every_notebook_has_both_times_and_the_machine_is_recorded():
    assert sorted(RECORD["notebooks"]) == notebook_times.notebook_names()
    for name, times in RECORD["notebooks"].items():
        assert set(times) == {"normal_s", "fast_s"} and all(t > 0 for t in times.values()), name
    assert {"processor", "cores", "python", "torch", "singlib"} <= set(RECORD["machine"])
    assert RECORD["command"] == "python benchmarks/notebook_times.py"


@pytest.mark.parametrize("name", notebook_times.notebook_names())
def test_each_notebook_states_its_measured_times(name):
    notebook = json.loads((notebook_times.NOTEBOOKS / f"{name}.ipynb").read_text(encoding="utf-8"))
    opening = "".join(notebook["cells"][0]["source"])
    match = notebook_times.HEADER.search(opening)
    assert match, f"{name}: no '| **Time** | running every cell: about N s (M s in fast mode)' row"
    times = RECORD["notebooks"][name]
    assert (match[2], match[3]) == (notebook_times.stated(times["normal_s"]), notebook_times.stated(times["fast_s"])), \
        f"{name}: run python benchmarks/notebook_times.py --tables"
    assert "on two idle cores; a busy machine multiplies it" in opening, name


def test_the_course_page_states_the_measured_times_and_that_a_busy_machine_multiplies_them():
    page = notebook_times.COURSE_PAGE.read_text(encoding="utf-8")
    rows = {m[1]: (m[2], m[3]) for m in re.finditer(r"^\| `(\d\d_\w+)` \|.* \| (\d+ s) \| (\d+ s) \|$", page, re.M)}
    assert sorted(rows) == notebook_times.notebook_names()
    for name, times in RECORD["notebooks"].items():
        assert rows[name] == (notebook_times.stated(times["normal_s"]), notebook_times.stated(times["fast_s"])), name
    assert "busy machine multiplies" in page
    assert "benchmarks/notebook_times.py" in page


def test_the_readme_states_the_measured_fresh_clone_times():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(r"set-up takes about (\d+ s) and the quick run about (\d+ s)", " ".join(readme.split()))
    assert match, "README: no 'set-up takes about N s and the quick run about M s'"
    clone = RECORD["fresh_clone"]
    stated = notebook_times.stated
    assert (match[1], match[2]) == (stated(clone["setup_s"]), stated(clone["quick_run_s"]))


def test_writing_the_tables_changes_nothing_when_they_agree(monkeypatch, tmp_path):
    for name in notebook_times.notebook_names():
        (tmp_path / f"{name}.ipynb").write_bytes((notebook_times.NOTEBOOKS / f"{name}.ipynb").read_bytes())
    page = tmp_path / "course.md"
    page.write_bytes(notebook_times.COURSE_PAGE.read_bytes())
    monkeypatch.setattr(notebook_times, "NOTEBOOKS", tmp_path)
    monkeypatch.setattr(notebook_times, "COURSE_PAGE", page)
    assert notebook_times.write_tables(RECORD) == []
    changed = json.loads(json.dumps(RECORD))
    first = notebook_times.notebook_names()[0]
    changed["notebooks"][first]["normal_s"] += 600
    assert notebook_times.write_tables(changed) == [f"{first}.ipynb", "course.md"]
    assert f"about {notebook_times.stated(changed['notebooks'][first]['normal_s'])} (" in \
        (tmp_path / f"{first}.ipynb").read_text(encoding="utf-8")
