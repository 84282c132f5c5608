import numpy as np


def nearest_candidate(esm, centroid, threshold):
    """p*: the pixel (row, col) with esm > threshold nearest the centroid (row, col), or None if there is none.

    Ties go to the first pixel in row-major order.
    """
    candidates = np.argwhere(esm > threshold)        # row-major order
    if len(candidates) == 0:
        return None
    squared = ((candidates - np.asarray(centroid)) ** 2).sum(axis=1)
    row, col = candidates[np.argmin(squared)]        # argmin keeps the first of equal distances
    return int(row), int(col)
