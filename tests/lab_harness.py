"""A JupyterLab server, a Chromium and the page's JavaScript for the browser checks: tests/test_browser.py and
.ci/wheel_lab.py.

The server listens on 127.0.0.1 on a free port, runs in its own process group (its kernels are its children, so
they go with it) with its own Jupyter, IPython and matplotlib folders, and is stopped by that group. The page is
driven by Playwright; the JavaScript below reads JupyterLab's app, which the server puts on ``window.jupyterapp``
(``lab_command``'s ``expose_app_in_browser``).

Only the standard library: .ci/wheel_lab.py imports this file (with the tests folder on ``sys.path``) from a Python
that has Playwright but need not have singlib or pytest.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

PRIVATE_FOLDERS = ("JUPYTER_CONFIG_DIR", "JUPYTER_DATA_DIR", "JUPYTER_RUNTIME_DIR", "IPYTHONDIR", "MPLCONFIGDIR",
                   "JUPYTERLAB_SETTINGS_DIR", "JUPYTERLAB_WORKSPACES_DIR")
"""The environment variables that point a server (and its kernels) at folders of its own."""
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
CHROMIUM_HINT = "install Debian's package (apt-get install chromium) or set SINGLIB_CHROMIUM"


def find_chromium() -> str | None:
    """Debian's Chromium, or the binary SINGLIB_CHROMIUM names (Playwright's own download fails on some machines)."""
    for candidate in (os.environ.get("SINGLIB_CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium"):
        if candidate and Path(candidate).is_file():
            return candidate
    return None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tail(log: Path) -> str:
    """The end of a server's log, for an error message."""
    return log.read_text(encoding="utf-8", errors="replace")[-3000:] if log.exists() else ""


def private_folders(root: Path) -> dict[str, str]:
    """PRIVATE_FOLDERS, each a folder under ``root``."""
    return {name: str(root / name.lower()) for name in PRIVATE_FOLDERS}


def lab_command(jupyter: list[str], port: int, token: str = "") -> list[str]:
    """``jupyter`` (e.g. ``[python, "-m", "jupyterlab"]``) with the options every check uses: 127.0.0.1, the port,
    the token (empty: none), no browser, no news or update checks, and the app on ``window.jupyterapp`` (to wait
    on a kernel's state from the page)."""
    command = [*jupyter, "--no-browser", "--ip=127.0.0.1", f"--port={port}", "--port-retries=0",
               f"--IdentityProvider.token={token}", "--ServerApp.password=", "--LabApp.expose_app_in_browser=True",
               "--LabApp.news_url=None", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    if os.geteuid() == 0:
        command.append("--allow-root")          # CI and these machines run as root
    return command


def start_server(command: list[str], cwd: Path, env: dict, log: Path, preexec_fn=None) -> subprocess.Popen:
    """Start the server in a process group of its own, its output into ``log``."""
    with open(log, "wb") as out:
        return subprocess.Popen(command, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=preexec_fn)


def wait_until_up(process: subprocess.Popen, url: str, log: Path, timeout_s: float, token: str = "",
                  failure=AssertionError):
    """Return once ``url`` answers its status request; raise ``failure`` when the server exits or stays silent."""
    status = f"{url}api/status" + (f"?token={token}" if token else "")
    deadline = time.monotonic() + timeout_s
    while True:
        if process.poll() is not None:
            raise failure(f"JupyterLab exited with {process.returncode}:\n{tail(log)}")
        try:
            with urllib.request.urlopen(status, timeout=5) as response:
                if response.status == 200:
                    return
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise failure(f"JupyterLab did not answer within {timeout_s} s:\n{tail(log)}")
        time.sleep(0.5)


def stop_server(process: subprocess.Popen, timeout_s: float = 30):
    """SIGTERM the server's process group, SIGKILL it after ``timeout_s``, then SIGKILL whatever of the group is
    left (a kernel that outlived its server)."""
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)


# --- JavaScript run in the page (page.evaluate, page.wait_for_function) ------------------------------------------

NOTEBOOK_READY_JS = """(name) => {  // the current tab is a notebook (the one named `name`, if given), its kernel idle
  const panel = window.jupyterapp && window.jupyterapp.shell.currentWidget;
  if (!panel || !panel.context || (name && panel.context.path !== name)) return false;
  const session = panel.sessionContext && panel.sessionContext.session;
  return !!(session && session.kernel && session.kernel.status === 'idle' && panel.content.widgets.length);
}"""
CLEARED_JS = """() => window.jupyterapp.shell.currentWidget.content.widgets
  .every(c => c.model.type !== 'code' || (c.model.executionCount === null && c.model.outputs.length === 0))"""
"""True once every code cell of the current notebook has no outputs and no execution count."""
KERNEL_PRINT_JS = """async ([code, timeoutMs]) => {  // run code in the notebook's kernel, return what it printed
  const kernel = window.jupyterapp.shell.currentWidget.sessionContext.session.kernel;
  const future = kernel.requestExecute({code, store_history: false});
  let text = '';
  future.onIOPub = msg => {
    if (msg.header.msg_type === 'stream') text += msg.content.text;
    if (msg.header.msg_type === 'error') text += 'ERROR ' + msg.content.ename + ': ' + msg.content.evalue;
  };
  const late = new Promise(resolve => setTimeout(() => resolve('ERROR the kernel did not answer'), timeoutMs));
  return await Promise.race([future.done.then(() => text), late]);
}"""


def kernel_print(page, code: str, timeout_s: float) -> str:
    """Run ``code`` in the current notebook's kernel (not in a cell) and return what it printed; an error, or no
    answer within ``timeout_s``, comes back as text that starts with "ERROR"."""
    return page.evaluate(KERNEL_PRINT_JS, [code, timeout_s * 1000])
