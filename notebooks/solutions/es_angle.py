import math


def es_angle(best_pixel, centroid):
    """theta (rad, world frame, from +x toward +y) of the push from the centroid toward p*, both (row, col)."""
    drow = best_pixel[0] - centroid[0]
    dcol = best_pixel[1] - centroid[1]
    return math.atan2(-drow, dcol)                   # rows grow with -y: the step (drow, dcol) is (dcol, -drow)
