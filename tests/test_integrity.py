"""Nothing corrupt loads: every artefact singlib writes carries a SHA-256 sidecar that every load checks first,
dataset chunks carry their own provenance, and caches are keyed on what they were computed from."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from singlib import SingulationConfig
from singlib.actor_input import ActorInput, actor_inputs_per_state
from singlib.agents import MODEL_DIR, LearnedPolicy
from singlib.autoencoder import AutoencoderConfig, ConvAutoencoder, LatentScaler, load_autoencoder, save_autoencoder
from singlib.dataset import collect, load_dataset
from singlib.ddpg import DDPGAgent, DDPGConfig
from singlib.ddpg_training import load_actor, save_actor, train_ddpg
from singlib.evaluation import load_results, save_results
from singlib.files import (MANIFEST_NAME, digest_path, digested_files, read_manifest, recorded_digest, sha256_file,
                           trust, verify_digest)

REPOSITORY = Path(__file__).resolve().parents[1]
TINY_DDPG = DDPGConfig(hidden=(16, 16), epochs=1, batch_size=16, seed=0)

posix_signals = pytest.mark.skipif(sys.platform == "win32", reason="os.kill(pid, SIGINT) ends the process on Windows")


def flip_bits(path: Path, n_bits: int, seed: int = 0):
    """Flip ``n_bits`` random bits of a file in place (the file's digest sidecar is left as it was)."""
    data = bytearray(path.read_bytes())
    rng = np.random.default_rng(seed)
    for position in rng.choice(len(data) * 8, size=n_bits, replace=False):
        data[position // 8] ^= 1 << int(position % 8)
    path.write_bytes(bytes(data))


def one_line(message: str) -> bool:
    return "\n" not in message.strip()


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    folder = tmp_path_factory.mktemp("integrity") / "data"
    collect(40, folder, seed=3, workers=1, episodes_per_chunk=4, progress=False)
    return folder


@pytest.fixture(scope="module")
def tiny_autoencoder(tmp_path_factory):
    config = AutoencoderConfig(latent_dim=16)
    path = tmp_path_factory.mktemp("ae") / "ae.pt"
    return save_autoencoder(path, ConvAutoencoder(config), LatentScaler(np.zeros(16), np.ones(16)), config)


# --- torch files: actor, checkpoints, autoencoder ------------------------------------------------

@pytest.mark.parametrize("n_bits", [1, 1000])
def test_a_flipped_bit_in_an_actor_is_refused_naming_the_file(tmp_path, n_bits):
    path = save_actor(tmp_path / "actor.pt", DDPGAgent(TINY_DDPG))
    flip_bits(path, n_bits)
    with pytest.raises(ValueError, match=r"actor\.pt: actor file is corrupt") as caught:
        load_actor(path)
    assert "train it again" in str(caught.value) and one_line(str(caught.value))


def test_a_flipped_bit_in_last_pt_stops_the_resume(tmp_path):
    rng = np.random.default_rng(0)
    n = 40
    data = {"actor_obs": rng.normal(size=(n, 8)).astype(np.float32), "action": rng.uniform(-1, 1, (n, 2)),
            "reward": rng.normal(size=n).astype(np.float32), "done": rng.random(n) < 0.2,
            "next_actor_obs": rng.normal(size=(n, 8)).astype(np.float32),
            "full_state": rng.normal(size=(n, 144)).astype(np.float32),
            "next_full_state": rng.normal(size=(n, 144)).astype(np.float32)}
    train_ddpg(data, TINY_DDPG, checkpoint_dir=tmp_path, progress=False)
    flip_bits(tmp_path / "last.pt", 1, seed=3)
    with pytest.raises(ValueError, match=r"last\.pt: DDPG checkpoint file is corrupt.*from scratch"):
        train_ddpg(data, DDPGConfig(**{**TINY_DDPG.to_dict(), "epochs": 2}), checkpoint_dir=tmp_path, progress=False)
    flip_bits(tmp_path / "best.pt", 1, seed=4)
    with pytest.raises(ValueError, match=r"best\.pt: .*corrupt"):
        load_actor(tmp_path / "best.pt")


def test_an_autoencoder_without_or_with_a_wrong_digest_is_refused(tiny_autoencoder, tmp_path):
    copy = tmp_path / "ae.pt"
    shutil.copyfile(tiny_autoencoder, copy)                    # copied without its sidecar
    with pytest.raises(ValueError, match=r"ae\.pt: autoencoder file has no readable digest.*singlib\.files trust"):
        load_autoencoder(copy)
    trust(copy)                                                # the user vouches for it: loads
    load_autoencoder(copy)
    flip_bits(copy, 1)
    with pytest.raises(ValueError, match=r"ae\.pt: autoencoder file is corrupt.*train-ae"):
        load_autoencoder(copy)


def test_the_shipped_models_match_their_digests_and_a_damaged_copy_is_refused(tmp_path):
    shipped = sorted(p for p in MODEL_DIR.iterdir() if p.name != MANIFEST_NAME and not p.name.startswith("."))
    assert {p.name for p in shipped} >= {"autoencoder.pt", "actor_rl.pt", "actor_rl-es.pt", "actor_rl-les.pt"}
    assert set(read_manifest(MODEL_DIR)) == {p.name for p in shipped}     # one sealed folder: every file listed
    for path in shipped:
        assert verify_digest(path, "shipped model") == sha256_file(path), path.name
    damaged = tmp_path / "actor_rl.pt"
    shutil.copyfile(MODEL_DIR / "actor_rl.pt", damaged)
    shutil.copyfile(MODEL_DIR / MANIFEST_NAME, tmp_path / MANIFEST_NAME)
    LearnedPolicy.load(damaged)
    flip_bits(damaged, 1, seed=7)
    with pytest.raises(ValueError, match=r"actor_rl\.pt: actor file is corrupt \(its SHA-256 does not match SHA256SUM"):
        LearnedPolicy.load(damaged)


def test_every_torch_load_is_weights_only():
    """torch.load runs pickled code unless weights_only=True: every call in the repository passes it."""
    offenders = []
    for path in [*REPOSITORY.glob("singlib/*.py"), *REPOSITORY.glob("experiments/*.py"),
                 *REPOSITORY.glob("benchmarks/*.py")]:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if "torch.load(" in line and "weights_only=True" not in line:
                offenders.append(f"{path.name}:{number}")
    assert offenders == []


# --- dataset chunks ------------------------------------------------------------------------------

def test_every_byte_flip_in_a_chunk_is_named(small_dataset, tmp_path):
    folder = tmp_path / "data"
    shutil.copytree(small_dataset, folder)
    chunk = folder / "chunk_00000.npz"
    good = chunk.read_bytes()
    rng = np.random.default_rng(0)
    for _ in range(300):
        damaged = bytearray(good)
        damaged[int(rng.integers(len(damaged)))] ^= 1 << int(rng.integers(8))
        chunk.write_bytes(bytes(damaged))
        with pytest.raises(ValueError, match=r"chunk_00000\.npz: dataset chunk is corrupt.*singlib collect"):
            load_dataset(folder)
    chunk.write_bytes(good)
    load_dataset(folder)


def test_chunks_carry_their_provenance_and_a_foreign_resume_is_refused(small_dataset, tmp_path):
    with np.load(small_dataset / "chunk_00001.npz") as chunk:
        assert (int(chunk["seed"]), int(chunk["chunk"]), int(chunk["episodes_per_chunk"])) == (3, 1, 4)
        assert str(chunk["format"]) == "singlib.dataset/2" and len(str(chunk["config_digest"])) == 16
    for other, message in (({"seed": 4, "episodes_per_chunk": 4}, "seed 3 \\(this collection: 4\\)"),
                           ({"seed": 3, "episodes_per_chunk": 5}, "episodes_per_chunk 4 \\(this collection: 5\\)"),
                           ({"seed": 3, "episodes_per_chunk": 4, "config": SingulationConfig(max_steps=10)},
                            "config_digest")):
        folder = tmp_path / f"mixed{len(list(tmp_path.iterdir()))}"
        shutil.copytree(small_dataset, folder)
        (folder / "manifest.json").unlink()                    # a lost manifest must not let two collections mix
        before = {p.name: p.read_bytes() for p in folder.iterdir()}
        with pytest.raises(ValueError, match=rf"chunk_00000\.npz was collected with other settings: .*{message}"):
            collect(80, folder, workers=1, progress=False, **other)
        assert {p.name: p.read_bytes() for p in folder.iterdir()} == before, "nothing was written"


def test_a_format_1_chunk_asks_to_collect_again(small_dataset, tmp_path):
    folder = tmp_path / "old"
    shutil.copytree(small_dataset, folder)
    chunk = folder / "chunk_00000.npz"
    with np.load(chunk) as data:
        arrays = {k: data[k] for k in data.files if k not in ("seed", "chunk", "episodes_per_chunk",
                                                              "config_digest")}
    np.savez_compressed(chunk, **{**arrays, "format": np.array("singlib.dataset/1")})
    trust(chunk)
    with pytest.raises(ValueError, match=r"format 'singlib.dataset/1'.*collect the dataset again"):
        load_dataset(folder)


def test_chunks_are_the_same_bytes_for_any_number_of_workers(small_dataset, tmp_path):
    collect(40, tmp_path / "two", seed=3, workers=2, episodes_per_chunk=4, progress=False)
    ours = [p for p in sorted((tmp_path / "two").glob("chunk_*.npz")) if (small_dataset / p.name).exists()]
    assert ours and [sha256_file(p) for p in ours] == [sha256_file(small_dataset / p.name) for p in ours]
    assert [recorded_digest(p) for p in ours] == [sha256_file(p) for p in ours]


# --- the actor-input cache -----------------------------------------------------------------------

def test_a_garbage_or_empty_cache_is_rebuilt_not_trusted(small_dataset, tiny_autoencoder, tmp_path):
    folder = tmp_path / "data"
    shutil.copytree(small_dataset, folder)
    dataset, actor_input = load_dataset(folder), ActorInput(tiny_autoencoder)
    fresh = actor_inputs_per_state(dataset, actor_input, cache_dir=folder)
    (cache,) = folder.glob("actor_inputs_*.npy")
    np.save(cache, np.full_like(fresh, 1e30))                  # same shape and dtype, garbage values
    with pytest.warns(UserWarning, match="actor-input cache is corrupt.*rebuilding"):
        again = actor_inputs_per_state(dataset, actor_input, cache_dir=folder)
    np.testing.assert_array_equal(again, fresh)
    cache.write_bytes(b"")                                     # an empty cache: was a raw EOFError
    with pytest.warns(UserWarning, match="rebuilding"):
        again = actor_inputs_per_state(dataset, actor_input, cache_dir=folder)
    np.testing.assert_array_equal(again, fresh)
    np.testing.assert_array_equal(actor_inputs_per_state(dataset, actor_input, cache_dir=folder), fresh)


def test_the_cache_is_keyed_on_the_autoencoder_and_the_chunks(small_dataset, tiny_autoencoder, tmp_path):
    folder = tmp_path / "data"
    shutil.copytree(small_dataset, folder)
    first = load_dataset(folder)
    actor_inputs_per_state(first, ActorInput(tiny_autoencoder), cache_dir=folder)
    other_config = AutoencoderConfig(latent_dim=16, seed=5)
    other_ae = save_autoencoder(tmp_path / "other.pt", ConvAutoencoder(other_config),
                                LatentScaler(np.zeros(16), np.ones(16)), other_config)
    actor_inputs_per_state(first, ActorInput(other_ae), cache_dir=folder)
    assert len(list(folder.glob("actor_inputs_*.npy"))) == 2, "another autoencoder: another cache"
    assert load_dataset(folder, 20).digest != first.digest, "other transitions: another key"
    # A chunk of another collection under the same name: refused by collect and by every reader.
    other = tmp_path / "other_data"
    collect(40, other, seed=9, workers=1, episodes_per_chunk=4, progress=False)
    for name in ("chunk_00000.npz", "chunk_00000.npz.sha256"):
        shutil.copyfile(other / name, folder / name)
    with pytest.raises(ValueError, match="collected with other settings"):
        collect(40, folder, seed=3, workers=1, episodes_per_chunk=4, progress=False)
    with pytest.raises(ValueError, match=r"chunk_00000\.npz was collected with other settings: seed 9.*not belong"):
        load_dataset(folder)


# --- JSON records ----------------------------------------------------------------------------------

def test_an_edited_evaluation_record_is_refused(tmp_path):
    path = save_results({"policy": "es", "episodes": 1, "success_rate": 1.0, "records": [{"pushes": 1}]},
                        tmp_path / "es.json")
    assert load_results(path)["success_rate"] == 1.0
    path.write_text(path.read_text(encoding="utf-8").replace('"success_rate": 1.0', '"success_rate": 0.9'),
                    encoding="utf-8")
    with pytest.raises(ValueError, match=r"es\.json: evaluation results is corrupt.*singlib evaluate"):
        load_results(path)


def test_the_committed_results_match_their_digests():
    checked = 0
    for path in digested_files(REPOSITORY / "results"):       # every committed result file is in its SHA256SUMS
        verify_digest(path, "committed result")
        checked += 1
    assert checked >= 80


def test_trust_and_check_by_hand(tmp_path):
    path = tmp_path / "x.bin"
    path.write_bytes(b"abc")
    run = subprocess.run([sys.executable, "-m", "singlib.files", "check", str(path)], capture_output=True,
                         text=True)
    assert run.returncode == 1 and "no readable digest" in run.stderr and "Traceback" not in run.stderr
    subprocess.run([sys.executable, "-m", "singlib.files", "trust", str(path)], check=True, capture_output=True)
    assert digest_path(path).read_text(encoding="utf-8") == \
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad  x.bin\n"   # sha256sum's format
    run = subprocess.run([sys.executable, "-m", "singlib.files", "check", str(path)], capture_output=True, text=True)
    assert run.returncode == 0 and "OK" in run.stdout


# --- packaging -------------------------------------------------------------------------------------

def test_the_license_is_an_spdx_string():
    """The project.license table is deprecated by setuptools (an error from February 2027)."""
    tomllib = pytest.importorskip("tomllib")                   # Python 3.11+
    pyproject = tomllib.loads((REPOSITORY / "pyproject.toml").read_text(encoding="utf-8"))
    assert pyproject["project"]["license"] == "MIT"
    assert "setuptools>=77" in pyproject["build-system"]["requires"]


def test_run_sh_says_what_it_installs():
    """A fresh clone's first `bash run.sh` installs for minutes: every step is announced and pip is not muted."""
    script = (REPOSITORY / "run.sh").read_text(encoding="utf-8")
    installs = [line for line in script.splitlines() if "pip\" install" in line]
    assert len(installs) >= 3 and not any(" -q" in line for line in installs), installs
    assert script.count('echo "[run.sh]') >= 4


def test_a_dataset_of_format_1_without_digests_asks_to_collect_again(small_dataset, tmp_path):
    """A dataset collected by an older singlib has no sidecars: the message is about its format, not digests."""
    folder = tmp_path / "v1"
    shutil.copytree(small_dataset, folder)
    for sidecar in folder.glob("*.sha256"):
        sidecar.unlink()
    manifest = folder / "manifest.json"
    manifest.write_text(manifest.read_text(encoding="utf-8").replace("singlib.dataset/2", "singlib.dataset/1"),
                        encoding="utf-8")
    with pytest.raises(ValueError, match=r"manifest\.json has format 'singlib.dataset/1'.*collect the dataset again"):
        load_dataset(folder)
    with pytest.raises(ValueError, match=r"manifest\.json has format 'singlib.dataset/1'.*collect the dataset again"):
        collect(40, folder, seed=3, workers=1, episodes_per_chunk=4, progress=False)


@posix_signals
def test_ctrl_c_between_the_two_renames_leaves_a_matching_pair(tmp_path, monkeypatch):
    """The file and its sidecar are renamed with Ctrl-C held back: an interrupt lands before or after both."""
    import os
    import signal
    import threading

    from singlib import files

    path = files.atomic_write_json(tmp_path / "m.json", {"chunks": 1}, digest=True)
    real_replace = os.replace
    calls = []

    def replace_then_ctrl_c(source, target):
        real_replace(source, target)
        # os.replace is patched for the whole process: only this write's renames count, not a thread's elsewhere
        if threading.current_thread() is not threading.main_thread() or Path(target).parent != tmp_path:
            return
        calls.append(target)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)              # Ctrl-C right after the file, before its sidecar

    monkeypatch.setattr(files.os, "replace", replace_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        files.atomic_write_json(path, {"chunks": 2}, digest=True)
    monkeypatch.undo()
    assert len(calls) == 2, "the interrupt came only after both renames"
    assert files.read_json(path, "manifest") == {"chunks": 2}
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.skipif(sys.platform == "win32", reason="symbolic links need privileges on Windows")
def test_an_output_through_a_symlink_writes_its_target_and_keeps_the_link(tmp_path):
    """`singlib evaluate --out link.json` where link.json points elsewhere: the target gets the results and its
    digest, the link stays a link (before, the rename replaced the link by a regular file)."""
    target = tmp_path / "store" / "results.json"
    target.parent.mkdir()
    target.write_text("old", encoding="utf-8")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    save_results({"policy": "es", "episodes": 0, "success_rate": 0.0, "records": []}, link)
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert load_results(target)["policy"] == "es" and load_results(link)["policy"] == "es"
    verify_digest(target, "results")
