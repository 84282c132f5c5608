"""Files: every write singlib makes is atomic, every read of a singlib file fails with one clear line.

* ``atomic_open`` / ``atomic_write_text`` / ``atomic_write_bytes`` / ``atomic_write_json`` /
  ``atomic_write_csv`` / ``atomic_save_npz`` / ``atomic_save_npy`` / ``atomic_torch_save``: write to a temp
  file beside the target, fsync, then ``os.replace`` -- a crash (or Ctrl-C) mid-write never leaves a truncated
  file where a good one was.
* ``plain``: metadata as plain JSON-able Python values.
* ``sha256_file`` / ``file_digest``: digests of a file's bytes.
* ``load_torch_file``: ``torch.load(weights_only=True)`` with a format check and a one-line error.
* ``results_root``: the repository's ``results/`` folder (the notebooks read the reported runs from it).

torch is imported inside the two torch functions only: the world and the dataset writers use this module in
worker processes that never need torch (importing it costs ~1 s and ~100 MB a process).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

REPOSITORY_ROOT = Path(__file__).resolve().parents[1]
"""The source checkout singlib was imported from (for results/ and figures/; absent in a wheel install)."""


def results_root() -> Path:
    """The repository's ``results/`` folder: the reported runs (full run, ablations) the notebooks read."""
    return REPOSITORY_ROOT / "results"


def short_error(error: BaseException, limit: int = 300) -> str:
    """A library exception as one short line (torch's long weights-only message cut to the reason)."""
    text = f"{type(error).__name__}: {error}"
    if "WeightsUnpickler error:" in text:   # torch's long weights_only message: keep the line that says why
        text = "file holds objects other than tensors and plain values: " + \
            text.split("WeightsUnpickler error:")[1].strip().split(". ")[0]
    text = text.replace("\n", " ")
    return text if len(text) <= limit else text[:limit] + " ..."


def plain(value):
    """Recursively turn metadata into plain Python (dict, list, str, int, float, bool, None); TypeError otherwise.

    numpy scalars and arrays become Python numbers and lists, tuples become lists, dict keys must be str.
    """
    if value is None or isinstance(value, bool):
        return value
    for kind in (int, float, str):      # exact types: a str subclass (e.g. torch.__version__) won't unpickle
        if isinstance(value, kind):
            return kind(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise TypeError("metadata dict keys must be strings")
        return {k: plain(v) for k, v in value.items()}
    raise TypeError(f"metadata must be plain values (str, numbers, lists, dicts), got {type(value).__name__}")


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb"):
    """Open a temp file beside ``path``; on success fsync it and ``os.replace`` it onto ``path``.

    If anything fails before the replace, the temp file is deleted and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)         # mkstemp makes the file 0600
        os.replace(tmp, path)        # atomic on POSIX and Windows when both are on the same filesystem
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write a binary file atomically."""
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path, text: str) -> Path:
    """Write a text file atomically."""
    with atomic_open(path, "w") as f:
        f.write(text)
    return Path(path)


def atomic_write_csv(path, header, rows) -> Path:
    """Write a CSV file (header + rows) atomically; floats are written with repr precision."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return atomic_write_text(path, buffer.getvalue())


def atomic_write_json(path, obj, indent: int = 2, sort_keys: bool = True) -> Path:
    """Write JSON atomically (indented; sorted keys by default); values pass through ``plain``."""
    return atomic_write_text(path, json.dumps(plain(obj), indent=indent, sort_keys=sort_keys) + "\n")


def atomic_save_npz(path, arrays: dict) -> Path:
    """``np.savez_compressed`` atomically."""
    with atomic_open(path, "wb") as f:
        np.savez_compressed(f, **arrays)
    return Path(path)


def atomic_save_npy(path, array: np.ndarray) -> Path:
    """``np.save`` atomically."""
    with atomic_open(path, "wb") as f:
        np.save(f, array)
    return Path(path)


def read_json(path, kind: str) -> dict:
    """A JSON file singlib wrote; FileNotFoundError or ValueError naming the file and what it is."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{kind} not found: {path}")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable {kind} ({short_error(error)})") from None


def sha256_file(path, chunk: int = 1 << 20) -> str:
    """The SHA-256 of a file's bytes, as 64 hex digits."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def file_digest(path) -> str:
    """A short SHA-256 (16 hex digits) of a file's bytes: ties an actor to the autoencoder it was trained with."""
    return sha256_file(path)[:16]


def atomic_torch_save(obj, path) -> Path:
    """``torch.save(obj)`` to ``path`` atomically."""
    import torch  # heavy: only the learning stages need it (see the module docstring)

    with atomic_open(path, "wb") as f:
        torch.save(obj, f)
    return Path(path)


def load_torch_file(path, expected_format: str, kind: str) -> dict:
    """``torch.load(weights_only=True)`` a singlib file and check its format string.

    Raises FileNotFoundError (missing file) or ValueError naming the file: unreadable or
    corrupt, not a dict with a 'format' key, or another format version than ``expected_format``.
    """
    import torch  # heavy: only the learning stages need it (see the module docstring)

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{kind} file not found: {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:   # corrupt, truncated, not a torch file, or holds non-plain objects
        raise ValueError(f"{path}: not a readable singlib {kind} file ({short_error(error)})") from None
    if not isinstance(payload, dict) or "format" not in payload:
        raise ValueError(f"{path}: not a singlib {kind} file (no format string)")
    if payload["format"] != expected_format:
        raise ValueError(f"{path}: file format is {payload['format']!r}, this version of singlib reads "
                         f"{expected_format!r}")
    return payload
