"""The learning pipeline end to end on a tiny budget: collect -> train-ae -> train -> evaluate, by the CLI."""

import itertools
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from singlib.dataset import load_dataset
from singlib.actor_input import ActorInput, training_arrays
from singlib.agents import POLICY_OF_SCHEME, LearnedPolicy, run_name
from singlib.config import DDPGConfig
from singlib.training import Job, plan_slices, plan_work, train_many, train_slice

ROOT = Path(__file__).resolve().parents[1]


def cli(*args):
    run = subprocess.run([sys.executable, "-m", "singlib.cli", *map(str, args)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    return run.stdout


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline")
    data, ae = root / "data", root / "ae.pt"
    out = cli("collect", "--transitions", 160, "--out", data, "--seed", 2, "--workers", 2, "--episodes-per-chunk", 10,
              "--quiet")
    assert "160 transitions" in out
    out = cli("train-ae", "--dataset", data, "--out", ae, "--images", 150, "--epochs", 1, "--latent-dim", 16,
              "--quiet")
    assert "held-out IoU" in out and "dead latent units" in out
    agents = {}
    for reward in ("sparse", "es", "les"):
        folder = root / f"agent_{reward}"
        out = cli("train", "--reward", reward, "--seed", 0, "--dataset", data, "--autoencoder", ae, "--out", folder,
                  "--epochs", 2, "--batch-size", 64, "--validation-scenes", 2, "--quiet")
        assert "best validation success" in out
        agents[reward] = folder
    return root, data, ae, agents


def test_every_stage_leaves_its_files(pipeline):
    _root, data, ae, agents = pipeline
    assert (data / "manifest.json").exists() and ae.exists()
    for folder in agents.values():
        for name in ("last.pt", "best.pt", "log.csv", "config.json", "actor.pt", "report.json"):
            assert (folder / name).exists(), name
        log = (folder / "log.csv").read_text(encoding="utf-8").splitlines()
        assert len(log) == 3                                   # header + 2 epochs
    report = json.loads((agents["es"] / "report.json").read_text(encoding="utf-8"))
    assert report["policy"] == "rl-es" and report["reward"] == "es" and 1 <= report["best_epoch"] <= 2


def test_the_agents_see_the_same_states_but_different_rewards(pipeline):
    _, data, ae, _ = pipeline
    dataset, actor_input = load_dataset(data), ActorInput(ae)
    arrays = {s: training_arrays(dataset, actor_input, s, cache_dir=data) for s in POLICY_OF_SCHEME}
    np.testing.assert_array_equal(arrays["sparse"]["actor_obs"], arrays["es"]["actor_obs"])
    np.testing.assert_array_equal(arrays["sparse"]["done"], arrays["les"]["done"])
    assert not np.array_equal(arrays["es"]["reward"], arrays["sparse"]["reward"])
    assert arrays["sparse"]["actor_obs"].shape == (160, 16 + 4)
    assert list(data.glob("actor_inputs_*.npy")), "the encoded states are cached for the next agent"


def test_evaluate_a_trained_agent(pipeline, tmp_path):
    _, _, _, agents = pipeline
    out_file = tmp_path / "rl.json"
    out = cli("evaluate", "--policy", "rl-es", "--model", agents["es"] / "actor.pt", "--episodes", 3, "--workers", 1,
              "--out", out_file, "--quiet")
    assert "success" in out
    results = json.loads(out_file.read_text(encoding="utf-8"))
    assert results["policy"] == "rl-es" and len(results["records"]) == 3
    assert all(len(r["es_actions"]) == r["pushes"] for r in results["records"])


def test_a_learned_policy_refuses_another_autoencoder(pipeline, tmp_path):
    _root, data, _ae, agents = pipeline
    other = tmp_path / "other_ae.pt"
    cli("train-ae", "--dataset", data, "--out", other, "--images", 150, "--epochs", 1, "--latent-dim", 16,
        "--seed", 1, "--quiet")
    with pytest.raises(ValueError, match="another autoencoder"):
        LearnedPolicy.load(agents["es"] / "actor.pt", other)


def test_training_on_a_missing_dataset_names_it(tmp_path):
    run = subprocess.run([sys.executable, "-m", "singlib.cli", "train", "--reward", "es", "--dataset",
                          tmp_path / "nothing", "--autoencoder", tmp_path / "ae.pt"], capture_output=True, text=True)
    assert run.returncode == 2 and "ae.pt" in run.stderr and "Traceback" not in run.stderr


def test_visual_state_figure_shows_the_reconstruction(pipeline):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from singlib.figures import visual_state_figure
    _, _, ae, _ = pipeline
    fig = visual_state_figure(seed=3, autoencoder_path=ae)
    assert [ax.get_title() for ax in fig.axes][:4] == ["heightmap H (cm)", "target mask M", "visual state V",
                                                        r"reconstruction $V_{dec}$"]
    plt.close(fig)


def test_reproduce_numbers_the_stages_of_each_run_from_one():
    from singlib.files import results_root
    from singlib.reproduce import ReproductionRun

    quick, full = ReproductionRun(out=Path("q"), quick=True), ReproductionRun(out=Path("f"))
    assert [quick.stage_key(s) for s in quick.stages] == ["1 evaluate", "2 similarity", "3 figures", "4 results.md"]
    assert [full.stage_key(s) for s in full.stages][:4] == ["1 collect", "2 autoencoder", "3 agents", "4 evaluate"]
    for run in ("paper", "cpu-budget"):
        recorded = json.loads((results_root() / run / "timings.json").read_text(encoding="utf-8"))
        assert set(recorded) <= {full.stage_key(s) for s in full.stages}, f"the {run} run's keys are unchanged"


def test_a_resumed_stage_adds_its_time_but_a_recomputed_one_replaces_it(tmp_path):
    import time

    from singlib.reproduce import RECOMPUTED_STAGES, ReproductionRun, _stage

    run = ReproductionRun(out=tmp_path)
    for _ in range(2):                       # the same run called twice: e.g. resumed for --beyond
        _stage(run, "evaluate", lambda: time.sleep(0.2))
        _stage(run, "figures", lambda: time.sleep(0.2))
    recorded = json.loads((tmp_path / "timings.json").read_text(encoding="utf-8"))
    assert "figures" in RECOMPUTED_STAGES and "evaluate" not in RECOMPUTED_STAGES
    assert recorded["4 evaluate"] >= 0.4                      # interrupted work goes on: the two calls add up
    assert 0.2 <= recorded["6 figures"] < 0.4                # redone from scratch: the last call's time


def test_a_running_stage_saves_its_time_so_far(monkeypatch):
    """A run stopped in the middle of a long stage (reproduce's agents, --beyond's training) keeps what it spent."""
    import time

    from singlib import reproduce

    monkeypatch.setattr(reproduce, "TIMING_INTERVAL", 0.05)
    timings, saved = {"agents": 10.0}, []

    def work():
        time.sleep(0.3)
        return "done"

    assert reproduce.timed(timings, "agents", lambda: saved.append(timings["agents"]), work) == "done"
    assert len(saved) >= 3, "saved while running, then at the end"
    assert 10.0 < saved[0] < saved[-2] < saved[-1] == timings["agents"]
    assert 10.3 <= timings["agents"] < 11.0                       # added to the 10 s an earlier call spent
    reproduce.timed(timings, "agents", lambda: None, lambda: None, accumulate=False)
    assert timings["agents"] < 0.1                                # replaced


def test_ship_models_and_reproduce_quick(pipeline, tmp_path, monkeypatch, capsys):
    """Ship tiny models into a temporary model folder and run the quick reproduction on them."""
    from singlib import agents as agents_module
    from singlib.agents import ship_models
    from singlib.config import ReproductionConfig
    from singlib.reproduce import ReproductionRun, reproduce

    _, _, ae, agents = pipeline
    model_dir = tmp_path / "models"
    actors = {"rl": agents["sparse"] / "actor.pt", "rl-es": agents["es"] / "actor.pt",
              "rl-les": agents["les"] / "actor.pt"}
    sizes = ship_models(ae, actors, logs={p: agents["es"] / "log.csv" for p in actors}, model_dir=model_dir)
    assert set(sizes) == {"autoencoder.pt", "actor_rl.pt", "actor_rl-es.pt", "actor_rl-les.pt"}
    assert sizes["autoencoder.pt"] < ae.stat().st_size * 0.75, "float16 weights"
    assert (model_dir / "SHA256SUMS").is_file() and not list(model_dir.glob("*.sha256")), "shipped sealed"
    monkeypatch.setattr(agents_module, "MODEL_DIR", model_dir)
    shipped = LearnedPolicy.load(model_dir / "actor_rl-es.pt")         # tied to the shipped autoencoder
    original = LearnedPolicy.load(agents["es"] / "actor.pt", ae)
    v = np.zeros((128, 128), np.float32)
    v[60:66, 60:70] = 0.5
    v[50:58, 80:90] = 1.0
    info = {"edge_distances": np.array([0.5, 0.5, 0.5, 0.5], np.float32)}
    np.testing.assert_allclose(shipped.act(v, info), original.act(v, info), atol=0.02)

    out = tmp_path / "quick"
    capsys.readouterr()
    results_md = reproduce(ReproductionRun(out=out, quick=True, config=ReproductionConfig(quick_episodes=3, workers=1)),
                           command="test")
    printed = capsys.readouterr()
    for number, stage in enumerate(("evaluate", "similarity", "figures", "results.md"), 1):
        assert f"[reproduce] stage {number}/4: {stage}" in printed.out, printed.out
    assert "evaluate es" in printed.err and "figures" in printed.err, "progress bars of the long stages"
    text = results_md.read_text(encoding="utf-8")
    for policy in ("ES", "LES", "RL", "RL-ES", "RL-LES"):
        assert f"| {policy} |" in text
    assert "Decision similarity" in text and "| total |" in text
    assert "(the shipped agents)" in text, "the quick run states the shipped agents' own schedule, not the preset's"
    smoke = text.index("## Smoke check (not an answer)")
    answer = text.index("## Does shaping help? The full run's answer")
    assert smoke < answer, "the quick run's own numbers come first, labelled as a smoke check"
    smoke_section = text[smoke:answer]
    assert "One shipped agent a side" in smoke_section and "p =" not in smoke_section and "p-value is given" in text
    answer_section = text[answer:text.index("## Decision similarity")]
    assert "`results/paper`" in answer_section and "Welch's t-test over training seeds" in answer_section
    seeds = {p: len(list((ROOT / "results" / "paper" / "evaluations").glob(f"{p}_[0-9].json")))
             for p in ("rl", "rl-es", "rl-les")}
    assert f"training seeds: RL {seeds['rl']}, RL-ES {seeds['rl-es']}, RL-LES {seeds['rl-les']}" in answer_section
    committed = (ROOT / "results" / "paper" / "results.md").read_text(encoding="utf-8")
    for line in (line for line in answer_section.splitlines() if line.startswith("* ")):
        assert line in committed, f"the quick run quotes the committed full run: {line}"
    assert "p = nan" not in text
    for name in ("environment", "visual_state", "empty_space_map", "global_vs_local", "success",
                 "error_distribution", "transitions"):
        assert (out / "figures" / f"{name}.png").exists() and (out / "figures" / f"{name}.pdf").exists(), name
    assert json.loads((out / "similarity.json").read_text(encoding="utf-8"))["per_push"]["rl_vs_es"]["n"] > 0


def test_train_ablation_options_are_recorded(pipeline, tmp_path):
    _, data, ae, _ = pipeline
    folder = tmp_path / "ablation"
    cli("train", "--reward", "sparse", "--dataset", data, "--autoencoder", ae, "--out", folder, "--epochs", 1,
        "--batch-size", 64, "--validation-scenes", 0, "--critic-input", "actor", "--no-shuffle",
        "--polyak-convention", "authors", "--quiet")
    config = json.loads((folder / "config.json").read_text(encoding="utf-8"))["config"]
    assert config["critic_input"] == "actor" and config["shuffle"] is False
    assert config["polyak_convention"] == "authors"


def test_train_many_shows_progress_by_epoch(pipeline, tmp_path, capsys):
    from singlib.training import train_many

    _, data, ae, _ = pipeline
    reports = train_many(data, ae, tmp_path / "agents", rewards=("sparse",), seeds=(0,), workers=1,
                         ddpg=DDPGConfig(epochs=2, batch_size=64), validation_scenes=1)
    assert [r["policy"] for r in reports] == ["rl"]
    bar = capsys.readouterr().err
    assert "2/2" in bar and "epoch" in bar and "1/1 agents" in bar, bar[-500:]


def _networks(folder):
    return torch.load(folder / "last.pt", map_location="cpu", weights_only=True)["networks"]


def _max_difference(a: dict, b: dict) -> float:
    return max((x - y).abs().max().item()
               for name in a for x, y in zip(a[name].values(), b[name].values(), strict=True))


TRAIN_ALL = {"rewards": ("sparse", "es"), "seeds": (0,), "ddpg": DDPGConfig(epochs=2, batch_size=64),
             "validation_scenes": 2, "progress": False}
"""The agents of the pipeline fixture, as train-all trains them."""


def test_train_all_trains_the_agents_of_train_as_one_batched_slice(pipeline, tmp_path):
    _, data, ae, agents = pipeline
    reports = train_many(data, ae, tmp_path, workers=1, **TRAIN_ALL)
    assert [(r["reward"], r["seed"]) for r in reports] == [("sparse", 0), ("es", 0)]
    for reward in ("sparse", "es"):
        folder = agents[reward]
        ours = tmp_path / run_name(POLICY_OF_SCHEME[reward], 0)
        for name in ("last.pt", "best.pt", "log.csv", "config.json", "actor.pt", "actor_last.pt", "report.json"):
            assert (ours / name).exists(), name
        assert _max_difference(_networks(ours), _networks(folder)) < 1e-4    # the same agent, to float rounding
        log = (ours / "log.csv").read_text(encoding="utf-8").splitlines()
        single = (folder / "log.csv").read_text(encoding="utf-8").splitlines()
        assert log[0] == single[0] and len(log) == len(single)


@pytest.mark.ray
def test_the_ray_backend_gives_the_local_backend_weights_bit_for_bit(pipeline, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'singlib[cluster]')")
    _, data, ae, _ = pipeline
    # One slice of both agents: in this process on the local backend, one Ray task (a Ray worker process) on Ray.
    train_many(data, ae, tmp_path / "local", workers=1, **TRAIN_ALL)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        train_many(data, ae, tmp_path / "ray", workers=1, backend="ray", **TRAIN_ALL)
    finally:
        ray.shutdown()
    for reward in TRAIN_ALL["rewards"]:
        name = run_name(POLICY_OF_SCHEME[reward], 0)
        local, remote = _networks(tmp_path / "local" / name), _networks(tmp_path / "ray" / name)
        for net in local:
            for key, value in local[net].items():
                assert torch.equal(value, remote[net][key]), (name, net, key)


def test_plan_slices_cuts_in_order_into_near_equal_parts():
    members = [(r, s) for r in ("sparse", "es", "les") for s in (0, 1, 2)]
    slices = plan_slices(members, 2)
    assert [len(s) for s in slices] == [5, 4] and [m for s in slices for m in s] == members
    assert [len(s) for s in plan_slices(members, 4)] == [3, 2, 2, 2]
    assert plan_slices(members[:2], 5) == [[members[0]], [members[1]]]      # never an empty slice
    with pytest.raises(ValueError, match="backend must be one of"):
        train_many("nowhere", "nothing.pt", "out", backend="slurm")


def test_the_ablations_script_writes_its_tables_with_digests(pipeline, tmp_path):
    """experiments/ablations.py on a group of two tiny runs: every output has a sidecar that verifies."""
    from singlib.files import read_json, verify_digest

    _, _, _, agents = pipeline
    group = tmp_path / "group"
    shutil.copytree(agents["sparse"], group / "rl_seed0")
    shutil.copytree(agents["es"], group / "rl-es_seed0")
    out = tmp_path / "tables"
    run = subprocess.run([sys.executable, str(ROOT / "experiments" / "ablations.py"), "--group", f"tiny={group}",
                          "--episodes", "2", "--workers", "1", "--out", str(out)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    report = read_json(out / "ablations.json", "ablations record")
    assert set(report["groups"]["tiny"]) == {"rl", "rl-es"}
    assert report["groups"]["tiny"]["rl-es"]["best"]["versus_rl"]["difference"] is not None
    for name in ("ablations.md", "ablations.png"):
        verify_digest(out / name, name)
    with open(out / "ablations.json", "a", encoding="utf-8") as f:
        f.write(" ")
    with pytest.raises(ValueError, match=r"ablations\.json"):
        read_json(out / "ablations.json", "ablations record")


def _work_per_core(jobs, epochs):
    """Agent-epochs each core does: a job with no predecessor opens a core; the first follower (not background)
    of a job stays on its core; a background job is counted on the core that idles first."""
    core_of, load, background = {}, [], []
    for i, job in enumerate(jobs):
        start = jobs[job.after].until if job.after is not None else 0
        work = len(job.members) * (job.until - start)
        if job.background:
            background.append(work)
        elif job.after is None:
            core_of[i] = len(load)
            load.append(work)
        else:
            core_of[i] = core_of[job.after]
            load[core_of[i]] += work
    for work in background:
        load[load.index(min(load))] += work
    return load


def test_plan_work_keeps_both_cores_busy_to_the_end():
    members = [(r, s) for r in ("sparse", "es", "les") for s in (0, 1, 2)]
    jobs = plan_work(members, 2, 50)
    assert jobs == [Job(members[:4] + members[8:], 25), Job(members[:4], 50, after=0),
                    Job(members[8:], 50, after=0, background=True), Job(members[4:8], 50)]
    assert _work_per_core(jobs, 50) == [225, 225]                       # today's cut: 250 and 200
    assert _work_per_core([Job(p, 50) for p in plan_slices(members, 2)], 50) == [250, 200]
    for count, cores, epochs in [(9, 2, 50), (7, 2, 20), (8, 3, 50), (5, 3, 7), (6, 2, 50), (2, 5, 3), (3, 2, 2)]:
        group = members[:count]
        jobs = plan_work(group, cores, epochs)
        for member in group:                        # every member's epochs, once each, in order, to the end
            chain = [job for job in jobs if member in job.members]
            assert chain[-1].until == epochs
            assert all(later.after == jobs.index(earlier) and later.until > earlier.until
                       for earlier, later in itertools.pairwise(chain))
        load = _work_per_core(jobs, epochs)
        assert sum(load) == len(group) * epochs
        assert max(load) <= math.ceil(len(group) * epochs / min(cores, len(group))) + epochs // 2, (count, cores, load)
    assert plan_work(members, 3, 50) == [Job(p, 50) for p in plan_slices(members, 3)]     # 9 on 3: no split


def test_a_split_plan_gives_the_same_bits_however_its_jobs_are_timed(pipeline, tmp_path):
    """3 agents on 2 cores: [sparse, les] to epoch 1, then [sparse] and, in the background, [les] to epoch 2,
    beside [es]; in worker processes, against the same plan's jobs one after the other in this process."""
    _, data, ae, _ = pipeline
    options = {"rewards": ("sparse", "es", "les"), "seeds": (0,), "ddpg": DDPGConfig(epochs=2, batch_size=64),
               "validation_scenes": 1, "progress": False}
    members = [(r, 0) for r in options["rewards"]]
    jobs = plan_work(members, 2, 2)
    assert [(job.members, job.until, job.background) for job in jobs] == [([members[0], members[2]], 1, False),
                                                                          ([members[0]], 2, False),
                                                                          ([members[2]], 2, True),
                                                                          ([members[1]], 2, False)]
    reports = train_many(data, ae, tmp_path / "pool", workers=2, **options)
    assert [(r["reward"], r["seed"]) for r in reports] == members
    for job in jobs:
        train_slice(data, ae, tmp_path / "serial", job.members, ddpg=options["ddpg"],
                    validation_scenes=1, progress=False, until=job.until)
    for reward, _ in members:
        name = run_name(POLICY_OF_SCHEME[reward], 0)
        pool, serial = _networks(tmp_path / "pool" / name), _networks(tmp_path / "serial" / name)
        assert all(torch.equal(pool[net][key], serial[net][key]) for net in pool for key in pool[net]), name
        assert (tmp_path / "pool" / name / "log.csv").read_text(encoding="utf-8").count("\n") == 3


def test_the_validation_cache_leaves_every_score_and_the_chosen_epochs_unchanged(pipeline):
    from singlib.ddpg import DDPGConfig
    from singlib.ensemble import train_ensemble
    from singlib.training import Validator

    _, data, ae, _ = pipeline
    actor_input = ActorInput(ae)
    arrays = training_arrays(load_dataset(data), actor_input, "sparse", cache_dir=data)
    configs = [DDPGConfig(epochs=3, batch_size=64, seed=s) for s in (0, 1)]
    cached, uncached = Validator(actor_input, 6), Validator(actor_input, 6, cache=False)
    scores = {"cached": [], "uncached": []}

    def both(agent, epoch):                          # every epoch's agent through both, the run follows the cache
        scores["uncached"].append(uncached(agent, epoch))
        scores["cached"].append(cached(agent, epoch))
        return scores["cached"][-1]

    results = train_ensemble(arrays, configs, validates=[both, both], progress=False)
    assert scores["cached"] == scores["uncached"] and len(scores["cached"]) == 6
    assert cached.first_inputs().shape == (6, arrays["actor_obs"].shape[1])
    policy = LearnedPolicy(results[0][0].actor, actor_input)
    for scene_seed, given in zip(cached.seeds, cached.first_inputs(), strict=True):   # the first actions, bit for bit
        _, info = cached.env.reset(seed=scene_seed)
        assert np.array_equal(policy.act(info["visual_state"], info), policy.actor.act(given))
    again = train_ensemble(arrays, configs, validates=[uncached, uncached], progress=False)
    for (_, history), (_, reference) in zip(results, again, strict=True):
        assert history["validation"] == reference["validation"]     # the same curves, hence the same best epochs
