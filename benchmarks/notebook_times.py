"""How long each notebook takes to run, in normal and in fast mode, and how long a fresh clone's `bash run.sh` takes.

    python benchmarks/notebook_times.py                 # every notebook, both modes -> notebooks/times.json
    python benchmarks/notebook_times.py 04 06           # only these (the others keep their recorded times)
    python benchmarks/notebook_times.py --fresh-clone   # also: clone this checkout, time `bash run.sh`
    python benchmarks/notebook_times.py --tables        # write the recorded times into the notebooks and docs

Each notebook runs as a learner's "Run All" does: a new kernel (its start is counted), every cell in order, from
``notebooks/`` (nbclient, the executor nbval and JupyterLab share), first in normal mode and then in fast mode
(``SINGLIB_FAST=1``). Matplotlib, IPython and Jupyter get temporary folders, so nothing of yours is read or
changed. Run it on an otherwise idle machine: a busy one multiplies every time. The record, ``notebooks/times.json``,
holds the seconds and the machine they were measured on; ``--tables`` rounds them as a learner reads them (5 s
below a minute, 10 s above) into each notebook's opening table and into docs/course.md's table, and
``tests/test_notebook_times.py`` checks that all three agree.

``--fresh-clone`` clones the checkout's HEAD into a temporary folder and times ``bash run.sh`` there: the set-up
(a new virtual environment, PyTorch and singlib's dependencies from pip's cache or the network) and then the quick
reproduction; the README quotes both.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
TIMES_FILE = NOTEBOOKS / "times.json"
COURSE_PAGE = ROOT / "docs" / "course.md"
KERNEL_TIMEOUT_S = 1800
"""The longest a single cell may run before the measurement is called failed."""

HEADER = re.compile(r"(\| \*\*Time\*\* \| running every cell: about )(\d+ s) \((\d+ s) in fast mode\)")
"""The time row of a notebook's opening table: normal, then fast."""


def stated(seconds: float) -> str:
    """A measured time as the course states it: to 5 s below a minute, to 10 s above, never under 5 s."""
    step = 5 if seconds < 60 else 10
    return f"{max(5, step * round(seconds / step))} s"


def notebook_names() -> list[str]:
    """The course's notebooks, by name without ``.ipynb``, in order."""
    return sorted(p.stem for p in NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))


def machine() -> dict:
    """What the times were measured on: processor, cores, operating system, Python and the libraries that matter."""
    import numpy
    import torch

    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():               # Linux names the model there; elsewhere platform's answer stands
        names = re.findall(r"^model name\s*:\s*(.+)$", cpuinfo.read_text(encoding="utf-8"), flags=re.M)
        model = names[0].strip() if names else model
    from singlib import __version__
    return {"processor": model, "cores": os.cpu_count(), "system": platform.platform(terse=True),
            "python": platform.python_version(), "numpy": numpy.__version__, "torch": torch.__version__,
            "singlib": __version__}


def run_notebook(name: str, fast: bool) -> float:
    """Seconds to run every cell of ``notebooks/<name>.ipynb`` in a new kernel (its start included).

    Raises RuntimeError naming the notebook and the cell if a cell fails: a failed run has no time."""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    notebook = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    scratch_folders = ("MPLCONFIGDIR", "IPYTHONDIR", "JUPYTER_RUNTIME_DIR")
    saved = {k: os.environ.get(k) for k in ("SINGLIB_FAST", *scratch_folders)}
    with tempfile.TemporaryDirectory() as scratch:
        os.environ.update({k: os.path.join(scratch, k.lower()) for k in scratch_folders})
        if fast:
            os.environ["SINGLIB_FAST"] = "1"
        else:
            os.environ.pop("SINGLIB_FAST", None)
        try:
            start = time.perf_counter()
            NotebookClient(notebook, timeout=KERNEL_TIMEOUT_S, kernel_name="python3",
                           resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
            return time.perf_counter() - start
        except CellExecutionError as error:
            raise RuntimeError(f"{name}.ipynb ({'fast' if fast else 'normal'} mode) failed: "
                               f"{str(error).strip().splitlines()[-1]}") from None
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value


def time_fresh_clone() -> dict:
    """Seconds of ``bash run.sh`` in a fresh clone of HEAD: its set-up, then its quick reproduction."""
    with tempfile.TemporaryDirectory() as scratch:
        clone = Path(scratch) / "singlib"
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=True, capture_output=True,
                              text=True).stdout.strip()
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
        subprocess.run(["git", "-C", str(clone), "checkout", "--quiet", head], check=True)
        start = time.perf_counter()
        set_up = None
        # The clone's own venv and code, as a newcomer's shell has them: none of this process's Python settings.
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SINGLIB_FAST", "VIRTUAL_ENV")}
        process = subprocess.Popen(["bash", "run.sh"], cwd=clone, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True, encoding="utf-8", errors="replace", env=env)
        for line in process.stdout:
            if set_up is None and line.startswith("[run.sh] set up in"):
                set_up = time.perf_counter() - start
        if process.wait() != 0 or set_up is None:
            raise RuntimeError(f"bash run.sh failed in a fresh clone (exit {process.returncode})")
        total = time.perf_counter() - start
    return {"setup_s": round(set_up, 1), "quick_run_s": round(total - set_up, 1)}


def load_times() -> dict:
    """The record (``notebooks/times.json``), or an empty one."""
    if TIMES_FILE.is_file():
        return json.loads(TIMES_FILE.read_text(encoding="utf-8"))
    return {"notebooks": {}}


def write_tables(record: dict) -> list[str]:
    """Write the recorded times into each notebook's opening table and docs/course.md's; returns the files changed."""
    changed = []
    for name, times in record["notebooks"].items():
        path = NOTEBOOKS / f"{name}.ipynb"
        text = path.read_text(encoding="utf-8")
        row = f"{stated(times['normal_s'])} ({stated(times['fast_s'])} in fast mode)"
        new = HEADER.sub(lambda m, row=row: m[1] + row, text, count=1)
        if new != text:
            path.write_text(new, encoding="utf-8", newline="\n")
            changed.append(path.name)
    page = COURSE_PAGE.read_text(encoding="utf-8")
    lines = page.splitlines(keepends=True)
    for i, line in enumerate(lines):
        match = re.match(r"\| `(\d\d_\w+)` \|", line)
        if match and match[1] in record["notebooks"]:
            times = record["notebooks"][match[1]]
            cells = line.rstrip("\n").split(" | ")
            cells[-2], cells[-1] = stated(times["normal_s"]), f"{stated(times['fast_s'])} |"
            lines[i] = " | ".join(cells) + "\n"
    if "".join(lines) != page:
        COURSE_PAGE.write_text("".join(lines), encoding="utf-8", newline="\n")
        changed.append(COURSE_PAGE.name)
    return changed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("only", nargs="*", help="notebook numbers or names to measure (default: all)")
    parser.add_argument("--fresh-clone", action="store_true", help="also time `bash run.sh` in a fresh clone")
    parser.add_argument("--tables", action="store_true",
                        help="measure nothing: write the recorded times into the notebooks and docs/course.md")
    args = parser.parse_args(argv)
    record = load_times()
    if args.tables:
        print("rewrote: " + (", ".join(write_tables(record)) or "nothing (the tables already agree)"))
        return 0
    names = [n for n in notebook_names() if not args.only or any(n == o or n.startswith(o) for o in args.only)]
    if args.only and not names:
        parser.error(f"no notebook in {NOTEBOOKS.name}/ matches {' '.join(args.only)}")
    record["machine"] = machine()
    record["command"] = "python benchmarks/notebook_times.py"
    for name in names:
        times = {f"{mode}_s": round(run_notebook(name, fast=mode == "fast"), 1) for mode in ("normal", "fast")}
        record["notebooks"][name] = times
        print(f"{name:30s} normal {times['normal_s']:6.1f} s   fast {times['fast_s']:6.1f} s", flush=True)
    record["notebooks"] = dict(sorted(record["notebooks"].items()))
    if args.fresh_clone:
        record["fresh_clone"] = time_fresh_clone()
        print(f"fresh clone: set-up {record['fresh_clone']['setup_s']:.0f} s, "
              f"quick run {record['fresh_clone']['quick_run_s']:.0f} s")
    TIMES_FILE.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8", newline="\n")
    total = sum(t["normal_s"] for t in record["notebooks"].values())
    print(f"wrote {TIMES_FILE.relative_to(ROOT)}: the course in {total / 60:.1f} min "
          f"(fast mode {sum(t['fast_s'] for t in record['notebooks'].values()) / 60:.1f} min); "
          "python benchmarks/notebook_times.py --tables writes them into the notebooks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
