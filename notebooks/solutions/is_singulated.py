import shapely


def is_singulated(boxes, distance):
    """True when the target boxes[0] is farther than distance (m) from every other footprint."""
    target = shapely.Polygon(boxes[0].corners())
    return all(shapely.distance(target, shapely.Polygon(box.corners())) > distance for box in boxes[1:])
