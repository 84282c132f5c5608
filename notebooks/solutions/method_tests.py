import numpy as np
from scipy.stats import binomtest, ttest_ind


def method_tests(successes_a, successes_b):
    """(McNemar p over every (scene, seed) pair pooled, Welch p over the per-seed success rates)."""
    a, b = np.asarray(successes_a, bool), np.asarray(successes_b, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(b & ~a))     # every (scene, seed) pair counted once
    p_scene_pairs = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
    p_seeds = ttest_ind(a.mean(axis=1), b.mean(axis=1), equal_var=False).pvalue   # one number a seed
    return float(p_scene_pairs), float(p_seeds)
