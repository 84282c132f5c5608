"""The autoencoder: code <-> V conversion, shapes, a tiny training run, determinism, files."""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from singlib import autoencoder as ae
from singlib.files import write_digest
from singlib.observation import codes_from_visual_state, visual_state_from_codes
from singlib.autoencoder import (
    AutoencoderConfig,
    ConvAutoencoder,
    LatentScaler,
    class_weights,
    dead_units,
    encode,
    iou_per_class,
    load_autoencoder,
    reconstruct,
    save_autoencoder,
    split_train_val,
    train_autoencoder,
)

torch.set_num_threads(1)

TINY = AutoencoderConfig(latent_dim=16, epochs=2, batch_size=8, seed=3)


def synthetic_scenes(n: int, seed: int = 0, size: int = 128) -> np.ndarray:
    """n scenes of uint8 codes: 3-6 obstacle rectangles (2), then one target rectangle (1) on top."""
    rng = np.random.default_rng(seed)
    codes = np.zeros((n, size, size), np.uint8)
    for scene in codes:
        for value, count in ((2, rng.integers(3, 7)), (1, 1)):
            for _ in range(count):
                h, w = rng.integers(6, 20, 2)
                r, c = rng.integers(0, size - h), rng.integers(0, size - w)
                scene[r:r + h, c:c + w] = value
    return codes


@pytest.fixture(scope="module")
def scenes():
    return synthetic_scenes(64, seed=0), synthetic_scenes(16, seed=1)


@pytest.fixture(scope="module")
def trained(scenes):
    train, val = scenes
    return train_autoencoder(train, val, TINY, progress=False)


def weights_hash(model) -> str:
    import hashlib
    h = hashlib.sha256()
    for k, v in model.state_dict().items():
        h.update(k.encode())
        h.update(v.contiguous().numpy().tobytes())
    return h.hexdigest()


# --- codes <-> V ---------------------------------------------------------------------------------

def test_codes_and_visual_state_round_trip_any_shape():
    codes = np.random.default_rng(0).integers(0, 3, (2, 3, 5, 7)).astype(np.uint8)
    v = visual_state_from_codes(codes)
    assert v.dtype == np.float32 and v.shape == codes.shape
    assert set(np.unique(v)) <= {0.0, 0.5, 1.0}
    np.testing.assert_array_equal(v, codes / 2)
    back = codes_from_visual_state(v)
    assert back.dtype == np.uint8
    np.testing.assert_array_equal(back, codes)
    assert codes_from_visual_state(0.5) == 1            # a scalar works too


@pytest.mark.parametrize("bad", [0.25, 1.5, -0.5, np.nan, 2.0])
def test_codes_from_visual_state_rejects_other_values(bad):
    v = np.zeros((4, 4), np.float32)
    v[1, 2] = bad
    with pytest.raises(ValueError, match=r"0 \(table\), 0\.5 \(target\) or 1"):
        codes_from_visual_state(v)


def test_visual_state_from_codes_rejects_bad_codes():
    with pytest.raises(ValueError, match="values must be 0"):
        visual_state_from_codes(np.array([[0, 3]], np.uint8))
    with pytest.raises(ValueError, match="integer"):
        visual_state_from_codes(np.array([[0.0, 1.0]]))


# --- network and helpers -------------------------------------------------------------------------

def test_shapes():
    model = ConvAutoencoder(AutoencoderConfig(latent_dim=24))
    codes = synthetic_scenes(3)
    logits = model(ae._network_input(codes))
    assert logits.shape == (3, 3, 128, 128)
    assert model.encode(ae._network_input(codes)).shape == (3, 24)
    z = encode(model, codes, batch_size=2)
    assert z.shape == (3, 24) and z.dtype == np.float32
    assert encode(model, codes[0]).shape == (24,)
    np.testing.assert_allclose(encode(model, codes[0]), z[0], rtol=1e-5, atol=1e-6)
    rec = reconstruct(model, codes)
    assert rec.shape == codes.shape and rec.dtype == np.uint8 and rec.max() <= 2
    with pytest.raises(ValueError, match="shape"):
        encode(model, np.zeros((2, 64, 64), np.uint8))


def test_class_weights_and_config_parsing():
    codes = synthetic_scenes(8)
    f = ae.class_frequencies(codes)
    w = class_weights(codes, AutoencoderConfig())
    assert np.isclose((f * w).sum(), 1.0)              # average pixel weight 1
    assert w[1] > w[2] > w[0]                            # rarest class (target) weighs most
    np.testing.assert_allclose(class_weights(codes, AutoencoderConfig(class_weighting="1,5,2")), [1, 5, 2])
    np.testing.assert_array_equal(class_weights(codes, AutoencoderConfig(class_weighting="none")), [1, 1, 1])
    for bad in ("1,2", "a,b,c", "1,-1,1", "inverse"):
        with pytest.raises(ValueError, match="class_weighting"):
            AutoencoderConfig(class_weighting=bad)
    with pytest.raises(ValueError, match="latent_activation"):
        AutoencoderConfig(latent_activation="sigmoid")
    assert AutoencoderConfig.from_dict(AutoencoderConfig().to_dict()) == AutoencoderConfig()


def test_split_by_groups_keeps_episodes_together():
    codes = synthetic_scenes(40)
    groups = np.repeat(np.arange(10), 4)
    train, val = split_train_val(codes, AutoencoderConfig(val_fraction=0.2), groups)
    assert len(train) == 32 and len(val) == 8


def test_dead_units_and_scaler_floor():
    z = np.random.default_rng(0).normal(size=(50, 6)).astype(np.float32)
    z[:, 2] = 0.0                                        # a dead ReLU unit
    z[:, 4] = 3.0                                        # a constant one
    np.testing.assert_array_equal(dead_units(z), [False, False, True, False, True, False])
    scaler = LatentScaler.fit(z)
    out = scaler.transform(z)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out[:, [0, 1, 3, 5]].mean(0), 0, atol=1e-5)
    np.testing.assert_allclose(out[:, [0, 1, 3, 5]].std(0), 1, atol=1e-4)
    np.testing.assert_array_equal(out[:, [2, 4]], 0)
    np.testing.assert_allclose(scaler.inverse_transform(out), z, atol=1e-5)


# --- training ------------------------------------------------------------------------------------

def test_tiny_training_run_learns(trained, scenes):
    model, history = trained
    assert history["epoch"] == [1, 2]
    assert history["train_loss"][1] < history["train_loss"][0]
    assert history["val_loss"][1] < history["train_loss"][0]
    assert history["best_epoch"] in (1, 2)
    assert history["val_loss"][history["best_epoch"] - 1] == min(history["val_loss"])
    assert not model.training
    iou = iou_per_class(model, scenes[1])
    assert set(iou) == {"table", "target", "obstacle"}
    assert all(0.0 <= v <= 1.0 for v in iou.values())
    assert iou["table"] > 0.5                            # even 2 epochs find the table


def test_training_keeps_best_validation_weights(scenes):
    train, val = scenes
    model, history = train_autoencoder(train, val, TINY, progress=False)
    best = history["best_epoch"]
    loss, _, _ = ae._evaluate(model, val, torch.tensor(history["class_weights"]))
    assert np.isclose(loss, history["val_loss"][best - 1], rtol=1e-5)


def test_same_seed_same_weights_and_log(trained, scenes, tmp_path):
    train, val = scenes
    again, history = train_autoencoder(train, val, TINY, progress=False, log_path=tmp_path / "log.csv")
    assert weights_hash(again) == weights_hash(trained[0])
    assert history["val_loss"] == trained[1]["val_loss"]
    lines = (tmp_path / "log.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("epoch,train_loss,val_loss") and len(lines) == 3
    other, _ = train_autoencoder(train, val, AutoencoderConfig(**{**TINY.to_dict(), "seed": 4}), progress=False)
    assert weights_hash(other) != weights_hash(again)


def test_same_seed_same_weights_in_a_new_process(trained):
    script = textwrap.dedent(f"""
        import sys, hashlib, torch
        torch.set_num_threads(1)
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        from test_autoencoder import synthetic_scenes, weights_hash, TINY
        from singlib.autoencoder import train_autoencoder
        model, _ = train_autoencoder(synthetic_scenes(64, 0), synthetic_scenes(16, 1), TINY, progress=False)
        print(weights_hash(model))
    """)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == weights_hash(trained[0])


# --- files ---------------------------------------------------------------------------------------

def test_save_load_round_trip(trained, scenes, tmp_path):
    model, history = trained
    train, val = scenes
    scaler = LatentScaler.fit(encode(model, train))
    path = save_autoencoder(tmp_path / "ae.pt", model, scaler, TINY,
                            {"history": history, "iou": iou_per_class(model, val), "n": np.int64(64)})
    loaded_model, loaded_scaler, config, extra = load_autoencoder(path)
    assert config == TINY
    assert extra["n"] == 64 and extra["history"]["best_epoch"] == history["best_epoch"]
    np.testing.assert_array_equal(encode(loaded_model, val), encode(model, val))
    np.testing.assert_array_equal(loaded_scaler.mean, scaler.mean)
    np.testing.assert_array_equal(loaded_scaler.std, scaler.std)
    torch.load(path, weights_only=True)                  # plain tensors and values only
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ae.pt", "ae.pt.sha256"]   # no temp file left behind


def test_load_errors_name_the_file(trained, tmp_path):
    model = trained[0]
    scaler = LatentScaler(np.zeros(16), np.ones(16))
    missing = tmp_path / "missing.pt"
    with pytest.raises(FileNotFoundError, match=r"missing\.pt"):
        load_autoencoder(missing)

    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(ValueError, match=r"corrupt\.pt"):
        load_autoencoder(corrupt)

    good = save_autoencoder(tmp_path / "good.pt", model, scaler, TINY)
    payload = torch.load(good, weights_only=True)
    torch.save({**payload, "format": "singlib.autoencoder/0"}, tmp_path / "old.pt")
    write_digest(tmp_path / "old.pt")
    with pytest.raises(ValueError, match=r"old\.pt.*format"):
        load_autoencoder(tmp_path / "old.pt")

    torch.save({**payload, "config": {**payload["config"], "latent_dim": 32}}, tmp_path / "mismatch.pt")
    write_digest(tmp_path / "mismatch.pt")
    with pytest.raises(ValueError, match=r"mismatch\.pt.*inconsistent"):
        load_autoencoder(tmp_path / "mismatch.pt")

    torch.save({"format": ae.AUTOENCODER_FORMAT, "x": object.__new__(LatentScaler)}, tmp_path / "pickled.pt")
    write_digest(tmp_path / "pickled.pt")
    with pytest.raises(ValueError, match=r"pickled\.pt"):
        load_autoencoder(tmp_path / "pickled.pt")


def test_failed_save_keeps_the_old_file(trained, tmp_path, monkeypatch):
    model = trained[0]
    scaler = LatentScaler(np.zeros(16), np.ones(16))
    path = save_autoencoder(tmp_path / "ae.pt", model, scaler, TINY, {"version": "old"})
    before = path.read_bytes()

    def crash_mid_write(obj, f):
        f.write(b"half a model")
        raise OSError("disk full")

    monkeypatch.setattr(ae.torch, "save", crash_mid_write)
    with pytest.raises(OSError, match="disk full"):
        save_autoencoder(path, model, scaler, TINY, {"version": "new"})
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert load_autoencoder(path).extra == {"version": "old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ae.pt", "ae.pt.sha256"]   # no temp file left


def test_save_rejects_non_plain_metadata(trained, tmp_path):
    with pytest.raises(TypeError, match="plain"):
        save_autoencoder(tmp_path / "ae.pt", trained[0], LatentScaler(np.zeros(16), np.ones(16)), TINY,
                         {"bad": object()})
    assert not (tmp_path / "ae.pt").exists()


def test_fused_adam_equals_the_for_loop_adam(scenes):
    """The fused kernel needs gradients with the parameters' strides (channels_last convolutions here)."""
    train, val = scenes
    config = AutoencoderConfig(**{**TINY.to_dict(), "epochs": 1})
    fused, _ = train_autoencoder(train, val, config, progress=False, fused=True)
    loop, _ = train_autoencoder(train, val, config, progress=False, fused=False)
    for (name, a), b in zip(fused.state_dict().items(), loop.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-5, msg=name)


def test_threads_are_set_for_the_call_and_restored(scenes, monkeypatch):
    train, val = scenes[0][:16], scenes[1][:4]
    config = AutoencoderConfig(**{**TINY.to_dict(), "epochs": 1})
    seen = []
    real = ae._train_autoencoder
    monkeypatch.setattr(ae, "_train_autoencoder", lambda *a: (seen.append(torch.get_num_threads()), real(*a))[1])
    first, _ = train_autoencoder(train, val, config, progress=False, threads=2)
    again, _ = train_autoencoder(train, val, config, progress=False, threads=2)
    train_autoencoder(train, val, config, progress=False, threads="all")
    assert seen == [2, 2, os.cpu_count()]
    assert torch.get_num_threads() == 1                  # restored
    assert weights_hash(first) == weights_hash(again)    # deterministic for a given thread count


class _RunsCodeWhenLoaded:
    """An object whose unpickling would call a function (here, one that writes a file): what a hostile .pt holds."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def test_a_file_that_would_run_code_is_refused_with_its_reason(tmp_path):
    """weights_only=True never runs it; the one line keeps torch's reason and never advises weights_only=False."""
    marker = tmp_path / "ran"
    torch.save({"format": ae.AUTOENCODER_FORMAT, "x": _RunsCodeWhenLoaded(marker)}, tmp_path / "hostile.pt")
    write_digest(tmp_path / "hostile.pt")
    with pytest.raises(ValueError) as refused:
        load_autoencoder(tmp_path / "hostile.pt")
    message = str(refused.value)
    assert "hostile.pt" in message and "unsupported global" in message.lower() and "nothing in it ran" in message
    assert "weights_only" not in message and "trust" not in message and "\n" not in message
    assert not marker.exists(), "no code of the file ran"
