import numpy as np


def class_weights(codes):
    """Cross-entropy weights (table, target, obstacle) of codes (N, H, W): w_c proportional to 1 / sqrt(f_c),
    scaled so that sum_c f_c w_c = 1; 0 for a class that never occurs."""
    counts = np.array([(codes == c).sum() for c in range(3)], float)
    f = counts / counts.sum()
    w = np.zeros(3)
    present = f > 0
    w[present] = 1 / np.sqrt(f[present])
    return w / (f * w).sum()
