"""Files: every write singlib makes is atomic, every artefact carries its digest, every read fails with one line.

* ``atomic_open`` / ``atomic_write_text`` / ``atomic_write_bytes`` / ``atomic_write_json`` /
  ``atomic_write_csv`` / ``atomic_save_npz`` / ``atomic_save_npy`` / ``atomic_torch_save``: write to a temp
  file beside the target, fsync, then ``os.replace`` -- a crash (or Ctrl-C) mid-write never leaves a truncated
  file where a good one was.
* **Digests** (``write_digest`` / ``verify_digest`` / ``trust`` / ``seal``): an *artefact* -- a file a later step
  loads: dataset chunks and manifest, caches, the autoencoder, actors, checkpoints, evaluation records, logs, the
  shipped models -- has its SHA-256 recorded in one of two places, both in ``sha256sum`` format
  (``<64 hex>  <file name>``, so ``sha256sum -c`` checks them by hand too):

  - a *sidecar* ``<file>.sha256`` beside it, what every writer makes: the folders a run writes file by file and
    may be killed in (datasets, agents, checkpoints, evaluations), where the file-and-sidecar pair is renamed into
    place as one step;
  - the *manifest* ``SHA256SUMS`` of a *sealed* folder: one line for each digested file of that folder, for the
    finished folders that are committed or shipped (``results/``, ``singlib/models/``). ``seal`` checks every
    sidecar of a folder and of the folders below it against its file, writes each folder's manifest and deletes
    the sidecars; ``python -m singlib.files seal FOLDER...`` does it by hand, and the experiments that publish
    into ``results/`` do it when they end.

  A sidecar is the newer record (a file written into a sealed folder since it was sealed): it takes precedence
  over the manifest's line, and the next ``seal`` folds it in. The writer computes the digest of the finished temp
  file and writes the sidecar (atomically) right after renaming the file into place; the loader hashes the file
  and compares before it parses a byte, so one flipped bit anywhere is caught and named, instead of loading as a
  different network or failing deep inside zlib. Torch, ``.npz`` and ``.npy`` files always get a sidecar; text,
  JSON and CSV writers take ``digest=True`` for the ones a later step reads (figures and ``results.md`` of a run
  are for people and get none). No digest is an error too (otherwise deleting it would switch the check off): a
  file you trust that has none (written by an older singlib, or copied without it) gets one with
  ``python -m singlib.files trust FILE...`` (in a sealed folder: its line in the manifest).
  The sidecar is prepared before the file is renamed into place, and the two renames happen with Ctrl-C and
  SIGTERM held back (``deferred_signals``), so an interrupted run never leaves a file beside a stale
  sidecar; only a SIGKILL or a power cut in the microseconds between the two renames can, and the file is
  then reported like a corrupt one, with how to regenerate it.
* **One writer at a time** (``output_lock``): every singlib command that writes a folder or a file first takes
  an exclusive, non-blocking lock on it (``flock`` on ``<folder>/.singlib.lock`` or ``.<file>.singlib.lock``;
  where there is no ``fcntl``, Windows, a lock file that appears complete, holding the pid and the process's start
  time, taken over when stale). A second writer is refused at once with ``OutputLockedError``, one line naming the
  holder's pid; so is a writer of a folder inside, or around, one another command holds. A file and
  its sidecar are renamed into place under a short lock of their own (``.<file>.pair.lock``), so two processes
  writing one file can never leave one's file beside the other's digest.
* **A full disk** (any ``OSError`` while writing) names the file being written, deletes the temp file and
  leaves the old file and its sidecar as they were; torch files are serialised in memory first. Temp files
  carry their writer's pid (``.<name>.<pid>-<random>.tmp``): ``remove_stale_temp_files`` deletes those whose
  writer is gone (a SIGKILL, a power cut), and ``output_lock`` does so whenever it takes a lock.
* ``digest_of_json``: a short digest of a JSON-able value (a config), to key caches and record provenance.
* ``check_writable``: fail *before* hours of work if the output location cannot be written;
  ``describe_os_error``: any ``OSError`` as one line naming the path.
* ``plain``: metadata as plain JSON-able Python values; ``json_text``: strict JSON (a NaN becomes ``null`` with
  ``<key>_null_reason`` beside it, which ``read_json`` turns back into NaN).
* ``sha256_file`` / ``file_digest``: digests of a file's bytes.
* ``load_torch_file``: digest check, then ``torch.load(weights_only=True)`` with a format check and a one-line
  error (``weights_only=True``: a torch file can never run code when it is loaded).
* ``results_root`` / ``course_root``: the reported runs (the notebooks read them) and the course's notebooks, in a
  checkout (``results/``, ``notebooks/``) or in an installed wheel (``singlib/bundled/``).

torch is imported inside the two torch functions only: the world and the dataset writers use this module in
worker processes that never need torch (importing it costs ~1 s and ~100 MB a process).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

try:
    import fcntl
except ImportError:        # Windows: output_lock falls back to lock files created with O_EXCL
    fcntl = None

import numpy as np

PACKAGE_ROOT = Path(__file__).resolve().parent
REPOSITORY_ROOT = PACKAGE_ROOT.parent
"""The source checkout singlib was imported from (for results/ and figures/; in a wheel install, site-packages)."""


def _bundled_or_checkout(bundled: str, checkout: str) -> Path:
    """A data folder that a wheel carries inside the package (``setup.py`` copies it there) and a checkout keeps at
    its top: ``singlib/<bundled>`` where it exists (an installed wheel), else ``<checkout root>/<checkout>``."""
    installed = PACKAGE_ROOT / bundled
    if installed.is_dir():
        return installed
    in_checkout = REPOSITORY_ROOT / checkout
    if in_checkout.is_dir():
        return in_checkout
    raise FileNotFoundError(f"{in_checkout}: singlib's {checkout}/ folder is missing (neither in the installed "
                            f"package, {installed}, nor in a checkout): reinstall singlib from a wheel or a full "
                            "sdist, or work from a git clone")


def results_root() -> Path:
    """The reported runs the notebooks read (``paper``, ``cpu-budget``, ``ablations``): ``results/``."""
    return _bundled_or_checkout("bundled/results", "results")


def course_root() -> Path:
    """The course: the notebooks and ``solutions/`` (``singlib course DIR`` copies them from here)."""
    return _bundled_or_checkout("bundled/notebooks", "notebooks")


def short_error(error: BaseException, limit: int = 300) -> str:
    """A library exception as one short line (torch's long weights-only message cut to the reason)."""
    text = f"{type(error).__name__}: {error}"
    if "Weights only load failed" in text or "WeightsUnpickler error:" in text:
        # torch's long weights-only message: keep its reason (never its advice to load with weights_only=False)
        lines = [line.strip() for line in text.replace("WeightsUnpickler error:", "\n").splitlines()]
        reason = next((line for line in lines if line and "weights_only" not in line and "Weights only" not in line
                       and not line.startswith("Check the documentation")), "unknown objects")
        reason = reason.split(". ")[0].rstrip(".")           # the reason, not torch's advice that follows it
        text = f"it holds objects other than tensors and plain values ({reason}); nothing in it ran"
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


NULL_REASON_SUFFIX = "_null_reason"
"""The key beside a value that could not be computed: ``{"p_seeds": null, "p_seeds_null_reason": "..."}``."""

NULL_REASONS = {
    "mean_pushes": "no successful episode",
    "std_pushes": "fewer than two successful episodes",
    "sem_pushes": "fewer than two successful episodes",
    "p_seeds": "fewer than two seeds a side, or no seed-to-seed variation: no seed-level test",
    "p_pooled": "no episode to compare",
    "success_seed_ci": "fewer than two seeds: no interval over seeds",
    "difference": "no pair to compare",
}
"""Why a value of that name can be undefined (JSON has no NaN); other names get ``DEFAULT_NULL_REASON``."""
DEFAULT_NULL_REASON = "not a finite number: undefined for these data"


def _is_missing(value) -> bool:
    return isinstance(value, float) and not math.isfinite(value)


def strict_json_value(value):
    """``plain(value)`` with every NaN or infinity turned into ``None`` and explained: a dict entry whose value is
    (or is a list holding) a non-finite number gets ``<key>_null_reason`` beside it (``NULL_REASONS``).
    ``restore_missing`` turns it back. Strict JSON (RFC 8259) has no NaN: browsers and strict parsers refuse it."""
    value = plain(value)

    def convert(v):
        if _is_missing(v):
            return None, True
        if isinstance(v, list):
            items = [convert(x) for x in v]
            return [x for x, _ in items], any(m for _, m in items)
        if isinstance(v, dict):
            out = {}
            for key, item in v.items():
                item, missing = convert(item)
                out[key] = item
                if missing and not isinstance(item, dict):
                    out[key + NULL_REASON_SUFFIX] = NULL_REASONS.get(key, DEFAULT_NULL_REASON)
            return out, False
        return v, False

    return convert(value)[0]


def restore_missing(value):
    """The inverse of ``strict_json_value`` on parsed JSON: the ``None``s of an entry with a ``_null_reason``
    beside it become NaN again (the in-memory convention), and the reason is dropped."""
    if isinstance(value, list):
        return [restore_missing(v) for v in value]
    if not isinstance(value, dict):
        return value
    out = {}
    for key, item in value.items():
        if key.endswith(NULL_REASON_SUFFIX) and key[:-len(NULL_REASON_SUFFIX)] in value:
            continue
        out[key] = _nan_for_none(item) if key + NULL_REASON_SUFFIX in value else restore_missing(item)
    return out


def _nan_for_none(value):
    """None -> NaN, in a value or (recursively) in a list of them."""
    if value is None:
        return math.nan
    return [_nan_for_none(v) for v in value] if isinstance(value, list) else value


def json_text(value, indent: int | None = 2, sort_keys: bool = False) -> str:
    """Strict JSON text of ``value`` (``strict_json_value``): what every JSON file singlib writes holds."""
    return json.dumps(strict_json_value(value), indent=indent, sort_keys=sort_keys, allow_nan=False)


# ------------------------------------------------------------------------------------------------
# Digests: a SHA-256 sidecar beside each artefact, or one manifest for a sealed folder
# ------------------------------------------------------------------------------------------------

DIGEST_SUFFIX = ".sha256"
"""The sidecar of ``name`` is ``name + DIGEST_SUFFIX``, in the same folder."""
MANIFEST_NAME = "SHA256SUMS"
"""A sealed folder's manifest: one ``<64 hex>  <name>`` line for each digested file of that folder (``seal``)."""
DEFAULT_REGENERATE = "regenerate it with the singlib command that wrote it"
_DIGEST_LINE = re.compile(r"(?P<digest>[0-9a-fA-F]{64}) [ *](?P<name>[^/\\]+)")
"""A line of ``sha256sum``'s output: the digest, two spaces (or `` *``, its binary mode) and a file name."""


def _target(path) -> Path:
    """``path``, or the file it links to: a link's digest lives beside its target."""
    path = Path(path)
    return path.resolve() if path.is_symlink() else path


def digest_path(path) -> Path:
    """Where the sidecar of ``path`` lives: ``<path>.sha256`` beside it (beside the target, for a symbolic link)."""
    path = _target(path)
    return path.with_name(path.name + DIGEST_SUFFIX)


def manifest_path(path) -> Path:
    """The manifest that may hold the digest of ``path``: ``SHA256SUMS`` in its folder (its target's, for a link)."""
    return _target(path).with_name(MANIFEST_NAME)


def is_sealed(folder) -> bool:
    """Whether ``folder`` has a manifest (``seal``)."""
    return (Path(folder) / MANIFEST_NAME).is_file()


def write_digest(path, digest: str | None = None) -> Path:
    """Write ``<path>.sha256`` (atomically): ``digest`` (64 hex digits), or the SHA-256 of the file as it is now."""
    path = Path(path)
    digest = digest or sha256_file(path)
    with atomic_open(digest_path(path), "w") as f:
        f.write(f"{digest}  {path.name}\n")
    return digest_path(path)


def _sidecar_digest(sidecar: Path) -> str | None:
    """The digest a sidecar holds; None if it is unreadable or not ``<64 hex>  <name>``; FileNotFoundError if absent."""
    try:
        text = sidecar.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError):
        return None
    digest = text.split(" ", 1)[0].strip().lower()
    return digest if len(digest) == 64 and all(c in "0123456789abcdef" for c in digest) else None


def parse_manifest(text: str, where, strict: bool = True) -> dict[str, str]:
    """{file name: SHA-256} of a manifest's text (``sha256sum`` lines; a trailing CR is tolerated).

    strict: a line that is not ``<64 hex>  <name>`` (or names a file of another folder), or a name listed twice, is
    a ValueError naming ``where`` and the line; otherwise such lines are passed over (a reader then finds no digest
    for that file, and refuses it)."""
    entries: dict[str, str] = {}
    for number, line in enumerate(text.split("\n"), 1):
        line = line.rstrip("\r")
        if not line:
            continue
        match = _DIGEST_LINE.fullmatch(line)
        problem = ("is not `<64 hex digits>  <file name>`" if match is None
                   else f"lists {match['name']} a second time" if match["name"] in entries else None)
        if problem is None:
            entries[match["name"]] = match["digest"].lower()
        elif strict:
            raise ValueError(f"{where}: line {number} {problem}; restore the file (`git checkout {where}`) or fix it "
                             "by hand")
    return entries


def read_manifest(folder, strict: bool = True) -> dict[str, str]:
    """The entries of ``folder``'s SHA256SUMS ({} if it has none); see ``parse_manifest``."""
    manifest = Path(folder) / MANIFEST_NAME
    try:
        text = manifest.read_text(encoding="utf-8")
    except FileNotFoundError:
        return {}
    except (OSError, UnicodeDecodeError) as error:
        if strict:
            raise ValueError(f"{manifest}: not a readable manifest ({short_error(error)})") from None
        return {}
    return parse_manifest(text, manifest, strict)


def manifest_text(entries: dict[str, str]) -> str:
    """A manifest's text: ``<64 hex>  <name>`` lines sorted by name, LF line ends: what ``sha256sum -c`` reads."""
    for name in entries:
        if _DIGEST_LINE.fullmatch(f"{'0' * 64}  {name}") is None or "\n" in name or "\r" in name:
            raise ValueError(f"{name!r}: not a name a manifest can list (a path, or a newline or a backslash, which "
                             "sha256sum would have to escape): rename it")
    return "".join(f"{entries[name]}  {name}\n" for name in sorted(entries))


def recorded_digest(path) -> str | None:
    """The SHA-256 recorded for ``path`` (64 hex digits), or None if none can be read.

    Its sidecar's if it has one (a file written since its folder was sealed: the newer record), else its line in
    the folder's SHA256SUMS. A sidecar that exists but cannot be read counts as no digest."""
    try:
        return _sidecar_digest(digest_path(path))
    except FileNotFoundError:      # no sidecar (or ``seal`` has just folded it into the manifest, written before)
        return read_manifest(manifest_path(path).parent, strict=False).get(_target(path).name)


def digest_source(path) -> str:
    """Where the digest of ``path`` is read from, for messages: its sidecar's name, or the manifest's."""
    return digest_path(path).name if digest_path(path).exists() else MANIFEST_NAME


def verify_digest(path, kind: str, regenerate: str = DEFAULT_REGENERATE) -> str:
    """Check ``path`` against its recorded digest (``recorded_digest``) before anything reads it; returns its SHA-256.

    kind: what the file is, for the message ("dataset chunk", "actor", ...); regenerate: how to make it again.
    Raises FileNotFoundError (no file) or ValueError, one line naming the file: no (readable) digest, or the bytes
    do not match it (corrupt, truncated, edited, or replaced without its digest).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{kind} not found: {path}")
    expected = recorded_digest(path)
    if expected is None:
        sidecar = digest_path(path).name
        where = (f"{sidecar} cannot be read" if digest_path(path).exists()
                 else f"no {sidecar} beside it, no line for it in {MANIFEST_NAME}")
        raise ValueError(f"{path}: {kind} has no readable digest ({where}: written by an older singlib, or copied "
                         f"without it); {regenerate}, or, if you trust this file, `python -m singlib.files trust "
                         f"{path}`")
    actual = sha256_file(path)
    if actual != expected:
        # Another process may be between the two renames of a new pair: look again once it is done.
        with contextlib.suppress(OSError), _pair_lock(_target(path)):
            expected, actual = recorded_digest(path), sha256_file(path)
    if actual != expected:
        raise ValueError(f"{path}: {kind} is corrupt (its SHA-256 does not match {digest_source(path)}); "
                         f"{regenerate}")
    return actual


def _remove_sidecar(path: Path, digest: str | None = None) -> None:
    """Delete the sidecar of ``path`` (only if it still records ``digest``, when given: a newer one stays, and takes
    precedence over the manifest), under the pair's lock."""
    sidecar = digest_path(path)
    with deferred_signals(), _pair_lock(_target(path)), contextlib.suppress(FileNotFoundError):
        if digest is None or _sidecar_digest(sidecar) == digest:
            sidecar.unlink()


def trust(path) -> Path:
    """Record the current bytes of ``path`` as good, for a file you know is intact; returns the file written.

    In a sealed folder (one with a SHA256SUMS) its line there is set and a sidecar it had is removed, so the folder
    stays sealed; elsewhere its sidecar is (re)written."""
    path = _target(path)
    if not path.is_file():
        raise FileNotFoundError(f"no file at {path}")
    if not is_sealed(path.parent):
        return write_digest(path)
    manifest = path.with_name(MANIFEST_NAME)
    with _pair_lock(manifest):                     # one rewrite of the manifest at a time (seal takes it too)
        entries = read_manifest(path.parent)
        entries[path.name] = sha256_file(path)
        atomic_write_bytes(manifest, manifest_text(entries).encode("utf-8"))
    _remove_sidecar(path)
    return manifest


SEAL_ADVICE = ("not sealed: regenerate it, or, if you changed it on purpose, `python -m singlib.files trust {path}`, "
               "then seal again")
"""How to go on when ``seal`` finds a file that does not match its digest."""


def _seal_plan(folder: Path) -> tuple[dict[str, str], dict[str, str]]:
    """What sealing ``folder`` writes: ({name: digest} of every digested file of the folder, {name: digest} of the
    sidecars folded in), each file checked against its digest first (ValueError naming the first that fails).
    The line of a file that is gone is dropped; a sidecar whose file is gone is left alone (not listed)."""
    listed = read_manifest(folder)
    sidecars = {}
    for sidecar in folder.glob("*" + DIGEST_SUFFIX):
        name = sidecar.name[:-len(DIGEST_SUFFIX)]
        if not name.startswith(".") and sidecar.is_file() and not sidecar.is_symlink() and (folder / name).is_file():
            sidecars[name] = ""                       # (hidden names: our temp and lock files)
    entries = {}
    for name in sorted(set(listed) | set(sidecars)):
        path = folder / name
        if path.is_file():        # its sidecar's digest where it has one, else its line; checked against its bytes
            entries[name] = verify_digest(path, "file to seal", SEAL_ADVICE.format(path=path))
    return entries, {name: entries[name] for name in sidecars}


def _folders_below(folder: Path) -> list[Path]:
    """``folder`` and every folder inside it, sorted (hidden ones and ``__pycache__`` left out)."""
    found = []
    for root, names, _ in os.walk(folder):
        names[:] = sorted(n for n in names if not n.startswith(".") and n != "__pycache__")
        found.append(Path(root))
    return found


def seal(folder, recursive: bool = True) -> list[Path]:
    """Seal a finished folder of committed results or models: one SHA256SUMS in place of its sidecars.

    In ``folder`` (and, recursive, in every folder below it that has digested files: each its own manifest, listing
    the files of that folder only) every sidecar and every line of an existing SHA256SUMS is checked against its
    file, then the manifest is written (atomically; ``sha256sum -c SHA256SUMS`` checks it by hand) and the
    sidecars folded into it are deleted. A sidecar records the newer digest (a file written since the folder was
    sealed): it replaces the file's old line; the line of a file deleted since is dropped. Every folder is checked
    before anything is written: a file that does not match its digest (or whose digest cannot be read) is a
    ValueError naming it, and nothing is sealed. Returns the manifests written or completed (a folder sealed
    already, with no sidecar, is left as it is)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no folder at {folder}: seal names a folder of results or models")
    folders = _folders_below(folder) if recursive else [folder]
    for here in folders:                              # every check first: a refusal leaves every folder as it was
        _seal_plan(here)
    sealed = []
    for here in folders:
        manifest = here / MANIFEST_NAME
        with _pair_lock(manifest):                    # one rewrite of the manifest at a time (trust takes it too)
            entries, sidecars = _seal_plan(here)      # again: what another process wrote meanwhile counts
            if not entries:                           # nothing digested here (any more)
                with contextlib.suppress(FileNotFoundError):
                    manifest.unlink()
                continue
            text = manifest_text(entries).encode("utf-8")
            unchanged = manifest.is_file() and manifest.read_bytes() == text
            if not unchanged:
                atomic_write_bytes(manifest, text)
            for name, digest in sidecars.items():    # after the manifest: a reader always finds one or the other
                _remove_sidecar(here / name, digest)
            if sidecars or not unchanged:
                sealed.append(manifest)
    return sealed


def reseal(folder) -> list[Path]:
    """``seal(folder, recursive=False)`` if ``folder`` is sealed, else nothing: for a command that writes one file into
    a folder it does not own (a record into ``results/twin``): a sealed folder stays sealed, any other keeps the
    file's sidecar."""
    return seal(folder, recursive=False) if is_sealed(folder) else []


def digested_files(folder) -> list[Path]:
    """The files of ``folder`` and every folder below it that have a sidecar or a manifest line (sorted)."""
    found = set()
    for here in _folders_below(Path(folder)):
        found |= {here / name for name in read_manifest(here, strict=False)}
        found |= {here / s.name[:-len(DIGEST_SUFFIX)] for s in here.glob("*" + DIGEST_SUFFIX)
                  if not s.name.startswith(".")}
    return sorted(found)


def digest_of_json(value) -> str:
    """A short SHA-256 (16 hex digits) of a JSON-able value, canonical (sorted keys): e.g. of a config dict."""
    text = json.dumps(plain(value), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------------------------
# Atomic writes
# ------------------------------------------------------------------------------------------------

INTERRUPTING_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM") if hasattr(signal, name))
"""Ctrl-C and a polite kill: the signals ``deferred_signals`` holds back by default."""


@contextlib.contextmanager
def deferred_signals(signals=INTERRUPTING_SIGNALS):
    """Hold ``signals`` back until the block ends: for steps that must not be cut in two.

    A signal that arrives meanwhile is recorded and acted on when the block ends, as it would have been
    (Ctrl-C raises KeyboardInterrupt, SIGTERM ends the process). Python runs signal handlers in the main
    thread only, so elsewhere (a worker's thread) nothing is held back.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = {number: signal.signal(number, lambda got, frame: received.append(got)) for number in signals}
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)
        if received:
            handler = previous[received[0]]
            if callable(handler):
                handler(received[0], None)                 # e.g. KeyboardInterrupt for Ctrl-C
            elif handler in (signal.SIG_DFL, None):
                os.kill(os.getpid(), received[0])          # the default action: end the process


TEMP_SUFFIX = ".tmp"
_TEMP_NAME = re.compile(r"^\.(?P<target>.+)\.(?P<pid>\d+)-[A-Za-z0-9_]+\.tmp$")
"""A temp file of ours: ``.<target name>.<writer's pid>-<random>.tmp`` (``_temp_beside``)."""


def _temp_beside(path: Path) -> tuple[int, str]:
    return tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}-", suffix=TEMP_SUFFIX)


def _named(error: OSError, path: Path) -> OSError:
    """``error`` with ``path`` as its file name when it names none (a full disk's write() or fsync())."""
    if error.errno is not None and not error.filename:
        return OSError(error.errno, error.strerror or str(error), str(path))   # OSError picks the subclass
    return error


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb", digest: bool = False, encoding: str | None = None):
    """Open a temp file beside ``path``; on success fsync it and ``os.replace`` it onto ``path``.

    If anything fails before the replace, the temp file is deleted and ``path`` is untouched; an OSError
    (a full disk: ``[Errno 28] No space left on device``) names ``path``.
    digest: also write ``<path>.sha256``, the SHA-256 of exactly the bytes renamed into place; the sidecar
    is written to its own temp file first, and both renames happen with Ctrl-C held back and under the
    pair's lock (``_pair_lock``), so an interruption or a second writer leaves the old pair or a new pair,
    never a file beside another one's digest. Text modes are UTF-8 unless ``encoding`` says otherwise.
    A ``path`` that is a symbolic link is written through: its target gets the new bytes (and the sidecar beside
    it), the link stays a link.
    """
    path = Path(path)
    if path.is_symlink():
        path = path.resolve()
    if "b" not in mode:
        encoding = encoding or "utf-8"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = _temp_beside(path)
    except OSError as error:
        raise _named(error, path) from None
    sidecar_tmp = None
    try:
        with os.fdopen(fd, mode, encoding=encoding) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)         # mkstemp makes the file 0600
        if digest:
            sidecar_fd, sidecar_tmp = _temp_beside(digest_path(path))
            with os.fdopen(sidecar_fd, "w", encoding="utf-8") as f:
                f.write(f"{sha256_file(tmp)}  {path.name}\n")
                f.flush()
                os.fsync(f.fileno())
            os.chmod(sidecar_tmp, 0o644)
        with deferred_signals(), (_pair_lock(path) if digest else contextlib.nullcontext()):
            os.replace(tmp, path)    # atomic on POSIX and Windows when both are on the same filesystem
            if sidecar_tmp:
                os.replace(sidecar_tmp, digest_path(path))
    except BaseException as error:
        for leftover in (tmp, sidecar_tmp):
            if leftover:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(leftover)
        if isinstance(error, OSError):
            raise _named(error, path) from None
        raise


STALE_SEARCH_DEPTH = 3
"""How many folder levels below an output ``remove_stale_temp_files`` looks into."""


def remove_stale_temp_files(folder, recursive: bool = False, target: str | None = None) -> list[Path]:
    """Delete our temp files in ``folder`` whose writer process is gone (killed mid-write); returns them.

    recursive: in its subfolders too, down to ``STALE_SEARCH_DEPTH`` levels (the deepest singlib writes: a
    reproduction's ``agents/<run>/``), so a folder such as ``--out .`` costs no walk of a whole tree;
    target: only the temp files of that file name (and of its sidecar). A temp file whose writer still
    runs (another singlib process writing there) is left alone.
    """
    folder = Path(folder)
    patterns = ["*/" * depth + ".*" + TEMP_SUFFIX for depth in range(STALE_SEARCH_DEPTH + 1 if recursive else 1)]
    removed = []
    try:
        candidates = [path for pattern in patterns for path in folder.glob(pattern)]
    except OSError:
        return removed
    for candidate in candidates:
        match = _TEMP_NAME.match(candidate.name)
        if not match or (target is not None and match["target"] not in (target, target + DIGEST_SUFFIX)):
            continue
        pid = int(match["pid"])
        if pid != os.getpid() and not pid_alive(pid):
            with contextlib.suppress(OSError):
                candidate.unlink()
                removed.append(candidate)
    return removed


def replace_pair(source, target) -> Path:
    """Move ``source`` onto ``target`` (``os.replace``) and give it ``source``'s digest in ``target``'s sidecar, with
    Ctrl-C held back and under the target pair's lock. A kill between the two (SIGKILL cannot be held back) leaves
    ``target`` new beside ``source``'s sidecar still waiting, which ``singlib.ddpg_training.settle_checkpoints``
    completes."""
    source, target = Path(source), Path(target)
    digest = recorded_digest(source)
    if digest is None:
        raise ValueError(f"{source}: no digest beside it ({digest_path(source).name}) to move with it")
    with deferred_signals(), _pair_lock(target):
        os.replace(source, target)
        write_digest(target, digest)            # the sidecar names its file: written anew, not renamed
        digest_path(source).unlink()
    return target


def atomic_write_bytes(path, data: bytes, digest: bool = False) -> Path:
    """Write a binary file atomically (``digest``: and its sidecar)."""
    with atomic_open(path, "wb", digest=digest) as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path, text: str, digest: bool = False) -> Path:
    """Write a text file atomically, UTF-8 (``digest``: and its sidecar)."""
    with atomic_open(path, "w", digest=digest, encoding="utf-8") as f:
        f.write(text)
    return Path(path)


def atomic_write_csv(path, header, rows, digest: bool = False) -> Path:
    """Write a CSV file (header + rows) atomically; floats are written with repr precision."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return atomic_write_text(path, buffer.getvalue(), digest=digest)


def atomic_write_json(path, obj, indent: int = 2, sort_keys: bool = True, digest: bool = False) -> Path:
    """Write strict JSON atomically (indented; sorted keys by default): ``json_text`` of ``obj``."""
    return atomic_write_text(path, json_text(obj, indent=indent, sort_keys=sort_keys) + "\n", digest=digest)


def atomic_copy(source, target) -> Path:
    """Copy a file atomically, with a sidecar for the copy (the source's own digest is checked when it has one)."""
    source = Path(source)
    if recorded_digest(source) is not None:
        verify_digest(source, "file to copy")
    return atomic_write_bytes(target, source.read_bytes(), digest=True)


def atomic_save_npz(path, arrays: dict) -> Path:
    """``np.savez_compressed`` atomically, with its sidecar."""
    with atomic_open(path, "wb", digest=True) as f:
        np.savez_compressed(f, **arrays)
    return Path(path)


def atomic_save_npy(path, array: np.ndarray) -> Path:
    """``np.save`` atomically, with its sidecar."""
    with atomic_open(path, "wb", digest=True) as f:
        np.save(f, array)
    return Path(path)


def read_json(path, kind: str, regenerate: str = DEFAULT_REGENERATE, digest: bool = True) -> dict:
    """A JSON file singlib wrote, checked against its digest (``digest``); one-line FileNotFoundError or
    ValueError naming the file and what it is."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{kind} not found: {path}")
    if digest:
        verify_digest(path, kind, regenerate)
    try:
        return restore_missing(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: not a readable {kind} ({short_error(error)}); {regenerate}") from None


# ------------------------------------------------------------------------------------------------
# One writer at a time: locks on output folders and files
# ------------------------------------------------------------------------------------------------

LOCK_NAME = ".singlib.lock"
"""The lock file of an output folder, inside it; a file's is ``.<name>.singlib.lock`` beside it."""
PAIR_LOCK_WAIT_S = 30.0
"""How long a writer waits for another one to finish renaming a file and its sidecar (a few microseconds)."""
LOCK_METHOD = "flock" if fcntl is not None else "exclusive-file"
"""How locks are taken: ``flock`` (POSIX; the kernel releases the lock when its holder dies, however it dies)
or ``exclusive-file`` (a lock file that appears, complete, holding its owner's pid and start time; one whose owner
is gone is taken over). The second is the fallback where there is no ``fcntl`` (Windows); tests force it."""
LOCK_PROBE_WAIT_S = 0.2
"""How long ``output_lock`` retries its own flock: another writer's check of nested folders (``_held_by_another``)
holds a lock file for microseconds, which must not read as a second writer."""
UNWRITTEN_LOCK_AGE_S = 2.0
"""An empty or unreadable fallback lock file older than this is free (a holder's is complete from its first
instant, except where the file system has no hard links and it is written just after its creation)."""
TAKEOVER_GUARD_STALE_S = 10.0
"""A take-over guard (``.<lock>.takeover``) older than this was left by a process killed during a take-over, which
lasts microseconds: it is removed."""

_held_lock_files: set[str] = set()
"""The lock files this process holds (absolute paths): its own nested locks are not another writer's."""


class OutputLockedError(OSError):
    """Another process is writing the same output folder or file, or one inside it or around it (raised at once,
    before any work)."""


def pid_alive(pid: int) -> bool:
    """Whether a process with this id runs (on this machine). Never sends a signal."""
    if pid <= 0:
        return False
    if sys.platform == "win32":
        # os.kill(pid, 0) would *terminate* the process on Windows: ask for its exit code instead.
        import ctypes

        kernel32 = ctypes.windll.kernel32
        handle = kernel32.OpenProcess(0x1000, False, pid)        # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return kernel32.GetLastError() == 5                   # ERROR_ACCESS_DENIED: it exists
        code = ctypes.c_ulong()
        try:
            kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
            return code.value == 259                              # STILL_ACTIVE
        finally:
            kernel32.CloseHandle(handle)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:       # it exists, owned by someone else
        return True
    return True


def process_start_time(pid: int) -> str | None:
    """When process ``pid`` started, as an opaque token that tells a reused pid from its first owner: clock ticks
    since boot on Linux (``/proc/<pid>/stat``), the creation time on Windows; None where unknown (another
    platform, or no such process). Two calls for one process give the same token."""
    if sys.platform.startswith("linux"):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text(encoding="utf-8", errors="replace")
        except OSError:
            return None
        fields = stat[stat.rfind(")") + 2:].split()       # the command name, in brackets, may hold spaces
        return fields[19] if len(fields) > 19 else None    # field 22 of proc(5): starttime
    if sys.platform == "win32":
        import ctypes                  # windll exists on Windows only

        kernel32 = ctypes.windll.kernel32
        handle = kernel32.OpenProcess(0x1000, False, pid)        # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return None
        try:
            created, exited, kernel, user = (ctypes.c_ulonglong() for _ in range(4))
            if not kernel32.GetProcessTimes(handle, *(ctypes.byref(t) for t in (created, exited, kernel, user))):
                return None
            return str(created.value)
        finally:
            kernel32.CloseHandle(handle)
    return None


def lock_path_of(path, folder: bool) -> Path:
    """The lock file that guards an output folder (``folder``) or file."""
    path = Path(path)
    return path / LOCK_NAME if folder else path.with_name(f".{path.name}.singlib.lock")


def _lock_record() -> bytes:
    """What a lock file holds: ``"<pid> <start time token or ->\\n"``."""
    return f"{os.getpid()} {process_start_time(os.getpid()) or '-'}\n".encode()


def _holder(lock_file: Path) -> str:
    """Who holds a lock, for the message: "pid 1234" (or "a process that has not written its pid yet")."""
    with contextlib.suppress(OSError, UnicodeDecodeError):
        text = lock_file.read_text(encoding="utf-8").split()
        if text and text[0].isdigit():
            return f"pid {text[0]}"
    return "a process that has not written its pid yet"


def _try_flock(lock_file: Path, blocking_until: float | None) -> int | None:
    """An open, flocked descriptor of ``lock_file`` (created if need be) holding our record, or None if another
    holds it.

    The file's inode is checked after locking: a holder deletes the file before it unlocks, so a waiter
    that locked the deleted file tries again with the new one."""
    while True:
        fd = os.open(lock_file, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if blocking_until is None or time.monotonic() > blocking_until:
                        os.close(fd)
                        return None
                    time.sleep(0.001)
            try:
                same = os.fstat(fd).st_ino == os.stat(lock_file).st_ino
            except FileNotFoundError:
                same = False
            if same:
                try:
                    os.ftruncate(fd, 0)
                    os.write(fd, _lock_record())
                except OSError as error:
                    raise _named(error, lock_file) from None
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)


def _age_s(path: Path) -> float:
    """Seconds since ``path`` was last modified (0 if it cannot be read)."""
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return 0.0


def _fallback_lock_is_free(lock_file: Path, record: bytes | None) -> bool:
    """Whether a fallback lock file with this content (None: unreadable) belongs to no running process: empty,
    unreadable or not a record (and older than ``UNWRITTEN_LOCK_AGE_S``), its pid gone, or its pid now another
    process's (a different start time)."""
    fields = (record or b"").decode("utf-8", errors="replace").split()
    if not fields or not fields[0].isdigit():
        return _age_s(lock_file) > UNWRITTEN_LOCK_AGE_S
    pid = int(fields[0])
    if not pid_alive(pid):
        return True
    recorded = fields[1] if len(fields) > 1 and fields[1] != "-" else None
    now = process_start_time(pid)
    return recorded is not None and now is not None and recorded != now


def _read_record(lock_file: Path) -> bytes | None:
    """A lock file's bytes; None if it cannot be read; FileNotFoundError if it is gone."""
    try:
        return lock_file.read_bytes()
    except FileNotFoundError:
        raise
    except OSError:
        return None


def _take_over(lock_file: Path, seen: bytes | None) -> None:
    """Delete a free fallback lock file, if it still holds what was judged free (``seen``). One process at a time
    does this, under a guard file created with O_EXCL: without it, a second process that judged the same file free
    could delete the lock the first one has just created in its place."""
    guard = lock_file.with_name(f"{lock_file.name}.takeover")
    try:
        guard_fd = os.open(guard, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        if _age_s(guard) > TAKEOVER_GUARD_STALE_S:
            with contextlib.suppress(FileNotFoundError):
                guard.unlink()                  # its process was killed in the middle of a take-over
        return                                  # another process is taking it over: look again
    try:
        with contextlib.suppress(FileNotFoundError):
            if _read_record(lock_file) == seen:
                lock_file.unlink()
    finally:
        os.close(guard_fd)
        with contextlib.suppress(FileNotFoundError):
            guard.unlink()


def _create_complete(lock_file: Path) -> int | None:
    """Create ``lock_file`` holding our record, complete from its first instant (a temp file hard-linked into
    place): an open descriptor of it, or None if it exists. Where the file system has no hard links, O_EXCL and a
    write just after (an empty file in between, which ``UNWRITTEN_LOCK_AGE_S`` covers)."""
    fd, temp = _temp_beside(lock_file)
    try:
        os.write(fd, _lock_record())
        try:
            os.link(temp, lock_file)
            return fd
        except FileExistsError:
            os.close(fd)
            return None
        except OSError:                     # no hard links on this file system
            os.close(fd)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temp)
    try:
        fd = os.open(lock_file, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return None
    os.write(fd, _lock_record())
    return fd


def _try_exclusive_file(lock_file: Path, blocking_until: float | None) -> int | None:
    """The fallback: create ``lock_file`` (None if it exists and its owner runs); a lock file whose owner is gone
    (killed: nothing removed it), or an empty or unreadable one, is taken over (``_take_over``) and the creation
    tried again."""
    while True:
        fd = _create_complete(lock_file)
        if fd is not None:
            return fd
        try:
            record = _read_record(lock_file)
        except FileNotFoundError:
            continue                                # released meanwhile
        if _fallback_lock_is_free(lock_file, record):
            _take_over(lock_file, record)
            continue
        if blocking_until is None or time.monotonic() > blocking_until:
            return None
        time.sleep(0.001)


def _held_by_another(lock_file: Path) -> bool:
    """Whether another process holds ``lock_file`` now (``LOCK_METHOD``); this process's own locks never count."""
    if str(lock_file.absolute()) in _held_lock_files:
        return False
    if LOCK_METHOD == "flock":
        try:
            fd = os.open(lock_file, os.O_RDONLY)
        except OSError:
            return False                            # gone (released), or not ours to read
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        finally:
            os.close(fd)                            # a probe: closing releases it at once
        return False
    try:
        record = _read_record(lock_file)
    except FileNotFoundError:
        return False
    return not _fallback_lock_is_free(lock_file, record)


def _nested_holder(path: Path, folder: bool) -> Path | None:
    """A lock file another process holds on a folder around ``path`` (any ancestor), or, for a folder, on a folder
    or file inside it; None if there is none."""
    path = path.absolute()
    for ancestor in path.parents:
        candidate = ancestor / LOCK_NAME
        if candidate.exists() and _held_by_another(candidate):
            return candidate
    if folder:
        for root, _, names in os.walk(path):
            for name in names:
                if name.endswith(".singlib.lock") and _held_by_another(Path(root) / name):
                    return Path(root) / name
    return None


@contextlib.contextmanager
def _lock_file(lock_file: Path, blocking_until: float | None = None):
    """Hold ``lock_file`` (``LOCK_METHOD``) for the block; yields True, or False if another process holds it
    (``blocking_until``: a ``time.monotonic()`` up to which to wait for it). The file holds our pid and start
    time and is removed on release."""
    take = _try_flock if LOCK_METHOD == "flock" else _try_exclusive_file
    fd = take(lock_file, blocking_until)
    if fd is None:
        yield False
        return
    key = str(lock_file.absolute())
    _held_lock_files.add(key)
    try:
        yield True
    finally:
        _held_lock_files.discard(key)
        with contextlib.suppress(FileNotFoundError):
            lock_file.unlink()                    # before unlocking: see _try_flock
        os.close(fd)                              # closing releases the flock


@contextlib.contextmanager
def _pair_lock(path: Path):
    """Serialise the two renames of ``path`` and its sidecar with other processes (waits up to
    ``PAIR_LOCK_WAIT_S``); an OSError (a read-only folder) goes to the caller."""
    lock_file = path.with_name(f".{path.name}.pair.lock")
    with _lock_file(lock_file, blocking_until=time.monotonic() + PAIR_LOCK_WAIT_S) as held:
        if not held:
            raise OutputLockedError(f"{path}: another process ({_holder(lock_file)}) has been renaming this file "
                                    f"and its digest for {PAIR_LOCK_WAIT_S:.0f} s; is it stuck? ({lock_file})")
        yield


def _refusal(path: Path, kind: str, lock_file: Path, where: str) -> OutputLockedError:
    """The one line of a refused lock: who holds which lock file, and, for the fallback's files, which to delete if
    that process is not a singlib command any more."""
    hint = (f"; if no singlib command runs, delete {lock_file}" if LOCK_METHOD == "exclusive-file"
            else f" (lock file {lock_file})")
    return OutputLockedError(f"{path}: another singlib process ({_holder(lock_file)}) is writing {where}; wait for "
                             f"it to end or use another --out{hint}")


@contextlib.contextmanager
def output_lock(path, kind: str, folder: bool):
    """``with output_lock(out, "dataset", folder=True):`` -- this process is the only singlib writer of ``out``.

    folder=True: ``path`` is a folder (created if missing; removed again on exit if it is still empty, e.g.
    after an error), locked by ``<path>/.singlib.lock``; False: a file, locked by ``.<name>.singlib.lock``
    beside it. Non-blocking: if another process holds the lock, or a lock on a folder around ``path`` (a
    ``reproduce`` writing the run folder a ``collect --out RUN/dataset`` names), or, for a folder, a lock inside it,
    OutputLockedError (one line naming the holder's pid and the lock file) at once. This process's own nested locks
    are allowed (``train-all`` locks its folder and every agent folder in it). The lock is taken first and the
    nested ones checked after, so of two processes starting at once one at least sees the other. On success the
    stale temp files of dead writers are removed (in the folder and below it, or beside the file). The lock ends
    with the block, or with the process (``flock``: whatever kills it; the fallback's lock file of a killed
    process is taken over as stale).
    """
    path = Path(path)
    created = []
    target_folder = path if folder else path.parent
    missing = target_folder
    while not missing.exists() and missing != missing.parent:
        created.append(missing)
        missing = missing.parent
    target_folder.mkdir(parents=True, exist_ok=True)
    lock_file = lock_path_of(path, folder)
    try:
        with _lock_file(lock_file, blocking_until=time.monotonic() + LOCK_PROBE_WAIT_S) as held:
            if not held:
                raise _refusal(path, kind, lock_file, f"this {kind}")
            nested = _nested_holder(path, folder)
            if nested is not None:
                around = nested.parent in path.absolute().parents
                where = f"the folder {nested.parent} around it" if around else "inside this folder"
                raise _refusal(path, kind, nested, where)
            if folder:
                remove_stale_temp_files(path, recursive=True)
            else:
                remove_stale_temp_files(path.parent, target=path.name)
            yield path
    finally:
        for empty in created:                      # innermost first: only folders this call made, still empty
            with contextlib.suppress(OSError):
                empty.rmdir()


# ------------------------------------------------------------------------------------------------
# Output locations and OS errors
# ------------------------------------------------------------------------------------------------

class OutputLocationError(OSError):
    """The place a command was told to write to cannot be written (raised before any work starts)."""


def check_writable(path, kind: str, folder: bool = False) -> Path:
    """Fail now, with one line, if ``kind`` (e.g. "evaluation results") cannot be written at ``path``.

    folder=False: ``path`` is a file to be (over)written; True: a folder to create or add files to.
    Creates nothing that stays: it writes (and deletes) a probe file in the nearest folder of the path that
    exists, the one the write would create the rest in. So a read-only disk, a path under a regular file,
    a name taken by a folder (or by a file, for a folder), and a missing permission are all found before
    hours of work are done. Raises OutputLocationError (an OSError) whose message names the path.
    """
    path = Path(path)
    preposition = "into" if folder else "to"
    if folder and path.exists() and not path.is_dir():
        raise OutputLocationError(f"cannot write the {kind} into {path}: it is a file, not a folder")
    if not folder and path.is_dir():
        raise OutputLocationError(f"cannot write the {kind} to {path}: it is a folder (name a file)")
    existing = (path if folder else path.parent).absolute()
    while not existing.exists():             # the folders the write will create: the nearest one there is
        existing = existing.parent
    if not existing.is_dir():
        raise OutputLocationError(f"cannot write the {kind} {preposition} {path}: {existing} is a file, not a folder")
    try:
        fd, probe = tempfile.mkstemp(dir=existing, prefix=".singlib-write-check.", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        if isinstance(error, FileNotFoundError):      # e.g. /proc: a folder, but it takes no new files
            reason = f"the folder {existing} takes no new files"
        raise OutputLocationError(f"cannot write the {kind} {preposition} {path}: {reason}") from None
    return path


def describe_os_error(error: OSError) -> str:
    """Any OSError as one line naming its path(s): "<path>: <reason>" (a singlib message passes as it is)."""
    if error.errno is None or not error.filename:          # our own message, or no path to name
        return str(error) if error.errno is None else f"{error.strerror or error}"
    names = f"{error.filename}" + (f" -> {error.filename2}" if error.filename2 else "")
    return f"{names}: {error.strerror}"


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
    """``torch.save(obj)`` to ``path`` atomically, with its sidecar.

    The file is serialised in memory first and then written like any other: a full disk is an OSError
    naming ``path`` (torch's own writer turns it into a RuntimeError about its zip container), and the old
    file stays as it was.
    """
    import torch  # heavy: only the learning stages need it (see the module docstring)

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return atomic_write_bytes(path, buffer.getbuffer(), digest=True)


def load_torch_file(path, expected_format: str, kind: str, regenerate: str = DEFAULT_REGENERATE) -> dict:
    """Check a singlib torch file against its digest, ``torch.load(weights_only=True)`` it, check its format.

    Raises FileNotFoundError (missing file) or ValueError naming the file, what it is and ``regenerate``
    (how to make it again): no digest or not matching it, unreadable, not a dict with a 'format' key,
    or another format version than ``expected_format``.
    """
    import torch  # heavy: only the learning stages need it (see the module docstring)

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{kind} file not found: {path}")
    verify_digest(path, f"{kind} file", regenerate)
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


USAGE = """usage: python -m singlib.files trust FILE... | check FILE_OR_FOLDER... | seal FOLDER...
  trust  record the current bytes of each FILE as good (its line in a sealed folder's SHA256SUMS, else its sidecar)
  check  verify each FILE, or every digested file in each FOLDER and below it, against its digest
  seal   check every file of each FOLDER and below it, then write one SHA256SUMS a folder in place of the sidecars"""


def _one_line(error: OSError | ValueError) -> str:
    """A refusal of ``python -m singlib.files`` as the line it prints."""
    return describe_os_error(error) if isinstance(error, OSError) and error.errno else str(error)


def _run_command(command: str, name: str) -> None:
    """One argument of ``python -m singlib.files``: prints what it did; raises OSError or ValueError on a refusal."""
    if command == "trust":
        print(f"recorded the digest of {name} in {trust(name)}")
    elif command == "seal":
        sealed = seal(name)
        for manifest in sealed:
            print(f"sealed {manifest.parent}: {len(read_manifest(manifest.parent))} files in {manifest.name}")
        manifests = len(list(Path(name).rglob(MANIFEST_NAME)))
        print(f"{name}: {len(sealed)} folders sealed now, {manifests - len(sealed)} were sealed already")
    elif Path(name).is_dir():
        files = digested_files(name)
        failed = 0
        for path in files:                            # every file named that fails, one line each
            try:
                verify_digest(path, "file")
            except (OSError, ValueError) as error:
                print(_one_line(error), file=sys.stderr)
                failed += 1
        if failed:
            raise ValueError(f"{name}: {failed} of {len(files)} digested files failed the check")
        print(f"{name}: {len(files)} files OK")
    else:
        verify_digest(name, "file")
        print(f"{name}: OK")


def _main(argv: list[str]) -> int:
    """``python -m singlib.files trust|check|seal ...``: write or check digests by hand (``USAGE``)."""
    if len(argv) < 2 or argv[0] not in ("trust", "check", "seal"):
        print(USAGE, file=sys.stderr)
        return 2
    status = 0
    for name in argv[1:]:
        try:
            _run_command(argv[0], name)
        except (OSError, ValueError) as error:
            print(_one_line(error), file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
