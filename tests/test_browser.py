"""Notebook 03 in a real browser: JupyterLab on 127.0.0.1 and headless Chromium driven by Playwright.

The test copies the notebook into a temporary folder, starts JupyterLab there (a free port, no token, its own
config and runtime folders), restarts the kernel and runs all cells, then, as a user would, moves the threshold
slider, adds an obstacle, types a seed, selects an obstacle and moves its x slider with the keyboard. It checks
that the picture changes, that each action redraws exactly once, that selecting an object does not move it, that
the notebook's printed numbers are the sliders' and that no cell shows an error. The server is stopped in a
``finally`` by the process group of the PID the test started; should pytest itself be killed (SIGKILL: no
``finally`` runs), the kernel (Linux) kills the server with it (``prctl(PR_SET_PDEATHSIG)``, set in the server's
process before it runs JupyterLab), and its kernels end when their parent server is gone (ipykernel's parent
poller). Tested by tests/test_signals.py.

Chromium: Playwright's own browser download does not work on these machines, so the test uses Debian's
(``apt-get install chromium``; ``SINGLIB_CHROMIUM`` may name another binary). Without it the test skips,
except in CI (``CI=true``), where it fails.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from lab_harness import (CHROMIUM_ARGS, CHROMIUM_HINT, CLEARED_JS, NOTEBOOK_READY_JS, find_chromium, free_port,
                         kernel_print, lab_command, private_folders, start_server, stop_server, wait_until_up)

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = "03_map_explorer.ipynb"
IN_CI = os.environ.get("CI") == "true"
SERVER_START_S = 90
RUN_ALL_S = 180
ACTION_S = 30


def _missing(reason: str):
    if IN_CI:
        pytest.fail(f"{reason} (CI must run the browser test: .ci/run installs Chromium)")
    pytest.skip(reason)


def _chromium() -> str:
    chromium = find_chromium()
    if chromium is None:
        _missing(f"no Chromium found: {CHROMIUM_HINT}")
    return chromium


def _die_with_parent():
    """In the server's process, before JupyterLab runs: Linux SIGKILLs it when its parent (pytest) dies."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(1, signal.SIGKILL, 0, 0, 0)       # PR_SET_PDEATHSIG = 1, from <linux/prctl.h>


@pytest.fixture
def jupyterlab(tmp_path):
    """The base URL of a JupyterLab server started for this test (on a copy of notebook 03), stopped after it."""
    folder = tmp_path / "notebooks"
    folder.mkdir()
    shutil.copy(ROOT / "notebooks" / NOTEBOOK, folder / NOTEBOOK)
    env = {**os.environ, **private_folders(tmp_path)}
    env.setdefault("OMP_NUM_THREADS", "1")
    port = free_port()
    log = tmp_path / "jupyterlab.log"
    command = [*lab_command([sys.executable, "-m", "jupyterlab"], port), f"--ServerApp.root_dir={folder}",
               "--LabApp.extension_manager=readonly"]
    process = start_server(command, folder, env, log,
                           preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    try:
        url = f"http://127.0.0.1:{port}/"
        wait_until_up(process, url, log, SERVER_START_S)
        yield url
    finally:
        stop_server(process, timeout_s=20)


# JavaScript run in the page (JupyterLab's app is on window.jupyterapp with expose_app_in_browser).
ALL_RUN_JS = """() => {  // after a restart: every code cell ran, in order, in the new kernel
  const panel = window.jupyterapp.shell.currentWidget;
  if (panel.sessionContext.session.kernel.status !== 'idle') return false;
  const counts = panel.content.widgets.filter(c => c.model.type === 'code').map(c => c.model.executionCount);
  return counts.every((count, i) => count === i + 1);
}"""
ERRORS_JS = """() => {
  const panel = window.jupyterapp.shell.currentWidget;
  const errors = [];
  panel.content.widgets.forEach((cell, i) => {
    if (cell.model.type !== 'code') return;
    for (const output of cell.model.outputs.toJSON()) {
      if (output.output_type === 'error') errors.push(`cell ${i}: ${output.ename}: ${output.evalue}`);
      if (output.output_type === 'stream' && output.name === 'stderr') errors.push(`cell ${i} stderr: ${output.text}`);
    }
  });
  document.querySelectorAll('.jp-OutputArea-output').forEach(node => {
    if (/Error displaying widget|Error rendering/.test(node.textContent)) errors.push(node.textContent.trim());
  });
  return errors;
}"""
RUN_LAST_CODE_CELL_JS = """async () => {
  const panel = window.jupyterapp.shell.currentWidget;
  const cells = panel.content.widgets;
  let last = cells.length - 1;
  while (cells[last].model.type !== 'code') last--;
  panel.content.activeCellIndex = last;
  await window.jupyterapp.commands.execute('notebook:run-cell');
  return last;
}"""
CELL_TEXT_JS = """(index) => window.jupyterapp.shell.currentWidget.content.widgets[index].model.outputs.toJSON()
  .filter(o => o.output_type === 'stream').map(o => o.text).join('')"""


def _slider(page, label: str):
    name = page.locator(".widget-label", has_text=re.compile(f"^{re.escape(label)}$"))
    return page.locator(".widget-slider", has=name)


def _readout(page, label: str) -> str:
    """A slider's readout as the user sees it, with the typographic minus (U+2212) written as '-'."""
    return _slider(page, label).locator(".widget-readout").inner_text().strip().replace("\u2212", "-")


def _kernel(page, code: str) -> str:
    text = kernel_print(page, code, ACTION_S)
    assert not text.startswith("ERROR"), text
    return text.strip()


def _picture(page):
    return page.locator(".jp-OutputArea-output img").first


def _after(page, action, picture_src: str):
    """Do one user action, then wait until the kernel is idle and the picture has been replaced."""
    action()
    page.wait_for_function("(src) => { const img = document.querySelector('.jp-OutputArea-output img');"
                           " return img && img.src !== src; }", arg=picture_src, timeout=ACTION_S * 1000)
    page.wait_for_function(NOTEBOOK_READY_JS, timeout=ACTION_S * 1000)
    return _picture(page).get_attribute("src")


# --- what the learner waits for: input event -> new picture loaded, measured in the page -------------------------
LATENCY_GOAL_MS = 100
"""The explorer's goal: a median of at most this from a user's input event to the new picture being loaded, in the
browser, on a quiet machine. A speed goal is read from the figures this test prints (and from
benchmarks/bench_explorer.py for the kernel's side), not asserted: on a loaded machine it is missed by load alone."""
BROKEN_LATENCY_MS = 1000
"""What the test does assert: a median above this is an explorer that redraws too much or hangs, whatever the load."""
ACTIONS_PER_CONTROL = 10
WATCH_LATENCY_JS = """() => {  // remember the time of the last input event and of the last picture load
  if (window.__latency) return;
  window.__latency = {input: null, loaded: null};
  for (const type of ['keydown', 'pointerdown', 'change'])
    document.addEventListener(type, () => { window.__latency.input = performance.now(); }, true);
  const img = document.querySelector('.jp-OutputArea-output img');
  img.addEventListener('load', () => { window.__latency.loaded = performance.now(); });
}"""
RESET_LATENCY_JS = "() => { window.__latency.input = null; window.__latency.loaded = null; }"
LOADED_JS = "() => window.__latency.loaded !== null && window.__latency.input !== null" \
            " && window.__latency.loaded > window.__latency.input"


def _timed(page, action) -> float:
    """Do one user action; return the milliseconds from its (last) input event to the new picture's load."""
    page.evaluate(RESET_LATENCY_JS)
    action()
    page.wait_for_function(LOADED_JS, timeout=ACTION_S * 1000)
    page.wait_for_function(NOTEBOOK_READY_JS, timeout=ACTION_S * 1000)
    return page.evaluate("() => window.__latency.loaded - window.__latency.input")


def _latency_actions(page):
    """ACTIONS_PER_CONTROL actions of every control that changes the picture: (control, action) pairs."""
    def press(label, key):
        handle = _slider(page, label).locator(".noUi-handle")
        return lambda: (handle.focus(), handle.press(key))
    seed_box = page.locator(".widget-text input").first
    dropdown = page.locator(".widget-dropdown select")
    add = page.locator(".widget-button", has_text="add obstacle")
    actions = []
    for k in range(ACTIONS_PER_CONTROL):
        key = "ArrowRight" if k % 2 == 0 else "ArrowLeft"       # back and forth: values stay in range
        actions += [(label, press(label, key)) for label in ("threshold", "LES window", "x (m)", "y (m)", "yaw (rad)")]
        actions.append(("add obstacle", lambda: add.click()))
        actions.append(("object", lambda k=k: dropdown.select_option(index=1 + k % 3)))
    # a new seed replaces the scene (and its obstacles): last, so the other controls act on one scene
    actions += [("seed", lambda k=k: (seed_box.fill(str(20 + k)), seed_box.press("Enter")))
                for k in range(ACTIONS_PER_CONTROL)]
    return actions


def _measure_latency(page) -> dict[str, list[float]]:
    page.evaluate(WATCH_LATENCY_JS)
    times: dict[str, list[float]] = {}
    for control, action in _latency_actions(page):
        times.setdefault(control, []).append(_timed(page, action))
    return times


def test_the_explorer_in_a_real_browser(jupyterlab):
    chromium = _chromium()
    try:
        from playwright.sync_api import sync_playwright  # a dev extra: without it the test skips (fails in CI)
    except ImportError:
        _missing("the Python package playwright is not installed (pip install -e '.[dev]')")
    url = jupyterlab
    started = time.monotonic()
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 1100})
            page.goto(f"{url}lab/tree/{NOTEBOOK}")
            page.wait_for_function(NOTEBOOK_READY_JS, timeout=SERVER_START_S * 1000)
            # Clear the saved outputs and counts (so that the wait below sees this run), then restart the kernel
            # and run every cell, as a user does with "Restart Kernel and Run All Cells".
            page.evaluate("() => window.jupyterapp.commands.execute('notebook:clear-all-cell-outputs')")
            page.wait_for_function(CLEARED_JS, timeout=ACTION_S * 1000)
            # (not awaited: the command's promise resolves only once its dialog is answered)
            page.evaluate("() => { window.jupyterapp.commands.execute('notebook:restart-run-all'); }")
            page.locator(".jp-Dialog button.jp-mod-accept").click(timeout=ACTION_S * 1000)   # "Restart"
            page.wait_for_function(ALL_RUN_JS, timeout=RUN_ALL_S * 1000)
            _picture(page).wait_for(timeout=ACTION_S * 1000)
            assert page.evaluate(ERRORS_JS) == []

            # After Run All the kernel, the sliders and the printed numbers agree (the 0.98-after-0.9 bug).
            assert _kernel(page, "print(explorer.result.threshold, explorer.controls['threshold'].value)") == \
                "0.9 0.9"
            assert _readout(page, "threshold") == "0.90"
            redraws = int(_kernel(page, "print(explorer.redraws)"))
            src = _picture(page).get_attribute("src")
            before = _picture(page).screenshot()

            # The threshold slider: one key press is one step and one action.
            handle = _slider(page, "threshold").locator(".noUi-handle")
            src = _after(page, lambda: (handle.focus(), handle.press("ArrowRight")), src)
            assert _readout(page, "threshold") == "0.91"
            assert _kernel(page, "print(explorer.result.threshold)") == "0.91"
            assert _picture(page).screenshot() != before, "the figure did not change"

            # The button and the seed box, which used to redraw three and four times.
            src = _after(page, lambda: page.locator(".widget-button", has_text="add obstacle").click(), src)
            seed_box = page.locator(".widget-text input").first
            src = _after(page, lambda: (seed_box.fill("5"), seed_box.press("Enter")), src)
            scene_5 = "from singlib.env import SingulationEnv; print(5, SingulationEnv().reset(seed=5)[1]['obstacles'])"
            assert _kernel(page, "print(explorer.controls['seed'].value, len(explorer.boxes) - 1)") == \
                _kernel(page, scene_5)
            assert int(_kernel(page, "print(explorer.redraws)")) == redraws + 3, "not one redraw per action"

            # Selecting an obstacle does not move it (its pose used to snap to the slider step).
            _kernel(page, "_poses_before = list(explorer.boxes)")
            src = _after(page, lambda: page.locator(".widget-dropdown select").select_option(label="obstacle 1"), src)
            assert _kernel(page, "print(explorer.selected, explorer.boxes == _poses_before)") == "1 True"
            x_before = float(_kernel(page, "print(explorer.boxes[1].x)"))

            # The obstacle's x slider: three steps to the right, three actions.
            handle = _slider(page, "x (m)").locator(".noUi-handle")
            handle.focus()
            for _ in range(3):
                src = _after(page, lambda h=handle: h.press("ArrowRight"), src)
            x_after = float(_kernel(page, "print(explorer.boxes[1].x)"))
            assert x_after == pytest.approx(round(x_before, 3) + 0.003, abs=1e-9)
            assert _readout(page, "x (m)") == f"{x_after:.3f}"
            assert int(_kernel(page, "print(explorer.redraws)")) == redraws + 7, "not one redraw per action"

            # The notebook's own numbers cell, run again, prints what the sliders show.
            index = page.evaluate(RUN_LAST_CODE_CELL_JS)
            page.wait_for_function(NOTEBOOK_READY_JS, timeout=ACTION_S * 1000)
            page.wait_for_function(f"() => ({CELL_TEXT_JS})({index}).includes('redraws so far')",
                                   timeout=ACTION_S * 1000)
            printed = page.evaluate(CELL_TEXT_JS, index)
            assert f"threshold {_readout(page, 'threshold')}, window {_readout(page, 'LES window')}" in printed
            x_shown, y_shown = _readout(page, "x (m)"), _readout(page, "y (m)")
            assert f"selected obstacle 1: x {x_shown} m, y {y_shown} m" in printed, printed
            assert f"redraws so far: {redraws + 7}" in printed
            assert page.evaluate(ERRORS_JS) == []

            # "remove object" with the target selected says why nothing happened, in the widget itself.
            page.locator(".widget-dropdown select").select_option(label="target")
            page.wait_for_function(NOTEBOOK_READY_JS, timeout=ACTION_S * 1000)
            page.locator(".widget-button", has_text="remove object").click()
            message = page.locator(".widget-label", has_text="cannot be removed")
            message.wait_for(state="visible", timeout=ACTION_S * 1000)
            assert "choose an obstacle" in message.inner_text()

            # What the learner waits for, measured in the page: input event -> new picture loaded.
            latency = _measure_latency(page)
            assert page.evaluate(ERRORS_JS) == []
        finally:
            browser.close()
    every = np.concatenate(list(latency.values()))
    print(f"\nexplorer in the browser, input event -> new picture loaded ({len(every)} actions):")
    for control, values in latency.items():
        print(f"  {control:12s} median {np.median(values):6.1f} ms   p90 {np.percentile(values, 90):6.1f} ms"
              f"   ({len(values)} actions)")
    median, p90 = np.median(every), np.percentile(every, 90)
    print(f"  {'all':12s} median {median:6.1f} ms   p90 {p90:6.1f} ms   (goal on a quiet machine: a median of at most "
          f"{LATENCY_GOAL_MS} ms: {'met' if median <= LATENCY_GOAL_MS else 'missed'})")
    print(f"browser test: {time.monotonic() - started:.1f} s from opening the page to the last check")
    assert median <= BROKEN_LATENCY_MS, (f"median {median:.0f} ms per action in the browser: above "
                                         f"{BROKEN_LATENCY_MS} ms the explorer redraws too much or hangs")
