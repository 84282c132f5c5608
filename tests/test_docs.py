"""The examples in the docs run: the env card's ``>>>`` lines (Gymnasium's cards have one too)."""

import doctest

import singlib.env


def test_env_card_example_runs():
    failures, tried = doctest.testmod(singlib.env, verbose=False, raise_on_error=False)
    assert tried >= 6 and failures == 0
