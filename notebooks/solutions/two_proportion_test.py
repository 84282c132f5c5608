import math

from scipy.stats import norm


def two_proportion_test(successes_a, trials_a, successes_b, trials_b):
    """(rate_a - rate_b, two-sided p-value of the pooled two-proportion z-test)."""
    rate_a, rate_b = successes_a / trials_a, successes_b / trials_b
    pooled = (successes_a + successes_b) / (trials_a + trials_b)
    if pooled in (0, 1):
        return rate_a - rate_b, 1.0                  # both always (or never) succeed: no evidence of a difference
    standard_error = math.sqrt(pooled * (1 - pooled) * (1 / trials_a + 1 / trials_b))
    z = (rate_a - rate_b) / standard_error
    return rate_a - rate_b, 2 * norm.sf(abs(z))
