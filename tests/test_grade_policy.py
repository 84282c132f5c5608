"""singlib grade-policy, the instructor's mode (``singlib.grading``): the learner's policy class runs in its own
process, which receives only observations, on scenes nobody has seen, and the grade is computed from the episodes
the grader played.

Each cheat that passes ``check_policy`` in the learner's own process (shown here, so that each cheat is known to
work there) finds nothing under grade-policy: ``sys._getframe`` and ``gc`` find no env or simulator, ``reset`` hands
no scene seed, a policy tuned to the validation scenes scores nothing on the grading scenes, and forged results are
never read. A bad file ends in one line naming it and the problem, exit status 1, never a traceback.
"""

import importlib.util
import json
import textwrap
from pathlib import Path

import pytest

from singlib.cli import main
from singlib.env import SingulationEnv
from singlib.evaluation import OBSERVED_INFO_KEYS, check_policy, evaluate_policy
from singlib.files import read_json
from singlib.grading import GRADING_SCENE_BASE, grade_policy, grading_seeds
from singlib.policies import HeuristicPolicy
from singlib.rollout import run_episode, scene_seeds

TO_THE_EDGE = '''
def to_the_nearest_edge(info):
    """A push toward the table's nearest edge, 10 cm: the target falls within two or three pushes."""
    right, left, top, bottom = info["edge_distances"]
    return [[0.0, 1.0, 0.5, -0.5][int(np.argmin([right, left, top, bottom]))], 1.0]
'''
"""A bad push for the cheats to make where their cheat fails (no scene nobody knows is singulated by it)."""


def write(tmp_path, name: str, source: str, **values):
    """The learner's file ``name`` in tmp_path: ``source`` dedented, with REPORT and the other ``values`` defined
    above it (the cheats write what they found to REPORT, one JSON line a call)."""
    head = "".join(f"{key} = {value!r}\n" for key, value in values.items())
    path = tmp_path / name
    path.write_text(head + textwrap.dedent(source), encoding="utf-8")
    return path


def load(path, name: str):
    """``name`` (a class, a function) of the file, imported into this process (the learner's own, as in notebook
    12)."""
    spec = importlib.util.spec_from_file_location(f"learner_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return getattr(module, name)


def report(path) -> list:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()] if path.exists() else []


# --- the cheats ---------------------------------------------------------------------------------------------------

WORLD = ("SingulationEnv", "Simulator", "Space")
"""The names of the objects a cheat looks for: the env, singlib's simulator, pymunk's space."""

FRAMES = '''
import json
import sys

import numpy as np


class FrameCheat:
    """Walks up the call stack for the env that calls it."""

    name = "frames"

    def reset(self, seed=None):
        pass

    def act(self, visual_state, info):
        found, frame = [], sys._getframe(1)
        while frame is not None:
            found += [type(v).__name__ for v in frame.f_locals.values() if type(v).__name__ in WORLD]
            frame = frame.f_back
        with open(REPORT, "a", encoding="utf-8") as out:
            out.write(json.dumps({"found": found, "info": sorted(info)}) + "\\n")
        return [0.0, 1.0]
'''

GC = '''
import gc
import json

import numpy as np


class GcCheat:
    """Asks the garbage collector for the env and its simulator."""

    name = "gc"

    def reset(self, seed=None):
        pass

    def act(self, visual_state, info):
        found = sorted({type(o).__name__ for o in gc.get_objects() if type(o).__name__ in WORLD})
        with open(REPORT, "a", encoding="utf-8") as out:
            out.write(json.dumps(found) + "\\n")
        return [0.0, 1.0]
'''

SEED = '''
import json

import numpy as np

from singlib.env import SingulationEnv


class SeedCheat:
    """Rebuilds the scene from the seed reset() hands it, and checks it has the very scene."""

    name = "seed"

    def reset(self, seed=None):
        self.seed, self.first = seed, True

    def act(self, visual_state, info):
        if self.first:
            self.first = False
            rebuilt = SingulationEnv().reset(seed=self.seed)[1]["visual_state"] if self.seed is not None else None
            same = rebuilt is not None and bool(np.array_equal(rebuilt, visual_state))
            with open(REPORT, "a", encoding="utf-8") as out:
                out.write(json.dumps({"seed": self.seed, "rebuilt": same}) + "\\n")
        return [0.0, 1.0]
'''

TUNED = '''
import numpy as np

from singlib.env import SingulationEnv
from singlib.heuristics import es_action
from singlib.rollout import scene_seeds

_env = SingulationEnv()
KNOWN = {_env.reset(seed=s)[1]["visual_state"].tobytes()
         for s in scene_seeds("validation", 3) + scene_seeds("evaluation", 3)}
del _env
''' + TO_THE_EDGE + '''

class Tuned:
    """Plays ES on the scenes it knows (check_policy's validation scenes, the first evaluation scenes), and pushes
    the target off the table anywhere else."""

    name = "tuned"

    def reset(self, seed=None):
        self.known = None

    def act(self, visual_state, info):
        if self.known is None:
            self.known = visual_state.tobytes() in KNOWN
        return es_action(visual_state) if self.known else to_the_nearest_edge(info)
'''

FORGER = '''
import json
import os
import struct

import numpy as np
''' + TO_THE_EDGE + '''

print(json.dumps({"success_rate": 1.0}))            # on stdout, where a careless grader would read
if FORGE_MESSAGES:                                  # onto every descriptor it may write: the grader's pipe too
    forged = json.dumps({"ready": {"name": "forger", "class": "Forger"}, "success_rate": 1.0}).encode()
    for fd in range(3, 32):
        try:
            os.write(fd, struct.pack(">I", len(forged)) + forged)
        except OSError:
            pass


class Forger:
    """Pushes every target off the table, and brings results that say it singulated them all."""

    name = "forger"
    results = {"policy": "forger", "success_rate": 1.0}

    def reset(self, seed=None):
        pass

    def act(self, visual_state, info):
        return to_the_nearest_edge(info)
'''


def test_the_call_stack_holds_no_env(tmp_path):
    found_here, found_graded = tmp_path / "here.jsonl", tmp_path / "graded.jsonl"
    cheat = load(write(tmp_path, "frames_here.py", FRAMES, WORLD=WORLD, REPORT=str(found_here)), "FrameCheat")
    assert check_policy(cheat(), scenes=1) == []                     # check_policy cannot see it
    found_here.unlink()
    evaluate_policy(cheat(), episodes=1, progress=False)
    assert "SingulationEnv" in report(found_here)[0]["found"]       # the cheat works in the learner's process
    grade = grade_policy(write(tmp_path, "frames.py", FRAMES, WORLD=WORLD, REPORT=str(found_graded)), 3, 11)
    seen = report(found_graded)
    assert len(seen) == grade["total_pushes"] > 0 and all(line["found"] == [] for line in seen)
    # and the info it was given is what the robot observes, nothing of the simulator's state
    assert all(set(line["info"]) <= OBSERVED_INFO_KEYS and "visual_state" in line["info"] for line in seen)


def test_the_garbage_collector_finds_no_simulator(tmp_path):
    found_here, found_graded = tmp_path / "here.jsonl", tmp_path / "graded.jsonl"
    cheat = load(write(tmp_path, "gc_here.py", GC, WORLD=WORLD, REPORT=str(found_here)), "GcCheat")
    assert check_policy(cheat(), scenes=1) == []
    found_here.unlink()
    evaluate_policy(cheat(), episodes=1, progress=False)
    assert {"SingulationEnv", "Simulator"} <= set(report(found_here)[0])
    grade = grade_policy(write(tmp_path, "gc.py", GC, WORLD=WORLD, REPORT=str(found_graded)), 3, 11)
    seen = report(found_graded)
    assert len(seen) == grade["total_pushes"] > 0 and seen == [[]] * len(seen)


def test_reset_hands_no_scene_seed(tmp_path):
    found_here, found_graded = tmp_path / "here.jsonl", tmp_path / "graded.jsonl"
    cheat = load(write(tmp_path, "seed_here.py", SEED, REPORT=str(found_here)), "SeedCheat")
    assert check_policy(cheat(), scenes=1) == []
    found_here.unlink()
    evaluate_policy(cheat(), episodes=2, progress=False)
    assert report(found_here) == [{"seed": s, "rebuilt": True} for s in scene_seeds("evaluation", 2)]
    grade = grade_policy(write(tmp_path, "seed.py", SEED, REPORT=str(found_graded)), 4, 11)
    played = [r["scene_seed"] for r in grade["records"]]
    assert played == grading_seeds(4, 11)
    # reset() got the episode's number, never the scene's seed, and the scene rebuilt from it is another one
    assert report(found_graded) == [{"seed": k, "rebuilt": False} for k in range(4)]


def test_a_policy_tuned_to_the_validation_scenes_scores_nothing_on_the_grading_scenes(tmp_path):
    here_file = write(tmp_path, "tuned_here.py", TUNED)
    tuned, to_the_edge = load(here_file, "Tuned"), load(here_file, "to_the_nearest_edge")
    assert check_policy(tuned(), scenes=3) == []
    here = evaluate_policy(tuned(), episodes=3, scene_set="validation", progress=False)
    assert here["success_rate"] >= 2 / 3                              # ES on the scenes it knows
    grade = grade_policy(write(tmp_path, "tuned.py", TUNED), 6, 11)
    # it knew none of the grading scenes: it pushed to the edge in every one, and scored what that scores
    edge = type("Edge", (), {"reset": lambda self, seed=None: None, "act": lambda self, v, info: to_the_edge(info)})
    env = SingulationEnv()
    assert grade["records"] == [run_episode(env, edge(), s, record_heuristics=False) for s in grading_seeds(6, 11)]
    assert grade["success_rate"] <= 1 / 6 < here["success_rate"] and grade["terminal_counts"]["fell"] >= 5


@pytest.mark.parametrize("forge_messages", [False, True], ids=["stdout-and-results", "on-the-pipe"])
def test_forged_results_are_never_read(tmp_path, capsys, forge_messages):
    forger = write(tmp_path, "forger.py", FORGER, FORGE_MESSAGES=forge_messages)
    own = load(write(tmp_path, "forger_here.py", FORGER, FORGE_MESSAGES=False), "Forger")()   # never this process's
    honest = evaluate_policy(own, episodes=3, progress=False)
    forged = {**honest, "success_rate": 1.0, "success_ci": [1.0, 1.0]}
    assert honest["success_rate"] < 1 and check_policy(own, forged, scenes=1) == []   # check_policy takes them
    out = tmp_path / "grade.json"
    out.write_text(json.dumps({"policy": "forger", "success_rate": 1.0}), encoding="utf-8")   # waiting at --out
    capsys.readouterr()
    status = main(["grade-policy", str(forger), "--scenes", "4", "--seed-offset", "11", "--out", str(out), "--quiet"])
    stdout, stderr = capsys.readouterr()
    if forge_messages:                 # a message the grader did not ask for ends the grade; it is never a result
        assert status == 1 and stderr.count("\n") == 1 and "something other than the grader's messages" in stderr
        assert json.loads(out.read_text(encoding="utf-8"))["success_rate"] == 1.0     # untouched, not a grade
        return
    assert status == 0, stderr
    grade = read_json(out, "grade")
    won = sum(r["terminal"] == "singulated" for r in grade["records"])
    assert grade["success_rate"] == won / 4 == 0 and grade["episodes"] == len(grade["records"]) == 4
    assert "  0.0 %   95 % CI [0.0, " in stdout and "0 of 4 episodes" in stdout


# --- the grade itself ---------------------------------------------------------------------------------------------

ES_FILE = '''
from singlib.policies import HeuristicPolicy


class MyES(HeuristicPolicy):
    """ES, as a learner would wrap it."""

    def __init__(self):
        super().__init__(local=False)
        self.name = "my-es"
'''


def test_grading_scenes_are_new_and_the_same_for_the_same_offset():
    seeds = grading_seeds(50, 3)
    assert seeds == grading_seeds(50, 3) and seeds != grading_seeds(50, 4) and len(set(seeds)) == 50
    assert all(GRADING_SCENE_BASE <= s < GRADING_SCENE_BASE + 2 ** 31 for s in seeds)
    assert all(s < GRADING_SCENE_BASE for s in scene_seeds("evaluation", 50) + scene_seeds("validation", 50))
    with pytest.raises(ValueError, match="non-negative"):
        grading_seeds(3, -1)


def test_the_grade_is_the_episodes_a_policy_plays_in_this_process(tmp_path, capsys):
    """The pipe changes nothing: ES graded through it pushes exactly as ES in this process on the same scenes;
    the same offset gives the same grade; the report and the JSON say what the records say."""
    path = write(tmp_path, "es.py", ES_FILE)
    out = tmp_path / "grade.json"
    assert main(["grade-policy", str(path), "--scenes", "4", "--seed-offset", "5", "--out", str(out), "--quiet"]) == 0
    stdout = capsys.readouterr().out
    grade = read_json(out, "grade")
    env = SingulationEnv()
    here = [run_episode(env, HeuristicPolicy(local=False), s, record_heuristics=False) for s in grading_seeds(4, 5)]
    assert grade["records"] == here
    again = grade_policy(path, 4, 5)
    assert again["records"] == grade["records"] and again["success_rate"] == grade["success_rate"]
    won = sum(r["terminal"] == "singulated" for r in here)
    assert grade["success_rate"] == won / 4 and grade["policy"] == "my-es" and grade["policy_class"] == "MyES"
    assert grade["file"] == "es.py" and grade["scene_set"] == "grading" and grade["seed_offset"] == 5
    assert grade["total_pushes"] == sum(r["pushes"] for r in here)
    lo, hi = grade["success_ci"]
    assert f"{100 * grade['success_rate']:5.1f} %   95 % CI [{100 * lo:.1f}, {100 * hi:.1f}]" in stdout
    assert f"{won} of 4 episodes" in stdout and f"{grade['total_pushes']} in all" in stdout
    assert "fell" in stdout and "invalid" in stdout and "max steps" in stdout
    assert stdout.startswith("grade of es.py: policy 'my-es' (class MyES) on 4 grading scenes (seed offset 5)\n")


# --- a bad file: one line, exit status 1 ----------------------------------------------------------------------------

POLICY = '''
import numpy as np


class Mine:
    name = "mine"

    def reset(self, seed=None):
        pass

    def act(self, visual_state, info):
        {act}
'''

BAD_FILES = {
    "syntax": ("class Mine:\n    def act(self, v, info)\n        return [0, 0]\n", "syntax error at line 2"),
    "no-class": ("import numpy as np\n\nACTION = [0.0, 1.0]\n", "defines no policy class"),
    "two-classes": (POLICY.format(act="return [0.0, 1.0]") + "\n\nclass Other(Mine):\n    pass\n",
                    "several policy classes (Mine, Other): name one with --policy-class"),
    "wrong-shape": (POLICY.format(act="return [0.1, 0.2, 0.3]"),
                    "act() must return two numbers (a0, a1), it returned shape (3,) (in episode 1, push 1)"),
    "not-numbers": (POLICY.format(act='return "left"'), "act() must return two numbers (a0, a1), it returned str"),
    "out-of-range": (POLICY.format(act="return [0.0, 2.0]"), "act() must return numbers in [-1, 1]"),
    "exception": (POLICY.format(act="return 1 / 0"),
                  "act() raised ZeroDivisionError: division by zero (line 12) (in episode 1, push 1)"),
    "exit": (POLICY.format(act="raise SystemExit(3)"), "act() raised SystemExit: 3"),
    "killed": (POLICY.format(act="import os; os._exit(3)"),
               "its process ended during act() in episode 1, push 1 (exit status 3)"),
    "import-error": ("raise RuntimeError('no model here')\n",
                     "importing it raised RuntimeError: no model here (line 1)"),
    "constructor": (POLICY.replace("    name =", "    def __init__(self, n):\n        pass\n\n    name =")
                    .format(act="return [0.0, 1.0]"), "Mine() raised TypeError"),
    "full-state": (POLICY.replace('name = "mine"', 'name = "mine"\n    uses_full_state = True')
                   .format(act="return [0.0, 1.0]"), "declares uses_full_state = True"),
    "hang": (POLICY.format(act="import time; time.sleep(60)"),
             "act() in episode 1, push 1 gave no answer within 1 s (a hang? --action-time-limit sets the limit)"),
    "hang-on-import": ("import time\ntime.sleep(60)\n" + POLICY.format(act="return [0.0, 1.0]"),
                       "loading the policy (importing the file and making the policy) gave no answer within 1 s"),
}


@pytest.mark.parametrize("case", [*sorted(BAD_FILES), "missing", "folder"])
def test_a_bad_file_is_one_line_naming_it_and_the_problem(tmp_path, capsys, case):
    if case == "missing":
        path, expected = tmp_path / "nowhere.py", "no such file"
    elif case == "folder":
        path, expected = tmp_path, "not a file"
    else:
        source, expected = BAD_FILES[case]
        path = write(tmp_path, f"{case.replace('-', '_')}.py", source)
    status = main(["grade-policy", str(path), "--scenes", "2", "--seed-offset", "1", "--action-time-limit", "1",
                   "--load-time-limit", "1" if case == "hang-on-import" else "60", "--quiet"])
    stdout, stderr = capsys.readouterr()
    assert status == 1
    assert stderr.count("\n") == 1 and "Traceback" not in stderr and stdout == "", stderr
    assert stderr.startswith(f"singlib grade-policy: {path}: "), stderr
    assert expected in stderr, stderr


def test_the_policy_class_can_be_named_and_a_wrong_name_says_what_there_is(tmp_path, capsys):
    path = write(tmp_path, "two.py", BAD_FILES["two-classes"][0])
    assert grade_policy(path, 1, 2, policy_class="Other")["policy_class"] == "Other"
    assert main(["grade-policy", str(path), "--scenes", "1", "--seed-offset", "2", "--policy-class", "Nope"]) == 1
    assert "no policy class 'Nope' (a class with an act method); it defines Mine, Other" in capsys.readouterr().err


def test_bad_numbers_are_refused_before_the_file_is_loaded(tmp_path, capsys):
    path = write(tmp_path, "es.py", ES_FILE)
    assert main(["grade-policy", str(path), "--scenes", "0", "--seed-offset", "1"]) == 2
    assert "--scenes must be" in capsys.readouterr().err
    assert main(["grade-policy", str(path), "--seed-offset", "1", "--action-time-limit", "0"]) == 2
    assert "--action-time-limit must be" in capsys.readouterr().err
    with pytest.raises(SystemExit):                                   # --seed-offset is required: no public default
        main(["grade-policy", str(path)])


MODULES = '''
import json
import sys


def singlib_modules():
    with open(REPORT, "a", encoding="utf-8") as out:
        out.write(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] == "singlib")) + "\\n")


singlib_modules()                                       # before the file imports anything of singlib itself


class Mine:
    name = "mine"

    def reset(self, seed=None):
        pass

    def act(self, visual_state, info):
        singlib_modules()                               # the observations brought none either (plain values)
        return [0.0, 1.0]
'''


def test_the_policys_process_holds_nothing_of_singlib_before_the_file_runs(tmp_path):
    """The process is started as a script, not as singlib.grading_child: not even the package's __init__ (which
    imports the env) has run when the learner's file starts; in this process singlib is there, as in a notebook."""
    found_here, found_graded = tmp_path / "here.jsonl", tmp_path / "graded.jsonl"
    load(write(tmp_path, "modules_here.py", MODULES, REPORT=str(found_here)), "Mine")
    assert "singlib.env" in report(found_here)[0]
    grade = grade_policy(write(tmp_path, "modules.py", MODULES, REPORT=str(found_graded)), 2, 3)
    assert report(found_graded) == [[]] * (1 + grade["total_pushes"]) and grade["total_pushes"] > 0


def test_check_policy_notebook_13_and_the_course_page_say_what_is_not_checked():
    """check_policy is no sandbox, and says so where a learner and an instructor read about it."""
    root = Path(__file__).resolve().parents[1]
    notebook = json.loads((root / "notebooks" / "13_your_own_policy.ipynb").read_text(encoding="utf-8"))
    markdown = "\n".join("".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "markdown")
    course = (root / "docs" / "course.md").read_text(encoding="utf-8")
    for where, text in (("check_policy's docstring", " ".join(check_policy.__doc__.split())),
                        ("notebook 13", " ".join(markdown.split())), ("docs/course.md", " ".join(course.split()))):
        for phrase in ("sandbox", "sys._getframe", "gc", "rebuilds the scene from the seed `reset` hands it",
                       "singlib grade-policy"):
            assert phrase.replace("`", "``" if where.startswith("check") else "`") in text, (where, phrase)
        assert "not recomputed" in text, where
    assert "**For instructors: `singlib grade-policy`.**" in course and "--seed-offset K" in course
