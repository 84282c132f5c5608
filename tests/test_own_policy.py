"""A policy of the learner's own (notebook 13): evaluated on the evaluation scenes and checked for its interface and
its honesty (``singlib.evaluation.evaluate_policy``, ``check_policy``)."""

import numpy as np
import pytest

from singlib.evaluation import ObservedInfo, check_policy, evaluate, evaluate_policy
from singlib.policies import HeuristicPolicy, Policy
from singlib.rollout import scene_seeds


class Straight(Policy):
    """Always pushes the target toward +x, 10 cm."""

    name = "straight"

    def act(self, visual_state, info):
        return np.array([0.0, 1.0], np.float32)


class Peeking(Straight):
    name = "peeking"

    def act(self, visual_state, info):
        x = info["full_state"][0]               # the simulator's exact target pose
        return np.array([-1.0 if x > 0 else 0.0, 1.0], np.float32)


class DeclaredPeeking(Peeking):
    name = "declared"
    uses_full_state = True


class Unseeded(Straight):
    name = "unseeded"

    def __init__(self):
        self.rng = np.random.default_rng()      # not reseeded in reset(seed): another push every run

    def act(self, visual_state, info):
        return self.rng.uniform(-1, 1, 2)


class OutOfRange(Straight):
    name = "far"

    def act(self, visual_state, info):
        return np.array([0.0, 2.0])


def test_an_honest_policy_passes_and_its_results_are_on_the_evaluation_scenes():
    results = evaluate_policy(Straight(), episodes=4, progress=False)
    assert [r["scene_seed"] for r in results["records"]] == scene_seeds("evaluation", 4)
    assert results["uses_full_state"] is False and 0 <= results["success_rate"] <= 1
    assert check_policy(Straight(), results, scenes=1) == []


def test_a_heuristic_as_an_object_gives_the_numbers_of_the_named_evaluation():
    mine = evaluate_policy(HeuristicPolicy(local=False), episodes=3, progress=False)
    named = evaluate("es", episodes=3, workers=1, progress=False)
    assert [r["actions"] for r in mine["records"]] == [r["actions"] for r in named["records"]]
    assert mine["success_rate"] == named["success_rate"]


def test_peeking_at_the_full_state_is_refused_unless_declared():
    problems = check_policy(Peeking(), scenes=1)
    assert len(problems) == 1 and "privileged" in problems[0] and "full_state" in problems[0]
    with pytest.raises(KeyError, match="uses_full_state = True"):
        evaluate_policy(Peeking(), episodes=1, progress=False)
    results = evaluate_policy(DeclaredPeeking(), episodes=2, progress=False)
    assert results["uses_full_state"] is True
    assert check_policy(DeclaredPeeking(), results, scenes=1) == []


def test_interface_seeding_range_and_foreign_results_are_reported():
    assert any("reset(" in p for p in check_policy(Unseeded(), scenes=1))
    assert any("[-1, 1]" in p for p in check_policy(OutOfRange(), scenes=1))
    assert any("no act()" in p for p in check_policy(type("Nameless", (), {"name": "x", "reset": print})()))
    assert any("needs a name" in p for p in check_policy(type("NoName", (Straight,), {"name": ""})(), scenes=1))
    other_scenes = evaluate_policy(Straight(), episodes=2, seed=5, scene_set="validation", progress=False)
    assert any("evaluation scenes" in p for p in check_policy(Straight(), other_scenes, scenes=1))
    declared = evaluate_policy(DeclaredPeeking(), episodes=1, progress=False)
    declared["policy"] = "straight"
    assert any("declaration" in p for p in check_policy(Straight(), declared, scenes=1))


def test_observed_info_withholds_the_privileged_entries():
    info = ObservedInfo({"visual_state": 1, "full_state": 2, "boxes": 3, "pushes": 0})
    assert set(info) == {"visual_state", "pushes"} and info.withheld == ["boxes", "full_state"]
    with pytest.raises(KeyError, match="withheld"):
        info.get("boxes")
    assert info.get("nothing", 7) == 7


def test_first_scenes_is_the_shorter_evaluation():
    from singlib.evaluation import first_scenes
    long, short = evaluate("les", episodes=5, workers=1, progress=False), evaluate("les", episodes=2, workers=1,
                                                                                    progress=False)
    cut = first_scenes(long, 2)
    assert cut["records"] == short["records"] and cut["success_rate"] == short["success_rate"]
    assert cut["episodes"] == 2 and cut["success_ci"] == short["success_ci"]
    with pytest.raises(ValueError, match="n must be in"):
        first_scenes(long, 6)
