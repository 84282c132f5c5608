"""Graded exercises of the course: the learner writes a function in a notebook, a grader here checks it.

Every exercise is an ``Exercise`` in the registry ``EXERCISES`` (name -> exercise), defined in the module of its
notebook (``ch02_maps``, ``ch05_autoencoder``, ``ch06_training``, ``ch08_statistics``, ``ch09_similarity``,
``ch10_power``, ``ch11_beyond``); the machinery is ``framework``. Its ``reference`` is the library's own function
(or a thin wrapper that calls it with the learner's arguments), so the grader checks the learner against exactly
what singlib runs.
``check(name, fn)``:

* runs ``fn`` and the reference on the same cases -- hand-picked edge cases first (an empty map, a full map, a
  target at the edge, an all-terminal batch, ...), then seeded random ones, the same in every process -- each case
  under a time limit;
* on the first case where they differ raises ``ExerciseFailed`` (an ``AssertionError``) that shows that input, the
  expected and the obtained value, what is wrong and a hint (more steps after repeated failures, or ``hint(name)``);
  for a map it also draws the two maps side by side (inside a notebook only);
* raises the learner's own exception, at the learner's line, when ``fn`` raises;
* prints ``✓ <name>: <n> cases passed`` when every case agrees, and ``○ <name>: not attempted yet (...)``, without
  raising, while the function is still the notebook's stub (it raises ``NotImplementedError`` or returns None),
  so a notebook runs top to bottom before any exercise is done.

In a notebook: ``check("limits_distance_map", limits_distance_map)``. The solutions live in
``notebooks/solutions/<name>.py``, apart from the notebooks. Importing this package loads no chapter: the map
exercises of notebook 02 run without torch.
"""

from .framework import (EXERCISES, FAILED, NOT_ATTEMPTED, NOT_ATTEMPTED_MARK, PASSED, PASSED_MARK, RAISED,
                        TIME_LIMIT, TIMED_OUT, CheckUsageError, Exercise, ExerciseFailed, GraderError, Outcome, check,
                        hint)

__all__ = ["EXERCISES", "FAILED", "NOT_ATTEMPTED", "NOT_ATTEMPTED_MARK", "PASSED", "PASSED_MARK", "RAISED",
           "TIMED_OUT", "TIME_LIMIT", "CheckUsageError", "Exercise", "ExerciseFailed", "GraderError", "Outcome",
           "check", "hint"]
