"""The agents beyond the paper: behaviour cloning and DDPG regularised toward a heuristic (issue 19 A).

The objectives (the imitation distance on the circle, the regulariser's gradient against a finite difference), the
trainers (a tiny run of each, single and batched alike), the heuristic actions of a dataset, the policy names and
files, and the ``--beyond`` stage of a tiny reproduction end to end.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from singlib.actor_input import HEURISTIC_INDEX, heuristic_actions, heuristic_actions_per_state
from singlib.agents import AGENT_KINDS, BEYOND_POLICIES, make_policy, parse_run_name, policy_of, recorded_policy
from singlib.beyond import write_beyond_records
from singlib.reproduce import RUN_FIGURES, redraw_run_figures, write_run_records
from singlib.config import DDPGConfig, NetworkSizes
from singlib.dataset import load_dataset
from singlib.ddpg import IMITATION_KEY, Actor, Critic, DDPGAgent, actor_loss, imitation_distance, imitation_loss
from singlib.ddpg_training import read_log, train_ddpg
from singlib.ensemble import train_ensemble
from singlib.evaluation import paired_runs
from singlib.files import atomic_torch_save, file_digest, verify_digest
from singlib.heuristics import decide_both
from singlib.observation import visual_state_from_codes
from singlib.stats import p_value_text, paired_success_test
from singlib.training import Member

from conftest import singlib_cli


def synthetic_data(n: int = 192, actor_dim: int = 6, seed: int = 0) -> dict:
    """Random training arrays of the shapes ``train_ddpg`` takes, with a heuristic action on every row."""
    rng = np.random.default_rng(seed)
    f32 = np.float32
    data = {"actor_obs": rng.normal(size=(n, actor_dim)).astype(f32),
            "full_state": rng.normal(size=(n, 144)).astype(f32),
            "action": rng.uniform(-1, 1, (n, 2)).astype(f32), "reward": rng.normal(size=n).astype(f32),
            "done": rng.random(n) < 0.1, "next_actor_obs": rng.normal(size=(n, actor_dim)).astype(f32),
            "next_full_state": rng.normal(size=(n, 144)).astype(f32),
            IMITATION_KEY: None}
    # a heuristic that depends on the observation (as ES and LES do on V), so that it can be learned
    data[IMITATION_KEY] = np.tanh(0.7 * data["actor_obs"][:, :2]).astype(f32)
    return data


def small_config(**changes) -> DDPGConfig:
    return DDPGConfig(**{"hidden": (16, 16), "epochs": 3, "batch_size": 32, **changes})


SMALL_SIZES = NetworkSizes(actor_dim=6, full_state_dim=144, action_dim=2)
"""The sizes of ``synthetic_data``'s data."""


# --- the objective ------------------------------------------------------------------------------------------

def test_the_imitation_distance_measures_the_angle_on_the_circle():
    a = torch.tensor([[0.99, 0.0], [0.5, 0.3], [0.0, -1.0]])
    h = torch.tensor([[-0.99, 0.0], [0.5, 0.3], [1.0, 1.0]])
    d = imitation_distance(a, h)
    # +-0.99 are two pushes 3.6 degrees apart: close, not 1.98 apart
    assert d[0].item() == pytest.approx(2 - 2 * math.cos(math.pi * 1.98), abs=1e-6) and d[0].item() < 0.02
    assert d[1].item() == pytest.approx(0.0, abs=1e-7)
    assert d[2].item() == pytest.approx(4.0 + 4.0, abs=1e-6)       # opposite direction, the other end of the range
    # the chord formula: |u(a0) - u(h0)|^2 with u = (cos, sin) of pi a0
    u = lambda x: torch.stack([torch.cos(math.pi * x), torch.sin(math.pi * x)], -1)  # noqa: E731
    chord = (u(a[:, 0]) - u(h[:, 0])).pow(2).sum(-1) + (a[:, 1] - h[:, 1]).pow(2)
    assert torch.allclose(d, chord, atol=1e-6)
    assert imitation_loss(a, h).item() == pytest.approx(d.mean().item())
    stacked = imitation_loss(torch.stack([a, a]), torch.stack([h, a]))
    assert stacked.shape == (2,) and stacked[1].item() == pytest.approx(0.0, abs=1e-7)


def test_the_regularised_actor_loss_has_the_gradient_of_its_finite_differences():
    torch.manual_seed(0)
    config = small_config(imitation="les", imitation_weight=2.5, preactivation_weight=0.3,
                          preactivation_threshold=0.2)
    actor, critic = Actor(config, SMALL_SIZES).double(), Critic(config, SMALL_SIZES).double()
    obs, state = torch.randn(7, 6, dtype=torch.float64), torch.randn(7, 144, dtype=torch.float64)
    target = torch.tanh(torch.randn(7, 2, dtype=torch.float64))
    weight = actor.net[-1].weight

    def loss_of(w):
        hidden = actor.net[:-1](obs)
        preact = torch.nn.functional.linear(hidden, w, actor.net[-1].bias)
        action = torch.tanh(preact)
        return actor_loss(critic(state, action), preact, config.preactivation_weight, config.preactivation_threshold,
                          imitation_loss(action, target), config.imitation_weight)

    assert torch.autograd.gradcheck(loss_of, (weight.detach().clone().requires_grad_(True),), eps=1e-6, atol=1e-6)
    # and the imitation term is in it: without it the gradient differs
    w = weight.detach().clone().requires_grad_(True)
    (full,) = torch.autograd.grad(loss_of(w), w)
    hidden = actor.net[:-1](obs)
    preact = torch.nn.functional.linear(hidden, w, actor.net[-1].bias)
    (plain,) = torch.autograd.grad(actor_loss(critic(state, torch.tanh(preact)), preact,
                                              config.preactivation_weight, config.preactivation_threshold), w)
    assert (full - plain).abs().max() > 1e-3


# --- the configs and names ----------------------------------------------------------------------------------

@pytest.mark.parametrize("changes, message", [
    ({"method": "bc"}, "needs a heuristic to imitate"),
    ({"imitation": "es"}, "needs both a heuristic and a weight"),
    ({"imitation_weight": 1.0}, "needs both a heuristic and a weight"),
    ({"method": "td3"}, "method must be one of"),
    ({"imitation": "random"}, "imitation must be one of"),
])
def test_a_config_that_imitates_nothing_or_without_weight_is_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        DDPGConfig(**changes)


def test_every_trained_policy_has_one_way_of_learning():
    for policy, kind in AGENT_KINDS.items():
        assert policy_of(*kind) == policy
    assert policy_of("es", "bc", "les") == "bc-les"        # cloning does not use the reward
    assert set(BEYOND_POLICIES) == {"bc-es", "bc-les", "rl-bc-es", "rl-bc-les"}
    with pytest.raises(ValueError, match="no policy learns"):
        policy_of("es", "ddpg", "les")
    assert parse_run_name("rl-bc-les_seed2_lambda0.1") == ("rl-bc-les", 2)
    assert Member.of(("les", 1)) == Member("rl-les", 1) and Member.of(("bc-es", 0)).reward == "sparse"
    assert Member("rl-bc-es", 0, 10.0).folder_name() == "rl-bc-es_seed0_lambda10"
    assert Member("rl-bc-es", 0, 0.1).config(DDPGConfig(epochs=2)).imitation_weight == 0.1
    assert Member("rl", 0).config(DDPGConfig(imitation="es", imitation_weight=3.0)).imitation_weight == 0.0
    # the base config is every member's schedule; the seed, method and imitation are the member's own
    assert Member("rl", 4).config(DDPGConfig(epochs=2, seed=9)) == DDPGConfig(epochs=2, seed=4)
    with pytest.raises(ValueError, match="neither a reward scheme"):
        Member.of(("ddpg", 0))


# --- the trainers ------------------------------------------------------------------------------------------

def test_behaviour_cloning_fits_the_heuristic_and_trains_no_critic():
    data = synthetic_data()
    config = small_config(method="bc", imitation="es", epochs=10, actor_lr=3e-3)
    agent, history = train_ddpg(data, config, progress=False)
    assert all(math.isnan(v) for v in history["critic_loss"] + history["mean_q"])
    # the actor's loss is the imitation loss and the penalty, no Q
    assert np.allclose(history["actor_loss"], np.add(history["imitation"], history["penalty"]), atol=1e-6)
    assert history["imitation"][-1] < 0.5 * history["imitation"][0], history["imitation"]
    # the critic and the targets are untouched: still the initial weights of a fresh agent of that seed
    fresh = DDPGAgent(config, SMALL_SIZES)
    for name in ("critic", "critic_target", "actor_target"):
        for a, b in zip(getattr(agent, name).parameters(), getattr(fresh, name).parameters(), strict=True):
            assert torch.equal(a.cpu(), b), name


def test_ddpg_plus_bc_stacks_members_of_other_heuristics_and_weights_like_single_runs():
    data = synthetic_data()
    les = np.tanh(np.random.default_rng(5).normal(size=(len(data["reward"]), 2))).astype(np.float32)
    configs = [small_config(imitation="es", imitation_weight=1.0, seed=0),
               small_config(imitation="les", imitation_weight=0.1, seed=1)]
    stacked = train_ensemble(data, configs, heuristic_actions=[data[IMITATION_KEY], les], progress=False)
    for k, heuristic in enumerate((data[IMITATION_KEY], les)):
        single, history = train_ddpg({**data, IMITATION_KEY: heuristic}, configs[k], progress=False)
        assert np.allclose(stacked[k][1]["actor_loss"], history["actor_loss"], atol=1e-4)
        assert np.allclose(stacked[k][1]["imitation"], history["imitation"], atol=1e-4)
        for a, b in zip(stacked[k][0].actor.parameters(), single.actor.parameters(), strict=True):
            assert (a - b).abs().max() < 1e-4
    # the weight matters: lambda 1 ends nearer its heuristic than lambda 0.1 relative to where each started
    assert stacked[0][1]["imitation"][-1] < stacked[0][1]["imitation"][0]
    with pytest.raises(ValueError, match="must share one config"):
        train_ensemble(data, [configs[0], small_config(seed=2)], progress=False)


def test_imitation_without_the_heuristic_actions_is_refused_in_one_line():
    data = synthetic_data()
    del data[IMITATION_KEY]
    with pytest.raises(ValueError, match="needs data\\['heuristic_action'\\]"):
        train_ddpg(data, small_config(method="bc", imitation="es"), progress=False)
    bad = synthetic_data()
    bad[IMITATION_KEY][3, 0] = np.nan
    with pytest.raises(ValueError, match="finite and lie in"):
        train_ddpg(bad, small_config(method="bc", imitation="es"), progress=False)


def test_an_old_log_without_the_imitation_column_resumes(tmp_path):
    data = synthetic_data()
    data.pop(IMITATION_KEY)
    config = small_config(epochs=1)
    train_ddpg(data, config, checkpoint_dir=tmp_path, progress=False)
    last = torch.load(tmp_path / "last.pt", weights_only=False)
    del last["history"]["imitation"]                       # as a checkpoint written before the column existed
    atomic_torch_save(last, tmp_path / "last.pt")            # with its digest, as singlib writes it
    _, history = train_ddpg(data, small_config(epochs=2), checkpoint_dir=tmp_path, progress=False)
    assert len(history["imitation"]) == 2 and all(math.isnan(v) for v in history["imitation"])
    assert len(read_log(tmp_path / "log.csv")["imitation"]) == 2


# --- the data ------------------------------------------------------------------------------------------------

def test_heuristic_actions_of_a_dataset_are_the_decisions_on_its_states(tiny_run, tmp_path):
    data, _, _ = tiny_run
    dataset = load_dataset(data)
    actions = heuristic_actions_per_state(dataset, cache_dir=tmp_path)
    assert actions.shape == (len(dataset.v), 2, 2) and actions.dtype == np.float32
    visible = np.isfinite(dataset.es_theta)
    assert np.isfinite(actions[visible]).all() and np.isnan(actions[~visible]).all()
    for i in np.flatnonzero(visible)[:5]:
        es, les = decide_both(visual_state_from_codes(dataset.v[i]), dataset.config)
        assert np.array_equal(actions[i, HEURISTIC_INDEX["es"]], es.action)
        assert np.array_equal(actions[i, HEURISTIC_INDEX["les"]], les.action)
    cached = list(tmp_path.glob("heuristic_actions_*.npy"))
    assert len(cached) == 1
    np.testing.assert_array_equal(heuristic_actions_per_state(dataset, cache_dir=tmp_path), actions)  # read back
    per_push = heuristic_actions(dataset, "les", cache_dir=tmp_path)
    assert per_push.shape == (len(dataset), 2)
    np.testing.assert_array_equal(per_push, actions[dataset.state, 1])
    cached[0].write_bytes(cached[0].read_bytes()[:-8])        # a damaged cache is rebuilt, with a warning
    with pytest.warns(UserWarning, match="rebuilding"):
        np.testing.assert_array_equal(heuristic_actions_per_state(dataset, cache_dir=tmp_path), actions)
    with pytest.raises(ValueError, match="'es' or 'les'"):
        heuristic_actions(dataset, "random")


def test_paired_success_test_counts_the_discordant_scenes():
    a = np.array([1, 1, 1, 0, 1, 0, 1, 1], bool)
    b = np.array([1, 0, 0, 0, 1, 1, 0, 0], bool)
    test = paired_success_test(a, b)
    assert (test["only_a"], test["only_b"], test["pairs"]) == (4, 1, 8)
    assert test["difference"] == pytest.approx(3 / 8)
    assert test["p"] == pytest.approx(0.375)              # 2 * P(X >= 4 | n = 5, 1/2) = 2 * 6/32
    assert paired_success_test(a, a)["p"] == 1.0
    with pytest.raises(ValueError, match="one length"):
        paired_success_test(a, b[:3])


def _evaluation(outcomes: str, scenes=None) -> dict:
    """The part of an evaluation a paired test reads: its records, from a string of outcomes (s singulated)."""
    scenes = scenes if scenes is not None else range(100, 100 + len(outcomes))
    return {"records": [{"scene_seed": seed, "terminal": "singulated" if o == "s" else "fell"}
                        for seed, o in zip(scenes, outcomes, strict=True)]}


def test_paired_runs_pairs_seed_k_with_seed_k_and_refuses_other_scenes():
    new = [_evaluation("ssfs"), _evaluation("ssss")]
    reference = [_evaluation("sfff"), _evaluation("sfss"), _evaluation("ffff")]    # its third seed has no partner
    test = paired_runs(new, reference, "bc-es", "rl")
    assert (test["seeds"], test["pairs"], test["only_a"], test["only_b"]) == (2, 8, 3, 0)
    assert test["difference"] == pytest.approx(3 / 8)
    shuffled = [_evaluation("sfff", scenes=[101, 100, 102, 103]), _evaluation("sfss")]
    with pytest.raises(ValueError, match="bc-es and rl were evaluated on different scenes; rerun them"):
        paired_runs(new, shuffled, "bc-es", "rl", hint="rerun them")
    with pytest.raises(ValueError, match="different scenes"):                      # the same count is not enough
        paired_runs(new, [_evaluation("sfff", scenes=range(200, 204)), _evaluation("sfss")], "bc-es", "rl")


def test_p_values_print_with_three_decimals_and_never_as_zero():
    assert p_value_text(0.0123) == "0.012"
    assert p_value_text(0.001) == "0.001"
    assert p_value_text(0.000999) == "< 0.001" and p_value_text(0.0) == "< 0.001"
    assert p_value_text(float("nan")) == "n/a"


def test_the_committed_beyond_results_md_is_the_one_its_results_json_gives():
    """results/beyond/results.md is written from the dict saved beside it as results.json; reading that back gives
    the same page (so the two cannot disagree), with the tiny McNemar p-values printed as "< 0.001"."""
    from pathlib import Path

    from singlib.beyond import results_markdown
    from singlib.files import read_json

    folder = Path(__file__).resolve().parents[1] / "results" / "beyond"
    text = (folder / "results.md").read_text(encoding="utf-8")
    assert results_markdown(read_json(folder / "results.json", "beyond results", "singlib reproduce --beyond")) == text
    assert "| 0.000 |" not in text and "| < 0.001 |" in text


# --- the CLI and the files ----------------------------------------------------------------------------------

def test_train_method_bc_writes_a_bc_agent_that_evaluates_only_as_itself(tiny_run, tmp_path):
    data, ae, _ = tiny_run
    out = tmp_path / "agent"
    run = singlib_cli("train", "--reward", "sparse", "--method", "bc", "--imitation", "les", "--dataset", data,
                      "--autoencoder", ae, "--out", out, "--epochs", 1, "--batch-size", 32, "--hidden", 16, 16,
                      "--validation-scenes", 1, "--quiet")
    assert run.returncode == 0, run.stderr[-2000:]
    assert "bc-les" in run.stdout
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert (report["policy"], report["method"], report["imitation"]) == ("bc-les", "bc", "les")
    assert recorded_policy(out / "actor.pt") == "bc-les"
    policy = make_policy("bc-les", model=str(out / "actor.pt"))
    assert policy.name == "bc-les"
    with pytest.raises(ValueError, match="trained as bc-les"):
        make_policy("rl", model=str(out / "actor.pt"))
    evaluated = singlib_cli("evaluate", "--policy", "bc-les", "--model", out / "actor.pt", "--episodes", 1,
                            "--workers", 1, "--quiet")
    assert evaluated.returncode == 0, evaluated.stderr[-2000:]
    refused = singlib_cli("train", "--reward", "sparse", "--imitation", "es", "--dataset", data, "--autoencoder", ae,
                          "--out", tmp_path / "x", "--epochs", 1, "--quiet")
    assert refused.returncode != 0 and "needs both a heuristic and a weight" in refused.stderr
    assert "Traceback" not in refused.stderr


def test_make_policy_without_a_model_names_what_to_train():
    from singlib.agents import ModelNotFoundError

    with pytest.raises(ModelNotFoundError, match="bc-es"):
        make_policy("bc-es")


# --- the --beyond stage end to end ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_reproduction(tmp_path_factory):
    """A tiny full reproduction (2 seeds, 2-epoch agents, 3 evaluation scenes) and its beyond stage."""
    from singlib.beyond import run_beyond
    from singlib.config import AutoencoderConfig, DatasetConfig, ReproductionConfig
    from singlib.reproduce import ReproductionRun, reproduce

    run = ReproductionRun(
        out=tmp_path_factory.mktemp("beyond"), progress=False,
        config=ReproductionConfig(seeds=(0, 1), episodes=3, validation_scenes=2, workers=1,
                                  imitation_weights=(0.5, 2.0)),
        dataset=DatasetConfig(transitions=120, episodes_per_chunk=10),
        autoencoder=AutoencoderConfig(epochs=1, images=150, latent_dim=16),
        ddpg=DDPGConfig(epochs=2, batch_size=64, hidden=(16, 16)))
    reproduce(run)
    return run, run_beyond(run)


def test_the_beyond_stage_trains_evaluates_and_reports_every_new_agent(tiny_reproduction, tmp_path):
    run, path = tiny_reproduction
    folder = path.parent
    results = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    sweep = json.loads((folder / "sweep.json").read_text(encoding="utf-8"))
    # the sweep: every weight on the first seed, and the chosen one is the best on validation (ties: smaller)
    assert sorted((r["policy"], r["imitation_weight"]) for r in sweep["validation"]) == [
        ("rl-bc-es", 0.5), ("rl-bc-es", 2.0), ("rl-bc-les", 0.5), ("rl-bc-les", 2.0)]
    for policy, chosen in sweep["chosen"].items():
        scores = {r["imitation_weight"]: r["best_validation"] for r in sweep["validation"] if r["policy"] == policy}
        assert scores[chosen] == max(scores.values())
        assert chosen == min(w for w, s in scores.items() if s == max(scores.values()))
        for seed in run.seeds:
            assert (folder / "agents" / f"{policy}_seed{seed}_lambda{chosen:g}" / "actor.pt").is_file()
            config = json.loads((folder / "agents" / f"{policy}_seed{seed}_lambda{chosen:g}" / "config.json")
                                .read_text(encoding="utf-8"))["config"]
            assert config["imitation_weight"] == chosen and config["imitation"] == policy.rsplit("-", 1)[1]
    for policy in ("bc-es", "bc-les"):
        for seed in run.seeds:
            assert (folder / "agents" / f"{policy}_seed{seed}" / "actor_last.pt").is_file()
    # every new agent evaluated twice per seed, on the run's own evaluation scenes
    for policy in BEYOND_POLICIES:
        aggregate = results["aggregates"][policy]
        assert aggregate["seeds"] == 2 and aggregate["episodes"] == 6
        assert results["aggregates_last"][policy]["seeds"] == 2
        for k in range(2):
            for name in (f"{policy}_{k}.json", f"{policy}_{k}_last.json"):
                assert (folder / "evaluations" / name).is_file(), name
    paper = json.loads((run.out / "evaluations" / "rl_0.json").read_text(encoding="utf-8"))
    ours = json.loads((folder / "evaluations" / "bc-es_0.json").read_text(encoding="utf-8"))
    assert [r["scene_seed"] for r in paper["records"]] == [r["scene_seed"] for r in ours["records"]]
    # paired tests: each new agent against RL, RL-ES and RL-LES, counts consistent with the success rates
    assert len(results["paired_best"]) == 4 * 3
    for row in results["paired_best"]:
        a, b = results["aggregates"][row["policy"]], results["aggregates"][row["reference"]]
        assert row["scene_pairs"]["pairs"] == 6
        assert row["scene_pairs"]["seeds"] == row["seeds_a"] == row["seeds_b"] == 2
        assert row["difference"] == pytest.approx(a["success_rate"] - b["success_rate"])
        assert -1 <= row["ci"][0] <= row["ci"][1] <= 1 and 0 <= row["probability_of_improvement"] <= 1
    assert {f"{p}_vs_{h}" for p in BEYOND_POLICIES for h in ("es", "les")} <= set(results["similarity"])
    text = path.read_text(encoding="utf-8")
    for name in ("BC-ES", "BC-LES", "RL+BC-ES", "RL+BC-LES", "(chosen)", "McNemar", "Cost"):
        assert name in text, name
    for figure in ("success.png", "success.pdf"):
        verify_digest(folder / figure, "beyond figure")
    # the records written again from the evaluations alone are the stage's own, byte for byte
    before = {name: (folder / name).read_bytes() for name in ("results.json", "results.md")}
    write_beyond_records(folder, run.out, results["command"])
    assert {name: (folder / name).read_bytes() for name in before} == before
    paper_records = ("aggregates.json", "aggregates_last.json", "similarity.json")
    before = {name: (run.out / name).read_bytes() for name in paper_records}
    shaping = [line for line in (run.out / "results.md").read_text(encoding="utf-8").splitlines() if " − RL = " in line]
    write_run_records(run.out, "test")
    assert {name: (run.out / name).read_bytes() for name in paper_records} == before
    again = (run.out / "results.md").read_text(encoding="utf-8").splitlines()
    assert shaping and [line for line in again if " − RL = " in line] == shaping
    # the run's figures drawn again from its records are its figures stage's, byte for byte
    redrawn = redraw_run_figures(run.out, tmp_path / "figures")
    assert sorted(p.name for p in redrawn) == sorted(f"{name}.{fmt}" for name in RUN_FIGURES for fmt in ("png", "pdf"))
    for figure in redrawn:
        assert figure.read_bytes() == (run.out / "figures" / figure.name).read_bytes(), figure.name


def test_the_beyond_stage_resumes_without_training_again(tiny_reproduction):
    from singlib.beyond import run_beyond

    run, path = tiny_reproduction
    folder = path.parent
    actors = sorted(folder.glob("agents/*/last.pt"))
    before = {p: p.stat().st_mtime_ns for p in actors}
    exported = {p: file_digest(p) for p in folder.glob("agents/*/actor*.pt")}
    timings = json.loads((folder / "timings.json").read_text(encoding="utf-8"))
    run_beyond(run)
    assert {p: p.stat().st_mtime_ns for p in actors} == before          # nothing trained again
    # an actor exported again has the same bytes (not this call's time): cells made with it stay current
    assert {p: file_digest(p) for p in exported} == exported
    again = json.loads((folder / "timings.json").read_text(encoding="utf-8"))
    assert set(again) == set(timings) and again["evaluate"] - timings["evaluate"] < 30


def test_beyond_needs_the_paper_stages_first(tmp_path):
    from singlib.beyond import run_beyond
    from singlib.reproduce import ReproductionRun

    with pytest.raises(FileNotFoundError, match="run the paper's stages first"):
        run_beyond(ReproductionRun(out=tmp_path))
    refused = singlib_cli("reproduce", "--quick", "--beyond", "--out", tmp_path / "q", "--quick-episodes", 1,
                          "--workers", 1)
    assert refused.returncode != 0 and "cannot go with --quick" in refused.stderr
