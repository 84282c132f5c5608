"""The d3rlpy experiment's comparison with singlib's own agents (experiments/d3rlpy_baselines.py). It needs no
d3rlpy: the comparison reads only evaluation records, so it runs in the project's venv and in CI."""
from pathlib import Path

import pytest

from conftest import load_experiment
from singlib.terminal import Ending


@pytest.fixture(scope="module")
def baselines():
    return load_experiment("d3rlpy_baselines")


def evaluation(outcomes, scenes=None, policy="x"):
    """An evaluation dict as singlib's harness writes it, from a string of outcomes: s singulated, f fell."""
    scenes = scenes if scenes is not None else list(range(100, 100 + len(outcomes)))
    endings = {"s": Ending.SINGULATED, "f": Ending.FELL}
    records = [{"scene_seed": seed, "terminal": endings[o], "pushes": 2}
               for seed, o in zip(scenes, outcomes, strict=True)]
    counts = {str(e): sum(r["terminal"] == e for r in records) for e in (Ending.SINGULATED, Ending.FELL)}
    counts.update({"invalid": 0, "max_steps": 0})
    return {"policy": policy, "episodes": len(records), "records": records, "terminal_counts": counts,
            "success_rate": outcomes.count("s") / len(outcomes), "fell_rate": outcomes.count("f") / len(outcomes)}


def d3rlpy_run(algorithm, target, seed, best, last):
    return {"settings": {"algorithm": algorithm, "target": target, "seed": seed},
            "evaluation": {"best": best, "last": last}}


def test_each_d3rlpy_run_is_paired_with_singlibs_rl_and_its_bc_scene_by_scene(baselines):
    results = [d3rlpy_run("bc", "les", 0, evaluation("ssff"), evaluation("ssss")),
               d3rlpy_run("bc", "les", 1, evaluation("sfff"), evaluation("ffff")),
               d3rlpy_run("td3+bc", "sparse", 0, evaluation("ffff"), evaluation("ffff"))]
    agents = {which: {"rl": [evaluation("fsff", policy="rl"), evaluation("fsfs", policy="rl"),
                             evaluation("ssss", policy="rl")],
                      "bc-les": [evaluation("ssss", policy="bc-les"), evaluation("sfff", policy="bc-les")]}
              for which in ("best", "last")}
    beside = baselines.beside_singlib(results, agents)
    paired = {(r["d3rlpy"], r["singlib"]): r for r in beside["best"]["paired"]}
    assert set(paired) == {("bc/les", "rl"), ("bc/les", "bc-les"), ("td3+bc/sparse", "rl")}
    # bc/les seeds 0, 1 against rl seeds 0, 1 (rl's third seed has no partner): ssff|sfff against fsff|fsfs
    rl = paired["bc/les", "rl"]
    assert (rl["seeds_a"], rl["seeds_b"], rl["scene_pairs"]["seeds"]) == (2, 3, 2), "every seed over seeds, 2 pairs"
    assert (rl["scene_pairs"]["pairs"], rl["scene_pairs"]["only_a"], rl["scene_pairs"]["only_b"]) == (8, 2, 2)
    bc = paired["bc/les", "bc-les"]
    scenes = bc["scene_pairs"]
    assert (scenes["only_a"], scenes["only_b"], scenes["difference"]) == (0, 2, -2 / 8)
    # the method comparison is over seeds: bc/les 50 %, 25 % against bc-les 100 %, 25 %
    assert bc["difference"] == pytest.approx((0.5 + 0.25) / 2 - (1.0 + 0.25) / 2)
    assert bc["ci"][0] <= bc["difference"] <= bc["ci"][1] and bc["p_permutation_floor"] == pytest.approx(1 / 3)
    assert paired["td3+bc/sparse", "rl"]["scene_pairs"]["seeds"] == 1
    # every policy of both libraries is aggregated: the mean over seeds and the pooled Wilson interval
    assert beside["best"]["d3rlpy"]["bc/les"]["success_per_seed"] == [0.5, 0.25]
    assert beside["best"]["singlib"]["rl"]["seeds"] == 3
    assert beside["last"]["d3rlpy"]["bc/les"]["success_rate"] == 0.5
    text = baselines.beside_markdown(beside)
    assert "| bc/les | BC-LES | 2 vs 2 | -25.0 [" in text and "| singlib RL |" in text


def test_runs_evaluated_on_other_scenes_are_not_compared(baselines):
    results = [d3rlpy_run("cql", "sparse", 0, evaluation("ssss", scenes=[1, 2, 3, 4]), evaluation("ssss"))]
    agents = {which: {"rl": [evaluation("ssss")]} for which in ("best", "last")}
    with pytest.raises(ValueError, match="different scenes"):
        baselines.beside_singlib(results, agents)


def test_the_committed_summary_md_is_the_one_its_summary_json_gives(baselines):
    """results/d3rlpy/summary.md is written from the dict saved as summary.json: reading the JSON back (its keys
    sorted) gives the same table, rows in the same order, and no p-value printed as an impossible 0.000."""
    from singlib.files import read_json

    folder = Path(__file__).resolve().parents[1] / "results" / "d3rlpy"
    summary = read_json(folder / "summary.json", "d3rlpy summary", "see experiments/README.md")
    text = (folder / "summary.md").read_text(encoding="utf-8")
    assert baselines.summary_text(summary) == text
    assert "| 0.000 |" not in text and "| < 0.001 |" in text
    singlib_rows = [line.split("|")[1].strip() for line in text.splitlines() if line.startswith("| singlib ")]
    assert singlib_rows[:3] == ["singlib RL", "singlib RL-ES", "singlib RL-LES"]
