"""The convolutional autoencoder that compresses the visual state V into the actor's latent.

Read top to bottom: the class frequencies and weights, the train/validation split, the network, the
training loop with its class-weighted loss, encoding and reconstruction, the diagnostics (IoU, dead units), the
latent scaler, save/load. The config is ``singlib.config.AutoencoderConfig``; the conversion between class codes and
V is ``singlib.observation`` (``codes_from_visual_state``, ``visual_state_from_codes``).

Data contract. Every function here takes the visual state as **uint8 class
codes**, shape (N, H, W) with H = W = 128 by default: 0 = table, 1 = target,
2 = obstacle. Codes are 1 byte a pixel, so 100 000 scenes take 1.6 GB; they are
turned into the float network input V = codes / 2 (0 table, 0.5 target,
1 obstacle, the authors' encoding, one channel) one batch at a time. Where the
codes come from (a dataset file, the simulator) is not this module's business.

Deviations from the authors' autoencoder (summarised in environment.md,
"Deviations from the paper and from the authors' code"), all ours:

* latent 256 with no activation instead of 512 with ReLU (358 of the released
  model's 512 ReLU units are dead; see ``AutoencoderConfig.latent_dim``);
* a 3-class decoder head (table / target / obstacle) instead of their 5-channel
  head, whose classes are not documented;
* the cross-entropy is class-weighted by default (the target covers a small
  fraction of the pixels; see ``AutoencoderConfig.class_weighting``).

Files are written and read through ``singlib.files`` (atomic writes, one-line errors).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm.auto import tqdm

from .config import AutoencoderConfig, parse_class_weights
from .device import resolve_device
from .files import atomic_torch_save, atomic_write_csv, load_torch_file, plain, short_error
from .observation import check_codes

CLASS_NAMES = ("table", "target", "obstacle")
"""Class code -> name: code 0 is the table, 1 the target, 2 an obstacle."""


AUTOENCODER_FORMAT = "singlib.autoencoder/1"
"""Format string stored in (and required of) every autoencoder file."""
REGENERATE_AUTOENCODER = "train it again (`singlib train-ae`); the shipped one: reinstall singlib"


# ------------------------------------------------------------------------------------------------
# Class weights and the train / validation split (the config is singlib.config.AutoencoderConfig)
# ------------------------------------------------------------------------------------------------

def class_frequencies(codes: np.ndarray, chunk: int = 1024) -> np.ndarray:
    """Fraction of pixels of each class over a set of codes (N, H, W) -> float64 (3,), sums to 1."""
    counts = np.zeros(3, np.int64)
    for start in range(0, len(codes), chunk):   # chunked: bincount on 1.6 G pixels would need 13 GB of int64
        counts += np.bincount(codes[start:start + chunk].ravel(), minlength=3)[:3]
    return counts / max(counts.sum(), 1)


def class_weights(codes_train: np.ndarray, config: AutoencoderConfig) -> np.ndarray:
    """The cross-entropy weight of each class (table, target, obstacle), float32 (3,).

    'inverse_sqrt_frequency': w_c proportional to 1 / sqrt(f_c), scaled so that sum_c f_c w_c = 1
    (the average weight of a training pixel is 1, so the loss stays on the unweighted scale).
    A class absent from the training set gets weight 0 ... it has nothing to teach.
    """
    fixed = parse_class_weights(config.class_weighting)
    if fixed is not None:
        return np.array(fixed, np.float32)
    if config.class_weighting == "none":
        return np.ones(3, np.float32)
    f = class_frequencies(codes_train)
    w = np.where(f > 0, 1.0 / np.sqrt(np.maximum(f, 1e-12)), 0.0)
    return (w / (f * w).sum()).astype(np.float32)


def split_train_val(codes: np.ndarray, config: AutoencoderConfig = AutoencoderConfig(), groups=None):
    """Random train / validation split of a set of codes (N, H, W) -> (codes_train, codes_val).

    groups: optional (N,) ints, e.g. the episode id of each image. Images of one episode are near
    copies of each other, so splitting by episode keeps the validation loss honest. A fraction
    ``config.val_fraction`` of the groups (or of the images, without groups) goes to validation.
    Seeded by ``config.seed``.
    """
    rng = np.random.default_rng([config.seed, 7])
    if groups is None:
        groups = np.arange(len(codes))
    groups = np.asarray(groups)
    if groups.shape != (len(codes),):
        raise ValueError(f"groups must have shape ({len(codes)},), got {groups.shape}")
    unique = np.unique(groups)
    n_val = max(1, round(config.val_fraction * len(unique)))
    if n_val >= len(unique):
        raise ValueError(f"cannot split {len(unique)} groups into train and validation")
    is_val = np.isin(groups, rng.choice(unique, n_val, replace=False))
    return codes[~is_val], codes[is_val]


# ------------------------------------------------------------------------------------------------
# The network
# ------------------------------------------------------------------------------------------------

class ConvAutoencoder(nn.Module):
    """V (B, 1, s, s) float -> latent (B, latent_dim) -> 3 class logits (B, 3, s, s).

    Encoder: 4 x [Conv2d(kernel 4, stride 2, padding 1) + ReLU], 1 -> 16 -> 32 -> 64 -> 128 channels,
    s -> s/16 (128 -> 8), flatten (128 * 8 * 8 = 8192) -> Linear -> latent activation.
    Decoder: Linear(latent -> 8192), reshape (128, 8, 8), 3 x [ConvTranspose2d(4, 2, 1) + ReLU]
    128 -> 64 -> 32 -> 16, then ConvTranspose2d(16 -> 3) giving raw logits at s x s.
    """

    def __init__(self, config: AutoencoderConfig = AutoencoderConfig()):
        super().__init__()
        self.config = config
        c1, c2, c3, c4 = config.channels
        self.bottleneck = (c4, config.image_size // 16, config.image_size // 16)
        flat = c4 * self.bottleneck[1] * self.bottleneck[2]
        self.encoder = nn.Sequential(
            nn.Conv2d(1, c1, 4, 2, 1), nn.ReLU(),
            nn.Conv2d(c1, c2, 4, 2, 1), nn.ReLU(),
            nn.Conv2d(c2, c3, 4, 2, 1), nn.ReLU(),
            nn.Conv2d(c3, c4, 4, 2, 1), nn.ReLU(),
            nn.Flatten(),
            nn.Linear(flat, config.latent_dim),
        )
        self.latent_activation = {
            "none": nn.Identity(), "relu": nn.ReLU(), "tanh": nn.Tanh(),
            "layernorm": nn.LayerNorm(config.latent_dim),
        }[config.latent_activation]
        self.decoder_linear = nn.Linear(config.latent_dim, flat)   # no activation (code)
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(c4, c3, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c3, c2, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c2, c1, 4, 2, 1), nn.ReLU(),
            nn.ConvTranspose2d(c1, 3, 4, 2, 1),                    # logits: no softmax, cross_entropy applies it
        )
        # channels_last is ~10-30 % faster for these convolutions on CPU (oneDNN); same maths.
        self.to(memory_format=torch.channels_last)

    def encode(self, v: torch.Tensor) -> torch.Tensor:
        """(B, 1, s, s) float V -> (B, latent_dim) latent."""
        return self.latent_activation(self.encoder(v.contiguous(memory_format=torch.channels_last)))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """(B, latent_dim) -> (B, 3, s, s) class logits (table, target, obstacle)."""
        return self.decoder(self.decoder_linear(z).view(-1, *self.bottleneck))

    def forward(self, v: torch.Tensor) -> torch.Tensor:
        """(B, 1, s, s) float V -> (B, 3, s, s) class logits."""
        return self.decode(self.encode(v))


def _network_input(codes_batch: np.ndarray, device=None) -> torch.Tensor:
    """uint8 codes (B, s, s) -> float V (B, 1, s, s): code / 2 gives 0, 0.5, 1 (the authors' input), on device."""
    codes = torch.from_numpy(np.ascontiguousarray(codes_batch))
    if device is not None:
        codes = codes.to(device)        # the uint8 codes travel, 4x smaller than V
    return codes.unsqueeze(1).float().mul_(0.5)


def _device_of(model: nn.Module) -> torch.device:
    return next(model.parameters()).device


def resolve_threads(threads: int | str | None) -> int | None:
    """A thread-count option as a number: 'all' is every core (``os.cpu_count()``); None stays None."""
    if threads == "all":
        return os.cpu_count() or 1
    return None if threads is None else int(threads)


@contextlib.contextmanager
def torch_threads(threads: int | None):
    """Run the block with this many torch intra-op threads (None: leave the count alone); restored after."""
    previous = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(int(threads))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _batches(n: int, batch_size: int):
    for start in range(0, n, batch_size):
        yield slice(start, min(start + batch_size, n))


# ------------------------------------------------------------------------------------------------
# Training
# ------------------------------------------------------------------------------------------------

def _evaluate(model: ConvAutoencoder, codes: np.ndarray, weights: torch.Tensor, batch_size: int = 128):
    """Weighted cross-entropy over a whole set, and the per-class intersections and unions.

    Returns (loss, intersection (3,), union (3,)). The loss is the weighted mean over every pixel of
    the set (sum of w[c] * CE / sum of w[c]), not the mean of batch means.
    """
    model.eval()
    device = _device_of(model)
    weights = weights.to(device)
    total, weight_sum = 0.0, 0.0
    inter, union = np.zeros(3, np.int64), np.zeros(3, np.int64)
    with torch.no_grad():
        for sl in _batches(len(codes), batch_size):
            truth = torch.from_numpy(codes[sl]).to(device).long()
            logits = model(_network_input(codes[sl], device))
            total += F.cross_entropy(logits, truth, weight=weights, reduction="sum").item()
            weight_sum += weights[truth].sum().item()
            pred = logits.argmax(1)
            for c in range(3):
                p, t = pred == c, truth == c
                inter[c] += (p & t).sum().item()
                union[c] += (p | t).sum().item()
    return total / max(weight_sum, 1e-12), inter, union


def _iou(inter: np.ndarray, union: np.ndarray) -> dict:
    # A class absent from both truth and prediction has no defined IoU: NaN, not a flattering 1.
    return {name: (float(inter[c] / union[c]) if union[c] else float("nan")) for c, name in enumerate(CLASS_NAMES)}


def train_autoencoder(codes_train: np.ndarray, codes_val: np.ndarray,
                      config: AutoencoderConfig = AutoencoderConfig(), progress: bool = True,
                      log_path=None, *, threads: int | str | None = None, fused: bool = True, device="cpu"):
    """Train an autoencoder with per-pixel class-weighted cross-entropy; keep the best-validation weights.

    codes_train: uint8 (N_train, s, s) class codes. codes_val: uint8 (N_val, s, s), held out.
    progress: show a tqdm bar over all gradient steps. log_path: optional CSV, rewritten atomically
    after every epoch with one row per epoch.

    Returns (model, history). model: the ConvAutoencoder of the epoch with the lowest validation
    loss, in eval mode. history: dict of per-epoch lists 'epoch' (1-based), 'train_loss' (mean over
    the epoch's batches), 'val_loss', 'val_iou_table', 'val_iou_target', 'val_iou_obstacle',
    'seconds', plus 'best_epoch' (int, 0 if epochs == 0) and 'class_weights' (list of 3).

    Deterministic given config.seed: torch.manual_seed fixes the initial weights and the epoch-e
    shuffle comes from numpy.random.default_rng([seed, e]), so a rerun in a new process gives the
    same numbers (on the same machine and torch thread count; float reductions depend on both).

    threads: torch threads for this call, restored after: None leaves the count as it is, 'all' takes every
    core (``os.cpu_count()``; the stage trains alone, so a second thread helps unless other jobs hold the cores:
    docs/performance-history.md, "The autoencoder"). The thread count changes the float results slightly (a
    convolution sums in another order), never their determinism for a given count. fused: the fused Adam kernel
    (faster, the same update to float rounding; autograd makes the gradients with the parameters' strides, which
    the fused CPU kernel needs).
    device: 'cpu' (default), 'cuda' or 'auto'; the initial weights are drawn on the CPU and the returned
    model is on the CPU whatever the device.
    """
    with torch_threads(resolve_threads(threads)):
        return _train_autoencoder(codes_train, codes_val, config, progress, log_path, fused, resolve_device(device))


def _train_autoencoder(codes_train, codes_val, config, progress, log_path, fused, device):
    codes_train, codes_val = np.asarray(codes_train), np.asarray(codes_val)
    check_codes(codes_train, "codes_train", config.image_size)
    check_codes(codes_val, "codes_val", config.image_size)
    if len(codes_train) == 0 or len(codes_val) == 0:
        raise ValueError("codes_train and codes_val must each hold at least one image")

    with torch.random.fork_rng(devices=[]):          # seed the init without disturbing the caller's RNG
        torch.manual_seed(config.seed)
        model = ConvAutoencoder(config)
    model.to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, fused=fused)
    weights = torch.from_numpy(class_weights(codes_train, config)).to(device)

    keys = ("epoch", "train_loss", "val_loss", "val_iou_table", "val_iou_target", "val_iou_obstacle", "seconds")
    history = {k: [] for k in keys}
    best_loss, best_state, best_epoch = math.inf, None, 0
    steps_per_epoch = math.ceil(len(codes_train) / config.batch_size)
    bar = tqdm(total=steps_per_epoch * config.epochs, desc="autoencoder", disable=not progress, unit="step")
    for epoch in range(1, config.epochs + 1):
        start = time.perf_counter()
        model.train()
        order = np.random.default_rng([config.seed, epoch]).permutation(len(codes_train))
        losses = []
        for sl in _batches(len(codes_train), config.batch_size):
            idx = np.sort(order[sl])                    # sorted: faster gather, same set of images
            batch = codes_train[idx]
            logits = model(_network_input(batch, device))
            loss = F.cross_entropy(logits, torch.from_numpy(batch).to(device).long(), weight=weights)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(loss.item())
            bar.update(1)
        val_loss, inter, union = _evaluate(model, codes_val, weights)
        iou = _iou(inter, union)
        row = [epoch, float(np.mean(losses)), val_loss, iou["table"], iou["target"], iou["obstacle"],
               time.perf_counter() - start]
        for k, v in zip(keys, row, strict=False):
            history[k].append(v)
        bar.set_postfix(epoch=epoch, train=f"{row[1]:.4f}", val=f"{val_loss:.4f}", iou_target=f"{iou['target']:.3f}")
        if val_loss < best_loss:    # keep a copy: state_dict() returns views of the live, still-training weights
            best_loss, best_epoch = val_loss, epoch
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        if log_path is not None:
            atomic_write_csv(log_path, keys, zip(*(history[k] for k in keys), strict=False), digest=True)
    bar.close()
    if best_state is not None:
        model.load_state_dict(best_state)
    model.cpu().eval()
    history["best_epoch"] = best_epoch
    history["class_weights"] = weights.tolist()
    return model, history


# ------------------------------------------------------------------------------------------------
# Using a trained model
# ------------------------------------------------------------------------------------------------

def _as_batch(codes, model: ConvAutoencoder):
    codes = np.asarray(codes)
    single = codes.ndim == 2
    codes = codes[None] if single else codes
    check_codes(codes, "codes", model.config.image_size)
    return codes, single


def _eval_mode(model: nn.Module) -> None:
    """``model.eval()`` unless the model is in eval mode already: eval() walks every submodule (~0.1 ms, a
    twentieth of encoding one image, which a policy does every push). train() and eval() set the whole tree, so
    the top module's flag is the tree's (and the autoencoder has no layer that acts otherwise in training)."""
    if model.training:
        model.eval()


def encode(model: ConvAutoencoder, codes, batch_size: int = 256) -> np.ndarray:
    """uint8 codes (N, s, s) -> float32 latents (N, latent_dim); a single (s, s) image -> (latent_dim,).

    Runs in eval mode without gradients. The latent is raw: standardise it with a LatentScaler
    before giving it to the actor.
    """
    codes, single = _as_batch(codes, model)
    _eval_mode(model)
    out = np.empty((len(codes), model.config.latent_dim), np.float32)
    device = _device_of(model)
    with torch.no_grad():
        for sl in _batches(len(codes), batch_size):
            out[sl] = model.encode(_network_input(codes[sl], device)).cpu().numpy()
    return out[0] if single else out


def reconstruct(model: ConvAutoencoder, codes, batch_size: int = 128) -> np.ndarray:
    """uint8 codes (N, s, s) -> uint8 codes (N, s, s): the argmax class of the decoder's logits."""
    codes, single = _as_batch(codes, model)
    _eval_mode(model)
    out = np.empty(codes.shape, np.uint8)
    device = _device_of(model)
    with torch.no_grad():
        for sl in _batches(len(codes), batch_size):
            out[sl] = model(_network_input(codes[sl], device)).argmax(1).cpu().numpy().astype(np.uint8)
    return out[0] if single else out


def iou_per_class(model: ConvAutoencoder, codes, batch_size: int = 128) -> dict:
    """Reconstruction IoU of each class over a held-out set of codes (N, s, s).

    Intersection and union of (argmax reconstruction == c) and (truth == c), summed over every
    pixel of the set before dividing. Returns {'table', 'target', 'obstacle': float in [0, 1]},
    NaN for a class absent from both truth and reconstruction.
    """
    codes, _ = _as_batch(codes, model)
    _, inter, union = _evaluate(model, codes, torch.ones(3), batch_size)
    return _iou(inter, union)


def dead_units(latents, tol: float = 1e-6) -> np.ndarray:
    """Which latent units are dead over a set: (N, latent_dim) -> bool (latent_dim,), True where std < tol.

    A dead ReLU unit is exactly 0 for every image (std 0). ``dead_units(z).sum()`` is the count
    (358 of 512 for the authors' released model).
    """
    latents = np.asarray(latents, np.float64)
    if latents.ndim != 2 or len(latents) < 2:
        raise ValueError(f"latents must have shape (N >= 2, latent_dim), got {latents.shape}")
    return latents.std(0) < tol


class LatentScaler:
    """Per-unit standardiser of latents: (z - mean) / std, fitted on the training latents only.

    std is floored at ``std_floor`` so a dead (constant) unit maps to 0 instead of dividing by 0.
    mean, std: float32 arrays (latent_dim,).
    """

    def __init__(self, mean, std, std_floor: float = 1e-6):
        self.mean = np.asarray(mean, np.float32).copy()
        self.std = np.maximum(np.asarray(std, np.float32), np.float32(std_floor))
        if self.mean.ndim != 1 or self.mean.shape != self.std.shape:
            raise ValueError(f"mean and std must be equal 1-D shapes, got {self.mean.shape} and {self.std.shape}")

    @classmethod
    def fit(cls, latents, std_floor: float = 1e-6) -> LatentScaler:
        """Fit on training latents (N, latent_dim), N >= 2."""
        latents = np.asarray(latents, np.float64)
        if latents.ndim != 2 or len(latents) < 2:
            raise ValueError(f"latents must have shape (N >= 2, latent_dim), got {latents.shape}")
        return cls(latents.mean(0), latents.std(0), std_floor)

    def transform(self, latents) -> np.ndarray:
        """(..., latent_dim) -> float32 (..., latent_dim) standardised."""
        latents = np.asarray(latents, np.float32)
        if latents.shape[-1:] != self.mean.shape:
            raise ValueError(f"latents must end in dimension {self.mean.shape[0]}, got shape {latents.shape}")
        return (latents - self.mean) / self.std

    def inverse_transform(self, standardised) -> np.ndarray:
        """Inverse of transform (dead units come back as their mean)."""
        return np.asarray(standardised, np.float32) * self.std + self.mean

    def state_dict(self) -> dict:
        return {"mean": torch.from_numpy(self.mean.copy()), "std": torch.from_numpy(self.std.copy())}

    @classmethod
    def from_state_dict(cls, state: dict) -> LatentScaler:
        return cls(state["mean"].numpy(), state["std"].numpy(), std_floor=0.0)


# ------------------------------------------------------------------------------------------------
# Save / load
# ------------------------------------------------------------------------------------------------

class LoadedAutoencoder(NamedTuple):
    """What load_autoencoder returns; unpacks as (model, scaler, config, extra)."""

    model: ConvAutoencoder
    scaler: LatentScaler
    config: AutoencoderConfig
    extra: dict


def save_autoencoder(path, model: ConvAutoencoder, scaler: LatentScaler, config: AutoencoderConfig | None = None,
                     extra: dict | None = None) -> Path:
    """Write model weights, scaler, config and metadata to one file, atomically. Returns the path.

    extra: JSON-like metadata (str, numbers, bool, None, lists, dicts; numpy scalars/arrays are
    converted), e.g. the training history, the dataset name, IoU. The file loads with
    torch.load(weights_only=True): it holds only tensors and plain Python values.
    """
    config = model.config if config is None else config
    if config != model.config:
        raise ValueError("config does not match the model's config")
    payload = {
        "format": AUTOENCODER_FORMAT,
        "config": config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "scaler": scaler.state_dict(),
        "extra": plain(extra or {}),
        "torch_version": str(torch.__version__),
    }
    return atomic_torch_save(payload, path)


def load_autoencoder(path) -> LoadedAutoencoder:
    """Read a file written by save_autoencoder -> LoadedAutoencoder(model (eval mode), scaler, config, extra).

    Raises FileNotFoundError if the file is missing and ValueError (naming the file) if it is not
    a singlib autoencoder file, has another format version, or its config does not fit its weights.
    """
    payload = load_torch_file(path, AUTOENCODER_FORMAT, "autoencoder", REGENERATE_AUTOENCODER)
    try:
        config = AutoencoderConfig.from_dict(payload["config"])
        model = ConvAutoencoder(config)
        model.load_state_dict(payload["state_dict"])
        scaler = LatentScaler.from_state_dict(payload["scaler"])
        if scaler.mean.shape != (config.latent_dim,):
            raise ValueError(f"scaler has {scaler.mean.shape[0]} units, latent_dim is {config.latent_dim}")
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise ValueError(f"{path}: autoencoder file is inconsistent: {short_error(error)}") from None
    model.eval()
    return LoadedAutoencoder(model, scaler, config, payload.get("extra", {}))
