"""The examples in the docs run, the env card (the class docstring, as Gymnasium's cards) is complete, and every
recorded results page is in the site's table of contents."""

import doctest
import inspect
import posixpath
import re
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np

import singlib.env
from singlib.env import RESET_OPTIONS, SingulationEnv

CARD_SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
                 "Arguments", "Info", "Rendering", "Vectorized environment", "Example", "Version History")
"""Gymnasium's sections (CartPole's card), plus Info and Rendering, in this order."""


def _sections(doc: str) -> dict:
    """The card's "## Title" sections: title -> text."""
    parts = re.split(r"^\s*## (.+)$", inspect.cleandoc(doc), flags=re.MULTILINE)
    return {title.strip(): text for title, text in zip(parts[1::2], parts[2::2], strict=True)}


def test_env_card_example_runs():
    failures, tried = doctest.testmod(singlib.env, verbose=False, raise_on_error=False)
    assert tried >= 6 and failures == 0
    assert "## Example" in SingulationEnv.__doc__, "the example is on the class, where help() shows it"


def test_the_card_is_on_the_class_in_gymnasiums_sections():
    sections = _sections(SingulationEnv.__doc__)
    assert tuple(sections) == CARD_SECTIONS
    assert all(len(text.split()) >= 10 for text in sections.values())


def test_the_card_names_every_argument_reset_option_and_info_key():
    sections = _sections(SingulationEnv.__doc__)
    for argument in inspect.signature(SingulationEnv.__init__).parameters:
        if argument != "self":
            assert f"``{argument}``" in sections["Arguments"], argument
    for option in RESET_OPTIONS:
        assert f'"{option}"' in sections["Arguments"], option
    env = SingulationEnv(record_frames=True)
    _, after_reset = env.reset(seed=0)
    _, _, _, _, after_step = env.step([0.0, 0.0])
    keys = set(after_reset) | set(after_step) | set(after_reset["scene"]) | set(after_step["push"])
    missing = sorted(key for key in keys if f"``{key}``" not in sections["Info"])
    assert missing == [], f"info keys not in the card's Info section: {missing}"


def test_reset_step_render_have_docstrings_and_the_module_points_to_the_card():
    for method in (SingulationEnv.reset, SingulationEnv.step, SingulationEnv.render):
        assert method.__doc__ and len(method.__doc__.split()) >= 15, method.__name__
    assert "SingulationEnv" in singlib.env.__doc__


def test_the_cards_numbers_are_the_envs():
    env = SingulationEnv()
    sections = _sections(SingulationEnv.__doc__)
    assert "Box(-1, 1, (2,), float32)" in sections["Action Space"]
    assert env.action_space.shape == (2,) and np.all(env.action_space.low == -1)
    assert f"truncated after {env.config.max_steps} pushes" in sections["Episode End"]
    assert f"``metadata[\"render_fps\"] = {SingulationEnv.metadata['render_fps']:.0f}``" in sections["Rendering"]


def _toctree_entries(index_text: str) -> list[str]:
    """The entries of every ```{toctree}``` block of a MyST page: the target of `Label <target>` or the bare line."""
    entries = []
    for block in re.findall(r"```\{toctree\}\n(.*?)```", index_text, flags=re.S):
        for line in block.splitlines():
            line = line.strip()
            if not line or line.startswith(":"):
                continue
            labelled = re.fullmatch(r".*<(.+)>", line)
            entries.append(labelled.group(1) if labelled else line)
    return entries


def _in_toctree(page: str, entries: list[str]) -> bool:
    """Whether a page (repository-relative, no suffix) is named by an entry of docs/index.md's toctrees, whose
    entries are relative to docs/ and may be globs (a `*` stays within one folder, as in Sphinx)."""
    parts = page.split("/")
    for entry in entries:
        pattern = posixpath.normpath(posixpath.join("docs", entry)).split("/")
        if len(pattern) == len(parts) and all(fnmatchcase(p, q) for p, q in zip(parts, pattern, strict=True)):
            return True
    return False


def test_every_recorded_results_page_is_in_the_sites_table_of_contents():
    # Sphinx (-W in CI) fails on a page that no toctree includes: a new results/NAME/*.md needs its line in
    # docs/index.md's "Recorded results".
    repo = Path(__file__).resolve().parents[1]
    entries = _toctree_entries((repo / "docs" / "index.md").read_text(encoding="utf-8"))
    assert _in_toctree("results/paper/results", entries) and _in_toctree("docs/shift", entries)
    assert not _in_toctree("results/paper/elsewhere", entries) and not _in_toctree("docs/api/x", entries)
    pages = sorted(path.relative_to(repo).with_suffix("").as_posix() for path in repo.glob("results/*/*.md"))
    assert pages, "no results pages found"
    missing = [page for page in pages if not _in_toctree(page, entries)]
    assert not missing, f"results pages in no toctree of docs/index.md: {missing}"
