import math

from scipy.stats import norm


def detectable_difference(sd, n_per_side, alpha, power):
    """The smallest difference of two means of n_per_side measurements (std sd) detected by a two-sided test at
    level alpha with the given power."""
    standard_error = sd * math.sqrt(2 / n_per_side)
    return (norm.ppf(1 - alpha / 2) + norm.ppf(power)) * standard_error
