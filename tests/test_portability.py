"""The course runs where students are: a Windows clone, an installed wheel, the sdist, Python 3.10, Colab.

What cannot run here (Windows, macOS, Colab itself) is simulated as far as Linux allows: a clone made with Git for
Windows' default ``core.autocrlf=true``, a wheel installed into a folder of its own outside the checkout, and the
torch-free part of the suite on the lowest and highest declared Python (``.ci/other_pythons.sh``, run by CI).
"""

import os
import shutil
import shlex
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import nbformat
import pytest

import singlib.course
from singlib.course import (PACKAGE_FOLDER, RECORD_NAME, CourseRecordError, EditedNotebookError, install_course,
                            shipped_files)
from singlib.files import (MANIFEST_NAME, atomic_write_json, course_root, digested_files, read_manifest, results_root,
                           verify_digest)

REPOSITORY = Path(__file__).resolve().parents[1]
IN_A_GIT_CHECKOUT = (REPOSITORY / ".git").exists() and shutil.which("git") is not None


def git_tracked(*folders: str) -> list[str]:
    listed = subprocess.run(["git", "ls-files", *folders], cwd=REPOSITORY, capture_output=True, text=True,
                            check=True)
    return [line for line in listed.stdout.splitlines() if line]


@pytest.mark.skipif(not IN_A_GIT_CHECKOUT, reason="needs a git checkout and git (an sdist has no history)")
def test_a_clone_with_windows_line_endings_keeps_every_digest(tmp_path):
    """Git for Windows converts LF to CRLF on checkout by default; .gitattributes keeps artefacts byte-exact and
    the sealed folders' SHA256SUMS in LF."""
    clone = tmp_path / "clone"
    subprocess.run(["git", "-c", "core.autocrlf=true", "clone", "-q", "--no-hardlinks", str(REPOSITORY),
                    str(clone)], check=True)
    manifests = sorted(clone.rglob(MANIFEST_NAME))
    assert len(manifests) >= 100 and all(b"\r" not in m.read_bytes() for m in manifests)
    committed = digested_files(clone / "results") + digested_files(clone / "singlib" / "models")
    assert len(committed) >= 700
    for path in committed:                            # raises ValueError naming the file on the first mismatch
        verify_digest(path, "committed artefact")
    # ... and the text files really were subject to conversion (this is not a vacuous pass):
    converted = subprocess.run(["git", "-c", "core.autocrlf=true", "ls-files", "--eol", "README.md"], cwd=clone,
                               capture_output=True, text=True, check=True).stdout
    assert "attr/text=auto eol=lf" in converted, converted


def test_text_files_are_opened_with_an_encoding():
    """Windows' locale encoding (CP1252) cannot write the '−' singlib prints: every text open names UTF-8.
    (ruff's PLW1514 enforces it; this checks that the rule is switched on.)"""
    tomllib = pytest.importorskip("tomllib")
    lint = tomllib.loads((REPOSITORY / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["ruff"]["lint"]
    assert "PLW1514" in lint.get("select", []) + lint.get("extend-select", [])


# --- the course from an installed package -----------------------------------------------------------------------

def test_the_course_copy_keeps_what_the_learner_edited(tmp_path):
    course = tmp_path / "course"
    first = install_course(course)
    assert sorted(first.copied) == shipped_files() and not first.unchanged
    assert (course / RECORD_NAME).is_file() and any(name.startswith("solutions/") for name in first.copied)
    assert install_course(course).copied == []                     # a second call finds everything up to date

    edited = course / "01_the_world.ipynb"
    edited.write_text(edited.read_text(encoding="utf-8") + " ", encoding="utf-8")
    with pytest.raises(EditedNotebookError, match=r"01_the_world\.ipynb.*--force"):
        install_course(course)
    assert edited.read_text(encoding="utf-8").endswith(" ")      # refused before anything was touched

    forced = install_course(course, force=True)
    assert forced.copied == ["01_the_world.ipynb"] and forced.kept_aside == ["01_the_world.edited.ipynb"]
    assert (course / "01_the_world.edited.ipynb").read_text(encoding="utf-8").endswith(" ")
    assert (course / "01_the_world.ipynb").read_bytes() == (course_root() / "01_the_world.ipynb").read_bytes()


def test_the_course_command_prints_a_command_the_shell_can_run(tmp_path):
    """A folder with a space and a non-ASCII letter is quoted in the printed `jupyter lab` line."""
    run = subprocess.run([sys.executable, "-m", "singlib.cli", "course", "my course ü"], capture_output=True,
                         text=True, encoding="utf-8", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    line = next(line for line in run.stdout.splitlines() if "jupyter lab" in line)
    assert shlex.split(line.split("open it with: ")[1]) == ["jupyter", "lab", "my course ü"]


def test_the_course_command_refuses_in_one_line(tmp_path):
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("x", encoding="utf-8")
    run = subprocess.run([sys.executable, "-m", "singlib.cli", "course", str(not_a_folder)], capture_output=True,
                         text=True)
    assert run.returncode == 2 and "not a folder" in run.stderr and "Traceback" not in run.stderr


@pytest.mark.parametrize("record", [{"files": ["01_the_world.ipynb"], "format": 1},
                                    {"files": {"01_the_world.ipynb": 5}, "format": 1},
                                    {"files": {"01_the_world.ipynb": "abc"}, "format": 1},
                                    {"format": 1}, {"files": {}}, ["not", "a", "record"]])
def test_a_damaged_course_record_is_one_line_saying_what_to_do(tmp_path, record):
    """Hand-edited and re-trusted (its digest rewritten): before, a KeyError or AttributeError traceback."""
    course = tmp_path / "course"
    install_course(course)
    atomic_write_json(course / RECORD_NAME, record, digest=True)
    with pytest.raises(CourseRecordError, match=rf"damaged course record .*delete .*{RECORD_NAME}"):
        install_course(course)
    run = subprocess.run([sys.executable, "-m", "singlib.cli", "course", str(course)], capture_output=True, text=True)
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr, \
        run.stderr


def test_an_up_to_date_course_folder_is_only_read_and_stale_temp_files_go(tmp_path, monkeypatch):
    course = tmp_path / "course"
    install_course(course)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = course / f".01_the_world.ipynb.{int(dead.stdout)}-k1ll3d.tmp"      # a copy killed mid-write
    stale.write_bytes(b"half a notebook")
    install_course(course)
    assert not stale.exists()
    before = {p: (p.stat().st_mtime_ns, p.stat().st_ino) for p in course.rglob("*")}

    def no_write(*args, **kwargs):
        raise AssertionError("an up-to-date course folder was written to")

    monkeypatch.setattr(singlib.course, "atomic_write_bytes", no_write)
    monkeypatch.setattr(singlib.course, "atomic_write_json", no_write)
    again = install_course(course)
    assert again.copied == [] and len(again.unchanged) == len(shipped_files())
    assert {p: (p.stat().st_mtime_ns, p.stat().st_ino) for p in course.rglob("*")} == before


def test_the_course_is_refused_inside_the_installed_package():
    inside = PACKAGE_FOLDER / "my_course"
    with pytest.raises(ValueError, match="inside the installed singlib package"):
        install_course(inside)
    assert not inside.exists()


def copy_of_the_checkout(target: Path) -> Path:
    """The checkout's files copied into ``target``, so that a build's own folders (build/, *.egg-info) never touch the
    checkout: git's tracked and untracked-but-not-ignored files in a git checkout (what a fresh clone holds, as
    .ci/wheel_lab.py copies; not a venv or a cache that .gitignore names), else every file but the build litter."""
    if not IN_A_GIT_CHECKOUT:
        shutil.copytree(REPOSITORY, target, ignore=shutil.ignore_patterns(
            ".git", ".venv*", "build", "dist", "out", "runs", "*.egg-info", "__pycache__", ".ipynb_checkpoints"))
        return target
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPOSITORY,
                            capture_output=True, check=True).stdout.decode("utf-8").split("\0")
    for name in filter(None, listed):
        if (REPOSITORY / name).is_file():          # a tracked file deleted in the working tree is left out
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPOSITORY / name, target / name)
    return target


@pytest.fixture(scope="module")
def built_distributions(tmp_path_factory):
    """singlib's sdist and wheel, both built from one copy of the checkout, once for the module's tests:
    ``(sdist or None, wheel)``. With the ``build`` package, one ``python -m build --sdist --wheel`` (which builds each
    from the source folder, the wheel not from the sdist); without it the wheel alone, by pip, and no sdist."""
    work = tmp_path_factory.mktemp("dist")
    source = copy_of_the_checkout(work / "source")
    dist = work / "dist"
    try:
        import build  # noqa: F401  (only whether it is there)
    except ImportError:
        subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", str(source),
                        "-w", str(dist)], check=True, capture_output=True)
        return None, next(dist.glob("singlib-*.whl"))
    subprocess.run([sys.executable, "-m", "build", "--sdist", "--wheel", "--no-isolation", "-o", str(dist),
                    str(source)], check=True, capture_output=True)
    return next(dist.glob("singlib-*.tar.gz")), next(dist.glob("singlib-*.whl"))


@pytest.fixture(scope="module")
def installed_wheel(built_distributions, tmp_path_factory):
    """singlib built as a wheel (as `pip install` would) and unpacked into a folder outside the checkout."""
    wheel = built_distributions[1]
    site = tmp_path_factory.mktemp("wheel") / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                   check=True, capture_output=True)
    return wheel, site


def test_the_wheel_carries_the_course_the_results_and_the_licence(installed_wheel):
    wheel, site = installed_wheel
    bundled = site / "singlib" / "bundled"
    assert sorted(p.name for p in (bundled / "notebooks").glob("*.ipynb")) == \
        sorted(p.name for p in course_root().glob("*.ipynb"))
    for name in ("paper/evaluations/es.json", "paper/timings.json", "cpu-budget/evaluations", "ablations",
                 "shift/results.json", "beyond/results.json"):
        assert (bundled / "results" / name).exists(), name
    assert not (bundled / "results" / "shift" / "evaluations").exists()    # the study's cells stay in the checkout
    assert (bundled / "results" / "twin" / "evaluations" / "es.json").exists()             # notebook 12 reads it
    assert not (bundled / "results" / "twin" / "evaluations" / "2d").exists()             # the script's alone
    assert not list((bundled / "results").rglob("*.pt")), "the reported actors stay in the checkout"
    for manifest in [*(bundled / "results").rglob(MANIFEST_NAME), site / "singlib" / "models" / MANIFEST_NAME]:
        listed = {p.name for p in manifest.parent.iterdir() if p.is_file() and p.name != MANIFEST_NAME}
        assert set(read_manifest(manifest.parent)) == listed, manifest     # the bundled files, no left-out actor
    assert not list(site.rglob("*.sha256")), "sealed folders: one SHA256SUMS each, no sidecars"
    verify_digest(bundled / "results" / "paper" / "agents" / "rl_seed3" / "report.json", "bundled record")
    assert list(site.glob("singlib-*.dist-info/licenses/LICENSE"))
    megabytes = wheel.stat().st_size / 1e6
    print(f"wheel: {megabytes:.1f} MB")
    # The models (~13 MB, float16) + the course and the results (~7.5 MB zipped: every seed's episode records, which
    # notebooks 08-13 read); a wheel far above that carries something it should not (an actor, a run's files).
    assert megabytes < 25


def test_the_wheel_declares_the_course_extra_the_readme_installs(installed_wheel):
    """`pip install "singlib[course]"` brings JupyterLab and ipykernel, what `jupyter lab my-course` needs; the
    README's install line, `singlib course`'s hint and .ci/wheel_lab.py (a fresh venv that installs the wheel alone,
    then opens the course in JupyterLab) use that extra."""
    _, site = installed_wheel
    metadata = next(site.glob("singlib-*.dist-info")).joinpath("METADATA").read_text(encoding="utf-8")
    assert "Provides-Extra: course" in metadata
    course_needs = {line.split(";")[0].split(":", 1)[1].strip().split(">")[0]
                    for line in metadata.splitlines()
                    if line.startswith("Requires-Dist:") and 'extra == "course"' in line}
    assert course_needs == {"jupyterlab", "ipykernel"}
    readme = (REPOSITORY / "README.md").read_text(encoding="utf-8")
    assert 'pip install "singlib[course] @ git+' in readme
    assert '[course]"], "pip install the wheel with its course extra"' in \
        (REPOSITORY / ".ci" / "wheel_lab.py").read_text(encoding="utf-8")


def test_the_course_command_says_how_to_get_jupyterlab_when_it_is_missing(tmp_path, capsys, monkeypatch):
    import importlib.util

    from singlib.cli import main

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "jupyterlab" else real_find_spec(name, *a))
    assert main(["course", str(tmp_path / "c")]) == 0
    assert 'JupyterLab is not installed in this environment: pip install "singlib[course]"' in capsys.readouterr().out
    monkeypatch.setattr(importlib.util, "find_spec", real_find_spec)
    assert main(["course", str(tmp_path / "c")]) == 0
    assert "not installed" not in capsys.readouterr().out


def test_notebook_08_runs_from_a_course_folder_of_an_installed_wheel(installed_wheel, tmp_path):
    """A pip user: no checkout anywhere on the path; `singlib course DIR`, then the notebook runs from DIR."""
    nbclient = pytest.importorskip("nbclient")
    _, site = installed_wheel
    environment = {**os.environ, "PYTHONPATH": str(site), "SINGLIB_FAST": "1"}
    where = subprocess.run([sys.executable, "-c", "import singlib.files as f; print(f.results_root())"],
                           env=environment, cwd=tmp_path, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where).is_relative_to(site), where             # the wheel's results, not the checkout's
    subprocess.run([sys.executable, "-m", "singlib.cli", "course", "my-course"], env=environment, cwd=tmp_path,
                   check=True, capture_output=True)
    notebook_path = tmp_path / "my-course" / "08_results.ipynb"
    notebook = nbformat.read(notebook_path, as_version=4)
    notebook.cells.insert(0, nbformat.v4.new_code_cell("import singlib\nprint('singlib from', singlib.__file__)"))
    old = dict(os.environ)
    os.environ.update(PYTHONPATH=str(site), SINGLIB_FAST="1")    # the kernel inherits this process's environment
    try:
        nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3",
                                resources={"metadata": {"path": str(notebook_path.parent)}}).execute()
    finally:
        os.environ.clear()
        os.environ.update(old)
    printed = "".join(o.get("text", "") for o in notebook.cells[0].outputs)
    assert str(site) in printed, printed


def test_the_sdist_holds_what_its_tests_and_the_wheel_need(built_distributions):
    pytest.importorskip("build")
    if not IN_A_GIT_CHECKOUT:
        pytest.skip("needs the git checkout to list the files the sdist must hold")
    sdist = built_distributions[0]
    with tarfile.open(sdist) as archive:
        members = {name.split("/", 1)[1] for name in archive.getnames() if "/" in name}
    needed = git_tracked("tests", "notebooks", "results", "LICENSE", "setup.py", "pyproject.toml")
    missing = [name for name in needed if name not in members]
    assert not missing, missing[:10]


def test_the_world_and_the_explorer_do_not_import_torch():
    """What .ci/other_pythons.sh runs without torch really needs no torch."""
    code = ("import sys, gymnasium as gym, singlib, singlib.heuristics, singlib.widgets\n"
            "env = gym.make('singlib/Singulation-v0'); env.reset(seed=1); env.step([0.25, 0.0])\n"
            "print('torch' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=tempfile.gettempdir())
    assert run.stdout.strip() == "False"


def test_requires_python_is_the_lowest_python_ci_tests():
    tomllib = pytest.importorskip("tomllib")
    declared = tomllib.loads((REPOSITORY / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    script = (REPOSITORY / ".ci" / "other_pythons.sh").read_text(encoding="utf-8")
    assert declared["requires-python"] == ">=3.10" and '"3.10:' in script
    assert (REPOSITORY / ".ci" / "run").read_text(encoding="utf-8").count("other_pythons.sh") == 1
    torch_bound = next(dep for dep in declared["dependencies"] if dep.startswith("torch"))
    assert "<" not in torch_bound, "a preinstalled newer torch (Colab) would be downgraded"
    widgets = next(dep for dep in declared["dependencies"] if dep.startswith("ipywidgets"))
    assert widgets.split("#")[0].strip() == "ipywidgets>=7.7"


def test_results_and_course_are_found_in_the_checkout():
    assert (results_root() / "paper" / "evaluations").is_dir()
    assert (course_root() / "solutions").is_dir()


# --- Colab -------------------------------------------------------------------------------------------------------

def test_every_notebook_starts_with_the_colab_set_up_cell():
    from singlib.course import SETUP_CELL, SETUP_CELL_TAG

    for path in sorted(course_root().glob("*.ipynb")):
        cells = nbformat.read(path, as_version=4).cells
        first_code = next(cell for cell in cells if cell.cell_type == "code")
        assert SETUP_CELL_TAG in first_code.metadata.get("tags", []), path.name
        assert first_code.source == SETUP_CELL, f"{path.name}: run python .ci/colab_cells.py {path}"
        assert all(cell.cell_type == "markdown" for cell in cells[:cells.index(first_code)]), path.name


@pytest.mark.parametrize("on_colab, installed, expected_installs", [
    (True, False, 1), (True, True, 0), (False, False, 0)])
def test_the_set_up_cell_installs_only_on_colab_and_only_once(monkeypatch, on_colab, installed, expected_installs):
    """The cell as IPython runs it (its %pip turned into a magic call), with Colab simulated by its variable."""
    import importlib.util

    from IPython.core.inputtransformer2 import TransformerManager

    from singlib.course import REPOSITORY_URL, SETUP_CELL

    python = TransformerManager().transform_cell(SETUP_CELL)
    calls = []

    class FakeShell:
        def run_line_magic(self, name, line):
            calls.append((name, line))
            nonlocal installed
            installed = True                                  # the install worked

    monkeypatch.delitem(sys.modules, "google.colab", raising=False)
    if on_colab:
        monkeypatch.setenv("COLAB_RELEASE_TAG", "release-colab-simulated")
    else:
        monkeypatch.delenv("COLAB_RELEASE_TAG", raising=False)
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: (real_find_spec(name, *a) if installed or name != "singlib" else None))
    exec(python, {"get_ipython": FakeShell})
    assert len(calls) == expected_installs
    if calls:
        assert calls[0][0] == "pip" and f"singlib @ git+{REPOSITORY_URL}" in calls[0][1]


def test_a_failed_install_on_colab_stops_the_set_up_cell_with_one_line(monkeypatch):
    """pip fails (no network, a bad address): the cell raises one line naming the address and what to do, instead
    of succeeding and leaving the learner a ModuleNotFoundError in the next cell."""
    import importlib.util

    from IPython.core.inputtransformer2 import TransformerManager

    from singlib.course import REPOSITORY_URL, SETUP_CELL

    class FailingPip:
        def run_line_magic(self, name, line):
            pass                                              # pip printed its error; nothing was installed

    monkeypatch.setenv("COLAB_RELEASE_TAG", "release-colab-simulated")
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "singlib" else
                        real_find_spec(name, *a))
    with pytest.raises(RuntimeError) as failed:
        exec(TransformerManager().transform_cell(SETUP_CELL), {"get_ipython": FailingPip})
    message = str(failed.value)
    assert REPOSITORY_URL in message and "%pip install singlib-*.whl" in message and "\n" not in message


def test_one_repository_address():
    tomllib = pytest.importorskip("tomllib")
    from singlib.course import REPOSITORY_URL, colab_url

    urls = tomllib.loads((REPOSITORY / "pyproject.toml").read_text(encoding="utf-8"))["project"]["urls"]
    assert urls["Repository"] == REPOSITORY_URL
    assert colab_url("01_the_world.ipynb").endswith("singlib/singlib/blob/main/notebooks/01_the_world.ipynb")


def test_the_readme_opens_every_notebook_in_colab_from_the_one_address():
    import re

    from singlib.course import colab_url

    readme = (REPOSITORY / "README.md").read_text(encoding="utf-8")
    links = set(re.findall(r"https://colab\.research\.google\.com/\S+?\.ipynb", readme))
    assert links == {colab_url(path.name) for path in course_root().glob("*.ipynb")}
