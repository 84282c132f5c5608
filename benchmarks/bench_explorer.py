"""Time the map explorer: milliseconds from a control change to the updated figure, and redraws per action.

Run: OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_explorer.py [--repeats 10] [--baseline GIT_REF]

Kernel side, without a browser: each action sets a control's value (or clicks a button) the way the
ipywidgets front end would, and the clock stops when the call returns, which is when the new picture
has been handed to the widget (PNG bytes in the ``ipywidgets.Image``). A redraw is one new picture.

``--baseline REF`` runs the explorer of another commit (its ``singlib/widgets.py``, loaded beside
this one) through the same actions in the same process, for a side-by-side comparison. That older
explorer redrew by ``display(figure)`` into an ``Output`` widget; here each such display is turned
into a PNG exactly as Jupyter's inline backend does it (``IPython.core.pylabtools.print_figure``) and
counted. What a browser adds (the old sliders echoed values back to the kernel, which caused more
redraws) is not in these numbers; ``tests/test_browser.py`` checks the new explorer in Chromium.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import subprocess
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np
from IPython import display as ipython_display
from IPython.core.pylabtools import print_figure

import singlib.widgets

REPO = Path(__file__).resolve().parent.parent


def load_baseline(ref: str):
    """The ``singlib.widgets`` module of git commit ``ref``, importable beside the current one."""
    try:
        source = subprocess.run(["git", "show", f"{ref}:singlib/widgets.py"], cwd=REPO, check=True,
                                capture_output=True, text=True).stdout
    except subprocess.CalledProcessError as error:
        sys.exit(f"bench_explorer: cannot read singlib/widgets.py at {ref!r}: {error.stderr.strip()}")
    name = "singlib._baseline_widgets"
    spec = importlib.util.spec_from_loader(name, loader=None)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "singlib"              # its relative imports resolve to the current package
    sys.modules[name] = module
    exec(compile(source, f"{ref}:singlib/widgets.py", "exec"), module.__dict__)
    return module


class DisplayCounter:
    """Stands in for IPython's display(): renders a Figure to PNG like the inline backend, and counts."""

    def __init__(self):
        self.count = 0

    def __call__(self, obj, *args, **kwargs):
        print_figure(obj, "png")
        self.count += 1


def actions(explorer):
    """(control name, what to do before each action (not timed), one action with the k-th value) per control."""
    c = explorer.controls

    def set_value(name, value):
        c[name].value = value

    def select_obstacle(k):                             # the pose sliders and the remove button act on it
        set_value("object", 1)

    def nothing(k):
        pass

    return [
        ("threshold", nothing, lambda k: set_value("threshold", (0.95, 0.9)[k % 2])),
        ("LES window", nothing, lambda k: set_value("window_fraction", (0.5, 0.25)[k % 2])),
        ("seed", nothing, lambda k: set_value("seed", 5 + k)),
        ("object (select)", nothing, lambda k: set_value("object", 1 + k % (len(c["object"].options) - 1))),
        ("x", select_obstacle, lambda k: set_value("x", (0.05, 0.08)[k % 2])),
        ("y", select_obstacle, lambda k: set_value("y", (-0.05, -0.08)[k % 2])),
        ("yaw", select_obstacle, lambda k: set_value("yaw", (0.5, 1.0)[k % 2])),
        ("add obstacle", nothing, lambda k: c["add"].click()),
        ("remove object", select_obstacle, lambda k: c["remove"].click()),
    ]


def measure(module, repeats: int, redraws) -> dict[str, tuple[float, float, float]]:
    """{control: (median ms, 90th percentile ms, redraws per action)} for one explorer module."""
    explorer = module.MapExplorer(seed=4)
    explorer.widget()
    figures = {}
    for name, prepare, act in actions(explorer):
        times, counts = [], []
        for k in range(repeats):
            prepare(k)
            before = redraws(explorer)
            start = time.perf_counter()
            act(k)
            times.append(time.perf_counter() - start)
            counts.append(redraws(explorer) - before)
        ms = np.array(times) * 1e3
        figures[name] = (float(np.median(ms)), float(np.percentile(ms, 90)), float(np.mean(counts)))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="actions per control (>= 2)")
    parser.add_argument("--baseline", help="a git ref whose explorer to time beside this one (e.g. main)")
    args = parser.parse_args()
    if args.repeats < 2:
        sys.exit("bench_explorer: --repeats must be at least 2")
    matplotlib.use("Agg")        # a script: no inline backend, the PNG is made explicitly
    runs = {}
    if args.baseline:
        old = load_baseline(args.baseline)
        counter = DisplayCounter()
        # The old explorer calls IPython's display(), imported at its top or when it redraws: replace both.
        ipython_display.display = counter
        if hasattr(old, "display"):
            old.display = counter
        with contextlib.redirect_stdout(io.StringIO()):     # its Output.clear_output prints terminal codes
            runs[f"baseline {args.baseline}"] = measure(old, args.repeats, lambda explorer: counter.count)
    runs["this tree"] = measure(singlib.widgets, args.repeats, lambda explorer: explorer.redraws)
    print(f"map explorer, seed 4, {args.repeats} actions per control; ms from the change to the new picture "
          "(median / 90th percentile), redraws per action")
    header = f"{'control':<16}" + "".join(f"{name:>30}" for name in runs)
    print(header)
    for control in next(iter(runs.values())):
        cells = []
        for figures in runs.values():
            median, p90, redraws = figures[control]
            cells.append(f"{median:7.1f} / {p90:6.1f} ms, {redraws:4.1f} x")
        print(f"{control:<16}" + "".join(f"{cell:>30}" for cell in cells))
    if len(runs) == 2:
        old, new = runs.values()
        ratio = np.median([old[c][0] / new[c][0] for c in new])
        print(f"median speed-up over the controls: {ratio:.1f}x")


if __name__ == "__main__":
    main()
