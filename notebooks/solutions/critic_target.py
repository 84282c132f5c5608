import numpy as np


def critic_target(reward, terminated, truncated, next_q, gamma):
    """y = r + gamma (1 - done) Q'(s', mu'(s')) for a batch (B,), done = terminated (a time limit is not an end)."""
    done = np.asarray(terminated, float)             # truncated transitions are bootstrapped like ordinary ones
    return np.asarray(reward) + gamma * (1 - done) * np.asarray(next_q)
