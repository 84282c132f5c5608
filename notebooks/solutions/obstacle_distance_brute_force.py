import numpy as np

from singlib.heuristics import contour_image


def obstacle_distance_brute_force(mask):
    """ODT by brute force: for every pixel, the distance (pixels) to the nearest contour pixel of the obstacles.

    mask: bool (rows, cols), True on obstacles. Returns float (rows, cols); +inf everywhere with no obstacle.
    """
    contour = np.argwhere(contour_image(mask))       # C as (k, 2) pixel centres (row, col)
    rows, cols = mask.shape
    if len(contour) == 0:
        return np.full((rows, cols), np.inf)
    pixels = np.argwhere(np.ones((rows, cols), bool))
    odt = np.empty(len(pixels))
    for start in range(0, len(pixels), 1024):        # in chunks: all pairs at once could take a lot of memory
        block = pixels[start:start + 1024]
        squared = ((block[:, None, :] - contour[None, :, :]) ** 2).sum(axis=2)
        odt[start:start + 1024] = np.sqrt(squared.min(axis=1))
    return odt.reshape(rows, cols)
