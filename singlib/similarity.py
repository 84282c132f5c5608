"""Decision similarity (the paper's second question): how close are the RL agents' pushes to ES and LES?

For every push a policy makes, the evaluation record holds the policy's action
and the ES and LES actions on the same state. The error between two directions
is the paper's e(theta_p, theta_h) = (1 - cos|theta_h - theta_p|) / 2, in [0, 1].
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import mannwhitneyu

from .rewards import angle_error


def angle_errors(records: list[dict], against: str = "es", first_only: bool = False) -> np.ndarray:
    """e(theta_policy, theta_heuristic) for every push (or every episode's first push) of a list of records.

    against: 'es' or 'les'. Angles are pi * a0 of the normalised actions.
    """
    if against not in ("es", "les"):
        raise ValueError(f"against must be 'es' or 'les', got {against!r}")
    key = f"{against}_actions"
    errors = []
    for record in records:
        if key not in record:
            raise ValueError(f"an episode record has no {key!r}: evaluate with the heuristic actions recorded")
        pairs = list(zip(record["actions"], record[key], strict=True))
        for action, heuristic in pairs[:1] if first_only else pairs:
            errors.append(angle_error(math.pi * action[0], math.pi * heuristic[0]))
    return np.asarray(errors, dtype=float)


def summary(errors: np.ndarray, close: float = 0.2) -> dict:
    """Mean error, its bootstrap-free standard error, and the fraction of pushes with e < close."""
    errors = np.asarray(errors, float)
    n = len(errors)
    return {"n": n, "mean": float(errors.mean()) if n else math.nan,
            "sem": float(errors.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan,
            "fraction_below": float(np.mean(errors < close)) if n else math.nan, "close": close}


def bootstrap_difference(a: np.ndarray, b: np.ndarray, resamples: int = 5000, seed: int = 0,
                         groups_a=None, groups_b=None) -> dict:
    """Mean(a) - mean(b) with a 95 % percentile bootstrap interval.

    groups_a / groups_b: optional group labels (e.g. the episode of each push); the
    bootstrap then resamples whole groups, because pushes of one episode are not
    independent. Also returns the two-sided Mann-Whitney U p-value (pushes as if independent).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    rng = np.random.default_rng(seed)

    def group_totals(x, groups):
        """Per-group sums and counts: a resample of whole groups has mean sum(sums) / sum(counts)."""
        if groups is None:
            return x, np.ones(len(x))
        _, index = np.unique(np.asarray(groups), return_inverse=True)
        return np.bincount(index, weights=x), np.bincount(index).astype(float)

    def resampled_means(sums, counts):
        picks = rng.integers(0, len(sums), (resamples, len(sums)))
        return sums[picks].sum(1) / counts[picks].sum(1)

    diffs = resampled_means(*group_totals(a, groups_a)) - resampled_means(*group_totals(b, groups_b))
    low, high = np.percentile(diffs, [2.5, 97.5])
    return {"difference": float(a.mean() - b.mean()), "ci": [float(low), float(high)],
            "p_mann_whitney": float(mannwhitneyu(a, b, alternative="two-sided").pvalue), "resamples": resamples}


def episode_labels(records: list[dict], first_only: bool = False) -> np.ndarray:
    """The episode index of every push in the order ``angle_errors`` lists them."""
    return np.concatenate([np.full(1 if first_only else len(r["actions"]), i) for i, r in enumerate(records)
                           if r["actions"]]).astype(int) if records else np.empty(0, int)
