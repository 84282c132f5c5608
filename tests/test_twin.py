"""The 3D twin (singlib.twin) on its own: pushes, contacts, rest, determinism, verdicts, the camera, the checkers.

Skipped where PyBullet is not installed (``pip install "singlib[twin]"``). Tolerances are stated where they are
used; the push test compares the twin with a one-dimensional rigid model of the same push (the finger's quintic
law, a box carried by the finger until the finger slows faster than friction slows the box, then sliding).
"""

import json
import math
import pickle
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("pybullet", reason='the 3D twin needs PyBullet: pip install "singlib[twin]"')

import pybullet

import singlib
from conftest import load_experiment
from singlib import SingulationConfig
from singlib.actions import push_to_action
from singlib.env import OBSERVATION_MODES, SingulationEnv
from singlib.files import read_json
from singlib.geometry import Box
from singlib.observation import heightmap_and_mask, pixel_to_world
from singlib.push import PushPlan, plan_push
from singlib.sim import quintic
from singlib.twin import (
    TWIN_ENV_ID,
    Singulation3DEnv,
    TwinConfig,
    World3D,
    footprint_box,
    tilt_of,
    yaw_of,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIG = SingulationConfig()
TARGET = (0.02, 0.015, 0.01)            # half-extents (m) of the hand-made scenes' target: h = 1 cm


def one(x, y, yaw=0.0, half=TARGET) -> dict:
    return {"x": x, "y": y, "yaw": yaw, "half_extents": half}


def rigid_model_displacement(offset: float, distance: float, half_length: float) -> float:
    """How far (m) a push along a free box's length axis carries the box, in a 1D rigid model.

    offset: the plan's |c - p1| (m); distance: d (m), p2 = c + d u. The finger (a kinematic square, side
    finger_size) moves p1 -> p2 with the quintic law in the same steps as in the worlds. The box (rear face at
    -half_length) moves with the finger while the finger is against it; friction slows it by table_friction * g
    once it runs ahead of a finger that slows down faster; after the stroke it slides to rest.
    """
    cfg = CONFIG
    p1, length = -offset, offset + distance
    dt, slowing = cfg.time_step, cfg.table_friction * cfg.gravity
    n = max(1, math.ceil(length / cfg.push_speed / dt))
    rear, speed, front = -half_length, 0.0, p1 + cfg.finger_size / 2
    for k in range(n):
        ahead = p1 + quintic((k + 1) / n) * length + cfg.finger_size / 2
        speed = max(speed - slowing * dt, 0.0)
        rear += speed * dt
        if ahead > rear:                                     # the finger is against the box: it carries it
            rear, speed = ahead, (ahead - front) / dt
        front = ahead
    rear += speed * speed / (2 * slowing)
    return rear + half_length


# --- a push -------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("theta", [0.0, math.pi / 3, -2.5])
@pytest.mark.parametrize("distance", [0.02, 0.06, 0.10])
@pytest.mark.parametrize("world", [Singulation3DEnv, SingulationEnv], ids=["3d", "2d"])
def test_a_push_moves_a_free_box_the_commanded_distance(world, theta, distance):
    """A lone box pushed along its length axis ends where the rigid model puts it, to 2 mm, moved less than
    1 mm sideways and turned less than 1 degree, in the twin and in the 2D world alike. (Both overshoot the model a
    little where the finger meets the box, about 1 mm in the twin and 2 mm in 2D at most as measured: there the
    finger has entered the box, and the contact pushes it out ahead.)"""
    env = world(observation="float")
    env.reset(options={"objects": [one(-0.05, 0.02, theta)]})
    _, _, _, _, info = env.step(push_to_action(theta, distance))
    x, y, yaw = info["boxes"][0][:3]
    u = np.array([math.cos(theta), math.sin(theta)])
    moved = np.array([x + 0.05, y - 0.02])
    model = rigid_model_displacement(info["push"]["offset"], distance, TARGET[0])
    assert moved @ u == pytest.approx(model, abs=2e-3)
    assert abs(moved @ np.array([-u[1], u[0]])) < 1e-3
    if world is Singulation3DEnv:
        yaw = yaw_of(env.sim.pose(0)[1])
    assert abs(math.remainder(yaw - theta, 2 * math.pi)) < math.radians(1)
    assert info["terminal"] == "singulated"                   # a lone target
    env.close()


def test_the_rigid_model_is_not_the_commanded_distance_for_short_pushes():
    """The model the push test compares with is not a restatement of d: a short push carries the box farther
    than d + finger/2 + half-length (it slides on after the finger slows), a long one by exactly that."""
    def model(distance):
        offset = plan_push([Box(0, 0, 0, *TARGET)], 0.0, distance, CONFIG).offset
        return rigid_model_displacement(offset, distance, TARGET[0])

    short, long = model(0.02), model(0.10)
    assert short > 0.02 + CONFIG.finger_size / 2 + TARGET[0] + 5e-3
    assert long == pytest.approx(0.10 + CONFIG.finger_size / 2 + TARGET[0], abs=1e-4)


class WatchedWorld(World3D):
    """A world that measures the deepest interpenetration of its bodies after every physics step."""

    def step(self, n: int = 1):
        for _ in range(n):
            super().step()
            self.deepest = max(getattr(self, "deepest", 0.0), self.deepest_penetration())
            self.order.append([self.box(i).x for i in range(len(self.bodies))])


def test_a_box_never_passes_through_another():
    """The finger drives the target into a row of two boxes at full distance: no two bodies (table and finger
    included) interpenetrate by more than 2 mm at any step, and the row keeps its order along the push."""
    half = (0.015, 0.015, 0.015)
    target = Box(-0.1, 0.0, 0.0, *TARGET)
    first = Box(-0.1 + TARGET[0] + 0.001 + half[0], 0.0, 0.0, *half)
    second = Box(first.x + 2 * half[0] + 0.001, 0.0, 0.0, *half)
    world = WatchedWorld([target, first, second], CONFIG)
    world.order = []
    plan = plan_push(world.boxes(), 0.0, CONFIG.push_distance_range[1], CONFIG)
    world.push(plan.p1, plan.p2)
    world.settle()
    assert 0 < world.deepest < 2e-3
    order = np.array(world.order)
    assert np.all(np.diff(order, axis=1) > 2 * half[0] - 2e-3)          # centres stay a box apart, in order
    assert order[-1, 2] - second.x > 0.05                                 # the push reached the last box
    world.close()


def test_a_box_lower_than_the_push_height_passes_under_the_finger():
    """The 2D world's height layers, here by geometry: a box 8 mm tall behind a 2 cm target, where the finger
    comes down (h = 1 cm), is not touched by it."""
    low = (0.012, 0.012, 0.004)
    scene = [Box(0.0, 0.0, 0.0, *TARGET), Box(-TARGET[0] - 0.0035 - low[0], 0.0, 0.0, *low)]
    world = World3D(scene, CONFIG)
    plan = plan_push(world.boxes(), 0.0, 0.06, CONFIG)
    assert plan.p1[0] - CONFIG.finger_size / 2 < scene[1].x + low[0]     # the finger's stroke starts over it
    before = world.pose(1)[0]
    world.push(plan.p1, plan.p2)
    world.settle()
    assert np.hypot(*(np.array(world.pose(1)[0][:2]) - before[:2])) < 5e-4
    assert world.box(0).x > 0.05
    world.close()


# --- rest and determinism -----------------------------------------------------------------------------------------

def turned(q0, q1) -> float:
    """The angle (rad) of the rotation from orientation q0 to q1 (quaternions), in double precision."""
    r0 = np.reshape(pybullet.getMatrixFromQuaternion(q0), (3, 3))
    r1 = np.reshape(pybullet.getMatrixFromQuaternion(q1), (3, 3))
    return math.acos(float(np.clip((np.trace(r0.T @ r1) - 1) / 2, -1.0, 1.0)))


@pytest.mark.parametrize("seed, hugged, moves, turns", [
    (0, False, 1e-6, math.radians(0.001)), (3, False, 1e-6, math.radians(0.001)),
    (2, True, 2e-4, math.radians(0.25)), (11, True, 2e-4, math.radians(0.25))])
def test_a_settled_scene_stays_put(seed, hugged, moves, turns):
    """After reset, a second of physics moves no box across the table by more than ``moves`` (m) nor turns it by
    more than ``turns`` (rad); vertically, boxes sink into and rise out of the table's contact by less than
    0.1 mm. A scene of boxes apart rests exactly (1 um); in a hugged cluster, where boxes press on each other,
    PyBullet's solver leaves them trembling (measured: under 0.05 mm and 0.1 degree in a second), far below the
    settle's 1 mm/s."""
    env = Singulation3DEnv()
    _, info = env.reset(seed=seed)
    assert info["scene"]["hugged"] is hugged and info["scene"]["settled"]
    world = env.sim
    before = [world.pose(i) for i in range(len(world.bodies)) if world.on_table[i]]
    world.step(round(1.0 / CONFIG.time_step))
    after = [world.pose(i) for i in range(len(world.bodies)) if world.on_table[i]]
    for (p0, q0), (p1, q1) in zip(before, after, strict=True):
        assert np.hypot(p1[0] - p0[0], p1[1] - p0[1]) < moves
        assert abs(p1[2] - p0[2]) < 1e-4
        assert turned(q0, q1) < turns
    env.close()


@pytest.mark.parametrize("seed", [2, 7, 11])
def test_the_twin_sets_down_the_2d_worlds_scene(seed):
    """The same seed gives the 2D world's boxes: the same sizes exactly, the same footprints after the 3D settle
    to 1 mm (the 2D settle leaves footprints overlapping by up to ``settle_overlap``, 1 mm, which PyBullet's
    contacts push apart) and 0.1 degree; their tops sink a few micrometres into the table's contact."""
    flat, env = SingulationEnv(), Singulation3DEnv()
    _, info2 = flat.reset(seed=seed)
    _, info3 = env.reset(seed=seed)
    assert info3["obstacles"] == info2["obstacles"] and info3["scene"]["attempts"] == info2["scene"]["attempts"]
    assert env.sim.half_extents == [b[3:] for b in info2["boxes"]]
    for a, b in zip(info2["boxes"], info3["boxes"], strict=True):
        assert b[3:] == pytest.approx(a[3:], abs=1e-4)
        assert np.hypot(b[0] - a[0], b[1] - a[1]) < CONFIG.settle_overlap
        assert abs(math.remainder(b[2] - a[2], math.pi)) < math.radians(0.1)
    env.close()


ACTIONS = [[0.3, -0.2], [-0.8, 0.9], [0.1, 0.4]]


def episode_digest(seed: int) -> str:
    env = Singulation3DEnv(observation="privileged")
    _, info = env.reset(seed=seed)
    rows = [info["boxes"]]
    for action in ACTIONS:
        _, _, terminated, truncated, info = env.step(action)
        rows.append(info["boxes"])
        if terminated or truncated:
            break
    env.close()
    return repr(rows)


def test_the_same_seed_gives_the_same_scene_and_episode_in_any_order_and_process():
    """Two envs stepped in turn in one process, and a fresh process, give bit-identical episodes."""
    a, b = Singulation3DEnv(observation="privileged"), Singulation3DEnv(observation="privileged")
    obs_a, _ = a.reset(seed=5)
    obs_b, _ = b.reset(seed=5)
    assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a)
    for action in ACTIONS[:2]:
        out_a, out_b = a.step(action), b.step(action)
        assert all(np.array_equal(out_a[0][k], out_b[0][k]) for k in out_a[0])
        assert out_a[1:4] == out_b[1:4] and out_a[4]["boxes"] == out_b[4]["boxes"]
    code = ("import sys; sys.path.insert(0, 'tests'); from test_twin import episode_digest; "
            "print(episode_digest(5))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert run.stdout.strip().splitlines()[-1] == episode_digest(5)
    a.close()
    b.close()


def test_a_pickled_env_continues_the_same_episode():
    env = Singulation3DEnv()
    env.reset(seed=4)
    env.step([0.5, 0.0])
    copy = pickle.loads(pickle.dumps(env))
    assert copy.step([-0.5, 0.5])[4]["boxes"] == env.step([-0.5, 0.5])[4]["boxes"]
    env.close()
    copy.close()


# --- the verdicts -------------------------------------------------------------------------------------------------

def test_a_push_away_from_the_clutter_singulates():
    env = Singulation3DEnv()
    _, info = env.reset(options={"objects": [one(0.0, 0.0), one(0.0, 0.04, 0.0, (0.015, 0.015, 0.01))]})
    assert info["scene"]["singulated"] is False
    _, reward, terminated, truncated, info = env.step(push_to_action(0.0, 0.10))
    assert (info["terminal"], terminated, truncated, reward) == ("singulated", True, False, 1.0)
    env.close()


def test_a_target_pushed_over_the_edge_falls():
    """The target leaves the table (its centre past the edge; in 3D it tips and falls): 'fell', terminated, and
    the observation is still in the space (the target where it left the table)."""
    env = Singulation3DEnv()
    env.reset(options={"objects": [one(0.2, 0.0), one(0.2, 0.045, 0.0, (0.015, 0.015, 0.01))]})
    obs, reward, terminated, _, info = env.step(push_to_action(0.0, 0.10))
    assert (info["terminal"], terminated, reward) == ("fell", True, -1.0)
    assert obs in env.observation_space
    assert info["boxes"][0][0] > CONFIG.half_workspace and not info["target_mask"].any()
    env.close()


def test_an_obstacle_pushed_off_the_table_leaves_it():
    """An obstacle pushed past the edge by the target is taken off the table and counts in no distance: the
    target, alone, is singulated."""
    half = (0.015, 0.015, 0.01)
    env = Singulation3DEnv()
    env.reset(options={"objects": [one(0.1, 0.0), one(0.1 + TARGET[0] + 0.001 + half[0], 0.0, 0.0, half)]})
    _, _, _, _, info = env.step(push_to_action(0.0, 0.10))
    assert info["obstacles"] == 0 and info["terminal"] == "singulated"
    assert abs(info["boxes"][0][0]) < CONFIG.half_workspace
    env.close()


def test_the_push_limit_truncates():
    """A push into a box flush against the target leaves them together: with max_steps = 1, 'max_steps' and
    truncated (not terminated)."""
    half = (0.015, 0.015, 0.01)
    env = Singulation3DEnv(SingulationConfig(max_steps=1))
    env.reset(options={"objects": [one(0.0, 0.0), one(TARGET[0] + 0.001 + half[0], 0.0, 0.0, half)]})
    _, _, terminated, truncated, info = env.step(push_to_action(0.0, 0.02))
    assert (info["terminal"], terminated, truncated) == ("max_steps", False, True)
    env.close()


def test_a_finger_landing_on_a_box_is_invalid(monkeypatch):
    """A plan whose p1 lies on an obstacle taller than h (the p1 search never makes one) ends the episode
    'invalid' without moving anything."""
    env = Singulation3DEnv()
    env.reset(options={"objects": [one(0.0, 0.0), one(0.0, 0.05, 0.0, (0.015, 0.015, 0.015))]})
    bad = PushPlan(0.0, 0.05, np.array([0.0, 0.05]), np.array([0.05, 0.05]), 0.05, TARGET[2])
    monkeypatch.setattr(singlib.env, "plan_push", lambda *args, **kwargs: bad)
    before = env.sim.boxes()
    _, _, terminated, _, info = env.step([0.0, 0.0])
    assert (info["terminal"], terminated, info["sim_steps"]) == ("invalid", True, 0)
    assert env.sim.boxes() == before
    env.close()


def test_a_box_standing_on_its_end_has_the_footprint_it_stands_on():
    """footprint_box reads a box's height from its most vertical axis: a box turned onto its side."""
    orientation = pybullet.getQuaternionFromEuler([math.pi / 2, 0, 0.4])     # its y axis up, then turned
    box = footprint_box((0.1, -0.05, 0.015), orientation, (0.03, 0.015, 0.01))
    assert (box.x, box.y) == (0.1, -0.05)
    assert (box.half_length, box.half_width, box.height) == pytest.approx((0.03, 0.01, 0.03))
    assert math.remainder(box.yaw - 0.4, math.pi) == pytest.approx(0.0, abs=1e-9)
    assert tilt_of(orientation) == pytest.approx(math.pi / 2)


# --- the camera ---------------------------------------------------------------------------------------------------

def test_the_camera_measures_heights_and_sees_the_target():
    """H is the target's height (to 0.1 mm) over its top and 0 on the table; M covers its top."""
    env = Singulation3DEnv()
    _, info = env.reset(options={"objects": [one(0.0, 0.0, 0.3)]})
    heights, mask = info["heightmap"], info["target_mask"]
    _, exact_mask = heightmap_and_mask(env.sim.boxes(), CONFIG)
    top = heights > 0
    assert np.abs(heights[top] - 2 * TARGET[2]).max() < 1e-4 and np.array_equal(top, mask)
    assert mask[exact_mask].all()             # near the table's centre the perspective only widens it
    env.close()


@pytest.mark.parametrize("seed", [1, 8])
def test_a_distant_camera_sees_what_the_2d_world_draws(seed):
    """With the camera 60 m up (no perspective), M and V of random scenes are the 2D renderer's on the same boxes
    but for a few pixels whose centres lie on a footprint's edge: the image axes and pixel centres agree."""
    env = Singulation3DEnv(twin=TwinConfig(camera_height=60.0, camera_near=59.5, camera_far=60.5))
    _, info = env.reset(seed=seed)
    heights, mask = heightmap_and_mask(env.sim.boxes(), CONFIG)
    assert np.count_nonzero(mask != info["target_mask"]) <= 3
    assert np.count_nonzero((heights > 0) != (info["heightmap"] > 0)) <= 10
    env.close()


def test_the_paper_camera_sees_a_box_top_farther_out_by_its_height():
    """The paper's camera is a pinhole 0.6 m up: a 4 cm box near the table's corner shows its top at
    position * H / (H - 0.04) (to a pixel), not over its footprint."""
    half = (0.015, 0.015, 0.02)
    env = Singulation3DEnv()
    _, info = env.reset(options={"objects": [one(0.15, 0.15, 0.0, half)]})
    rows, cols = np.nonzero(np.abs(info["heightmap"] - 2 * half[2]) < 5e-4)
    seen = pixel_to_world(np.stack([rows, cols], -1), CONFIG).mean(0)
    height = TwinConfig().camera_height
    expected = np.array([0.15, 0.15]) * height / (height - 2 * half[2])
    assert np.abs(seen - expected).max() < CONFIG.pixel_size
    assert np.abs(seen - 0.15).min() > 2 * CONFIG.pixel_size          # the perspective shift is real
    env.close()


# --- the Gymnasium env ---------------------------------------------------------------------------------------------

def test_registered_with_the_episode_length():
    assert TWIN_ENV_ID == "singlib/Singulation3D-v0"
    env = gym.make(TWIN_ENV_ID)
    assert env.spec.max_episode_steps == CONFIG.max_steps and isinstance(env.unwrapped, Singulation3DEnv)
    assert env.observation_space == gym.make(singlib.ENV_ID).observation_space
    assert env.action_space == gym.make(singlib.ENV_ID).action_space
    env.close()


@pytest.mark.parametrize("mode", OBSERVATION_MODES)
def test_passes_gymnasium_check_env(mode):
    from gymnasium.utils.env_checker import check_env

    # The default mode through gym.make (the checker makes the env in every render mode from its spec).
    env = gym.make(TWIN_ENV_ID).unwrapped if mode == "image" else Singulation3DEnv(observation=mode)
    check_env(env, skip_render_check=mode != "image")
    assert env.observation_space == SingulationEnv(observation=mode).observation_space
    env.close()


def test_passes_stable_baselines3_check_env():
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    env = Singulation3DEnv()
    sb3.check_env(env, warn=True)
    env.close()


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(ValueError, match=r"twin must be a singlib\.twin\.TwinConfig"):
        Singulation3DEnv(twin={"camera_height": 1})
    with pytest.raises(ValueError, match="camera_height"):
        TwinConfig(camera_height=-1.0)
    with pytest.raises(ValueError, match="between the clipping planes"):
        TwinConfig(camera_height=2.0)
    with pytest.raises(ValueError, match="seed"):
        Singulation3DEnv().reset(seed=-1)


def test_without_pybullet_the_error_says_what_to_install():
    """import singlib stays free of PyBullet; the twin's import, and making its id, fail in one line naming the
    extra."""
    code = ("import sys; sys.modules['pybullet'] = None\n"
            "import gymnasium as gym, singlib\n"
            "try:\n    gym.make('singlib/Singulation3D-v0')\n"
            "except ImportError as error:\n    print(error)\n"
            "import singlib.twin\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    message = 'singlib.twin needs PyBullet: pip install "singlib[twin]"'
    assert run.returncode == 1 and message in run.stdout
    assert run.stderr.strip().splitlines()[-1] == f"ImportError: {message}"


# --- the committed fidelity record --------------------------------------------------------------------------------

RECORD = ROOT / "results" / "twin" / "fidelity.json"


def twin_section() -> str:
    text = (ROOT / "environment.md").read_text(encoding="utf-8")
    start = text.index("\n## 3D twin\n")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else len(text)]


def test_the_fidelity_record_is_committed_with_its_digest():
    record = read_json(RECORD, "twin fidelity record")          # checks the .sha256 sidecar
    assert record["format"] == "singlib.twin_fidelity/1" and len(record["records"]) >= 500
    assert record["twin_config"] == TwinConfig().to_dict() and record["world_config"] == CONFIG.to_dict()
    assert (ROOT / "figures" / "twin_fidelity.png").is_file()


NUMBER = re.compile(r"(?<![\w.])[−+-]?\d+(?:\.\d+)?(?![\w])")


def numbers_of(text: str) -> list[str]:
    """The numbers of a Markdown passage, inline code left out, signs dropped."""
    return [n.replace("−", "-").lstrip("+-") for n in NUMBER.findall(re.sub(r"`[^`]*`", " ", text))]


def measured_part() -> str:
    text = twin_section()
    return text[text.index("### Measured"):]


EVALUATIONS = ROOT / "results" / "twin" / "evaluations"


def quotable() -> set[str]:
    """The numbers the measured part may quote: the fidelity record's and the twin evaluations', as the scripts
    format them."""
    return (load_experiment("twin_fidelity").doc_numbers(read_json(RECORD, "twin fidelity record"))
            | load_experiment("twin_evaluation").doc_numbers(EVALUATIONS))


def test_the_twin_evaluations_are_committed_on_the_2d_evaluations_scenes():
    from singlib.evaluation import load_results

    for policy in ("random", "es", "les"):
        results = load_results(EVALUATIONS / f"{policy}.json")                # checks the digest
        flat = load_results(ROOT / "results" / "paper" / "evaluations" / f"{policy}.json")
        assert [r["scene_seed"] for r in results["records"]] == [r["scene_seed"] for r in flat["records"]]
        assert results["twin_config"] == TwinConfig().to_dict() and results["against_2d"]["pairs"] == 200


def test_environment_md_quotes_the_fidelity_record():
    """Every number of the section's measured part is one the records give (as the scripts format them)."""
    allowed = quotable()
    numbers = numbers_of(measured_part())
    assert len(numbers) >= 30
    assert [n for n in numbers if n not in allowed] == []


def test_changing_a_quoted_number_is_caught():
    """The check above can fail: a quoted decimal changed in its last digit is reported (unless the change happens to
    give another number of the records)."""
    allowed = quotable()
    text, caught = measured_part(), 0
    for match in NUMBER.finditer(re.sub(r"`[^`]*`", lambda m: " " * len(m.group()), text)):
        number = match.group()
        if "." not in number:
            continue
        changed = number[:-1] + str((int(number[-1]) + 5) % 10)
        if changed.lstrip("+-−") in allowed:
            continue
        edited = text[:match.start()] + changed + text[match.end():]
        assert changed.lstrip("+-−") in [n for n in numbers_of(edited) if n not in allowed]
        caught += 1
    assert caught >= 20


# --- every policy in both worlds (results/twin/results.md) ----------------------------------------------------------
TWIN_RESULTS = ROOT / "results" / "twin"
UNTIED = ("not_evaluated", "seeds_with_records")
"""What the report reads from the agents' folders rather than from the records (which seeds have a folder, which
lack a committed actor): a committed actor that is not evaluated yet changes these, not the measured part."""


def twin_report():
    module = load_experiment("twin_evaluation")
    committed = ROOT / "results" / "paper" / "evaluations"
    return module, module.build_report(EVALUATIONS, module.available_policies(), committed)


def test_the_twin_report_is_what_the_script_makes_of_the_records():
    """results/twin/results.json and results.md are experiments/twin_evaluation.py's report of the committed
    evaluations (each loaded with its digest): no hand-typed number."""
    from singlib.files import json_text, plain

    module, report = twin_report()
    committed = read_json(TWIN_RESULTS / "results.json", "twin results")
    rebuilt = json.loads(json_text(plain(report)))
    assert {k: v for k, v in committed.items() if k not in UNTIED} == {k: v for k, v in rebuilt.items()
                                                                       if k not in UNTIED}
    measured = (TWIN_RESULTS / "results.md").read_text(encoding="utf-8").split("## What was evaluated")[0]
    assert measured == module.report_markdown(report).split("## What was evaluated")[0]
    assert len(report["rows"]) >= 6 and {"random", "es", "les", "rl_shipped"} <= {r["name"] for r in report["rows"]}


def test_each_actor_is_paired_with_its_own_2d_evaluation():
    """Every 3D evaluation is paired scene by scene with the 2D evaluation of the same file (digest) on the same 200
    scenes; where the committed 2D record is of the same actor, the recomputed 2D side plays its very episodes."""
    from singlib.evaluation import load_results

    _, report = twin_report()
    for row in report["rows"]:
        twin, flat = (load_results(ROOT / row[f"file_{w}"]) for w in ("3d", "2d"))
        assert [r["scene_seed"] for r in twin["records"]] == [r["scene_seed"] for r in flat["records"]]
        assert len(twin["records"]) == 200 and twin["against_2d"]["file"] == row["file_2d"]
        assert all(len(r["push_stats"]) == r["pushes"] for res in (twin, flat) for r in res["records"])
        if row["model"] is not None:
            assert twin["model_digest"] == flat["model_digest"] == row["model_digest"]
        check = flat["committed_2d"]
        if row["model"] is None or not row["name"].endswith("_shipped"):      # the same file as the committed record
            assert check["differing_scenes"] == 0 and check["same_actions"], row["name"]


def test_a_fixed_actor_is_tested_over_scenes_and_a_method_only_over_two_seeds_a_side():
    _, report = twin_report()
    assert all(r["paired"]["unit"] == "scenes" and r["paired"]["pairs"] == 200 for r in report["rows"])
    assert all("no method claim" in s["unit"] for s in report["shaping"])
    for test in report["method_tests"]:
        assert test["unit"] == "training seeds" and len(test["seeds_a"]) >= 2 and len(test["seeds_b"]) >= 2
    for pair in report["single_actor_pairs"]:
        assert min(len(pair["seeds_a"]), len(pair["seeds_b"])) < 2


def test_the_push_kinds_are_measured_on_pushes_that_show_them():
    """The push measures see what they name: a push that hits nothing misses; a box set down on its side is tipped."""
    module = load_experiment("twin_evaluation")
    before = {"boxes": [(0.0, 0.0, 0.0, 0.02, 0.015, 0.01)], "terminal": None}
    after = {"boxes": [(0.001, 0.0, 0.0, 0.02, 0.015, 0.01)], "terminal": None,
             "push": {"theta": 0.0, "distance": 0.05}}
    env = SingulationEnv()
    env.reset(seed=1)
    measures = module.push_measures(before, after, (0.0, 0.0), env, CONFIG)
    assert module.episode_kinds({"push_stats": [measures]}) == {"missed": 1, "slid_past": 0, "overshot": 0,
                                                                 "tipped": 0}
    world = World3D([Box(0.0, 0.0, 0.0, *TARGET)])
    pybullet.resetBasePositionAndOrientation(world.bodies[0], [0, 0, 0.02],
                                             pybullet.getQuaternionFromEuler([math.pi / 2, 0, 0]),
                                             physicsClientId=world.cid)

    class Twin:
        sim = world

    assert module.tilts(Twin())[0] > 80
    world.close()
