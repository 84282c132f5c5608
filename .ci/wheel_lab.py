"""The course as a pip user meets it: singlib from a wheel, in a fresh venv, opened in JupyterLab in a real browser.

    python .ci/wheel_lab.py [--notebooks 01_the_world 03_map_explorer | --notebooks all] [--keep]

Run it with a Python that has Playwright (the dev extra, e.g. ``.venv/bin/python``). In a temporary folder outside
the checkout it

1. builds singlib as PyPI would deliver it: an sdist from a copy of the checkout's files (git's tracked and
   untracked-but-not-ignored ones), then the wheel from that sdist (``python -m build``);
2. makes a fresh venv and installs torch (``SINGLIB_TORCH``, default ``torch==2.13.0``), then the wheel and
   its ``course`` extra (JupyterLab, ipykernel), as the README's install line does, and checks ``jupyter lab
   --version``; ``PYTHON`` names the Python the venv is made from (default: the one running this script);
3. runs ``singlib course my-course`` from that venv and starts that venv's ``jupyter lab`` in ``my-course`` (on
   127.0.0.1, a free port, a token, no browser, ``SINGLIB_FAST=1``, its own Jupyter, IPython and matplotlib folders,
   no ``PYTHONPATH``);
4. in headless Chromium (Debian's; Playwright's own browser download does not work everywhere: ``SINGLIB_CHROMIUM``
   may name another binary), opens each notebook from the file browser, clears its stored outputs
   (*Edit > Clear Outputs of All Cells*), runs it (*Run > Run All Cells*) and waits until every code cell has run or
   one has failed; then it checks that no cell shows an error, a warning or other stderr (a tqdm text bar is only
   counted), that every image output is drawn (at least one per notebook), that notebook 03's widgets are drawn
   (sliders), in the notebook's kernel that singlib, its results and its course come from the venv's
   site-packages and not from a checkout, that the markdown's relative links lead to files in the course folder,
   and that *File > Save Notebook* writes the run into the learner's folder.

It prints one line per notebook (cells run, seconds, problems found), stops the server by its process group in a
``finally``, removes the temporary folder (unless ``--keep``) and exits with 1 when anything failed (2 without
Chromium or Playwright).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

try:
    from playwright.sync_api import Error as PlaywrightError   # the dev extra's; its TimeoutError is one
    from playwright.sync_api import sync_playwright
except ImportError:
    sync_playwright = None

ROOT = Path(__file__).resolve().parents[1]
# This script runs from the checkout (python .ci/wheel_lab.py), not from the tests folder, and the venv it makes
# holds only the wheel: put the checkout's tests/ on the path by hand for the server, browser and page helpers it
# shares with tests/test_browser.py (lab_harness needs only the standard library).
sys.path.insert(0, str(ROOT / "tests"))
from lab_harness import (CHROMIUM_ARGS, CHROMIUM_HINT, CLEARED_JS, NOTEBOOK_READY_JS, find_chromium,  # noqa: E402
                         free_port, kernel_print, lab_command, private_folders, start_server, stop_server, tail,
                         wait_until_up)

DEFAULT_NOTEBOOKS = ("01_the_world", "03_map_explorer")      # the fast ones (their header tables: 15 s and 5 s)
WIDGET_NOTEBOOKS = {"03_map_explorer"}                      # these must draw ipywidgets sliders
SERVER_START_S = 180        # generous: the machine this runs on may be busy
OPEN_S = 180                # a notebook opened and its kernel idle
RUN_ALL_S = 900             # every cell of one notebook in fast mode
STEP_S = 60                 # one UI step (a menu, a dialog, a kernel request)


class LabFailure(Exception):
    """A step of the check failed: the message says which, in one line (plus a log tail where there is one)."""


def log(message: str):
    print(f"[wheel-lab] {message}", flush=True)


def run(command: list[str], what: str, **kwargs) -> str:
    """Run a command; raise LabFailure naming ``what`` with the end of its output when it fails."""
    started = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, **kwargs)
    if done.returncode != 0:
        raise LabFailure(f"{what} failed (exit {done.returncode}):\n{(done.stdout + done.stderr)[-3000:]}")
    log(f"{what}: {time.monotonic() - started:.0f} s")
    return done.stdout


def chromium() -> str:
    found = find_chromium()
    if found is None:
        raise LabFailure(f"no Chromium: {CHROMIUM_HINT}")
    return found


# --- 1. the wheel, built as PyPI would: sdist first, then the wheel from the sdist ---------------------------------

def build_wheel(work: Path) -> Path:
    """Build sdist and wheel from a copy of the checkout's files (so no build folder lands in the checkout)."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, check=True).stdout.decode("utf-8").split("\0")
    source = work / "source"
    for name in filter(None, listed):
        path = ROOT / name
        if path.is_file():                      # a tracked file deleted in the working tree is left out
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, source / name)
    run([sys.executable, "-m", "build", "--outdir", str(work / "dist"), str(source)], "build (sdist, then wheel)")
    wheels = list((work / "dist").glob("singlib-*.whl"))
    if len(wheels) != 1:
        raise LabFailure(f"the build made {len(wheels)} wheels in {work / 'dist'}, expected one")
    log(f"wheel: {wheels[0].name}, {wheels[0].stat().st_size / 1e6:.1f} MB")
    return wheels[0]


# --- 2. a fresh venv with torch, the wheel and JupyterLab --------------------------------------------------------

def make_venv(work: Path, wheel: Path) -> Path:
    venv = work / "venv"
    python = os.environ.get("PYTHON") or sys.executable
    run([python, "-m", "venv", str(venv)], f"venv from {python}")
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--progress-bar", "off", "-q"]
    torch = os.environ.get("SINGLIB_TORCH", "torch==2.13.0")
    run([*pip, torch], f"pip install {torch}", env=clean_environment(venv))
    run([*pip, f"{wheel}[course]"], "pip install the wheel with its course extra", env=clean_environment(venv))
    run([str(venv / "bin" / "jupyter"), "lab", "--version"], "jupyter lab --version", env=clean_environment(venv))
    return venv


def clean_environment(venv: Path, extra: dict[str, str] | None = None) -> dict[str, str]:
    """os.environ without anything that could lead Python or Jupyter to a checkout, with the venv first on PATH."""
    environment = {key: value for key, value in os.environ.items()
                   if key not in {"PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV", "JUPYTER_PATH",
                                  "JUPYTER_CONFIG_PATH", "SINGLIB_FAST"}}
    environment["PATH"] = f"{venv / 'bin'}{os.pathsep}{environment.get('PATH', '')}"
    environment["VIRTUAL_ENV"] = str(venv)
    environment.update(extra or {})
    return environment


# --- 3. the course folder and JupyterLab in it -------------------------------------------------------------------

def start_lab(work: Path, venv: Path, course: Path, token: str) -> tuple[subprocess.Popen, str, Path]:
    environment = clean_environment(venv, {**private_folders(work / "dirs"), "SINGLIB_FAST": "1",
                                           "OMP_NUM_THREADS": "1"})
    port = free_port()
    server_log = work / "jupyterlab.log"
    process = start_server(lab_command([str(venv / "bin" / "jupyter"), "lab"], port, token), course, environment,
                           server_log)
    url = f"http://127.0.0.1:{port}/"
    wait_until_up(process, url, server_log, SERVER_START_S, token=token, failure=LabFailure)
    log(f"JupyterLab {url} (pid {process.pid}) serving {course}")
    return process, url, server_log


# --- 4. the notebooks in the browser -----------------------------------------------------------------------------

FINISHED_JS = """() => {  // the kernel is idle and every code cell has run, or one stopped the run with an error
  const panel = window.jupyterapp.shell.currentWidget;
  const session = panel.sessionContext.session;
  if (!session || !session.kernel || session.kernel.status === 'dead') return 'the notebook lost its kernel';
  if (session.kernel.status !== 'idle') return false;
  const code = panel.content.widgets.filter(c => c.model.type === 'code');
  if (code.every(c => c.model.executionCount !== null)) return true;
  return code.some(c => c.model.outputs.toJSON().some(o => o.output_type === 'error'));
}"""
CELLS_RUN_JS = """() => { const code = window.jupyterapp.shell.currentWidget.content.widgets
  .filter(c => c.model.type === 'code');
  return [code.filter(c => c.model.executionCount !== null).length, code.length]; }"""
PROBLEMS_JS = """() => {  // [problems, progress bars]: what a learner sees as an error, cell by cell, model and page
  const alarming = /Traceback|\\b[A-Z]\\w*(Error|Warning)\\b/;
  const progress = /\\d+%\\|/;                 // tqdm's text bar (plain tqdm writes to stderr)
  const problems = [];
  let bars = 0;
  window.jupyterapp.shell.currentWidget.content.widgets.forEach((cell, i) => {
    if (cell.model.type !== 'code') return;
    const found = [];
    for (const output of cell.model.outputs.toJSON()) {
      if (output.output_type === 'error') found.push(`cell ${i}: ${output.ename}: ${output.evalue}`);
      if (output.output_type === 'stream' && output.name === 'stderr') {
        const text = [].concat(output.text).join('');
        if (alarming.test(text) || !progress.test(text)) found.push(`cell ${i} stderr: ${text.slice(0, 300)}`);
        else bars += 1;
      }
    }
    if (!found.length)                        // what the page shows, in case the model hides it
      cell.node.querySelectorAll('.jp-OutputArea-output .jp-RenderedText').forEach(n => {
        if (alarming.test(n.textContent)) found.push(`cell ${i} shows: ${n.textContent.trim().slice(0, 300)}`);
      });
    cell.node.querySelectorAll('.jp-OutputArea-output').forEach(n => {
      if (/Error displaying widget|Error rendering|Failed to load model class/.test(n.textContent))
        found.push(`cell ${i} widget: ${n.textContent.trim().slice(0, 300)}`);
    });
    problems.push(...found);
  });
  return [problems, bars];
}"""
IMAGES_JS = """() => {  // [drawn, not drawn]: images in the outputs that have loaded with a size
  const images = [...window.jupyterapp.shell.currentWidget.node.querySelectorAll('.jp-OutputArea-output img')];
  const drawn = images.filter(img => img.complete && img.naturalWidth > 0 && img.getBoundingClientRect().width > 0);
  return [drawn.length, images.length - drawn.length];
}"""
WIDGETS_JS = """() => {  // visible sliders of ipywidgets in the outputs
  const sliders = [...window.jupyterapp.shell.currentWidget.node
    .querySelectorAll('.jp-OutputArea-output .jupyter-widgets.widget-slider')];
  return sliders.filter(s => s.getBoundingClientRect().width > 0).length;
}"""
WHERE_CODE = """import json, os, sys, singlib, singlib.files as f
print(json.dumps({"singlib": singlib.__file__, "results": str(f.results_root()), "course": str(f.course_root()),
                  "prefix": sys.prefix, "cwd": os.getcwd(), "fast": os.environ.get("SINGLIB_FAST")}))"""


def menu(page, top: str, item: str):
    """Click a menu of JupyterLab's menu bar, then one of its items (exact labels)."""
    page.locator(".lm-MenuBar-item", has=page.locator(".lm-MenuBar-itemLabel",
                                                      has_text=re.compile(f"^{re.escape(top)}$"))).click()
    page.locator(".lm-Menu-item", has=page.locator(".lm-Menu-itemLabel",
                                                   has_text=re.compile(f"^{re.escape(item)}$"))).click()


def where_singlib_came_from(page, venv: Path, course: Path) -> list[str]:
    """Ask the notebook's kernel where singlib, its results and its course are; the problems found."""
    printed = kernel_print(page, WHERE_CODE, STEP_S)
    if printed.startswith("ERROR"):
        return [f"kernel: {printed}"]
    try:
        where = json.loads(printed)
    except ValueError:
        return [f"kernel: expected one JSON line about singlib, got {printed[:300]!r}"]
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c",
                                "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip()).resolve()
    problems = []
    for key in ("singlib", "results", "course"):
        path = Path(where[key]).resolve()
        if not path.is_relative_to(site / "singlib"):
            problems.append(f"the kernel's {key} is {path}, not in the venv's {site}")
        if path.is_relative_to(ROOT):
            problems.append(f"the kernel's {key} is in the checkout: {path}")
    if Path(where["prefix"]).resolve() != venv.resolve():
        problems.append(f"the kernel runs in {where['prefix']}, not in the venv {venv}")
    if Path(where["cwd"]).resolve() != course.resolve():
        problems.append(f"the kernel's working folder is {where['cwd']}, not the course folder {course}")
    if where["fast"] != "1":
        problems.append(f"the kernel has SINGLIB_FAST={where['fast']!r}, not '1'")
    return problems


LINK = re.compile(r"""\]\(\s*<?([^)\s>]+)|(?:href|src)=["']([^"']+)["']""")   # markdown and HTML link targets


def broken_links(notebook: Path, course: Path) -> list[str]:
    """Links in the notebook's markdown to files that are not in the course folder (JupyterLab's root there)."""
    problems = []
    cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
    for index, cell in enumerate(cells):
        if cell["cell_type"] != "markdown":
            continue
        for match in LINK.finditer("".join(cell["source"])):
            target = (match.group(1) or match.group(2)).split("#")[0]
            if not target or re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):   # an anchor, http:, ...
                continue
            resolved = (notebook.parent / target).resolve()
            if not resolved.is_relative_to(course.resolve()):
                problems.append(f"cell {index}: the link {target} leads outside the course folder")
            elif not resolved.exists():
                problems.append(f"cell {index}: the link {target} leads to nothing")
    return problems


def save_and_close(page, notebook: Path) -> list[str]:
    """File > Save Notebook (the run's outputs go into the learner's folder), then File > Close Tab."""
    menu(page, "File", "Save Notebook")
    page.wait_for_function("() => !window.jupyterapp.shell.currentWidget.context.model.dirty",
                           timeout=STEP_S * 1000)
    saved = json.loads(notebook.read_text(encoding="utf-8"))
    unsaved = [i for i, cell in enumerate(saved["cells"])
               if cell["cell_type"] == "code" and cell.get("execution_count") is None]
    menu(page, "File", "Close Tab")
    return [f"{notebook.name} on disk: code cells {unsaved} have no execution count after saving"] if unsaved else []


def run_notebook(page, name: str, venv: Path, course: Path) -> tuple[str, bool]:
    """Open, clear and run one notebook through the UI; its summary line and whether it passed."""
    path = f"{name}.ipynb"
    page.locator(".jp-DirListing-item", has_text=path).first.dblclick()
    page.wait_for_function(NOTEBOOK_READY_JS, arg=path, timeout=OPEN_S * 1000)
    menu(page, "Edit", "Clear Outputs of All Cells")
    page.wait_for_function(CLEARED_JS, timeout=STEP_S * 1000)
    started = time.monotonic()
    menu(page, "Run", "Run All Cells")
    finished = page.wait_for_function(FINISHED_JS, timeout=RUN_ALL_S * 1000, polling=500).json_value()
    seconds = time.monotonic() - started
    if finished is not True:
        return f"{name}: FAILED after {seconds:.0f} s: {finished}", False
    # images: give the browser a moment to decode the last ones (any still undrawn are counted just below)
    with contextlib.suppress(PlaywrightError):
        page.wait_for_function(f"() => ({IMAGES_JS})()[1] === 0", timeout=STEP_S * 1000)
    ran, code_cells = page.evaluate(CELLS_RUN_JS)
    problems, progress_bars = page.evaluate(PROBLEMS_JS)
    if ran < code_cells:
        problems.append(f"only {ran} of {code_cells} code cells ran")
    drawn, undrawn = page.evaluate(IMAGES_JS)
    if drawn == 0:
        problems.append("no image output drawn")
    if undrawn:
        problems.append(f"{undrawn} image outputs not drawn")
    sliders = page.evaluate(WIDGETS_JS)
    if name in WIDGET_NOTEBOOKS and sliders == 0:
        problems.append("no widget slider drawn (is the ipywidgets JupyterLab extension missing?)")
    problems += where_singlib_came_from(page, venv, course)
    problems += broken_links(course / path, course)
    page.screenshot(path=str(course.parent / f"{name}.png"))         # kept with --keep
    if sliders:
        page.locator(".jp-OutputArea-output .jupyter-widgets").first.screenshot(
            path=str(course.parent / f"{name}-widgets.png"))
    problems += save_and_close(page, course / path)
    line = (f"{name}: {ran}/{code_cells} code cells run in {seconds:.0f} s, {drawn} images and {sliders} sliders "
            f"drawn, {progress_bars} text progress bars on stderr, {len(problems)} problems")
    line += "".join(f"\n    - {problem}" for problem in problems)
    return line, not problems


def shut_down_kernel(url: str, token: str, path: str):
    """Through the server's REST API: end the notebook's session, so the next notebook has the CPUs to itself."""
    headers = {"Authorization": f"token {token}"}
    with urllib.request.urlopen(urllib.request.Request(f"{url}api/sessions", headers=headers), timeout=30) as r:
        sessions = json.load(r)
    for session in (s for s in sessions if s["path"] == path):
        request = urllib.request.Request(f"{url}api/sessions/{session['id']}", method="DELETE", headers=headers)
        urllib.request.urlopen(request, timeout=60).close()


def check_in_browser(url: str, token: str, names: list[str], venv: Path, course: Path, report):
    """Run each notebook in headless Chromium; ``report(line, passed)`` is called once per notebook (or failure)."""
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium(), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 1100})
            page.goto(f"{url}lab?reset&token={token}")      # reset: no tabs restored from an earlier session
            try:
                page.locator(".jp-DirListing-item").first.wait_for(timeout=OPEN_S * 1000)
            except PlaywrightError as error:
                page.screenshot(path=str(course.parent / "lab-failed.png"))
                raise LabFailure(f"JupyterLab's file browser did not show within {OPEN_S} s: "
                                 f"{str(error).splitlines()[0]}") from None
            for name in names:
                try:
                    report(*run_notebook(page, name, venv, course))
                except PlaywrightError as error:        # a timeout or a missing element: report, go on
                    report(f"{name}: FAILED: {type(error).__name__}: {str(error).splitlines()[0]}", False)
                    page.screenshot(path=str(course.parent / f"{name}-failed.png"))
                try:
                    shut_down_kernel(url, token, f"{name}.ipynb")
                except OSError as error:
                    report(f"{name}: its kernel could not be shut down: {error}", False)
        finally:
            browser.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--notebooks", nargs="+", default=list(DEFAULT_NOTEBOOKS), metavar="NAME",
                        help="notebook names without .ipynb, or 'all' (default: %(default)s)")
    parser.add_argument("--keep", action="store_true", help="keep the temporary folder (printed) for a look")
    args = parser.parse_args(argv)
    try:
        chromium()                              # before minutes of building: is there a browser at all?
    except LabFailure as failure:
        print(f"wheel_lab: {failure}", file=sys.stderr)
        return 2
    if sync_playwright is None:
        print("wheel_lab: run this with a Python that has playwright (pip install -e '.[dev]')", file=sys.stderr)
        return 2

    started = time.monotonic()
    work = Path(tempfile.mkdtemp(prefix="singlib-wheel-lab-")).resolve()
    if work.is_relative_to(ROOT):
        raise SystemExit(f"wheel_lab: the temporary folder {work} is inside the checkout: set TMPDIR elsewhere")
    server, server_log, results = None, None, []

    def report(line: str, passed: bool):
        print(line, flush=True)
        results.append(passed)

    try:
        wheel = build_wheel(work)
        venv = make_venv(work, wheel)
        course = work / "my-course"
        print(run([str(venv / "bin" / "singlib"), "course", str(course)], "singlib course my-course",
                  cwd=work, env=clean_environment(venv)).strip())
        if args.notebooks == ["all"]:
            args.notebooks = sorted(path.stem for path in course.glob("*.ipynb"))
        missing = [name for name in args.notebooks if not (course / f"{name}.ipynb").is_file()]
        if missing:
            raise LabFailure(f"not in the course folder: {', '.join(missing)}")
        token = secrets.token_hex(16)
        server, url, server_log = start_lab(work, venv, course, token)
        check_in_browser(url, token, args.notebooks, venv, course, report)
    except LabFailure as failure:
        report(f"FAILED: {failure}", False)
    finally:
        if server is not None:
            stop_server(server)
        if server_log is not None and not all(results):
            print(f"--- end of the JupyterLab log ---\n{tail(server_log)}")
        if args.keep:
            print(f"kept: {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    passed = bool(results) and all(results)
    print(f"wheel_lab: {'passed' if passed else 'FAILED'} in {time.monotonic() - started:.0f} s")
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
