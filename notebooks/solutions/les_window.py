import math


def les_window(centroid, n, window_fraction):
    """The LES window (row0, row1, col0, col1), half-open: pixels whose centres lie in the closed square of side
    n * sqrt(window_fraction) centred on the centroid (row, col), cut at the border of the n x n image."""
    half = n * math.sqrt(window_fraction) / 2
    bounds = []
    for centre in centroid:
        first = max(math.ceil(centre - half), 0)
        last = min(math.floor(centre + half), n - 1)
        bounds += [first, max(last + 1, first)]
    return tuple(bounds)
