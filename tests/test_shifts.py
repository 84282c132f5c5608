"""Shifted worlds (singlib.shifts): each shift changes what it claims and nothing else, deterministically, and
bad shifts are refused in one line; the shift study resumes."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import load_experiment

from singlib import stats
from singlib.agents import POLICY_LABELS, TRAINED_POLICIES
from singlib.cli import main as cli_main
from singlib.config import ReproductionConfig, SingulationConfig
from singlib.env import SingulationEnv
from singlib.files import atomic_write_json, read_json, read_manifest, verify_digest
from singlib.reproduce import evaluation_file
from singlib.scene import draw_scene, draw_target
from singlib.shifts import SHIFTS, Sensor, parse_shift, shift_image, shifted_config, study_worlds

ROOT = Path(__file__).resolve().parents[1]
PUSHES = ([0.25, 0.0], [-0.6, 0.5], [0.9, -0.3])


def env_of(specs, observation="float"):
    return SingulationEnv(shifted_config(specs), observation=observation)


def run_pushes(env, seed):
    """(reset info, [step info, ...]) of the same pushes from scene ``seed``, stopping where the episode ends."""
    _, first = env.reset(seed=seed)
    infos = []
    for action in PUSHES:
        _, reward, terminated, truncated, info = env.step(action)
        infos.append({**info, "reward": reward})
        if terminated or truncated:
            break
    return first, infos


# --- scene shifts ------------------------------------------------------------------------------------------------

def test_more_obstacles_give_more_boxes():
    config = shifted_config("obstacles=2")
    assert config.n_obstacles_range == (16, 26) and config.max_objects >= 27
    paper = [len(draw_scene(np.random.default_rng(s))[0]) for s in range(20)]
    more = [len(draw_scene(np.random.default_rng(s), config)[0]) for s in range(20)]
    assert np.mean(more) > np.mean(paper) + 5
    _, info = SingulationEnv(config).reset(seed=3)
    assert info["obstacles"] > SingulationConfig().n_obstacles_range[1]
    assert info["full_state"].shape == (config.max_objects * 10 + 4,)


def test_target_size_scales_the_drawn_target_and_nothing_else():
    paper = draw_target(np.random.default_rng(5))
    larger = draw_target(np.random.default_rng(5), shifted_config("target-size=1.5"))
    assert larger.half_length == pytest.approx(1.5 * paper.half_length)
    assert larger.half_width == pytest.approx(1.5 * paper.half_width)
    assert larger.half_height == paper.half_height and larger.yaw == paper.yaw


def test_taller_scales_every_obstacle_height_only():
    paper, _ = draw_scene(np.random.default_rng(11))
    taller, _ = draw_scene(np.random.default_rng(11), shifted_config("taller=2"))
    assert taller[0] == paper[0]                                   # the target is untouched
    assert len(taller) == len(paper)
    for a, b in zip(paper[1:], taller[1:], strict=True):
        assert b.half_height == pytest.approx(2 * a.half_height)
        assert (b.x, b.y, b.half_length, b.half_width) == (a.x, a.y, a.half_length, a.half_width)


def test_a_smaller_margin_brings_the_target_to_the_border():
    config = shifted_config("margin=0.25")
    for seed in range(10):
        paper = draw_target(np.random.default_rng(seed))
        near = draw_target(np.random.default_rng(seed), config)
        assert np.hypot(near.x, near.y) >= np.hypot(paper.x, paper.y) - 1e-12
        assert np.abs(near.corners()).max() <= SingulationConfig().half_workspace + 1e-9   # still on the table
    edge = draw_target(np.random.default_rng(0), shifted_config("margin=0"))
    assert np.abs(edge.corners()).max() == pytest.approx(SingulationConfig().half_workspace, abs=2e-3)


def test_tighter_clutter_shrinks_the_gaps():
    config = shifted_config("gap=0.25")
    assert config.obstacle_gap_mean == pytest.approx(0.0025)
    assert config.obstacle_gap_mean_spread == pytest.approx(0.025)


# --- sensing shifts ----------------------------------------------------------------------------------------------

def test_the_paper_world_has_the_exact_camera():
    config = shifted_config([])
    assert config == SingulationConfig() and config.sensing == "none"
    assert shifted_config(["flips=0", "camera-offset=0"]).sensing == "none"   # the identity levels change nothing


def test_camera_offset_shifts_the_image_by_the_given_pixels():
    env, exact = env_of("camera-offset=3"), env_of([])
    for seed in range(4):
        _, seen = env.reset(seed=seed)
        _, true = exact.reset(seed=seed)
        rows, cols = env._sensor.offset
        assert sorted([abs(rows), abs(cols)]) == [0, 3]
        assert np.array_equal(seen["visual_state"], shift_image(true["visual_state"], rows, cols, 0.0))
        assert np.array_equal(seen["heightmap"], shift_image(true["heightmap"], rows, cols, 0.0))
        assert not np.array_equal(seen["visual_state"], true["visual_state"])
        # the target is seen (cols, -rows) pixels away: its distances to the right, left, top, bottom edges move
        s = SingulationConfig().pixel_size / SingulationConfig().edge_scale
        expected = true["edge_distances"] + np.array([-cols, cols, rows, -rows]) * s
        assert np.allclose(seen["edge_distances"], expected, atol=1e-6)
        assert np.array_equal(seen["full_state"], true["full_state"])        # the privileged state stays exact


def test_target_erosion_and_dilation_change_the_target_in_v():
    _, true = env_of([]).reset(seed=2)
    _, eroded = env_of("target-erode=1").reset(seed=2)
    _, dilated = env_of("target-dilate=2").reset(seed=2)
    target = (true["visual_state"] == 0.5).sum()
    assert 0 < (eroded["visual_state"] == 0.5).sum() < target
    assert (dilated["visual_state"] == 0.5).sum() > target
    rim = (true["visual_state"] == 0.5) & (eroded["visual_state"] != 0.5)
    assert (eroded["visual_state"][rim] == 1.0).all()                      # the rim has height: an obstacle
    assert np.array_equal(eroded["target_mask"], eroded["visual_state"] == 0.5)


def test_pixel_flips_change_about_the_given_share_of_pixels():
    _, true = env_of([]).reset(seed=4)
    _, seen = env_of("flips=0.02").reset(seed=4)
    changed = (seen["visual_state"] != true["visual_state"]).mean()
    assert 0.01 < changed < 0.03
    assert set(np.unique(seen["visual_state"])) <= {0.0, 0.5, 1.0}


def test_height_noise_corrupts_the_heightmap_and_v_from_it():
    _, true = env_of([]).reset(seed=4)
    _, seen = env_of("height-noise=3").reset(seed=4)
    assert np.std(seen["heightmap"] - true["heightmap"]) > 0.001
    changed = (seen["visual_state"] != true["visual_state"]).mean()
    assert 0.005 < changed < 0.15                                          # spurious and missed obstacle pixels
    assert np.array_equal(seen["target_mask"], true["target_mask"])


@pytest.mark.parametrize("spec", ["flips=0.02", "target-erode=2", "target-dilate=3", "height-noise=3",
                                  "camera-offset=4", "flips=0.01,camera-offset=2"])
def test_sensing_errors_leave_the_physics_unchanged(spec):
    # the LES-shaped reward reads V: it must be the exact V's, whatever the camera shows
    seen_env = SingulationEnv(shifted_config(spec.split(",")), reward="les", observation="float")
    exact_env = SingulationEnv(reward="les", observation="float")
    for seed in (1, 6):
        first_seen, seen = run_pushes(seen_env, seed)
        first_true, true = run_pushes(exact_env, seed)
        assert first_seen["boxes"] == first_true["boxes"]                 # the same scene
        assert len(seen) == len(true)
        for a, b in zip(seen, true, strict=True):
            assert a["boxes"] == b["boxes"] and a["terminal"] == b["terminal"] and a["reward"] == b["reward"]
            assert np.array_equal(a["full_state"], b["full_state"])
        assert any(not np.array_equal(a["visual_state"], b["visual_state"]) for a, b in zip(seen, true, strict=True))


def test_the_heuristics_read_the_corrupted_views():
    """run_episode hands ES the view the sensor made (the learned agents read the same info), not the exact one."""
    from singlib.heuristics import es_action
    from singlib.policies import HeuristicPolicy
    from singlib.rollout import run_episode

    env = env_of("flips=0.02")
    record = run_episode(env, HeuristicPolicy(local=False), scene_seed=5)
    _, seen = env.reset(seed=5)                     # the same seed: the same first corrupted view
    _, true = env_of([]).reset(seed=5)
    assert np.allclose(record["actions"][0], es_action(seen["visual_state"]))
    assert np.allclose(record["es_actions"][0], record["actions"][0])
    assert not np.allclose(es_action(true["visual_state"]), record["actions"][0])


DETERMINISM = """
import hashlib, numpy as np
from singlib.env import SingulationEnv
from singlib.shifts import shifted_config
env = SingulationEnv(shifted_config(["flips=0.01", "height-noise=2", "camera-offset=2", "target-size=1.5"]))
h = hashlib.sha256()
for seed in (3, 8):
    _, info = env.reset(seed=seed)
    h.update(info["visual_state"].tobytes()); h.update(info["heightmap"].tobytes())
    _, _, _, _, info = env.step([0.3, 0.1])
    h.update(info["visual_state"].tobytes()); h.update(info["edge_distances"].tobytes())
print(h.hexdigest())
"""


def test_the_same_seed_gives_the_same_shifted_world_in_two_processes():
    digests = [subprocess.run([sys.executable, "-c", DETERMINISM], capture_output=True, text=True, check=True,
                              cwd=ROOT).stdout.strip() for _ in range(2)]
    assert digests[0] == digests[1] and len(digests[0]) == 64


def test_a_sensor_draws_nothing_from_the_scene_stream():
    """Corruptions come from a jumped generator: after a shifted reset the env's own stream is where it was."""
    a, b = env_of("flips=0.01"), env_of([])
    a.reset(seed=9)
    b.reset(seed=9)
    assert a.np_random.bit_generator.state == b.np_random.bit_generator.state
    sensor = Sensor(["flips=0.01"], SingulationConfig(), np.random.default_rng(0))
    assert sensor.levels == {"flips": 0.01}


# --- validation --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("spec, message", [
    ("wind=2", "unknown shift 'wind'"),
    ("obstacles=9", "out of range"),
    ("obstacles", "needs a level"),
    ("flips=lots", "not a number"),
    ("camera-offset=1.5", "whole number"),
    ("margin=-1", "out of range"),
])
def test_a_bad_shift_is_one_line_naming_the_valid_ones(spec, message):
    with pytest.raises(ValueError, match=message) as error:
        parse_shift(spec)
    text = str(error.value)
    assert "\n" not in text
    name = spec.partition("=")[0]
    if name in SHIFTS:
        assert SHIFTS[name].range_text() in text
    else:
        assert all(s in text for s in SHIFTS)


def test_the_cli_refuses_a_bad_shift_in_one_line_with_exit_2(capsys):
    assert cli_main(["evaluate", "--policy", "es", "--episodes", "1", "--shift", "gap=99"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("singlib evaluate: shift gap=99") and "\n" not in err
    assert cli_main(["evaluate", "--policy", "es", "--episodes", "1", "--shift", "gap=0.5", "--shift",
                     "gap=0.25"]) == 2
    assert "once" in capsys.readouterr().err


def test_a_bad_sensing_field_fails_when_the_env_is_made():
    with pytest.raises(ValueError, match="unknown shift 'blur'"):
        SingulationEnv(SingulationConfig(sensing="blur=1"))
    with pytest.raises(ValueError, match="scene shift"):
        SingulationEnv(SingulationConfig(sensing="obstacles=2"))
    with pytest.raises(ValueError, match="target_margin_scale"):
        SingulationConfig(target_margin_scale=2.0)


def test_cli_evaluate_runs_in_a_shifted_world(tmp_path, capsys):
    out = tmp_path / "es.json"
    assert cli_main(["evaluate", "--policy", "es", "--episodes", "2", "--workers", "1", "--quiet",
                     "--shift", "flips=0.01", "--shift", "obstacles=1.5", "--out", str(out)]) == 0
    assert "flips=0.01, obstacles=1.5" in capsys.readouterr().out
    results = json.loads(out.read_text(encoding="utf-8"))
    assert results["shifts"] == ["flips=0.01", "obstacles=1.5"]
    assert results["config"]["sensing"] == "flips=0.01" and results["config"]["n_obstacles_range"] == [12, 20]


def test_singlib_config_lists_every_shift(capsys):
    assert cli_main(["config"]) == 0
    text = capsys.readouterr().out
    assert "## SHIFTS" in text and all(f"`{name}`" in text for name in SHIFTS)


# --- the study ---------------------------------------------------------------------------------------------------

def load_study():
    return load_experiment("shift_study")


def test_the_study_resumes_and_skips_what_is_done(tmp_path, capsys):
    study = load_study()
    args = ["--out", str(tmp_path), "--episodes", "2", "--policies", "random", "es", "--shifts", "camera-offset"]
    assert study.main(args) == 0
    assert "6 cells to run" in capsys.readouterr().out                     # 3 worlds x 2 policies
    cells = sorted((tmp_path / "evaluations").glob("*/*.json"))
    assert len(cells) == 6 and all(c.name in read_manifest(c.parent) for c in cells)    # the finished study is sealed
    assert not list(tmp_path.rglob("*.sha256"))
    stamps = {c: c.stat().st_mtime_ns for c in cells}
    assert study.main(args) == 0
    assert "0 cells to run" in capsys.readouterr().out
    assert {c: c.stat().st_mtime_ns for c in cells} == stamps
    lost = tmp_path / "evaluations" / "es" / "camera-offset=4.json"
    lost.unlink()
    assert study.main(args) == 0
    assert "1 cells to run" in capsys.readouterr().out and lost.exists()
    cell = json.loads(lost.read_text(encoding="utf-8"))
    assert cell["shifts"] == ["camera-offset=4"] and cell["config"]["sensing"] == "camera-offset=4"
    assert cell["model"] == {"source": "none"} and len(cell["records"]) == 2
    for name in ("results.md", "results.json", "shift.png", "shift.pdf", "shift-grid.png", "shift-grid.pdf"):
        verify_digest(tmp_path / name, "shift study output")                # each with a digest that verifies
    table = (tmp_path / "results.md").read_text(encoding="utf-8")
    assert "| camera-offset=2 |" in table and "| paper |" in table
    # a cell changed after it was written is refused, by name
    lost.write_text(lost.read_text(encoding="utf-8").replace('"episodes": 2', '"episodes": 3'), encoding="utf-8")
    with pytest.raises(ValueError, match=r"camera-offset=4\.json"):
        study.main(args)


def test_the_study_on_two_workers_writes_the_cells_of_one(tmp_path, capsys):
    study = load_study()
    args = ["--episodes", "3", "--policies", "random", "les", "--shifts", "flips"]
    assert study.main(["--out", str(tmp_path / "one"), *args]) == 0
    assert study.main(["--out", str(tmp_path / "two"), "--workers", "2", *args]) == 0
    assert "6 cells to run" in capsys.readouterr().out
    for cell in sorted((tmp_path / "one" / "evaluations").glob("*/*.json")):
        one = json.loads(cell.read_text(encoding="utf-8"))
        two = json.loads((tmp_path / "two" / cell.relative_to(tmp_path / "one")).read_text(encoding="utf-8"))
        assert one["records"] == two["records"] and (one["workers"], two["workers"]) == (1, 2)


def test_the_study_uses_a_run_folder_of_agents_and_falls_back_to_the_shipped_actor(tmp_path):
    study = load_study()
    from singlib.agents import shipped_model

    agents = tmp_path / "agents"
    (agents / "rl_seed2").mkdir(parents=True)
    (agents / "rl_seed2" / "actor.pt").write_bytes(shipped_model("rl").read_bytes())
    found = study.find_agents(["es", "rl", "rl-es"], [agents])
    assert [(a["name"], a["source"]) for a in found] == [("es", "none"), ("rl_seed2", "agents"),
                                                         ("rl-es_seed0", "shipped")]
    record = study.model_record(found[2])
    assert record["file"] == "singlib/models/actor_rl-es.pt" and len(record["digest"]) == 16
    # a cell made with the shipped actor is run again once a run's own actor of that name is found
    shipped = {**found[2], "name": "rl_seed2"}
    cell = tmp_path / "study" / "evaluations" / "rl_seed2" / "paper.json"
    cell.parent.mkdir(parents=True)
    atomic_write_json(cell, {"model": study.model_record(shipped)}, digest=True)
    assert not study.cell_done(tmp_path / "study", found[1], "paper")
    assert study.cell_done(tmp_path / "study", shipped, "paper")


def test_the_study_takes_only_the_chosen_lambda_of_the_beyond_agents(tmp_path):
    study = load_study()
    from singlib.agents import shipped_model

    agents = tmp_path / "beyond" / "agents"
    for name in ("bc-es_seed0", "bc-es_seed1", "rl-bc-les_seed0_lambda0.1", "rl-bc-les_seed0_lambda1",
                 "rl-bc-les_seed1_lambda1"):
        (agents / name).mkdir(parents=True)
        (agents / name / "actor.pt").write_bytes(shipped_model("rl").read_bytes())
    atomic_write_json(tmp_path / "beyond" / "sweep.json", {"chosen": {"rl-bc-les": 1.0}}, digest=True)
    found = study.find_agents(["bc-es", "bc-les", "rl-bc-les"], [agents])
    assert [a["name"] for a in found] == ["bc-es_seed0", "bc-es_seed1", "rl-bc-les_seed0_lambda1",
                                          "rl-bc-les_seed1_lambda1"]          # no shipped fallback beyond the paper


def test_environment_md_documents_every_shift():
    text = (ROOT / "environment.md").read_text(encoding="utf-8")
    section = text.split("## Shifted worlds", 1)[1].split("\n## ", 1)[0]
    assert all(f"`{name}`" in section for name in SHIFTS)


def test_a_pickled_env_in_a_shifted_world_continues_with_the_same_sensing_errors():
    """The copy replays its episode, sensor included: the same corrupted observations after the round trip."""
    import pickle

    from singlib.shifts import shifted_config

    env = SingulationEnv(config=shifted_config(["flips=0.01", "height-noise=2"], SingulationConfig()))
    env.reset(seed=5)
    env.step([0.3, -0.2])
    copy = pickle.loads(pickle.dumps(env))
    for action in ([0.1, 0.5], [-0.7, 0.0]):
        first, second = env.step(action), copy.step(action)
        for a, b in zip(first[0].values(), second[0].values(), strict=True):
            np.testing.assert_array_equal(a, b)
        assert first[1:4] == second[1:4]
        if first[2] or first[3]:
            break


def test_the_paired_rows_pool_a_policys_seeds_scene_by_scene():
    """Two seeds of RL against LES on the same 4 scenes: the pairs are (scene, seed), the counts add up, and each
    seed keeps its own difference; an agent that met other scenes is left out."""
    study = load_study()

    def cell(policy, agent, outcomes, seeds=(1, 2, 3, 4)):
        return {"policy": policy, "agent": agent, "world": "paper",
                "records": [{"scene_seed": s, "terminal": "singulated" if ok else "timeout"}
                            for s, ok in zip(seeds, outcomes, strict=True)]}

    cells = [cell("les", "les", [1, 1, 1, 0]), cell("rl", "rl_seed0", [1, 0, 0, 1]),
             cell("rl", "rl_seed1", [1, 1, 0, 0]), cell("rl", "rl_seed2", [1, 1, 1, 1], seeds=(5, 6, 7, 8))]
    (row,) = study.paired_rows(cells)
    assert (row["heuristic"], row["policy"], row["agents"]) == ("les", "rl", ["rl_seed0", "rl_seed1"])
    # seed 0: only LES on scenes 2 and 3, only RL on 4; seed 1: only LES on 3
    assert (row["only_heuristic"], row["only_agent"], row["scenes"]) == (3, 1, 8)
    assert row["difference"] == pytest.approx((3 - 1) / 8)
    assert row["p_value"] == stats.mcnemar_test(3, 1)
    assert [p["difference"] for p in row["per_agent"]] == [pytest.approx(0.25), pytest.approx(0.25)]
    # the scene-level test: LES's outcome minus RL's mean over its two seeds, scene by scene
    assert row["p_scenes"] == stats.scene_test([1 - 1, 1 - 0.5, 1 - 0, 0 - 0.5])
    table = study.results_markdown(study.summary_rows(
        [{**c, "shifts": [], "terminal_counts": {"singulated": 2, "fell": 0}, "episodes": 4, "success_rate": 0.5,
          "model": {"source": "none"}} for c in cells[:3]]), "cmd", [row])
    assert "| LES − RL |" in table and f"| paper | +25.0 (p {row['p_scenes']:.3f}) |" in table
    assert "RL (2 seeds)" in table


def test_the_seed_drops_compare_each_seed_with_its_own_paper_world_score():
    """BC-ES's seeds start at 0.9 and 0.8 in the paper's world and fall to 0.6 and 0.7 under flips: drops of 0.3 and
    0.1, not the pooled rates' difference applied to each; a heuristic, a world without the seed's paper-world cell
    and the paper's world itself get no drop."""
    study = load_study()

    def row(policy, world, rates):
        return {"policy": policy, "world": world, "per_agent": [{"agent": f"{policy}_seed{k}", "success_rate": r}
                                                               for k, r in enumerate(rates)]}

    rows = [row("bc-es", "paper", [0.9, 0.8]), row("bc-es", "flips=0.01", [0.6, 0.7]),
            row("rl", "paper", [0.9]), row("rl", "flips=0.01", [0.95]), row("es", "paper", [0.99]),
            row("es", "flips=0.01", [0.9]), row("rl-es", "flips=0.01", [0.5])]
    drops = study.seed_drops(rows)
    assert [(d["policy"], d["world"]) for d in drops] == [("bc-es", "flips=0.01"), ("rl", "flips=0.01")]
    bc, rl = drops
    assert [a["drop"] for a in bc["per_agent"]] == [pytest.approx(0.3), pytest.approx(0.1)]
    assert (bc["drop"], bc["low"], bc["high"]) == (pytest.approx(0.2), pytest.approx(0.1), pytest.approx(0.3))
    assert rl["drop"] == pytest.approx(-0.05)                      # a gain is a negative drop
    summary = [{**r, "success_ci": [0, 1], "success_rate": 0.5, "agents": [a["agent"] for a in r["per_agent"]],
                "models": [], "episodes": 200 * len(r["per_agent"])} for r in rows]
    table = study.results_markdown(summary, "cmd", [], drops)
    assert "| world | RL | BC-ES |" in table
    assert "| flips=0.01 | -5.0 | +20.0 [+10.0, +30.0] |" in table


def test_the_committed_random_policy_plays_the_paper_worlds_episodes_in_every_sensing_world():
    """A sensing shift corrupts only what a policy observes. The random policy observes nothing, so in every
    sensing world of results/shift it must end exactly the episodes it ends in the paper's world, record for record
    (and a scene shift, which changes the physics, must change some)."""
    cells = Path(__file__).resolve().parents[1] / "results" / "shift" / "evaluations" / "random"
    def records(world):
        return json.loads((cells / f"{world}.json").read_text(encoding="utf-8"))["records"]

    paper = records("paper")
    by_kind = {"sensing": [], "scene": []}
    for path in sorted(cells.glob("*=*.json")):
        world = path.stem
        by_kind[SHIFTS[world.partition("=")[0]].kind].append(world)
    assert len(by_kind["sensing"]) >= 6 and len(by_kind["scene"]) >= 6
    assert [w for w in by_kind["sensing"] if records(w) != paper] == []
    assert all(records(w) != paper for w in by_kind["scene"])


def test_the_committed_paper_world_cells_of_a_runs_agents_are_that_runs_evaluations():
    """A shift-study cell of the paper's world is an evaluation on the run's own evaluation scenes. For an agent
    whose actor came from a run (not the float16 shipped copy), it must end every episode as that run's evaluation
    of the same actor does, scene for scene: results/beyond/evaluations/<policy>_<k>.json for the agents beyond the
    paper, results/paper/evaluations/<policy>_<k>.json for the paper's. This ties the cells to the agents the
    tables report."""
    kept = load_study().RECORD_KEYS          # what a cell keeps of every episode
    root = ROOT / "results"
    seeds = list(ReproductionConfig().seeds)
    checked = 0
    for path in sorted((root / "shift" / "evaluations").glob("*_seed*/paper.json")):
        cell = read_json(path, "shift-study cell")
        if cell["model"]["source"] != "agents":
            continue
        run_part = "beyond" if "/beyond/" in cell["model"]["file"] else "paper"
        evaluation = evaluation_file(root / run_part / "evaluations", cell["policy"],
                                     seeds.index(cell["model"]["seed"]))
        reported = read_json(evaluation, f"{run_part} evaluation")
        assert reported["model"] == cell["model"]["file"], path
        assert [{k: r[k] for k in kept} for r in reported["records"]] == cell["records"], path
        checked += 1
    assert checked == len(TRAINED_POLICIES) * len(seeds), "results/shift should hold every run agent's paper cell"


def test_the_committed_study_has_every_seed_of_every_learned_policy_in_every_world():
    """docs/shift.md and notebook 11 read the study as three seeds of every learned policy, each a run's own
    float32 actor: every (trained policy, seed, world) must have its cell, from a run's agents, not the shipped
    seed-0 copy (and every cell's digest verifies)."""
    seeds = set(ReproductionConfig().seeds)
    found = {}
    for path in sorted((ROOT / "results" / "shift" / "evaluations").glob("*/*.json")):
        cell = read_json(path, "shift-study cell")     # checked against its digest
        assert cell["world"] == path.stem, path
        if cell["policy"] in TRAINED_POLICIES:
            assert cell["model"]["source"] == "agents", f"{path}: {cell['model']}"
            found.setdefault((cell["policy"], cell["world"]), set()).add(cell["model"]["seed"])
    worlds = study_worlds()
    missing = [(policy, world, sorted(seeds - found.get((policy, world), set())))
               for policy in TRAINED_POLICIES for world in worlds if found.get((policy, world)) != seeds]
    assert missing == [], f"cells missing (policy, world, seeds): {missing[:5]}"


def test_the_shift_pages_table_is_the_committed_results():
    """docs/shift.md copies a few rows of results/shift/results.md into its table by hand; every number there must
    be the committed success % of that policy (seeds pooled) in that world, so a study run again cannot leave the
    page behind."""
    page = (ROOT / "docs" / "shift.md").read_text(encoding="utf-8").splitlines()
    results = read_json(ROOT / "results" / "shift" / "results.json", "shift-study results")
    success = {(row["world"], row["policy"]): f"{100 * row['success_rate']:.1f}" for row in results["rows"]}
    policy_of_label = {label: policy for policy, label in POLICY_LABELS.items()}
    start = page.index(next(line for line in page if line.startswith("| world | random |")))
    header = [cell.strip() for cell in page[start].strip("|").split("|")]
    policies = [policy_of_label[label] for label in header[1:]]
    compared = 0
    for line in page[start + 2:]:
        if not line.startswith("|"):
            break
        world, *numbers = [cell.strip().strip("`") for cell in line.strip("|").split("|")]
        world = "paper" if world == "the paper's" else world
        assert len(numbers) == len(policies), line
        for policy, number in zip(policies, numbers, strict=True):
            assert number == success[world, policy], f"docs/shift.md: {policy} in {world} is {number}, " \
                                                     f"results.json has {success[world, policy]}"
            compared += 1
    assert compared >= 5 * len(set(policies)) and len(set(policies)) == len(policies) >= 10
