"""Scene generation: the distribution's rules, no overlaps, the singulation verdict, explicit scenes."""

import math

import numpy as np
import pytest

from singlib import SingulationConfig
from singlib.env import SingulationEnv
from singlib.geometry import Box, penetration_depths, rectangles_of
from singlib.scene import (boxes_from_dicts, draw_scene, is_singulated, random_scene, record_random_scene,
                           replay_scene)

CFG = SingulationConfig()


def max_overlap(boxes) -> float:
    depth = penetration_depths(rectangles_of(boxes), rectangles_of(boxes))
    np.fill_diagonal(depth, -np.inf)
    return float(depth.max(initial=-np.inf))


def test_no_two_footprints_overlap_by_more_than_a_millimetre_after_reset_over_200_seeds():
    env = SingulationEnv()
    worst, counts, hugged = -1.0, [], 0
    for seed in range(200):
        _, info = env.reset(seed=seed)
        boxes = env.sim.boxes()
        worst = max(worst, max_overlap(boxes))
        counts.append(len(boxes) - 1)
        hugged += info["scene"]["hugged"]
        assert not is_singulated(boxes, CFG.singulation_distance), "a singulated start must be redrawn"
        assert all(abs(b.x) <= CFG.half_workspace and abs(b.y) <= CFG.half_workspace for b in boxes)
    assert worst <= 0.001, worst
    assert 60 <= hugged <= 140, "about half the scenes are hugged"
    assert min(counts) >= 1 and max(counts) <= 13


def test_no_overlaps_after_pushes():
    env = SingulationEnv()
    rng = np.random.default_rng(1)
    worst = -1.0
    for seed in range(25):
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
            done = terminated or truncated
            worst = max(worst, max_overlap(env.sim.boxes()))
    assert worst <= 0.001, worst


def test_drawn_sizes_and_counts_follow_spec():
    rng = np.random.default_rng(0)
    lengths, widths, heights, n_drawn = [], [], [], []
    for _ in range(300):
        boxes, _ = draw_scene(rng, CFG)
        n_drawn.append(len(boxes) - 1)
        for b in boxes:
            lengths.append(b.half_length)
            widths.append(b.half_width)
            heights.append(b.half_height)
    lengths, widths, heights = map(np.array, (lengths, widths, heights))
    assert lengths.min() >= 0.01 and lengths.max() <= 0.03
    assert np.all(widths >= 0.01) and np.all(widths <= lengths)
    assert heights.min() >= 0.005 and heights.max() <= 0.02
    assert np.mean(heights) == pytest.approx(0.0125, abs=0.001)
    # Obstacles landing on the target are dropped, the rest kept: most scenes keep most of their 8-13.
    assert 7.5 <= np.mean(n_drawn) <= 11.5


def test_the_target_position_is_a_capped_half_normal_share_of_the_free_distance():
    from singlib.scene import draw_target
    rng = np.random.default_rng(5)
    shares = []
    for _ in range(2000):
        t = draw_target(rng, CFG)
        phi = math.atan2(t.y, t.x)
        free = CFG.half_workspace / max(abs(math.cos(phi)), abs(math.sin(phi))) - math.hypot(t.half_length,
                                                                                            t.half_width)
        shares.append(math.hypot(t.x, t.y) / free)
    shares = np.array(shares)
    assert shares.max() <= 1 + 1e-9
    assert np.mean(shares >= 1 - 1e-9) == pytest.approx(0.046, abs=0.015)  # P(|N(0, .5)| > 1)
    assert np.median(shares) == pytest.approx(0.5 * 0.6745, abs=0.03)        # median of |N(0, .5)|


def _brute_force_distance(a: Box, b: Box) -> float:
    """Polygon distance by brute force: the smallest point-to-segment distance over both polygons' edges."""
    pa, pb = a.corners(), b.corners()
    if penetration_depths(rectangles_of([a]), rectangles_of([b]))[0, 0] >= 0:
        return 0.0
    best = math.inf
    for points, poly in ((pa, pb), (pb, pa)):
        for p in points:
            for i in range(4):
                s, e = poly[i], poly[(i + 1) % 4]
                t = np.clip(np.dot(p - s, e - s) / np.dot(e - s, e - s), 0, 1)
                best = min(best, float(np.linalg.norm(p - (s + t * (e - s)))))
    return best


def test_singulation_verdict_agrees_with_an_exact_polygon_distance():
    rng = np.random.default_rng(2)
    agree = 0
    near_threshold = 0
    for _ in range(400):
        target = Box(0.0, 0.0, rng.uniform(0, 6.3), 0.02, 0.012, 0.01)
        gap = rng.uniform(0.0, 0.06)
        angle = rng.uniform(0, 6.3)
        other = Box((0.045 + gap) * math.cos(angle), (0.045 + gap) * math.sin(angle), rng.uniform(0, 6.3),
                    0.02, 0.01, 0.01)
        exact = _brute_force_distance(target, other)
        near_threshold += abs(exact - 0.03) < 0.005
        agree += is_singulated([target, other], 0.03) == (exact > 0.03)
    assert agree == 400 and near_threshold > 20


def test_singulation_at_the_threshold_through_the_env():
    for gap, expected in ((0.0295, None), (0.0305, "singulated")):
        env = SingulationEnv()
        # A long wall along y beside the target; pushing the target along -y keeps the gap along x.
        scene = [{"x": 0.0, "y": 0.0, "yaw": 0.0, "half_extents": (0.02, 0.02, 0.01)},
                 {"x": 0.02 + gap + 0.01, "y": 0.0, "yaw": math.pi / 2, "half_extents": (0.15, 0.01, 0.01)}]
        env.reset(options={"objects": scene})
        _, _, _, _, info = env.step([-0.5, -1.0])
        target, wall = info["boxes"]
        assert target[1] < -0.03, "the target moved along the wall"
        assert wall[0] - target[0] - 0.03 == pytest.approx(gap, abs=2e-4)
        assert info["terminal"] == expected


def test_random_scene_is_deterministic_per_seed():
    a, _ = random_scene(np.random.default_rng(11), CFG)
    b, _ = random_scene(np.random.default_rng(11), CFG)
    assert [x for x in a.boxes()] == [x for x in b.boxes()]


def _bodies(sim) -> list:
    """Every object's pose and velocities and whether it is on the table: the whole state a push starts from."""
    return [(o.on_table, tuple(o.body.position), o.body.angle, tuple(o.body.velocity), o.body.angular_velocity)
            for o in sim.objects]


def test_a_replayed_scene_has_the_bodies_of_the_recorded_one_bit_for_bit():
    hugged = removed = 0
    for seed in range(40):
        sim, facts, recipe = record_random_scene(np.random.default_rng(seed), CFG)
        again, facts_again = replay_scene(recipe, CFG)
        assert _bodies(again) == _bodies(sim), seed
        assert (again.time, again.steps, again.max_speed_seen) == (sim.time, sim.steps, sim.max_speed_seen)
        assert facts_again == facts
        hugged += facts["hugged"]
        removed += any(operation == "remove" for operation, _ in recipe.log)
        # The push from the replayed scene is the push from the recorded one (the contact cache came along).
        for world in (sim, again):
            world.push((recipe.boxes[0].x - 0.1, recipe.boxes[0].y), (recipe.boxes[0].x + 0.05, recipe.boxes[0].y))
            world.settle()
        assert _bodies(again) == _bodies(sim), seed
    assert hugged > 5 and removed > 0              # both kinds of logged operation were replayed


def test_random_scene_is_the_recorded_scene():
    sim, facts = random_scene(np.random.default_rng(5), CFG)
    recorded, recorded_facts, _ = record_random_scene(np.random.default_rng(5), CFG)
    assert _bodies(sim) == _bodies(recorded) and facts == recorded_facts


def test_a_simulator_log_refuses_a_push_and_an_unknown_operation():
    sim, _, _ = record_random_scene(np.random.default_rng(3), CFG)
    sim.start_log()
    with pytest.raises(RuntimeError, match=r"push\(\) while logging"):
        sim.push((0.0, 0.0), (0.01, 0.0))
    sim.stop_log()
    with pytest.raises(RuntimeError, match=r"stop_log\(\) without start_log"):
        sim.stop_log()
    with pytest.raises(ValueError, match="unknown operation 'teleport'"):
        sim.replay((("teleport", 1),))


GOOD = {"x": 0.0, "y": 0.0, "yaw": 0.0, "half_extents": (0.02, 0.01, 0.01)}


@pytest.mark.parametrize("objects, message", [
    ([], "non-empty"),
    ({"x": 0}, "non-empty"),
    ([{"x": 0.0, "y": 0.0, "half_extents": (0.02, 0.01, 0.01)}], r"target is missing field\(s\) \['yaw'\]"),
    ([GOOD, {"x": 0.1, "y": 0.0, "yaw": 0.0}], r"object 1 is missing field"),
    ([{**GOOD, "half_extents": (0.02, -0.01, 0.01)}], "at least 0.001 m"),
    ([GOOD, {**GOOD, "x": 0.1, "half_extents": (1e-300,) * 3}], "object 1: field 'half_extents' must be at least"),
    ([GOOD, {**GOOD, "x": 0.1, "half_extents": {"l": 0.01, "w": 0.01, "h": 0.01}}], "a list or tuple of three"),
    ([GOOD, {**GOOD, "x": 0.1, "half_extents": {0.01, 0.02, 0.03}}], "a list or tuple of three"),
    ([{**GOOD, "half_extents": (0.02, 0.01)}], "three finite numbers"),
    ([{**GOOD, "x": math.nan}], "'x' must be a finite number"),
    ([{**GOOD, "y": 0.3}], "off the table"),
    ([GOOD, {**GOOD, "x": 0.03}], "objects 0 and 1 overlap by 10.0 mm"),
    ([{**GOOD, "colour": "red"}], "unknown field"),
    ([GOOD] + [{**GOOD, "x": -0.2 + 0.05 * i, "y": 0.2} for i in range(14)], "at most"),
    ([{**GOOD, "x": True}], "'x' must be a finite number, got True"),
    ([GOOD, {**GOOD, "x": 0.1, "yaw": False}], "object 1: field 'yaw' must be a finite number"),
    ([{**GOOD, "half_extents": (0.02, 0.01, True)}], "three finite numbers"),
    ([{**GOOD, "half_extents": (0.001, 0.0015, 0.01)}], "smaller than 2.76 mm"),
    ([{**GOOD, "x": 0.25}], "off the table .* a target must lie wholly on it"),
    ([{**GOOD, "y": -0.235, "yaw": 0.7}], "a target must lie wholly on it"),
])
def test_bad_explicit_scenes_raise_a_clear_value_error(objects, message):
    with pytest.raises(ValueError, match=message):
        boxes_from_dicts(objects, CFG)
    with pytest.raises(ValueError, match=message):
        SingulationEnv().reset(options={"objects": objects})


def test_the_smallest_allowed_obstacle_is_simulated():
    env = SingulationEnv()
    env.reset(options={"objects": [GOOD, {**GOOD, "x": 0.1, "half_extents": (0.001, 0.001, 0.001)}]})
    _, _, terminated, truncated, _ = env.step([0.5, 0.0])          # the physics takes it: no assertion inside pymunk
    assert isinstance(terminated, bool) and isinstance(truncated, bool)


def test_explicit_scene_is_built_as_given_without_rejection():
    env = SingulationEnv()
    _, info = env.reset(options={"objects": [GOOD]})  # already singulated: allowed for explicit scenes
    assert info["obstacles"] == 0
    assert info["boxes"][0] == pytest.approx((0.0, 0.0, 0.0, 0.02, 0.01, 0.01))


def test_an_explicit_scene_singulated_at_reset_says_so_and_ends_at_the_first_push():
    env = SingulationEnv()
    _, info = env.reset(options={"objects": [GOOD]})
    assert info["scene"]["singulated"] is True and info["terminal"] is None
    _, reward, terminated, _, info = env.step([0.5, -1.0])
    assert terminated and info["terminal"] == "singulated" and reward == 1.0
    _, info = env.reset(options={"objects": [GOOD, {**GOOD, "x": 0.045}]})
    assert info["scene"]["singulated"] is False
    assert env.reset(seed=0)[1]["scene"]["singulated"] is False, "random scenes are never singulated at reset"


def test_the_smallest_allowed_target_is_seen_in_any_pose():
    least = CFG.pixel_size / math.sqrt(2) + 1e-6
    rng = np.random.default_rng(8)
    from singlib.observation import heightmap_and_mask
    for _ in range(300):
        target = Box(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(0, 2 * math.pi), least, least, 0.01)
        boxes_from_dicts([{"x": target.x, "y": target.y, "yaw": target.yaw, "half_extents": (least, least, 0.01)}])
        assert heightmap_and_mask([target], CFG)[1].any()
