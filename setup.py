"""The build's one addition to pyproject.toml: the course travels inside the wheel.

A wheel installed without a checkout has no ``notebooks/`` and no ``results/`` beside it, yet ``singlib course``
copies the notebooks and notebooks 08-11 read the reported runs. So the wheel carries both, as
``singlib/bundled/notebooks/`` (the notebooks and their solutions) and ``singlib/bundled/results/`` (the committed
runs); ``singlib.files.course_root`` and ``results_root`` find them there, or in the checkout. The folders are
copied at build time (not declared as packages: they hold data, not modules).
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
BUNDLED = {"notebooks": "bundled/notebooks", "results": "bundled/results"}   # checkout folder -> inside the package
SKIPPED_NAMES = shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__", "*.pyc")
NOT_BUNDLED = {"results/shift/evaluations", "results/twin/evaluations/2d"}
"""Checkout folders the wheel leaves out: the shift study's per-cell files (7 MB), which only the study itself reads
to resume (the course reads the study's results.json), and the twin's 2D side of each actor (1.8 MB), which only
experiments/twin_evaluation.py reads (notebook 12 reads results.json and the 3D records)."""
RESULT_FILES_NOT_BUNDLED = shutil.ignore_patterns("*.pt", "*.pt.sha256")
"""The reported agents' actors (float32, a few MB each, kept beside their records in results/): the checkout's, for
later studies; the wheel ships its own float16 actors in singlib/models. Their lines leave the folders' SHA256SUMS
too (``trim_manifests``)."""
MANIFEST_NAME = "SHA256SUMS"
"""A sealed folder's digests (``singlib.files.seal``), one ``<sha256>  <name>`` line a file."""


def skipped(folder, names):
    """``copytree``'s ignore: the build's litter, the folders of NOT_BUNDLED and the results' actors."""
    relative = Path(folder).resolve().relative_to(HERE).as_posix()
    left_out = set(SKIPPED_NAMES(folder, names)) | {n for n in names if f"{relative}/{n}" in NOT_BUNDLED}
    if relative.startswith("results"):
        left_out |= set(RESULT_FILES_NOT_BUNDLED(folder, names))
    return left_out


def trim_manifests(folder: Path) -> None:
    """Drop the lines of the files left out of the copy from every SHA256SUMS in ``folder``: the bundled manifests
    list exactly the bundled files, so that ``sha256sum -c SHA256SUMS`` passes in an installed wheel too."""
    for manifest in folder.rglob(MANIFEST_NAME):
        lines = manifest.read_bytes().decode("utf-8").splitlines(keepends=True)
        kept = [line for line in lines if (manifest.parent / line.rstrip("\r\n").split("  ", 1)[-1]).is_file()]
        if not kept:
            manifest.unlink()                       # a folder of left-out files only: nothing to list
        elif kept != lines:
            manifest.write_bytes("".join(kept).encode("utf-8"))


class BuildWithCourse(build_py):
    """``build_py`` that also copies the course folders into ``<build_lib>/singlib/``."""

    def run(self):
        super().run()
        if self.editable_mode:                  # an editable install reads the checkout's folders directly
            return
        for source, target in BUNDLED.items():
            if not (HERE / source).is_dir():
                raise SystemExit(f"setup.py: {HERE / source} is missing: build from a checkout or a full sdist")
            destination = Path(self.build_lib) / "singlib" / target
            shutil.rmtree(destination, ignore_errors=True)
            shutil.copytree(HERE / source, destination, ignore=skipped)
            trim_manifests(destination)


setup(cmdclass={"build_py": BuildWithCourse})
