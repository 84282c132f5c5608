"""Notebook 05, the autoencoder: the class weights of the cross-entropy."""

from __future__ import annotations

import numpy as np

from .. import autoencoder
from ..config import AutoencoderConfig
from ..observation import codes_from_visual_state
from .compare import compare_numbers, read_array
from .framework import Exercise, bind
from .mistakes import Mistake
from .scenes import scenes

# singlib's function this grader compares with, bound when its chapter is imported (the first check of notebook 05)
CLASS_WEIGHTS = bind(autoencoder, "class_weights")


def _class_weights_reference(codes):
    return CLASS_WEIGHTS(np.asarray(codes), AutoencoderConfig(class_weighting="inverse_sqrt_frequency"))


def _shares(codes) -> np.ndarray:
    """f_c: each class's share of the pixels (table, target, obstacle)."""
    return np.bincount(np.asarray(codes).ravel(), minlength=3)[:3] / np.asarray(codes).size


def _inverse_frequency(codes):
    """1 / f_c instead of 1 / sqrt(f_c), scaled as the statement asks."""
    f = _shares(codes)
    w = np.where(f > 0, 1 / np.where(f > 0, f, 1), 0)
    return w / (f * w).sum()


def _scaled_otherwise(args, expected, obtained):
    """The right ratios between the weights, another scale."""
    got, _ = read_array(obtained)
    scale = got @ expected / (expected @ expected)
    return abs(scale - 1) > 1e-3 and compare_numbers(scale * expected, got) is None


def _class_weights_cases():
    codes = [codes_from_visual_state(V) for V, _ in scenes()]
    cases = [np.stack(codes[:1]), np.stack(codes[:4]), np.stack(codes)]
    cases.append(np.array([[[0, 1, 2]]], np.uint8))                      # every class equally often
    cases.append(np.stack([np.where(c == 1, 0, c) for c in codes[:2]]).astype(np.uint8))  # no target
    cases.append(np.zeros((2, 4, 4), np.uint8))                          # only table
    rng = np.random.default_rng(7)
    for _ in range(12):
        shape = (int(rng.integers(1, 4)), int(rng.integers(2, 12)), int(rng.integers(2, 12)))
        cases.append(rng.choice(3, shape, p=rng.dirichlet((1, 1, 1))).astype(np.uint8))
    return [(c,) for c in cases]


EXERCISES = [
    Exercise(
        "class_weights", "05_autoencoder",
        "The cross-entropy weight of each class (table 0, target 1, obstacle 2) from codes (N, H, W), as an array "
        "of shape (3,) (any array-like): w_c proportional to 1 / sqrt(f_c), f_c the class's share of the pixels, "
        "scaled so that sum_c f_c w_c = 1; 0 for an absent class.",
        ("codes",), _class_weights_reference, _class_weights_cases, compare_numbers,
        ("a rare class weighs more, but by the square root of its rarity; an absent class weighs 0 (not inf); "
         "after the scaling the average pixel weighs 1.",
         "f_c is class c's share of all the pixels of codes; take 1 / sqrt(f_c) for the classes present, then "
         "divide all three weights by one number so that sum_c f_c w_c = 1.",
         "f = np.bincount(codes.ravel(), minlength=3) / codes.size; w = 1 / sqrt(f) where f > 0, else 0; then "
         "w / sum(f * w)."),
        library=(CLASS_WEIGHTS,),
        mistakes=(
            Mistake("weights proportional to 1 / f_c: singlib weighs a class by the square root of its rarity, "
                    "1 / sqrt(f_c)",
                    "the weight grows with the square root of the rarity: 1 / np.sqrt(f), not 1 / f.",
                    answer=_inverse_frequency),
            Mistake("the right ratios between the weights, but not the scale: sum_c f_c w_c must be 1 (the average "
                    "pixel weighs 1)",
                    "divide the three weights by sum(f * w) at the end.",
                    looks_like=_scaled_otherwise))),
]
