"""Decision similarity (the paper's second question): how close are the RL agents' pushes to ES and LES?

For every push a policy makes, the evaluation record holds the policy's action
and the ES and LES actions on the same state. The error between two directions
is the paper's e(theta_p, theta_h) = (1 - cos|theta_h - theta_p|) / 2, in [0, 1].
``similarity_analysis`` answers the paper's comparisons with ``singlib.stats.bootstrap_difference`` (episodes
resampled whole).
"""

from __future__ import annotations

import math

import numpy as np

from .agents import LEARNED_POLICIES
from .rewards import angle_error
from .stats import bootstrap_difference, standard_error

HEURISTICS = ("es", "les")
"""The heuristics the paper evaluates and compares the learned policies' pushes with."""


def angle_errors(records: list[dict], against: str = "es", first_only: bool = False) -> np.ndarray:
    """e(theta_policy, theta_heuristic) for every push (or every episode's first push) of a list of records.

    against: 'es' or 'les'. Angles are pi * a0 of the normalised actions.
    """
    if against not in HEURISTICS:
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
    """Mean error, its standard error (pushes as if independent), and the fraction of pushes with e < close."""
    errors = np.asarray(errors, float)
    n = len(errors)
    return {"n": n, "mean": float(errors.mean()) if n else math.nan,
            "sem": standard_error(errors),
            "fraction_below": float(np.mean(errors < close)) if n else math.nan, "close": close}


def episode_labels(records: list[dict], first_only: bool = False) -> np.ndarray:
    """The episode index of every push in the order ``angle_errors`` lists them."""
    return np.concatenate([np.full(1 if first_only else len(r["actions"]), i) for i, r in enumerate(records)
                           if r["actions"]]).astype(int) if records else np.empty(0, int)


def similarity_analysis(results: dict, policies=LEARNED_POLICIES) -> tuple[dict, dict]:
    """Errors of every learned policy against ES and LES, pooled over seeds, and the paper's comparisons.

    results: {policy: [evaluation results per seed]}; policies: whose errors to summarise (default: the paper's
    three; those missing from results are summarised as empty). Returns (the summary dict written to
    similarity.json, {(policy, heuristic): every push's error}).
    """
    out = {"per_push": {}, "first_push": {}, "tests": {}}
    errors = {}
    for first_only, key in ((False, "per_push"), (True, "first_push")):
        for policy in policies:
            records = [rec for run in results.get(policy, []) for rec in run["records"]]
            for heuristic in HEURISTICS:
                e = angle_errors(records, heuristic, first_only=first_only)
                out[key][f"{policy}_vs_{heuristic}"] = summary(e)
                if not first_only:
                    errors[(policy, heuristic)] = e
    rl_records = [rec for run in results.get("rl", []) for rec in run["records"]]
    if rl_records and "rl" in policies:
        labels = episode_labels(rl_records)
        # Same pushes, two references: is RL closer to LES than to ES? (negative = closer to LES)
        out["tests"]["rl_les_minus_rl_es"] = bootstrap_difference(errors[("rl", "les")], errors[("rl", "es")],
                                                                  groups_a=labels, groups_b=labels)
        per_seed = []
        for run in results["rl"]:
            les_mean = angle_errors(run["records"], "les").mean()
            per_seed.append(float(les_mean - angle_errors(run["records"], "es").mean()))
        out["tests"]["rl_les_minus_rl_es_per_seed"] = per_seed
        for shaped, heuristic in (("rl-es", "es"), ("rl-les", "les")):
            shaped_records = [rec for run in results.get(shaped, []) for rec in run["records"]]
            if shaped_records and shaped in policies:
                out["tests"][f"{shaped}_minus_rl_vs_{heuristic}"] = bootstrap_difference(
                    errors[(shaped, heuristic)], errors[("rl", heuristic)],
                    groups_a=episode_labels(shaped_records), groups_b=labels)
    return out, errors
