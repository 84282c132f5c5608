"""The config: every field with a default and its source (paper, code, ours); clear errors for impossible values."""

import dataclasses
import math
import re

import pytest

from singlib import SingulationConfig
from singlib.config import (STAGE_CONFIGS, AutoencoderConfig, DDPGConfig, HeuristicsConfig, Range, ReproductionConfig,
                            field_problem)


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


FIELD_REFUSALS = [
    # a number outside its Range: bounds, integer, multiple, finite
    (SingulationConfig, {"workspace_size": -0.5}, "world config: workspace_size must be a finite number > 0, got -0.5"),
    (SingulationConfig, {"time_step": 0.0}, "time_step must be a finite number > 0, got 0.0"),
    (SingulationConfig, {"hug_probability": 1.5}, "hug_probability must be a finite number >= 0 and <= 1, got 1.5"),
    (SingulationConfig, {"max_steps": 2.5}, "max_steps must be an integer >= 1, got 2.5"),
    (SingulationConfig, {"settle_timeout": math.nan}, "settle_timeout must be a finite number > 0, got nan"),
    (SingulationConfig, {"table_friction": -0.1}, "table_friction must be a finite number >= 0, got -0.1"),
    (SingulationConfig, {"gravity": "9.81"}, "gravity must be a finite number > 0, got '9.81'"),
    (AutoencoderConfig, {"image_size": 100}, "image_size must be a multiple of 16 >= 16 and <= 1024, got 100"),
    (HeuristicsConfig, {"threshold": 1.0}, "heuristics config: threshold must be a finite number >= 0 and < 1"),
    (HeuristicsConfig, {"window_fraction": 0.0}, "window_fraction must be a finite number > 0 and <= 1"),
    # a string: its type, its choices, its own format
    (SingulationConfig, {"p2_from": "finger"}, "p2_from must be one of 'target', 'p1', got 'finger'"),
    (SingulationConfig, {"sensing": 3}, "sensing must be a string, got 3"),
    (AutoencoderConfig, {"class_weighting": "1,2"}, "class_weighting must be 'inverse_sqrt_frequency', 'none' or "
                                                   "three positive numbers"),
    # a truth value
    (DDPGConfig, {"shuffle": 1}, "DDPG config: shuffle must be True or False, got 1"),
    # a tuple: its shape, its elements, a pair's order, no value twice
    (SingulationConfig, {"push_distance_range": (0.1, 0.02)}, "push_distance_range must be a (low, high) pair with "
                                                              "low <= high, got (0.1, 0.02)"),
    (SingulationConfig, {"push_distance_range": (0.0, 0.1)}, "push_distance_range must be a (low, high) pair, each "
                                                             "a finite number > 0, got (0.0, 0.1)"),
    (SingulationConfig, {"n_obstacles_range": 8}, "n_obstacles_range must be a (low, high) pair, each an integer"),
    (AutoencoderConfig, {"channels": (16, 32, 64)}, "channels must be 4 values, each an integer >= 1 and <= 1024"),
    (DDPGConfig, {"hidden": ()}, "hidden must be one value or more, each an integer >= 1 and <= 8192, got ()"),
    (ReproductionConfig, {"imitation_weights": (0.0, 1.0)}, "imitation_weights must be one value or more, each a "
                                                            "finite number > 0"),
    (ReproductionConfig, {"seeds": (0, 0)}, "reproduction config: seeds must name each value once, got [0, 0]"),
]
"""One refusal of every kind ``singlib.config.field_problem`` has, for the fields' own declarations."""

RULE_REFUSALS = [
    (SingulationConfig, {"half_width_min": 0.05}, "half_width_min 0.05 is larger than the largest half-length 0.03"),
    (SingulationConfig, {"half_length_range": (0.01, 0.2)}, "half_length_range (0.01, 0.2) is too large for the "
                                                            "workspace"),
    (SingulationConfig, {"n_obstacles_range": (8, 20)}, "n_obstacles_range allows 20 obstacles but max_objects is 14"),
    (DDPGConfig, {"method": "bc"}, "method 'bc' needs a heuristic to imitate"),
    (DDPGConfig, {"imitation": "es"}, "imitation 'es' with imitation_weight 0.0: DDPG+BC needs both"),
    (DDPGConfig, {"imitation_weight": 1.0}, "imitation 'none' with imitation_weight 1.0"),
]
"""Every rule between fields (the ``check_rules`` of a config class), each refused once."""


@pytest.mark.parametrize("config_class, changes, message", FIELD_REFUSALS + RULE_REFUSALS,
                         ids=lambda x: str(x) if isinstance(x, dict) else None)
def test_impossible_values_raise_one_line_naming_the_field(config_class, changes, message):
    with pytest.raises(ValueError, match=re.escape(message)) as error:
        config_class(**changes)
    assert "\n" not in str(error.value)
    assert next(iter(changes)) in str(error.value)


def test_every_field_declares_what_it_takes():
    """The declaration on the field is the one per-field check: every number (and every tuple's elements) has a
    Range, every string choices or a format check, except the free-form ones checked where they are read."""
    free_strings = {("SingulationConfig", "sensing")}          # its names and levels: singlib.shifts
    for config_class in STAGE_CONFIGS:
        for f in dataclasses.fields(config_class):
            meta = f.metadata
            if isinstance(f.default, bool):
                continue
            if isinstance(f.default, str):
                assert meta["choices"] or meta["problem"] or (config_class.__name__, f.name) in free_strings, f.name
            else:
                assert isinstance(meta["valid"], Range), f"{config_class.__name__}.{f.name} has no Range"
                assert field_problem(f, f.default) is None, f.name


def test_the_rules_between_fields_run_after_every_field_is_valid():
    """check_rules may trust each field's range: a field out of range is refused by its own check first."""
    with pytest.raises(ValueError, match="half_length_range must be a"):
        SingulationConfig(half_length_range=(0.01, math.inf), half_width_min=0.05)


def test_the_command_line_reads_the_same_declaration():
    """An option made from a config field takes the field's Range, choices and tuple length."""
    from singlib.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    train_ae = sub["train-ae"]
    ranges = train_ae.get_default("ranges")
    for f in dataclasses.fields(AutoencoderConfig):
        action = next((a for a in train_ae._actions if a.dest == f.name), None)
        if action is None:
            continue
        if f.metadata["valid"] is not None:
            assert ranges[f.name][1] is f.metadata["valid"], f.name
        assert action.choices == f.metadata["choices"], f.name
    channels = next(a for a in train_ae._actions if a.dest == "channels")
    assert channels.nargs == 4
