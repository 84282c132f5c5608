"""`bash run.sh lab` starts JupyterLab on the notebooks, also as root (containers, Colab-like VMs and CI run as root,
and Jupyter refuses root unless given --allow-root, which run.sh then adds and says so)."""

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(sys.platform == "win32" or not hasattr(os, "getuid"), reason="run.sh is a bash script")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_run_sh_lab_serves_the_notebooks(tmp_path):
    port = free_port()
    env = {**os.environ, "SINGLIB_VENV": sys.prefix, "JUPYTER_CONFIG_DIR": str(tmp_path / "config"),
           "JUPYTER_DATA_DIR": str(tmp_path / "data")}
    log = tmp_path / "lab.log"
    with open(log, "w", encoding="utf-8") as out:
        lab = subprocess.Popen(["bash", str(ROOT / "run.sh"), "lab", "--no-browser", f"--port={port}",
                                "--ServerApp.ip=127.0.0.1", "--IdentityProvider.token="], stdout=out,
                               stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        deadline, answered = time.time() + 90, None
        while time.time() < deadline and lab.poll() is None and answered is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/contents", timeout=2) as response:
                    answered = response.read().decode("utf-8")
            except OSError:
                time.sleep(0.5)
        text = log.read_text(encoding="utf-8")
        assert answered is not None, f"JupyterLab did not answer (exit {lab.poll()}): {text[-1500:]}"
        assert "01_the_world.ipynb" in answered, "the server's root is notebooks/"
        if os.getuid() == 0:
            assert "running as root: starting JupyterLab with --allow-root" in text
        else:
            assert "--allow-root" not in text
    finally:
        os.killpg(lab.pid, signal.SIGTERM)               # the server and its children, by the pid we started
        try:
            lab.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(lab.pid, signal.SIGKILL)
            lab.wait()
