"""The config: every field with a default and its source (paper, code, ours); clear errors for impossible values."""

import dataclasses

import pytest

from singlib import SingulationConfig


def test_defaults_match_spec():
    c = SingulationConfig()
    assert (c.workspace_size, c.image_size, c.max_steps, c.singulation_distance) == (0.5, 128, 15, 0.03)
    assert c.push_distance_range == (0.02, 0.10) and c.time_step == pytest.approx(1 / 240)
    assert c.pixel_size == pytest.approx(0.5 / 128)


def test_every_field_has_unit_source_and_doc():
    for f in dataclasses.fields(SingulationConfig):
        assert f.metadata["source"] in ("paper", "code", "ours"), f.name
        assert f.metadata["unit"] and f.metadata["doc"], f.name
    table = SingulationConfig.describe()
    assert all(f"`{f.name}`" in table for f in dataclasses.fields(SingulationConfig))


def test_round_trip_through_a_dict():
    c = SingulationConfig(max_steps=10, p2_from="p1")
    assert SingulationConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="unknown world config fields"):
        SingulationConfig.from_dict({"speed_of_light": 3e8})


@pytest.mark.parametrize("field, value, message", [
    ("workspace_size", -0.5, "'workspace_size' must be > 0"),
    ("time_step", 0.0, "'time_step' must be > 0"),
    ("hug_probability", 1.5, "'hug_probability' must be a probability"),
    ("push_distance_range", (0.1, 0.02), "low <= high"),
    ("push_distance_range", (0.0, 0.1), "'push_distance_range' must be positive"),
    ("n_obstacles_range", (8, 20), "max_objects"),
    ("max_steps", 2.5, "'max_steps' must be an integer"),
    ("p2_from", "finger", "'p2_from'"),
    ("settle_timeout", float("nan"), "'settle_timeout' must be finite"),
    ("table_friction", -0.1, "'table_friction' must be >= 0"),
    ("half_width_min", 0.05, "'half_width_min'"),
])
def test_impossible_values_raise_naming_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        SingulationConfig(**{field: value})
