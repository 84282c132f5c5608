"""The singlib command's options: every one has a help text that shows its default, and a stage's options are
its config's fields (one home for each default)."""

import argparse
import dataclasses

import pytest

from singlib.cli import build_parser, config_from_args
from singlib.config import PRESETS, AutoencoderConfig, DatasetConfig, DDPGConfig, ReproductionConfig

PARSER = build_parser()
COMMANDS = next(a for a in PARSER._actions if isinstance(a, argparse._SubParsersAction)).choices


def test_top_level_help_names_every_command_in_plain_text():
    text = PARSER.format_help()
    for name in COMMANDS:
        assert f"singlib {name}" in text and f"    {name}" in text, name
    assert "``" not in text, "reStructuredText leaked into --help"
    assert len(COMMANDS) == 13


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_has_help_showing_its_default(name):
    sub = COMMANDS[name]
    for action in sub._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"singlib {name} {action.option_strings}: no help text"
        if action.required or isinstance(action, (argparse._StoreTrueAction, argparse.BooleanOptionalAction)):
            continue
        assert "default" in action.help, f"singlib {name} {action.option_strings}: help does not show the default"
    sub.format_help()   # %-formatting of every help text works


def test_stage_options_are_the_config_fields_and_defaults_come_from_the_config():
    args = PARSER.parse_args(["collect", "--out", "x"])
    assert config_from_args(DatasetConfig, args) == DatasetConfig()
    args = PARSER.parse_args(["collect", "--out", "x", "--transitions", "7", "--episodes-per-chunk", "3"])
    assert config_from_args(DatasetConfig, args) == DatasetConfig(transitions=7, episodes_per_chunk=3)
    args = PARSER.parse_args(["train-ae", "--dataset", "d", "--out", "a.pt", "--latent-dim", "16", "--images", "90"])
    assert config_from_args(AutoencoderConfig, args) == AutoencoderConfig(latent_dim=16, images=90)
    for field in dataclasses.fields(AutoencoderConfig):
        if field.name != "image_size":
            assert any(a.dest == field.name for a in COMMANDS["train-ae"]._actions), field.name
    args = PARSER.parse_args(["train", "--reward", "es", "--dataset", "d", "--autoencoder", "a", "--no-shuffle",
                              "--polyak-convention", "authors", "--hidden", "64", "64"])
    config = config_from_args(DDPGConfig, args)
    assert config == DDPGConfig(shuffle=False, polyak_convention="authors", hidden=(64, 64))


def test_reproduce_defaults_to_the_paper_schedule_and_names_the_cpu_budget_preset():
    args = PARSER.parse_args(["reproduce", "--out", "o"])
    assert config_from_args(ReproductionConfig, args).preset == "paper"
    assert PRESETS["paper"] == {} and DDPGConfig().batch_size == 32 and DDPGConfig().epochs == 50
    args = PARSER.parse_args(["reproduce", "--out", "o", "--preset", "cpu-budget"])
    assert config_from_args(ReproductionConfig, args).ddpg_overrides() == {"epochs": 20, "batch_size": 128}
    with pytest.raises(SystemExit):
        PARSER.parse_args(["reproduce", "--out", "o", "--preset", "nope"])


def test_config_prints_every_stage(capsys):
    from singlib.cli import main

    assert main(["config"]) == 0
    out = capsys.readouterr().out
    for name in ("SingulationConfig", "HeuristicsConfig", "DatasetConfig", "AutoencoderConfig", "DDPGConfig",
                 "ReproductionConfig", "PRESETS"):
        assert f"## {name}" in out
    assert "| `batch_size` | 32 | transitions | paper |" in out


@pytest.mark.parametrize("command, options, called, agents_config", [
    ("train", ["--reward", "es", "--seed", "3", "--out", "agent"], "train_agent", DDPGConfig(batch_size=64, seed=3)),
    ("train-all", ["--seeds", "0", "1", "--out", "all"], "train_many", DDPGConfig(batch_size=64)),
])
def test_the_command_builds_each_config_once_and_passes_the_object_down(tmp_path, monkeypatch, command, options,
                                                                        called, agents_config):
    """--batch-size becomes one DDPGConfig, built before any work and handed to the trainer as that object."""
    import functools

    import singlib.cli as cli
    import singlib.training          # the command imports its trainer from there when it runs (torch-free start)

    built, received = [], []
    real_post_init, trainer = DDPGConfig.__post_init__, getattr(singlib.training, called)
    monkeypatch.setattr(DDPGConfig, "__post_init__", lambda self: (built.append(self), real_post_init(self)))

    @functools.wraps(trainer)
    def record(*args, **kwargs):
        received.append((*args, *kwargs.values()))
        return {"policy": "rl-es", "best_validation": 0.0, "best_epoch": 1, "seconds": 0.0} if command == "train" \
            else []

    monkeypatch.setattr(singlib.training, called, record)
    monkeypatch.chdir(tmp_path)
    assert cli.main([command, *options, "--dataset", "data", "--autoencoder", "ae.pt", "--batch-size", "64"]) == 0
    [users] = [config for config in built if config.batch_size == 64]    # DDPGConfig() of the parser's defaults aside
    assert users == agents_config
    [passed] = received
    assert any(value is users for value in passed)
