"""Graded exercises of the course: the learner writes a function in a notebook, a grader here checks it.

Every exercise is an ``Exercise`` in the registry ``EXERCISES`` (name -> exercise), defined in the module of its
notebook (``ch02_maps``, ``ch05_autoencoder``, ``ch06_training``, ``ch08_statistics``, ``ch09_similarity``,
``ch10_power``, ``ch11_beyond``); the machinery is ``framework``, the reading and comparing of values ``compare``,
the mistakes the graders recognise ``mistakes``. Its ``reference`` is the library's own function (or a thin wrapper
that calls it with the learner's arguments), so the grader checks the learner against exactly what singlib runs.
``check(name, fn)``:

* runs ``fn`` and the reference on the same cases -- hand-picked edge cases first (an empty map, a full map, a
  target at the edge, an all-terminal batch, ...), then seeded random ones, the same in every process -- each case
  under a time limit that covers reading the answer too;
* judges every answer by one policy (docs/course.md, "How the graders judge an answer"): numbers within one
  tolerance whatever their precision, any array-like for an array, exact ints and bools for indices and truth
  values, the arguments left unchanged;
* on the first case where they differ raises ``ExerciseFailed`` (an ``AssertionError``) that leads with what is
  wrong (a unit slip, a known mistake, the first differing value), then shows the input, the expected and the
  obtained value and a hint step that follows the mistake (one more step a failure, ``hint(name)`` for the next,
  the formula with ``hint(name, all_steps=True)`` or after repeated failures); for a map it also draws the two
  maps side by side (inside a notebook only);
* raises the learner's own exception, at the learner's line, when ``fn`` raises (a SystemExit or
  KeyboardInterrupt of the learner's code as an ``ExerciseFailed`` that names it);
* prints ``✓ <name>: <n> cases passed`` when every case agrees, and ``○ <name>: not attempted yet (...)``, without
  raising, while the function is still the notebook's stub (it raises ``NotImplementedError`` or its body is
  ``...`` or ``pass``), so a notebook runs top to bottom before any exercise is done.

In a notebook: ``check("limits_distance_map", limits_distance_map)``. The solutions live in
``notebooks/solutions/<name>.py``, apart from the notebooks. Importing this package imports the chapters that need
no torch, binding their references then (a later assignment to a singlib name changes none of them); the two that
need torch (05 and 06) are imported when one of their exercises is first asked for, so the map exercises of
notebook 02 run without torch.
"""

from .framework import (CHAPTERS, EXERCISES, FAILED, NOT_ATTEMPTED, NOT_ATTEMPTED_MARK, PASSED, PASSED_MARK, RAISED,
                        TIME_LIMIT, TIMED_OUT, TORCH_CHAPTERS, CheckUsageError, Exercise, ExerciseFailed, GraderError,
                        Outcome, ReferenceReplaced, check, hint)

EXERCISES.import_chapters(chapter for chapter in CHAPTERS if chapter not in TORCH_CHAPTERS)

__all__ = ["EXERCISES", "FAILED", "NOT_ATTEMPTED", "NOT_ATTEMPTED_MARK", "PASSED", "PASSED_MARK", "RAISED",
           "TIMED_OUT", "TIME_LIMIT", "CheckUsageError", "Exercise", "ExerciseFailed", "GraderError", "Outcome",
           "ReferenceReplaced", "check", "hint"]
