import math


def shaped_reward(theta_p, theta_h, ending, max_steps):
    """The RL-ES / RL-LES reward of one push (equations 2-3 of the paper)."""
    if ending == "singulated":
        return 1.0
    if ending == "fell":
        return -1.0
    e = (1 - math.cos(abs(theta_h - theta_p))) / 2
    return (-1 - e) / (2 * max_steps)
