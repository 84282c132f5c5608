"""Every number the README's Results and Beyond sections and the docs' headline tables quote is in the records.

Each checked passage is paired with the committed records it quotes; every number in it (a success rate, an interval
end, a difference, a p-value, a mean of pushes) must be one that those records give, formatted as the docs format
them, or a named constant of the code (the paper's numbers, the schedule, the scene counts). A rerun that changes a
record, or an edit that changes a number, then fails here until the prose says what the records say. docs/shift.md's
table has its own, row-by-row test (tests/test_shifts.py).
"""

import json
import math
import re
from pathlib import Path

import pytest

from singlib.agents import BEYOND_POLICIES
from singlib.config import DDPGConfig, ReproductionConfig
from singlib.evaluation import compare_methods
from singlib.files import read_json
from singlib.reproduce import PAPER, load_evaluations
from singlib.shifts import study_worlds

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
NUMBER = re.compile(r"(?<![\w.])[−+-]?\d+(?:\.\d+)?(?![\w])")


def normal(text: str) -> str:
    """A number as the comparison sees it: the minus sign '−' as '-', no '+'."""
    return text.replace("−", "-").lstrip("+")


def numbers_in(text: str) -> list[str]:
    """The numbers of a Markdown passage, leaving out what is not a quoted figure: inline code, link targets,
    citations of papers (arXiv ids, years) and list markers."""
    text = re.sub(r"`[^`]*`", " ", text)
    text = re.sub(r"\]\([^)]*\)", "] ", text)
    text = re.sub(r"!\[[^\]]*\]", " ", text)
    text = re.sub(r"[Nn]otebooks? \d+", " ", text)                   # a chapter of the course, not a figure
    return [normal(n) for n in NUMBER.findall(text)]


def rate(x) -> set[str]:
    """A fraction as the docs print it: a percentage with one decimal."""
    return {normal(f"{100 * x:.1f}")} if x is not None and math.isfinite(x) else set()


def p_value(p) -> set[str]:
    if p is None or not math.isfinite(p):
        return set()
    return {f"{p:.2f}", f"{p:.3f}"} | ({"0.001"} if p < 0.001 else set())


def aggregate_numbers(agg: dict) -> set[str]:
    found = rate(agg["success_rate"]) | rate(agg["fell_rate"])
    for x in (*agg["success_ci"], *agg["success_per_seed"]):
        found |= rate(x)
    for key in ("mean_pushes", "std_pushes"):
        if agg.get(key) is not None and math.isfinite(agg[key]):
            found.add(f"{agg[key]:.2f}")
    return found


def comparison_numbers(test: dict) -> set[str]:
    found = rate(test["difference"]) | p_value(test["p_seeds"])
    for key in ("p_permutation", "p_permutation_floor"):       # the exact test over seeds, and its smallest p
        if key in test:
            found |= p_value(test[key])
    for x in test.get("ci", ()):
        found |= rate(x)
    if "scene_pairs" in test:
        found |= p_value(test["scene_pairs"]["p"])
    return found


def paper_constants() -> set[str]:
    """The paper's table (singlib.reproduce.PAPER), its shaping gaps, the schedule and the scene counts."""
    found = {"95"}                                                     # "95 % CI"
    for success, mean, std in PAPER.values():
        found |= {f"{v}" for v in (success, mean, std) if v is not None}
    found |= {normal(f"{PAPER[p][0] - PAPER['rl'][0]:.1f}") for p in ("rl-es", "rl-les")}
    config, ddpg = ReproductionConfig(), DDPGConfig()
    found |= {str(v) for v in (config.episodes, config.validation_scenes, len(config.seeds), ddpg.batch_size,
                               ddpg.epochs)}
    return found


def section(path: Path, start: str, end: str) -> str:
    text = path.read_text(encoding="utf-8")
    return text[text.index(start):text.index(end, text.index(start))]


def under_heading(path: Path, heading: str) -> str:
    """The text under a Markdown heading, up to the next heading of its level or higher."""
    text = path.read_text(encoding="utf-8")
    start = text.index(heading + "\n")
    level = len(heading.split(" ")[0])
    following = re.search(rf"\n#{{1,{level}}} ", text[start + len(heading):])
    return text[start:start + len(heading) + following.start()] if following else text[start:]


def tables_after(path: Path, heading: str, header_contains: str) -> str:
    """The Markdown tables under ``heading`` whose header has the phrase."""
    text = under_heading(path, heading)
    out, keep = [], False
    for line in text.splitlines():
        if line.startswith("|"):
            keep = keep or header_contains in line
            if keep:
                out.append(line)
        else:
            keep = False
    return "\n".join(out)


# --- the records each passage quotes ---------------------------------------------------------------------------
def paper_run(folder: str = "paper") -> set[str]:
    found = paper_constants()
    for file in ("aggregates.json", "aggregates_last.json"):
        if (RESULTS / folder / file).exists():
            for agg in read_json(RESULTS / folder / file, "aggregates").values():
                found |= aggregate_numbers(agg)
    return found


def shaping_tests(seeds: int | None = None) -> set[str]:
    """The shaping comparisons of results/paper's evaluations, over every seed, or over the first ``seeds`` of
    each policy (what the records said before seeds 3-4)."""
    found = set()
    for checkpoint in ("best", "last"):
        runs = load_evaluations(RESULTS / "paper" / "evaluations", checkpoint, ("rl", "rl-es", "rl-les"))
        for shaped in ("rl-es", "rl-les"):
            found |= comparison_numbers(compare_methods(runs[shaped][:seeds], runs["rl"][:seeds]))
    return found


def beyond_against_first_rl_seeds(seeds: int = 3) -> set[str]:
    """The beyond agents against RL's first ``seeds`` training seeds (what the records said before seeds 3-4)."""
    found = set()
    paper = RESULTS / "paper" / "evaluations"
    for checkpoint in ("best", "last"):
        rl = load_evaluations(paper, checkpoint, ("rl",))["rl"][:seeds]
        for runs in load_evaluations(RESULTS / "beyond" / "evaluations", checkpoint, BEYOND_POLICIES).values():
            found |= comparison_numbers(compare_methods(runs, rl))
    return found


SEED_NAMES = {"0", "2", "3", "4", "5"}
"""Seed numbers and counts the prose names ("seeds 0-2", "seeds 3 and 4", "5 seeds")."""


def beyond_record() -> set[str]:
    beyond = read_json(RESULTS / "beyond" / "results.json", "beyond results")
    found = set()
    for key in ("aggregates", "aggregates_last"):
        for agg in beyond[key].values():
            found |= aggregate_numbers(agg)
    for key in ("paired_best", "paired_last"):
        for row in beyond[key]:
            found |= comparison_numbers(row)
    found |= {f"{w:g}" for w in beyond["chosen_weights"].values()}
    return found


def offline_record() -> set[str]:
    summary = read_json(RESULTS / "d3rlpy" / "summary.json", "d3rlpy summary")
    found = set()
    for row in summary["runs"].values():
        for which in ("best", "last"):
            found |= rate(row[which]["mean"])
            for x in row[which]["success_rates"]:
                found |= rate(x)
    for which in ("best", "last"):
        side = summary["beside_singlib"][which]
        for agg in (*side["d3rlpy"].values(), *side["singlib"].values()):
            found |= aggregate_numbers(agg)
        for row in side["paired"]:
            found |= comparison_numbers(row)
    epochs = {read_json(p, "d3rlpy run")["settings"]["epochs"] for p in (RESULTS / "d3rlpy").glob("*/result.json")}
    return found | {str(e) for e in epochs}


def shift_record() -> set[str]:
    results = read_json(RESULTS / "shift" / "results.json", "shift-study results")
    found = {str(len(study_worlds()) - 1)}                          # the shifted worlds (the paper's left out)
    for row in results["rows"]:
        found |= rate(row["success_rate"])
        for x in row.get("success_ci", ()):
            found |= rate(x)
        found |= {f"{v:.2f}" for v in (row.get("mean_pushes"),) if v is not None and math.isfinite(v)}
        found |= rate(row.get("fell_rate"))
        level = row["world"].split("=")[-1]
        found.add(level)
    for path in (RESULTS / "shift" / "evaluations").glob("*/paper.json"):    # a fixed policy's pushes
        cell = read_json(path, "shift-study cell")
        found |= {f"{cell[k]:.2f}" for k in ("mean_pushes", "std_pushes") if cell.get(k) is not None}
    return found


def twin_record() -> set[str]:
    """results/twin/results.json (experiments/twin_evaluation.py): each actor's success in 2D and in 3D with its
    interval, the difference 3D - 2D, the discordant scenes and McNemar's p (over scenes), the push kinds' counts and
    shares, and the seed-level comparisons where there are any."""
    twin = read_json(RESULTS / "twin" / "results.json", "twin results")
    found = set()
    for row in twin["rows"]:
        for world in ("2d", "3d"):
            found |= rate(row[world]["success_rate"])
            for x in row[world]["success_ci"]:
                found |= rate(x)
        found |= rate(row["paired"]["difference"]) | p_value(row["paired"]["p"])
        found |= {str(row["paired"]["only_a"]), str(row["paired"]["only_b"])}
    for pair in twin["shaping"]:
        for world in ("2d", "3d"):
            found |= rate(pair[world]["difference"]) | p_value(pair[world]["p"])
    for test in twin["method_tests"]:
        for world in ("2d", "3d"):
            found |= rate(test[world]["difference"]) | p_value(test[world]["p"])
    for world in ("2d", "3d"):
        pooled = twin["pooled"][world]
        found |= {str(pooled["pushes"])} | {str(pooled[k]) for k in ("missed", "slid_past", "overshot", "tipped")}
        found |= {normal(f"{100 * pooled[k] / pooled['pushes']:.1f}") for k in ("missed", "slid_past", "overshot",
                                                                                "tipped")}
    for key in ("won_2d_lost_3d", "won_3d_lost_2d"):
        found |= {str(v) for v in twin[key].values() if isinstance(v, int)}
    found |= {str(len(twin["rows"])), str(twin["rows"][0]["episodes"])}          # actors, scenes
    learned = [r for r in twin["rows"] if r["seed"] is not None]
    found |= {str(len(learned)), str(sum(r["paired"]["difference"] > 0 for r in learned))}
    tier = twin["heuristic_vs_learned"]                                  # ES and LES against each learned actor
    found |= {str(len(tier))} | {str(sum(t[w]["difference"] > 0 and t[w]["p"] < 0.05 for t in tier))
                                  for w in ("2d", "3d")}
    return found


def calibration_record() -> set[str]:
    """results/evidence/calibration.json (benchmarks/seed_tests_calibration.py): every row's seed spread, seeds, true
    gap and rates, in points as docs/evidence.md prints them, and its comparisons and scenes a seed."""
    calibration = read_json(RESULTS / "evidence" / "calibration.json", "calibration")
    found = set()
    for row in calibration["rows"]:
        found |= rate(row["seed_sd"]) | rate(row["gap"]) | {str(row["seeds"]), str(row["trials"])}
        for key in ("coverage", "welch_rejects", "permutation_rejects", "pooled_rejects"):
            found |= rate(row[key])
    return found


PASSAGES = {
    "README Results": (lambda: section(ROOT / "README.md", "## Results", "## Beyond the paper"),
                       lambda: paper_run() | shaping_tests() | calibration_record() | SEED_NAMES),
    "README Beyond the paper": (lambda: section(ROOT / "README.md", "## Beyond the paper", "## Read more"),
                                lambda: beyond_record() | offline_record() | shift_record()
                                | beyond_against_first_rl_seeds() | twin_record() | SEED_NAMES),
    "docs/results.md tables": (lambda: tables_after(ROOT / "docs" / "results.md", "## The paper-schedule run",
                                                    "success %") + "\n" + tables_after(
                                   ROOT / "docs" / "results.md", "## The batch-128 run", "success %"),
                               lambda: paper_run() | paper_run("cpu-budget") | shift_record()),
    "docs/results.md shaping": (lambda: section(ROOT / "docs" / "results.md", "Every p below is over training seeds",
                                                "Our plain RL"),
                                lambda: paper_run() | shaping_tests() | shaping_tests(seeds=3) | SEED_NAMES
                                | calibration_record()),
    "docs/beyond.md results": (lambda: section(ROOT / "docs" / "beyond.md", "## Results", "\nCost:"),
                               lambda: beyond_record() | paper_run() | {"0", "1", "10", "2.5", "3", "4", "600"}
                               | similarity_numbers() | {"2"} | beyond_against_first_rl_seeds() | SEED_NAMES),
    "docs/evidence.md calibration": (lambda: section(ROOT / "docs" / "evidence.md",
                                                     "`python benchmarks/seed_tests_calibration.py",
                                                     "## Five seeds where the answer hinges on it"),
                                     lambda: calibration_record() | paper_constants()
                                     | {"0.1", "2", "20", "0.008", "10"}),
    "docs/offline-rl.md tables": (lambda: tables_after(ROOT / "docs" / "offline-rl.md", "### Results", "| "),
                                  lambda: offline_record() | paper_run() | beyond_record()),
}
"""Each checked passage: (its text, the numbers its records give). The few constants beside the records are the
paper's facts (paper_constants) and, per passage, the numbers of its prose that are not records: in
docs/results.md's shaping bullets none (the power is calibration.json's); in docs/beyond.md the λ grid 0.1-10, "2.5
points", "3 points", "4 more seeds", 600 pairs and the /2 of the angle error's formula; in docs/evidence.md the exact
permutation test's floors (p = 0.1 with 3 a side, "2 of the 20 splits"; 0.008 with 5) and "10 distinct sets"."""


def similarity_numbers() -> set[str]:
    beyond = read_json(RESULTS / "beyond" / "results.json", "beyond results")
    return {f"{s['mean']:.2f}" for s in beyond["similarity"].values() if s.get("n")} | {"0.1"}


def unquoted(text: str, allowed: set[str]) -> list[str]:
    """The numbers of ``text`` that the records do not give."""
    return [n for n in numbers_in(text) if n not in allowed]


@pytest.mark.parametrize("name", list(PASSAGES))
def test_every_number_of_the_passage_is_in_its_records(name):
    text_of, allowed_of = PASSAGES[name]
    text, allowed = text_of(), allowed_of()
    assert len(numbers_in(text)) >= 10, f"{name}: the passage should quote the records"
    assert unquoted(text, allowed) == [], f"{name}: numbers the records do not give"


@pytest.mark.parametrize("name", list(PASSAGES))
def test_changing_a_quoted_number_is_caught(name):
    """The check can fail: every record number of the passage, changed in its last digit, is reported."""
    text_of, allowed_of = PASSAGES[name]
    text, allowed = text_of(), allowed_of()
    changed = 0
    for match in NUMBER.finditer(text):
        number = match.group()
        if "." not in number:
            continue
        digits = number[:-1] + str((int(number[-1]) + 5) % 10)
        edited = text[:match.start()] + digits + text[match.end():]
        if normal(digits) in allowed:            # the edit gives another record's number: not a detectable change
            continue
        assert normal(digits) in unquoted(edited, allowed), f"{name}: {number} -> {digits} was not caught"
        changed += 1
    assert changed >= 3


def test_the_readme_headlines_the_seed_level_test():
    """The README's method comparisons quote Welch's p over training seeds, each naming its unit."""
    beyond = section(ROOT / "README.md", "## Beyond the paper", "## Read more")
    row = next(r for r in read_json(RESULTS / "beyond" / "results.json", "beyond")["paired_last"]
               if r["policy"] == "rl-bc-es" and r["reference"] == "rl")
    assert any(f"{row['p_seeds']:.{digits}f}" in beyond for digits in (2, 3)) and "training seeds" in beyond
    assert "McNemar p < 0.001" not in beyond, "the pooled scene pairs are not the headline"
    results = section(ROOT / "README.md", "## Results", "## Beyond the paper")
    assert "over training seeds" in results and "pooled" not in results.split("CI (Wilson, pooled)")[-1]


def test_the_reference_scores_docs_quote_are_the_records():
    from singlib.minari_export import reference_scores

    text = section(ROOT / "docs" / "offline-rl.md", "**Reference scores.**", "**Expert data.**")
    allowed = {normal(f"{v:.4f}") for v in reference_scores().values()} | {"200", "1", "0"}   # scenes, seed, 0-1
    assert unquoted(text, allowed) == [] and len(numbers_in(text)) >= 4


def test_the_readme_states_the_twin_answer_from_its_record():
    """The README's Beyond section answers the 3D twin's question with results/twin's numbers: ES's and LES's success in
    3D beside 2D, the RL seeds' changes with McNemar's p over scenes (a fixed actor's unit), and links the report."""
    beyond = " ".join(section(ROOT / "README.md", "## Beyond the paper", "## Read more").split())
    twin = read_json(RESULTS / "twin" / "results.json", "twin results")
    rows = {r["name"]: r for r in twin["rows"]}
    assert "results/twin/results.md" in beyond and "over scenes" in beyond
    for name, label in (("es", "ES"), ("les", "LES")):
        assert f"{label} {100 * rows[name]['3d']['success_rate']:.1f}" in beyond, label
        assert f"{100 * rows[name]['2d']['success_rate']:.1f})" in beyond, label
    rl = [rows[n] for n in ("rl_shipped", "rl_3", "rl_4")]
    assert ", ".join(f"{100 * r['paired']['difference']:+.1f}" for r in rl) in beyond
    assert ", ".join(f"{r['paired']['p']:.3f}" for r in rl) in beyond


def largest_gap(pairs) -> float:
    """The largest best-minus-last difference of one agent's success, in points, by size (its sign kept)."""
    return max((100 * (best - last) for best, last in pairs), key=abs)


def test_the_checkpoint_gaps_notebook_10_and_results_md_quote_are_the_records():
    """Notebook 10's "Reading it" quotes the largest gap between one agent's best and last checkpoints in the
    ablations (results/ablations) and in the reported run (results/paper), which its section 2 computes and prints
    from the same records; docs/results.md quotes the reported run's."""
    groups = read_json(RESULTS / "ablations" / "ablations.json", "ablations record")["groups"]
    ablations = largest_gap(pair for group in groups.values() for entry in group.values()
                            for pair in zip(entry["best"]["success_per_seed"], entry["last"]["success_per_seed"],
                                            strict=True))
    best, last = (read_json(RESULTS / "paper" / name, "aggregates")
                  for name in ("aggregates.json", "aggregates_last.json"))
    paper = largest_gap(pair for policy in ("rl", "rl-es", "rl-les")
                        for pair in zip(best[policy]["success_per_seed"], last[policy]["success_per_seed"],
                                        strict=True))
    notebook = json.loads((ROOT / "notebooks" / "10_why_shaping_did_not_help.ipynb").read_text(encoding="utf-8"))
    reading = next(" ".join("".join(cell["source"]).split()) for cell in notebook["cells"]
                   if cell["cell_type"] == "markdown" and "".join(cell["source"]).startswith("## Reading it"))
    assert f"up to {abs(ablations):.1f} points in the ablations" in reading
    assert f"up to {abs(paper):.1f} points in the run the README reports" in reading
    results = " ".join((ROOT / "docs" / "results.md").read_text(encoding="utf-8").split())
    assert f"epochs differ by up to {abs(paper):.1f} points" in results
