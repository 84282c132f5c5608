"""The course as a folder of your own: ``singlib course DIR`` copies the notebooks and their solutions into DIR.

The notebooks come with singlib (a checkout's ``notebooks/``, or the copy inside an installed wheel, see
``singlib.files.course_root``), so a pip install is enough to take the course. DIR is yours: you edit the notebooks
there, and a later ``singlib course DIR`` (say after upgrading singlib) refreshes only what you have not changed.

How "changed" is told: DIR keeps ``.singlib-course.json``, the SHA-256 of every file as it was copied. A file whose
bytes still match that record (or the new shipped version) is yours untouched and is refreshed; a file that matches
neither is an edit of yours and is never overwritten. ``force=True`` (``--force``) replaces edited files too, but
first renames each one to ``<name>.edited.<suffix>`` (``.edited-2``, ... when that exists), so no work is lost.

A folder already up to date is only read (it may be read-only); the temp files of a ``singlib course`` killed
mid-copy are removed; a damaged record is one line saying what to do; DIR may not lie inside the installed singlib
package (an upgrade would replace it, and your edits with it).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from .files import (atomic_write_bytes, atomic_write_json, course_root, read_json, remove_stale_temp_files,
                    sha256_file)

RECORD_NAME = ".singlib-course.json"
"""The file in the learner's folder that records the digest of every file as copied."""

COPIED_PATTERNS = ("*.ipynb", "solutions/*.py")
"""What the course is: the notebooks and the solution of each exercise (paths relative to the course root)."""


RECORD_FORMAT = 1
"""The version of the record's layout: ``{"files": {relative path: SHA-256 hex}, "format": 1}``."""
PACKAGE_FOLDER = Path(__file__).resolve().parent
"""The installed singlib package: no course folder goes inside it."""


class EditedNotebookError(FileExistsError):
    """A learner's edited file would be overwritten (without ``force``)."""


class CourseRecordError(ValueError):
    """The course folder's record is not one ``install_course`` wrote (hand-edited, cut short)."""


def read_course_record(record_path: Path) -> dict[str, str]:
    """The recorded digest of every copied file, ``{relative path: SHA-256 hex}``; a damaged record is a
    one-line CourseRecordError saying what to do."""
    what_to_do = (f"delete {record_path} and run `singlib course` again (files you edited are then kept, not "
                  "overwritten)")
    record = read_json(record_path, "course record", regenerate=what_to_do)
    files = record.get("files") if isinstance(record, dict) else None
    problem = None
    if not isinstance(record, dict) or record.get("format") != RECORD_FORMAT:
        problem = f"not format {RECORD_FORMAT}"
    elif not isinstance(files, dict):
        problem = "no table of files"
    else:
        bad = [name for name, digest in files.items()
               if not isinstance(digest, str) or not re.fullmatch(r"[0-9a-f]{64}", digest)]
        if bad:
            problem = f"the digest of {bad[0]!r} is not a SHA-256"
    if problem is not None:
        raise CourseRecordError(f"{record_path}: a damaged course record ({problem}); {what_to_do}")
    return files


@dataclass
class CourseCopy:
    """What ``install_course`` did, each a list of paths relative to the course folder."""

    folder: Path
    copied: list[str] = field(default_factory=list)       # new, or refreshed because you had not changed them
    unchanged: list[str] = field(default_factory=list)    # already the shipped version
    kept_aside: list[str] = field(default_factory=list)   # your edited copies, renamed before a forced overwrite

    def summary(self) -> str:
        parts = [f"{len(self.copied)} copied", f"{len(self.unchanged)} already up to date"]
        if self.kept_aside:
            parts.append(f"{len(self.kept_aside)} edited files kept as " + ", ".join(self.kept_aside))
        return f"the course is in {self.folder} ({'; '.join(parts)})"


def shipped_files(source: Path | None = None) -> list[str]:
    """The course's files, as paths relative to ``source`` (the shipped course root by default), sorted."""
    source = course_root() if source is None else Path(source)
    names = {path.relative_to(source).as_posix() for pattern in COPIED_PATTERNS for path in source.glob(pattern)}
    if not names:
        raise FileNotFoundError(f"{source}: no notebooks there: singlib's course is missing from this install")
    return sorted(names)


def _aside_name(path: Path) -> Path:
    candidate = path.with_name(f"{path.stem}.edited{path.suffix}")
    counter = 2
    while candidate.exists():
        candidate = path.with_name(f"{path.stem}.edited-{counter}{path.suffix}")
        counter += 1
    return candidate


def install_course(folder, force: bool = False, source: Path | None = None) -> CourseCopy:
    """Copy the course into ``folder`` (created if needed); refresh what the learner has not edited.

    Raises ``EditedNotebookError`` (before copying anything) when an edited file would be replaced and ``force``
    is False; with ``force`` each edited file is first renamed aside (see the module docstring).
    """
    source = course_root() if source is None else Path(source)
    folder = Path(folder).expanduser().resolve()
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(f"{folder}: not a folder: give a folder for the course")
    if folder == PACKAGE_FOLDER or PACKAGE_FOLDER in folder.parents:
        raise ValueError(f"{folder}: inside the installed singlib package ({PACKAGE_FOLDER}), which an upgrade "
                         "replaces with your edits: give a folder of your own, e.g. `singlib course ~/course`")
    if folder.is_dir():
        remove_stale_temp_files(folder, recursive=True)      # a copy killed midway left them
    record_path = folder / RECORD_NAME
    recorded: dict[str, str] = {}
    if record_path.is_file():
        recorded = read_course_record(record_path)

    names = shipped_files(source)
    shipped = {name: sha256_file(source / name) for name in names}
    result = CourseCopy(folder)
    edited = []
    for name in names:
        target = folder / name
        if not target.exists():
            continue
        present = sha256_file(target)
        if present == shipped[name]:
            result.unchanged.append(name)
        elif present != recorded.get(name):
            edited.append(name)
    if edited and not force:
        raise EditedNotebookError(f"{folder}: you have edited {', '.join(edited)}; `singlib course` keeps them "
                                  "(pass --force to replace them: your versions are then renamed to "
                                  "<name>.edited.ipynb first)")

    for name in names:
        if name in result.unchanged:
            continue
        target = folder / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if name in edited:
            aside = _aside_name(target)
            target.rename(aside)
            result.kept_aside.append(aside.relative_to(folder).as_posix())
        atomic_write_bytes(target, (source / name).read_bytes())
        result.copied.append(name)
    if result.copied or recorded != shipped:
        atomic_write_json(record_path, {"files": shipped, "format": RECORD_FORMAT}, digest=True)
    return result


# --- the notebooks' first cell: installing singlib on Google Colab -------------------------------------------------

REPOSITORY_URL = "https://github.com/singlib/singlib"
"""Where singlib's source lives (also ``[project.urls]`` in pyproject.toml): Colab installs it from there."""

SETUP_CELL_TAG = "colab-setup"
"""The tag of every notebook's first code cell, the one ``SETUP_CELL`` holds."""

SETUP_CELL = f'''# Set-up for Google Colab: the first notebook run on a fresh Colab runtime installs singlib (a
# minute; the preinstalled torch, numpy and ipywidgets are kept). Anywhere else this cell does nothing.
import importlib.util
import os
import sys

if ("google.colab" in sys.modules or "COLAB_RELEASE_TAG" in os.environ) and not importlib.util.find_spec("singlib"):
    %pip install --quiet "singlib @ git+{REPOSITORY_URL}"
    importlib.invalidate_caches()
    if not importlib.util.find_spec("singlib"):
        raise RuntimeError("installing singlib from {REPOSITORY_URL} failed (pip's message is above): upload a singlib "
                           "wheel to this runtime and run %pip install singlib-*.whl, then run this notebook again")'''
"""The source of each notebook's first code cell (``.ci/colab_cells.py`` puts it there)."""


def colab_url(notebook_name: str, branch: str = "main") -> str:
    """The "Open in Colab" address of a course notebook, e.g. ``colab_url("01_the_world.ipynb")``."""
    return f"https://colab.research.google.com/github/{REPOSITORY_URL.removeprefix('https://github.com/')}" \
           f"/blob/{branch}/notebooks/{notebook_name}"
