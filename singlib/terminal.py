"""How an episode ends (SPEC 4), checked in this order after every push.

* ``"fell"``: the target's centre has left the table;
* ``"singulated"``: the exact footprint distance from the target to every
  obstacle still on the table is > singulation_distance (3 cm);
* ``"invalid"``: the finger would have landed on an object taller than the push height;
* ``"max_steps"``: T_max pushes were made. This one is a time limit, not a
  state of the world: a learner must bootstrap through it (Gymnasium's ``truncated``).

``None`` means the episode goes on. Obstacles that leave the table are removed
before the test, so they count in no distance.
"""

from __future__ import annotations

from .geometry import Box
from .scene import is_singulated

TERMINALS = ("singulated", "fell", "invalid", "max_steps")
"""Every ending; the first three are true terminal states (Gymnasium ``terminated``)."""


def terminal_reason(boxes: list[Box], target_fell: bool, invalid: bool, pushes: int,
                    singulation_distance: float, max_steps: int) -> str | None:
    """The ending after a push, or None. boxes[0] is the target; pushes counts this one."""
    if target_fell:
        return "fell"
    if is_singulated(boxes, singulation_distance):
        return "singulated"
    if invalid:
        return "invalid"
    if pushes >= max_steps:
        return "max_steps"
    return None
