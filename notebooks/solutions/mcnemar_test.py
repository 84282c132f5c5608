import numpy as np
from scipy.stats import binomtest


def mcnemar_test(singulated_a, singulated_b):
    """(success rate of a - success rate of b, exact two-sided McNemar p-value) of two policies on the same scenes."""
    a, b = np.asarray(singulated_a, bool), np.asarray(singulated_b, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(b & ~a))     # the discordant scenes: the rest says nothing
    p = binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
    return (only_a - only_b) / len(a), float(p)
