"""Notebook 06, training an agent: singulation, the shaped reward, the critic's target, the polyak update."""

from __future__ import annotations

import math

import numpy as np
import torch

from .. import ddpg, rewards, scene
from ..geometry import Box, footprint_distances
from ..terminal import Ending
from .compare import compare_exact, compare_lists_of_arrays, compare_numbers
from .framework import Exercise, bind
from .mistakes import Mistake
from .scenes import scenes

# singlib's functions these graders compare with, bound when this chapter is imported (the first check of notebook 06)
IS_SINGULATED = bind(scene, "is_singulated")
SHAPED_REWARD = bind(rewards, "shaped_reward")
CRITIC_TARGET = bind(ddpg, "critic_target")
SOFT_UPDATE = bind(ddpg, "soft_update")


def _singulation_cases():
    cases = [(boxes, 0.03) for _, boxes in scenes()]
    cases.insert(0, ([Box(0.0, 0.0, 0.0, 0.02, 0.01, 0.01)], 0.03))                # the target alone
    square = 0.0625                                                                  # exact in binary
    target = Box(0.0, 0.0, 0.0, square, square, 0.01)
    cases.append(([target, Box(0.25, 0.0, 0.0, square, square, 0.01)], 0.125))      # gap exactly 0.125: not >
    cases.append(([target, Box(0.25, 0.0, 0.0, square, square, 0.01)], 0.12))       # gap 0.125 > 0.12
    cases.append(([target, Box(0.1, 0.0, 0.3, square, square, 0.01)], 0.03))        # overlapping
    # a diamond whose corner points at the target: near by its corner, far by its centre
    cases.append(([Box(0.0, 0.0, 0.0, 0.02, 0.01, 0.01), Box(0.07, 0.0, math.pi / 4, 0.03, 0.03, 0.01)], 0.03))
    cases.append(([Box(0.0, 0.0, 0.0, 0.03, 0.005, 0.01), Box(0.0, 0.05, 0.0, 0.03, 0.005, 0.01),
                   Box(0.2, 0.2, 0.0, 0.01, 0.01, 0.01)], 0.03))                   # a far and a near obstacle
    # the obstacle with the nearest centre is 3.5 cm away, a wide one with a farther centre 2.5 cm
    cases.append(([Box(0.0, 0.0, 0.0, 0.01, 0.01, 0.01), Box(0.05, 0.0, 0.0, 0.005, 0.005, 0.01),
                   Box(0.0, 0.07, 0.0, 0.06, 0.035, 0.01)], 0.03))
    rng = np.random.default_rng(8)
    for _ in range(24):
        boxes = []
        for _ in range(int(rng.integers(2, 5))):
            length = rng.uniform(0.01, 0.03)
            boxes.append(Box(*rng.uniform(-0.08, 0.08, 2), rng.uniform(0, 2 * math.pi), length,
                             rng.uniform(0.005, length), 0.01))
        nearest = float(np.min(footprint_distances(boxes[0], boxes[1:])))
        cases.append((boxes, max(0.001, nearest + float(rng.choice([-0.003, 0.003])))))   # both sides of the line
    return cases


def _shaped_reward_cases():
    endings = [None, str(Ending.SINGULATED), str(Ending.FELL), str(Ending.INVALID), str(Ending.MAX_STEPS)]
    cases = [(0.3, 0.3, None, 15), (0.0, math.pi, None, 15), (math.pi / 2, 0.0, None, 15),
             (3.0, -3.0, None, 15), (0.5, -2.0, str(Ending.SINGULATED), 15), (0.5, -2.0, str(Ending.FELL), 15),
             (0.5, -2.0, str(Ending.INVALID), 15), (0.5, -2.0, str(Ending.MAX_STEPS), 15)]
    rng = np.random.default_rng(9)
    for _ in range(32):
        theta_p, theta_h = (float(v) for v in rng.uniform(-math.pi, math.pi, 2))
        cases.append((theta_p, theta_h, endings[int(rng.integers(0, len(endings)))], int(rng.choice([15, 10, 5]))))
    return cases


def _critic_target_reference(reward, terminated, truncated, next_q, gamma):
    """ddpg.critic_target (its ``done`` is terminated) with Q'(s', mu'(o')) given: the 'critic' hands back next_q,
    the 'actor' is unused."""
    y = CRITIC_TARGET(torch.as_tensor(np.asarray(reward, np.float64)),
                           torch.as_tensor(np.asarray(terminated, np.float64)),
                           next_actor_obs=torch.zeros(len(reward)),
                           next_full_state=torch.as_tensor(np.asarray(next_q, np.float64)),
                           actor_target=lambda obs: obs, critic_target_net=lambda state, action: state, gamma=gamma)
    return y.numpy()


def _critic_target_cases():
    def batch(rng, size, kind):
        reward = rng.choice([1.0, -1.0, -1 / 15, -1 / 30, -0.05], size)
        next_q = rng.normal(0, 1, size)
        if kind == "terminal":
            terminated, truncated = np.ones(size, bool), np.zeros(size, bool)
        elif kind == "truncated":
            terminated, truncated = np.zeros(size, bool), np.ones(size, bool)
        elif kind == "ongoing":
            terminated, truncated = np.zeros(size, bool), np.zeros(size, bool)
        else:
            ending = rng.integers(0, 3, size)               # 0 ongoing, 1 terminated, 2 truncated
            terminated, truncated = ending == 1, ending == 2
        return reward, terminated, truncated, next_q

    rng = np.random.default_rng(10)
    cases = [(*batch(rng, 6, "mixed"), 0.9), (*batch(rng, 5, "terminal"), 0.9), (*batch(rng, 5, "truncated"), 0.9),
             (*batch(rng, 5, "ongoing"), 0.9), (*batch(rng, 1, "truncated"), 0.9), (*batch(rng, 4, "mixed"), 0.0)]
    cases += [(*batch(rng, int(rng.integers(1, 33)), "mixed"), float(rng.choice([0.9, 0.99, 0.5])))
              for _ in range(24)]
    return cases


def _soft_update_reference(target_params, online_params, polyak):
    """ddpg.soft_update (the conventional direction) on modules holding these parameters; the new targets."""
    target = torch.nn.ParameterList([torch.nn.Parameter(torch.tensor(p, dtype=torch.float64)) for p in target_params])
    online = torch.nn.ParameterList([torch.nn.Parameter(torch.tensor(p, dtype=torch.float64)) for p in online_params])
    SOFT_UPDATE(target, online, polyak, "conventional")
    return [p.detach().numpy().copy() for p in target]


def _soft_update_cases():
    rng = np.random.default_rng(11)

    def params(shapes):
        return [rng.normal(0, 1, s) for s in shapes]

    cases = []
    for polyak in (0.999, 0.9, 0.5, 0.0, 1.0):
        shapes = [(3, 2), (2,)]
        cases.append((params(shapes), params(shapes), polyak))
    for _ in range(15):
        shapes = [tuple(int(v) for v in rng.integers(1, 6, int(rng.integers(1, 3)))) for _ in range(rng.integers(1, 4))]
        cases.append((params(shapes), params(shapes), float(rng.choice([0.999, 0.995, 0.9, 0.25]))))
    return cases


# --------------------------------------------------------------------------- the mistakes they recognise
def _singulated_by_centres(boxes, distance):
    """The boxes as discs: centre distance minus the two half-lengths."""
    target = boxes[0]
    return all(math.hypot(b.x - target.x, b.y - target.y) - b.half_length - target.half_length > distance
               for b in boxes[1:])


def _singulated_from_the_nearest_centre(boxes, distance):
    """Only the obstacle whose centre is nearest the target's is measured."""
    if len(boxes) == 1:
        return True
    target = boxes[0]
    nearest = min(boxes[1:], key=lambda b: math.hypot(b.x - target.x, b.y - target.y))
    return bool(footprint_distances(target, [nearest])[0] > distance)


def _gap_exactly_the_distance(args, expected, obtained):
    boxes, distance = args
    return len(boxes) > 1 and float(np.min(footprint_distances(boxes[0], boxes[1:]))) == distance


def _step_error(theta_p, theta_h):
    return (1 - math.cos(abs(theta_h - theta_p))) / 2


def _reward(theta_p, theta_h, ending, max_steps, step_cost):
    """+1 / -1 at the ends, step_cost(e) / (2 T) for every other push."""
    if ending == "singulated":
        return 1.0
    if ending == "fell":
        return -1.0
    return step_cost(_step_error(theta_p, theta_h)) / (2 * max_steps)


def _invalid_like_a_fall(args, expected, obtained):
    return args[2] == "invalid" and compare_numbers(-1.0, obtained) is None


def _truncated_ends_too(reward, terminated, truncated, next_q, gamma):
    return reward + gamma * (1 - (np.asarray(terminated) | np.asarray(truncated))) * next_q


def _truncated_for_terminated(reward, terminated, truncated, next_q, gamma):
    return reward + gamma * (1 - np.asarray(truncated, float)) * next_q


def _not_discounted(reward, terminated, truncated, next_q, gamma):
    return reward + (1 - np.asarray(terminated, float)) * next_q


def _polyak_of_the_online_net(target_params, online_params, polyak):
    pairs = zip(target_params, online_params, strict=True)
    return [polyak * online + (1 - polyak) * target for target, online in pairs]


def _copy_of_the_online_net(target_params, online_params, polyak):
    return list(online_params)


EXERCISES = [
    Exercise(
        "is_singulated", "06_training_an_agent",
        "True or False (a bool): is the target (boxes[0]) farther than distance (m) from every other box's "
        "footprint (the exact distance between the rotated rectangles, 0 when they touch or overlap)?",
        ("boxes", "distance"), IS_SINGULATED, _singulation_cases, compare_exact,
        ("measure between footprints (the rotated rectangles), not between centres, and check every obstacle, "
         "not only the nearest centre; a gap exactly equal to distance is not farther.",
         "a footprint is the polygon of box.corners(); the distance between two footprints is the shortest "
         "distance between the two polygons (0 when they touch or overlap); a target alone is singulated.",
         "shapely.distance(shapely.Polygon(boxes[0].corners()), shapely.Polygon(box.corners())) > distance for "
         "every other box (or geometry.footprint_distances); True for a target alone."),
        mistakes=(
            Mistake("the gap equals distance exactly here, and equal is not farther",
                    "compare with > distance, not >=.",
                    looks_like=_gap_exactly_the_distance),
            Mistake("what the obstacle with the nearest centre alone gives: every obstacle counts",
                    "a wide obstacle with a farther centre can come nearer: measure the footprint distance to every "
                    "other box (all(...) over boxes[1:]).",
                    answer=_singulated_from_the_nearest_centre),
            Mistake("what the centres give (the boxes as discs): footprints are rotated rectangles",
                    "measure between the footprints' polygons (box.corners()), not between centres minus sizes: a "
                    "corner can reach far beyond a half-length.",
                    answer=_singulated_by_centres))),
    Exercise(
        "shaped_reward", "06_training_an_agent",
        "The RL-ES / RL-LES reward of one push (the paper's equations 2-3), one number: +1 if ending is "
        "'singulated', -1 if 'fell', else (-1 - e) / (2 max_steps) with e = (1 - cos|theta_h - theta_p|) / 2.",
        ("theta_p", "theta_h", "ending", "max_steps"), SHAPED_REWARD, _shaped_reward_cases, compare_numbers,
        ("an ordinary push costs between 1 / (2 T) (along the heuristic) and 1 / T (opposite it): the closer to "
         "the heuristic, the cheaper; 'invalid' and 'max_steps' are ordinary pushes here, None means the episode "
         "goes on.",
         "+1 for 'singulated' and -1 for 'fell'; every other push costs (-1 - e) / (2 max_steps), where the error "
         "e between the push and the heuristic is in [0, 1].",
         "e = (1 - cos(abs(theta_h - theta_p))) / 2, in [0, 1]; reward = (-1 - e) / (2 * max_steps) unless "
         "ending is 'singulated' (+1) or 'fell' (-1)."),
        mistakes=(
            Mistake("-1 for an invalid push: in this reward an invalid push is an ordinary one, (-1 - e) / (2 T)",
                    "only 'singulated' (+1) and 'fell' (-1) have their own reward; 'invalid', 'max_steps' and None "
                    "all cost (-1 - e) / (2 max_steps).",
                    looks_like=_invalid_like_a_fall),
            Mistake("an aligned push costs more than an opposite one: the error e adds to the cost, (-1 - e)",
                    "the cost grows with the error: (-1 - e) / (2 T), so that following the heuristic is cheaper.",
                    answer=lambda *args: _reward(*args, lambda e: -1 + e)),
            Mistake("the error counted twice: e = (1 - cos|theta_h - theta_p|) / 2 has a half, it lies in [0, 1]",
                    "e = (1 - cos(...)) / 2: 0 along the heuristic, 1 opposite it.",
                    answer=lambda *args: _reward(*args, lambda e: -1 - 2 * e)))),
    Exercise(
        "critic_target", "06_training_an_agent",
        "The critic's target y = r + gamma (1 - terminated) Q'(s', mu'(o')) of a batch, an array (B,) (any "
        "array-like), with next_q = Q'(s', mu'(o')) given: only a terminated transition has nothing after it, never "
        "a truncated one (a time limit).",
        ("reward", "terminated", "truncated", "next_q", "gamma"), _critic_target_reference, _critic_target_cases,
        compare_numbers,
        ("a time limit is not the end of the world: bootstrap through a truncated transition as through an "
         "ordinary one; only terminated ones have nothing after them.",
         "turn terminated into numbers (1.0 or 0.0); the next value next_q is discounted by gamma and counts only "
         "where terminated is 0.",
         "y = reward + gamma * (1 - terminated) * next_q, with terminated as floats; truncated is not used."),
        library=(CRITIC_TARGET,),
        mistakes=(
            Mistake("no bootstrap through truncated transitions: a time limit is not the end of the episode",
                    "(1 - terminated) alone: truncated transitions are bootstrapped like ordinary ones.",
                    answer=_truncated_ends_too),
            Mistake("(1 - truncated) where (1 - terminated) belongs",
                    "the transitions with nothing after them are the terminated ones: (1 - terminated).",
                    answer=_truncated_for_terminated),
            Mistake("the next value is not discounted: multiply it by gamma",
                    "y = reward + gamma * (1 - terminated) * next_q: gamma discounts one step.",
                    answer=_not_discounted))),
    Exercise(
        "soft_update", "06_training_an_agent",
        "The polyak (soft) update of the target network: a new list of new arrays (any array-like), each polyak * "
        "target + (1 - polyak) * online; leave target_params and online_params unchanged (no in-place update).",
        ("target_params", "online_params", "polyak"), _soft_update_reference, _soft_update_cases,
        compare_lists_of_arrays,
        ("the target keeps polyak (0.999) of itself and moves only 1 - polyak of the way toward the online net "
         "(the released code swapped the two); build new arrays rather than writing into the given ones.",
         "one new array per parameter, from the target's array t and the online net's o of that parameter: a "
         "weighted average of the two with weights polyak (for t) and 1 - polyak (for o).",
         "[polyak * t + (1 - polyak) * o for t, o in zip(target_params, online_params)]: the arithmetic makes new "
         "arrays; t *= polyak would change the input."),
        library=(SOFT_UPDATE,),
        mistakes=(
            Mistake("the weights swapped (the released code's direction): the target keeps polyak of itself, not of "
                    "the online net",
                    "polyak (0.999) goes with the target's own array t: polyak * t + (1 - polyak) * o.",
                    answer=_polyak_of_the_online_net),
            Mistake("a copy of the online net: the target moves only 1 - polyak of the way toward it",
                    "with polyak = 0.999 the new target is almost the old one: polyak * t + (1 - polyak) * o.",
                    answer=_copy_of_the_online_net))),
]
