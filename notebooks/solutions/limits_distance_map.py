import numpy as np


def limits_distance_map(shape):
    """LDM: for every pixel of a (rows, cols) image, the distance (pixels) from its centre to the nearest border.

    Returns a float array of that shape.
    """
    rows, cols = shape
    r = np.arange(rows) + 0.5                        # pixel centres, from the top edge
    c = np.arange(cols) + 0.5                        # and from the left edge
    to_row_border = np.minimum(r, rows - r)
    to_col_border = np.minimum(c, cols - c)
    return np.minimum(to_row_border[:, None], to_col_border[None, :])
