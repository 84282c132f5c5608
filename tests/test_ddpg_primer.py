"""Notebook 06 explains before it shows: its DDPG primer (actor, critic, Q, return, bootstrapping, o and s,
terminated and truncated, what each reward gives an invalid push) comes before the first training cell, and the
primer, the exercises, the code and the learning curves' labels speak one notation.

(The notebook's cells are run by nbval; this reads its text.)
"""

import json
import math
import re
from pathlib import Path

import pytest

from singlib.agents import MODEL_DIR
from singlib.figures import plot_learning_curves
from singlib.rewards import angle_error, shaped_reward, sparse_reward

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "06_training_an_agent.ipynb"
CELLS = json.loads(NOTEBOOK.read_text(encoding="utf-8"))["cells"]
TEXTS = ["".join(c["source"]) for c in CELLS]
PRIMER = next(i for i, t in enumerate(TEXTS) if t.startswith("## How DDPG learns"))
WORDS = TEXTS[PRIMER]
"""The primer's first cell: its section 0, the words."""


def first_code_cell(call: str) -> int:
    return next(i for i, (c, t) in enumerate(zip(CELLS, TEXTS, strict=True))
                if c["cell_type"] == "code" and call in t)


def flat(text: str) -> str:
    return " ".join(text.split())


def test_the_primer_comes_before_the_first_training_cell_and_the_first_curves():
    training, curves = first_code_cell("train_agent("), first_code_cell("plot_learning_curves(")
    run = next(i for i, t in enumerate(TEXTS) if t.startswith("## A short training run"))
    assert max(training, curves, run) > PRIMER and min(training, curves, run) > PRIMER


@pytest.mark.parametrize("term", ["state s", "observation o", "transition", "terminated", "truncated", "reward",
                                  "return", "actor", "critic", "Q", "bootstrapping"])
def test_the_primer_defines_each_word_in_bold(term):
    assert f"**{term}**" in WORDS, term


@pytest.mark.parametrize("word", [r"\bactor\b", r"\bcritic\b", r"\bQ\(", r"\bbootstrap", r"\breturns?\b",
                                  r"\bobservation\b", r"\btruncat", r"\bterminated\b"])
def test_no_markdown_uses_a_word_of_the_primer_before_it(word):
    """Between the introduction (which lists what the primer defines) and the primer, no text uses its words."""
    for i in range(1, PRIMER):
        if CELLS[i]["cell_type"] == "markdown":
            assert not re.search(word, TEXTS[i]), (i, word)


def test_the_primer_says_what_each_reward_gives_an_invalid_push_as_singlib_computes_it():
    row = next(line for line in WORDS.splitlines() if line.strip().startswith("| is invalid"))
    cells = [c.strip() for c in row.strip().strip("|").split("|")]
    assert cells[1:] == ["−1/15", "(−1 − e)/30", "terminated"], cells
    assert sparse_reward("invalid", 15) == pytest.approx(-1 / 15)
    for theta_p, theta_h in ((0.0, 0.0), (0.3, 2.0), (math.pi, 0.0)):
        e = float(angle_error(theta_p, theta_h))
        assert shaped_reward(theta_p, theta_h, "invalid", 15) == pytest.approx((-1 - e) / 30)
    assert "An invalid push costs what an ordinary push costs, and ends the episode" in flat(WORDS)


def test_the_return_example_is_the_discounted_sum_it_names():
    assert "γ = 0.9" in WORDS and "−1/15 − 0.9 · 1/15 + 0.81 · 1 ≈ 0.68" in WORDS
    assert round(-1 / 15 - 0.9 / 15 + 0.9 ** 2, 2) == 0.68 and round(0.9 ** 10, 2) == 0.35


TARGET = "Q′(s′, μ′(o′))"
"""The next state's value, as the primer writes it: the critic reads s′, the target actor o′."""


def test_one_notation_for_the_critics_target_in_the_primer_the_exercise_and_its_code():
    bellman = next(t for t in TEXTS if t.startswith("### 1 · The critic's target"))
    exercise = next(t for t in TEXTS if t.startswith("### Exercise 3"))
    stub = next(t for t in TEXTS if t.startswith("def critic_target("))
    assert f"y = r + γ · (1 − terminated) · {TARGET}" in bellman
    assert f"y = r + γ (1 − terminated) {TARGET}" in exercise and f"already holds {TARGET}" in exercise
    assert "(1 - terminated) Q'(s', mu'(o'))" in stub
    solution = (NOTEBOOK.parent / "solutions" / "critic_target.py").read_text(encoding="utf-8")
    assert "(1 - terminated) Q'(s', mu'(o'))" in solution and "done" not in solution


def test_no_cell_writes_the_old_notation():
    for i, text in enumerate(TEXTS):
        for old in ("μ'(s')", "μ′(s′)", "mu'(s')", "(1 − done)", "(1 - done)"):
            assert old not in text, (i, old)
        # `done` is only ever the library's name for terminated, in code
        assert not re.search(r"(?<![`.])\bdone\b(?!`|\()", text) or CELLS[i]["cell_type"] == "code", (i, text)
        if CELLS[i]["cell_type"] == "markdown":          # primes are ′ in the text (the code's ASCII ' aside)
            assert not re.search(r"[Qμθ]'[(\s,]|\b[so]'[,)]", re.sub(r"`[^`]*`", "", text)), i


def test_polyak_is_rho_in_the_primer_and_in_exercise_4():
    polyak = next(t for t in TEXTS if t.startswith("### 3 · Target networks"))
    exercise = next(t for t in TEXTS if t.startswith("### Exercise 4"))
    for text in (polyak, exercise):
        assert "θ′ ← ρ · θ′ + (1 − ρ) · θ" in flat(text) and "ρ = `polyak` = 0.999" in flat(text)


def test_the_learning_curves_labels_are_the_primers_words():
    """Every label of the curves (from the figure itself) is named, in quotes, where the notebook says how to read
    them, before the training cell, and tied there to the primer's L_Q, L_μ and Q(s, a)."""
    figure = plot_learning_curves(sorted(MODEL_DIR.glob("log_*.csv"))[0])
    critic, actor, _ = figure.axes
    labels = [critic.get_ylabel(), *[text.get_text() for text in actor.get_legend().get_texts()]]
    assert labels == ["critic loss (MSE)", "actor loss", "mean Q(s, a) of data"], labels
    reading = flat(next(t for t in TEXTS if t.startswith("## A short training run")))
    for label in labels:
        assert f'"{label}"' in reading, label
    assert '"critic loss (MSE)": L_Q of section 1' in reading and '"actor loss": L_μ of section 2' in reading
    primer = flat("\n".join(TEXTS[PRIMER:first_code_cell("train_agent(")]))
    assert "L_Q = mean over the batch of (Q(s, a) − y)²" in primer and "L_μ = −mean Q(s, μ(o))" in primer
