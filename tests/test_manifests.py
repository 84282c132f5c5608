"""One SHA256SUMS a folder for the committed results and the shipped models (``singlib.files.seal``).

Run folders (written file by file, resumable, killed at any moment) keep a sidecar beside each file; a finished folder
that is committed or shipped is *sealed*: one manifest in ``sha256sum -c`` format lists the digests of its files, and
every read checks a file against its sidecar if it has one, else against its line there (docs/files-and-processes.md).
"""

import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

from singlib.evaluation import load_results
from singlib.files import (DIGEST_SUFFIX, MANIFEST_NAME, atomic_write_json, digest_path, manifest_text, read_json,
                           read_manifest, recorded_digest, seal, sha256_file, trust, verify_digest)
from singlib.reproduce import load_evaluations

REPOSITORY = Path(__file__).resolve().parents[1]
IN_A_GIT_CHECKOUT = (REPOSITORY / ".git").exists() and shutil.which("git") is not None
SEALED = ("results", "singlib/models")
"""The committed folders: every folder below these that holds files is sealed."""
needs_sha256sum = pytest.mark.skipif(shutil.which("sha256sum") is None, reason="needs the sha256sum program")


def change_one_byte(path: Path, where: int = 10) -> None:
    data = bytearray(path.read_bytes())
    data[where] = ord("7") if data[where] != ord("7") else ord("8")
    path.write_bytes(bytes(data))


def files_module(*args):
    """``python -m singlib.files ARGS``; its stderr without runpy's warning that ``singlib`` imports ``singlib.files``
    itself (harmless: the module runs as ``__main__``)."""
    run = subprocess.run([sys.executable, "-m", "singlib.files", *map(str, args)], capture_output=True, text=True)
    run.stderr = "".join(line for line in run.stderr.splitlines(keepends=True) if not line.startswith("<frozen runpy>"))
    return run


def sealed_folder(folder: Path, names=("a.json", "b.json")) -> Path:
    for i, name in enumerate(names):
        atomic_write_json(folder / name, {"value": i}, digest=True)
    seal(folder)
    return folder


# --- the committed folders ------------------------------------------------------------------------------------------

@pytest.mark.skipif(not IN_A_GIT_CHECKOUT, reason="needs a git checkout to list the committed files")
def test_every_committed_folder_is_sealed_and_lists_exactly_its_files():
    tracked = subprocess.run(["git", "ls-files", *SEALED], cwd=REPOSITORY, capture_output=True, text=True,
                             check=True).stdout.splitlines()
    assert not [name for name in tracked if name.endswith(DIGEST_SUFFIX)], "a sidecar is committed: seal its folder"
    by_folder = defaultdict(set)
    for name in tracked:
        by_folder[Path(name).parent].add(Path(name).name)
    assert len(by_folder) >= 100
    for folder, names in sorted(by_folder.items()):
        assert MANIFEST_NAME in names, f"{folder} has no {MANIFEST_NAME}: python -m singlib.files seal {folder}"
        entries = read_manifest(REPOSITORY / folder)
        assert set(entries) == names - {MANIFEST_NAME}, folder
        manifest = (REPOSITORY / folder / MANIFEST_NAME).read_bytes()
        assert manifest == manifest_text(entries).encode("utf-8"), f"{folder}: sorted, LF, sha256sum's format"


def test_gitattributes_keeps_the_manifests_lf_and_the_listed_files_byte_exact():
    if not IN_A_GIT_CHECKOUT:
        pytest.skip("needs git to read the attributes")
    checked = subprocess.run(["git", "check-attr", "text", "eol", "--", "results/paper/SHA256SUMS",
                              "singlib/models/SHA256SUMS", "results/paper/results.md", "singlib/models/log_rl.csv"],
                             cwd=REPOSITORY, capture_output=True, text=True, check=True).stdout
    assert "results/paper/SHA256SUMS: text: set" in checked and "results/paper/SHA256SUMS: eol: lf" in checked
    assert "singlib/models/SHA256SUMS: eol: lf" in checked
    assert "results/paper/results.md: text: unset" in checked and "singlib/models/log_rl.csv: text: unset" in checked


@needs_sha256sum
def test_sha256sum_checks_every_committed_folder():
    manifests = sorted(p for root in SEALED for p in (REPOSITORY / root).rglob(MANIFEST_NAME))
    assert len(manifests) >= 100
    for manifest in manifests:
        run = subprocess.run(["sha256sum", "-c", "--quiet", "--strict", MANIFEST_NAME], cwd=manifest.parent,
                             capture_output=True, text=True)
        assert run.returncode == 0, f"{manifest.parent}: {run.stdout}{run.stderr}"


def test_a_committed_results_folder_with_one_changed_byte_is_refused(tmp_path):
    folder = tmp_path / "paper"
    shutil.copytree(REPOSITORY / "results" / "paper", folder)
    assert not list(folder.rglob("*" + DIGEST_SUFFIX))
    load_evaluations(folder / "evaluations")                       # the copy loads as it is
    record = folder / "evaluations" / "rl-es_1.json"
    change_one_byte(record, where=record.stat().st_size // 2)
    with pytest.raises(ValueError) as refused:
        load_evaluations(folder / "evaluations")
    message = str(refused.value)
    assert "\n" not in message and message.startswith(f"{record}: ") and "is corrupt" in message, message
    assert f"does not match {MANIFEST_NAME}" in message
    with pytest.raises(ValueError, match=r"rl-es_1\.json: evaluation results is corrupt"):
        load_results(record)
    aggregates = folder / "aggregates.json"
    change_one_byte(aggregates)
    with pytest.raises(ValueError, match=r"aggregates\.json: aggregates is corrupt"):
        read_json(aggregates, "aggregates")
    run = files_module("check", folder)                             # by hand: every file that fails, one line each
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert run.stderr.splitlines()[:2] == [f"{aggregates}: file is corrupt (its SHA-256 does not match SHA256SUMS); "
                                           "regenerate it with the singlib command that wrote it",
                                           f"{record}: file is corrupt (its SHA-256 does not match SHA256SUMS); "
                                           "regenerate it with the singlib command that wrote it"]
    assert run.stderr.splitlines()[2].startswith(f"{folder}: 2 of ") and len(run.stderr.splitlines()) == 3


def test_a_shipped_model_folder_copied_with_one_changed_byte_is_refused(tmp_path):
    from singlib.autoencoder import load_autoencoder
    from singlib.files import PACKAGE_ROOT

    models = tmp_path / "models"
    shutil.copytree(PACKAGE_ROOT / "models", models)
    load_autoencoder(models / "autoencoder.pt")
    change_one_byte(models / "autoencoder.pt", where=5000)
    with pytest.raises(ValueError, match=r"autoencoder\.pt: autoencoder file is corrupt \(its SHA-256 does not match "
                                         r"SHA256SUMS\)"):
        load_autoencoder(models / "autoencoder.pt")


# --- seal, trust, and the sidecar's precedence ----------------------------------------------------------------------

def test_seal_writes_one_manifest_a_folder_in_sha256sum_format(tmp_path):
    atomic_write_json(tmp_path / "b.json", {"b": 1}, digest=True)
    atomic_write_json(tmp_path / "a.json", {"a": 1}, digest=True)
    atomic_write_json(tmp_path / "sub" / "c.json", {"c": 1}, digest=True)
    (tmp_path / "notes.txt").write_text("no digest: not listed\n", encoding="utf-8")
    (tmp_path / "empty").mkdir()
    assert seal(tmp_path) == [tmp_path / MANIFEST_NAME, tmp_path / "sub" / MANIFEST_NAME]
    assert (tmp_path / MANIFEST_NAME).read_bytes() == (
        f"{sha256_file(tmp_path / 'a.json')}  a.json\n{sha256_file(tmp_path / 'b.json')}  b.json\n").encode()
    assert read_manifest(tmp_path / "sub") == {"c.json": sha256_file(tmp_path / "sub" / "c.json")}
    assert not list(tmp_path.rglob("*" + DIGEST_SUFFIX)) and not (tmp_path / "empty" / MANIFEST_NAME).exists()
    assert not [p for p in tmp_path.rglob(".*")], "no lock or temp file left behind"
    assert read_json(tmp_path / "sub" / "c.json", "record") == {"c": 1}
    assert seal(tmp_path) == []                                    # sealed already: nothing to do


@needs_sha256sum
def test_sha256sum_checks_a_sealed_folder_and_finds_a_changed_byte(tmp_path):
    sealed_folder(tmp_path)
    assert subprocess.run(["sha256sum", "-c", "--strict", MANIFEST_NAME], cwd=tmp_path).returncode == 0
    change_one_byte(tmp_path / "b.json", where=3)
    run = subprocess.run(["sha256sum", "-c", MANIFEST_NAME], cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode == 1 and "b.json: FAILED" in run.stdout


def test_seal_refuses_a_file_that_does_not_match_its_sidecar_and_writes_nothing(tmp_path):
    atomic_write_json(tmp_path / "a.json", {"a": 1}, digest=True)
    atomic_write_json(tmp_path / "deep" / "b.json", {"b": 1}, digest=True)
    change_one_byte(tmp_path / "deep" / "b.json", where=3)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    with pytest.raises(ValueError) as refused:
        seal(tmp_path)
    message = str(refused.value)
    assert "\n" not in message and message.startswith(f"{tmp_path / 'deep' / 'b.json'}: file to seal is corrupt")
    assert "b.json.sha256" in message and "not sealed" in message
    assert sorted(p.name for p in tmp_path.rglob("*")) == before    # the good folder above it was not sealed either
    run = files_module("seal", tmp_path)
    assert run.returncode == 1 and "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert "b.json: file to seal is corrupt" in run.stderr


def test_seal_refuses_a_file_that_no_longer_matches_its_line(tmp_path):
    sealed_folder(tmp_path)
    change_one_byte(tmp_path / "a.json", where=3)
    with pytest.raises(ValueError, match=r"a\.json: file to seal is corrupt \(its SHA-256 does not match SHA256SUMS\)"):
        seal(tmp_path)


def test_a_newer_sidecar_takes_precedence_and_seal_folds_it_in(tmp_path):
    sealed_folder(tmp_path)
    old_line = read_manifest(tmp_path)["a.json"]
    atomic_write_json(tmp_path / "a.json", {"value": "new"}, digest=True)     # a write into a sealed folder
    assert digest_path(tmp_path / "a.json").exists() and read_manifest(tmp_path)["a.json"] == old_line
    assert recorded_digest(tmp_path / "a.json") == sha256_file(tmp_path / "a.json")
    assert read_json(tmp_path / "a.json", "record") == {"value": "new"}      # the sidecar decides, not the old line
    atomic_write_json(tmp_path / "c.json", {"value": 2}, digest=True)         # a new file
    assert seal(tmp_path) == [tmp_path / MANIFEST_NAME]
    assert read_manifest(tmp_path) == {name: sha256_file(tmp_path / name) for name in ("a.json", "b.json", "c.json")}
    assert not list(tmp_path.glob("*" + DIGEST_SUFFIX))


def test_resealing_after_an_older_singlib_published_into_a_sealed_tree(tmp_path):
    """What an older singlib (sidecars only) leaves in a sealed results/ tree: rewritten records beside the manifest,
    and a new agent folder with sidecars only; one ``seal`` of the tree puts it right."""
    results = tmp_path / "results"
    sealed_folder(results / "paper" / "agents" / "rl_seed3", ("config.json", "report.json"))
    sealed_folder(results / "paper", ("aggregates.json",))
    for path in (results / "paper" / "aggregates.json", results / "paper" / "agents" / "rl_seed3" / "report.json",
                 results / "paper" / "agents" / "rl_seed5" / "report.json"):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text('{"rewritten": true}\n', encoding="utf-8")
        path.with_name(path.name + DIGEST_SUFFIX).write_text(f"{sha256_file(path)}  {path.name}\n", encoding="utf-8")
    run = files_module("seal", results)
    assert run.returncode == 0, run.stderr
    assert "results: 3 folders sealed now, 0 were sealed already" in run.stdout
    assert not list(results.rglob("*" + DIGEST_SUFFIX))
    for folder in ("paper", "paper/agents/rl_seed3", "paper/agents/rl_seed5"):
        assert all(verify_digest(results / folder / name, "record") for name in read_manifest(results / folder))
    assert read_json(results / "paper" / "aggregates.json", "aggregates") == {"rewritten": True}


def test_trust_in_a_sealed_folder_sets_its_line_and_leaves_no_sidecar(tmp_path):
    sealed_folder(tmp_path)
    edited = tmp_path / "b.json"
    edited.write_text('{"value": "edited on purpose"}\n', encoding="utf-8")
    with pytest.raises(ValueError, match=r"b\.json: record is corrupt"):
        read_json(edited, "record")
    run = files_module("trust", edited)
    assert run.returncode == 0 and MANIFEST_NAME in run.stdout, run.stderr
    assert not digest_path(edited).exists() and read_manifest(tmp_path)["b.json"] == sha256_file(edited)
    assert read_json(edited, "record") == {"value": "edited on purpose"}
    outside = tmp_path / "unsealed" / "x.bin"                              # elsewhere: a sidecar, as before
    outside.parent.mkdir()
    outside.write_bytes(b"abc")
    assert trust(outside) == digest_path(outside)


def test_a_file_with_neither_a_sidecar_nor_a_line_is_refused(tmp_path):
    sealed_folder(tmp_path)
    stranger = tmp_path / "stranger.json"
    stranger.write_text("{}\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"stranger\.json: record has no readable digest \(no stranger\.json\.sha256 "
                                         r"beside it, no line for it in SHA256SUMS.*singlib\.files trust"):
        read_json(stranger, "record")


def test_seal_drops_the_line_of_a_deleted_file(tmp_path):
    sealed_folder(tmp_path)
    (tmp_path / "a.json").unlink()
    assert seal(tmp_path) == [tmp_path / MANIFEST_NAME]
    assert set(read_manifest(tmp_path)) == {"b.json"}
    (tmp_path / "b.json").unlink()
    seal(tmp_path)
    assert not (tmp_path / MANIFEST_NAME).exists()                 # nothing digested left: no manifest


def test_a_damaged_manifest_line_is_refused_for_that_file_and_named_by_seal(tmp_path):
    sealed_folder(tmp_path)
    manifest = tmp_path / MANIFEST_NAME
    lines = manifest.read_text(encoding="utf-8").splitlines(keepends=True)
    manifest.write_text(lines[0][:20] + "\n" + lines[1], encoding="utf-8")     # a.json's line cut short
    with pytest.raises(ValueError, match=r"a\.json: record has no readable digest"):
        read_json(tmp_path / "a.json", "record")
    assert read_json(tmp_path / "b.json", "record") == {"value": 1}            # the other lines still count
    with pytest.raises(ValueError, match=r"SHA256SUMS: line 1 is not `<64 hex digits>  <file name>`"):
        seal(tmp_path)
