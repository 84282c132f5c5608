"""`singlib bench`: every figure is measured and printed, however few pushes are asked for."""

import math

from singlib.bench import format_benchmark, run_benchmark

TIMES = ("reset_ms", "push_step_ms", "physics_limit_push_ms", "empty_space_map_ms")


def test_every_figure_is_measured_even_when_no_episode_finishes():
    figures = run_benchmark(resets=2, pushes=2, progress=False)      # fewer pushes than any episode
    assert (figures["resets"], figures["pushes"]) == (2, 2)
    for key in (*TIMES, "resets_per_s", "push_steps_per_s", "raw_pymunk_steps_per_s", "physics_steps_per_push"):
        assert math.isfinite(figures[key]) and figures[key] > 0, key
    assert math.isclose(figures["resets_per_s"], 1000 / figures["reset_ms"])


def test_the_table_has_one_row_a_figure_with_its_unit():
    figures = dict.fromkeys(TIMES, 2.0) | {"resets_per_s": 500.0, "push_steps_per_s": 500.0,
                                            "physics_steps_per_push": 120.0, "raw_pymunk_steps_per_s": 50_000.0}
    rows = format_benchmark(figures).splitlines()
    assert len(rows) == 6
    assert rows[0].split()[-4:] == ["2.00", "ms", "500", "resets/s"]
    assert "20.0 us" in rows[3] and "50000 steps/s" in rows[3]
