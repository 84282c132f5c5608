import numpy as np


def critic_target(reward, terminated, truncated, next_q, gamma):
    """y = r + gamma (1 - terminated) Q'(s', mu'(o')) for a batch (B,); truncated is unused (a time limit is no end)."""
    ended = np.asarray(terminated, float)            # truncated transitions are bootstrapped like ordinary ones
    return np.asarray(reward) + gamma * (1 - ended) * np.asarray(next_q)
