import math


def decision_error(theta_p, theta_h):
    """e(theta_p, theta_h) = (1 - cos|theta_h - theta_p|) / 2: 0 for the same direction, 1 for opposite ones."""
    return (1 - math.cos(abs(theta_h - theta_p))) / 2
