"""How faithful is the 2D world? The same scenes and the same single pushes in the 2D world and in its 3D twin.

    OMP_NUM_THREADS=1 python experiments/twin_fidelity.py [--pushes 500] [--seed 1] \
        [--out results/twin/fidelity.json] [--figure figures/twin_fidelity.png]

Needs PyBullet (``pip install "singlib[twin]"``). For each of --pushes scenes (``singlib.rollout.scene_seeds``: the
evaluation scenes of --seed, the first 200 of them the 2D evaluation's), both worlds are reset to the same scene
(``singlib/Singulation-v0`` and ``singlib/Singulation3D-v0`` draw it from the same seed) and play the same push,
the first action the random policy takes on that scene (``singlib.policies.RandomPolicy``, reseeded per scene).
Measured:

* **the initial scene's views**: the IoU of the target masks M of the two worlds, the IoU of their obstacle pixels
  (V = 1) and the mean absolute difference of their heightmaps H (over the pixels where either world sees a box),
  with the twin's depth camera (perspective, the paper's geometry) and, to tell physics from camera, with the 2D
  world's exact renderer on the twin's settled boxes;
* **the push's outcome**: the target's displacement (mm) and rotation (deg) in each world, their differences, the
  endings of both, boxes that tipped in 3D, and how far apart the two worlds' scenes are after the push (IoU of the
  exact renders);
* **the cost**: each push's (and reset's) wall and CPU time in both worlds, side by side in this one process, one
  core: pushes per second and the ratio of the twin's time to the 2D world's.

Writes strict JSON with its SHA-256 (--out; the summary, the cost and every push's record; its digest goes into the
folder's SHA256SUMS where the folder is sealed, else into a sidecar) and the figure of the distributions (--figure).
The measures are deterministic for a seed (the timings are not). Takes about 3 minutes for 500 pushes on one busy
core: run it again rather than resume it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import sys
import time
from importlib.metadata import version
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from singlib.config import REPRODUCTION, SingulationConfig
from singlib.env import SingulationEnv
from singlib.files import atomic_write_json, check_writable, reseal
from singlib.observation import OBSTACLE, heightmap_and_mask
from singlib.policies import RandomPolicy
from singlib.rollout import scene_seeds

try:
    from singlib.twin import Singulation3DEnv, TwinConfig, tilt_of, yaw_of
except ImportError as error:          # one line: the extra is missing
    sys.exit(f"twin_fidelity: {error}")

FORMAT = "singlib.twin_fidelity/1"
TIPPED = math.radians(10)
"""A 3D box counts as tipped when its own z axis is farther than this from vertical (rad)."""


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks; 1 when both are empty."""
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def height_error(a: np.ndarray, b: np.ndarray) -> float:
    """Mean |a - b| (m) over the pixels where either heightmap sees a box (0 when neither does)."""
    seen = (a > 0) | (b > 0)
    return float(np.abs(a - b)[seen].mean()) if seen.any() else 0.0


def view_measures(h2, m2, v2, h3, m3, v3) -> dict:
    """Target-mask IoU, obstacle-pixel IoU and height error (mm) of one world's views against the other's."""
    return {"target_iou": iou(m2, m3), "obstacle_iou": iou(v2 == OBSTACLE, v3 == OBSTACLE),
            "height_error_mm": 1000 * height_error(h2, h3)}


def exact_views(boxes, config):
    """H, M and V of boxes by the 2D world's exact renderer (orthographic, pixel centres)."""
    heights, mask = heightmap_and_mask(boxes, config)
    codes = np.where(heights > 0, OBSTACLE, 0.0)
    codes[mask] = 0.5
    return heights, mask, codes


def timed(call):
    """(result, wall seconds, CPU seconds of this process) of call()."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = call()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def target_pose_3d(env3) -> tuple[float, float, float, float]:
    """The twin's target: x, y (m), yaw of its own x axis (rad), tilt (rad); where it left the table if it fell."""
    world = env3.sim
    if not world.on_table[0]:
        box = world.box(0)
        return box.x, box.y, box.yaw, math.nan
    (x, y, _), orientation = world.pose(0)
    return x, y, yaw_of(orientation), tilt_of(orientation)


def measure(scene_seed: int, env2: SingulationEnv, env3: Singulation3DEnv) -> dict:
    """One scene in both worlds: its views, then one random push in each. Returns the push's record (m, rad)."""
    config = env2.config
    (_, info2), reset2_wall, reset2_cpu = timed(lambda: env2.reset(seed=scene_seed))
    (_, info3), reset3_wall, reset3_cpu = timed(lambda: env3.reset(seed=scene_seed))
    views2 = (info2["heightmap"], info2["target_mask"], info2["visual_state"])
    camera = view_measures(*views2, info3["heightmap"], info3["target_mask"], info3["visual_state"])
    exact = view_measures(*views2, *exact_views(env3.sim.boxes(), config))
    policy = RandomPolicy()
    policy.reset(scene_seed)
    action = policy.act(info2["visual_state"], info2)
    before2 = env2.sim.boxes()[0]
    before3 = target_pose_3d(env3)
    obstacles2, obstacles3 = info2["obstacles"], info3["obstacles"]
    (_, _, _, _, after2), step2_wall, step2_cpu = timed(lambda: env2.step(action))
    (_, _, _, _, after3), step3_wall, step3_cpu = timed(lambda: env3.step(action))
    target2 = env2.sim.boxes()[0]
    x3, y3, yaw3, tilt3 = target_pose_3d(env3)
    tipped = [i for i in env3.sim.obstacle_indices() if tilt_of(env3.sim.pose(i)[1]) > TIPPED]
    final = view_measures(*exact_views(env2.sim.boxes(), config), *exact_views(env3.sim.boxes(), config))
    return {
        "scene_seed": scene_seed, "action": [float(a) for a in action], "obstacles": obstacles2,
        "obstacles_3d": obstacles3, "settled_3d_at_reset": bool(info3["scene"]["settled"]),
        "camera": camera, "exact": exact,
        "displacement_2d": [target2.x - before2.x, target2.y - before2.y],
        "displacement_3d": [x3 - before3[0], y3 - before3[1]],
        "rotation_2d": math.remainder(target2.yaw - before2.yaw, 2 * math.pi),
        "rotation_3d": math.remainder(yaw3 - before3[2], 2 * math.pi),
        "target_tilt_3d": tilt3, "obstacles_tipped_3d": len(tipped),
        "ending_2d": str(after2["terminal"]) if after2["terminal"] else None,
        "ending_3d": str(after3["terminal"]) if after3["terminal"] else None,
        "obstacles_fell_2d": obstacles2 - after2["obstacles"], "obstacles_fell_3d": obstacles3 - after3["obstacles"],
        "settled_2d": bool(after2["settled"]), "settled_3d": bool(after3["settled"]),
        "sim_steps_2d": int(after2["sim_steps"]), "sim_steps_3d": int(after3["sim_steps"]),
        "after_push": final,
        "seconds": {"reset_2d": [reset2_wall, reset2_cpu], "reset_3d": [reset3_wall, reset3_cpu],
                    "push_2d": [step2_wall, step2_cpu], "push_3d": [step3_wall, step3_cpu]},
    }


PROBE_TARGET = (0.03, 0.015, 0.01)
"""Half-extents (m) of the lone box of the off-axis probe."""
PROBE_YAWS = (0.0, 0.15, 0.3, 0.6, 1.0, 1.3)
"""Its yaws (rad) against the push, which runs along +x through its centre."""


def off_axis_probe(env2: SingulationEnv, env3: Singulation3DEnv, distance: float = 0.06) -> list[dict]:
    """A lone box pushed through its centre at an angle to its sides, in both worlds: how far it turns (deg).

    The finger's flat face meets a corner first, off the push's line, and the box turns. Where sliding and turning
    share one friction limit (Coulomb friction over the contact patch, 3D), a sliding box turns readily; the 2D
    world brakes them with two joints, each at its full limit, so its boxes turn less.
    """
    rows = []
    action = [0.0, 2 * (distance - env2.config.push_distance_range[0]) / np.ptp(env2.config.push_distance_range) - 1]
    for yaw in PROBE_YAWS:
        scene = [{"x": -0.05, "y": 0.0, "yaw": yaw, "half_extents": PROBE_TARGET}]
        turned = {}
        for name, env in (("2d", env2), ("3d", env3)):
            env.reset(options={"objects": scene})
            env.step(action)
            final = env.sim.boxes()[0].yaw if name == "2d" else target_pose_3d(env)[2]
            turned[name] = math.degrees(math.remainder(final - yaw, 2 * math.pi))
        rows.append({"yaw_deg": math.degrees(yaw), "rotation_2d_deg": turned["2d"], "rotation_3d_deg": turned["3d"]})
    return rows


def settings_probe(config: SingulationConfig, twin: TwinConfig) -> dict:
    """The two solver settings of the twin against PyBullet's defaults, measured: what each choice buys.

    substeps: a lone box (``PROBE_TARGET``) pushed 10 cm through its centre along its length, in four directions,
    with ``twin.substeps`` and with 1: the largest sideways drift (mm) and turn (deg). solver_residual: how far
    (um) boxes of three unhugged scenes move in the second after reset with ``twin.solver_residual`` and with
    PyBullet's default 1e-7.
    """
    out = {}
    for label, variant in (("chosen", twin), ("one", dataclasses.replace(twin, substeps=1))):
        env = Singulation3DEnv(config, observation="float", twin=variant)
        drift, turn = 0.0, 0.0
        for theta in (0.0, math.pi / 3, -2.5, 2.0):
            env.reset(options={"objects": [{"x": -0.05, "y": 0.0, "yaw": theta, "half_extents": PROBE_TARGET}]})
            env.step([theta / math.pi, 1.0])
            x, y, yaw, _ = target_pose_3d(env)
            u = np.array([math.cos(theta), math.sin(theta)])
            drift = max(drift, abs(np.array([x + 0.05, y]) @ np.array([-u[1], u[0]])))
            turn = max(turn, abs(math.remainder(yaw - theta, 2 * math.pi)))
        env.close()
        out[f"substeps_{label}"] = {"substeps": variant.substeps, "max_sideways_mm": 1000 * drift,
                                    "max_turn_deg": math.degrees(turn)}
    for label, variant in (("chosen", twin), ("default", dataclasses.replace(twin, solver_residual=1e-7))):
        env = Singulation3DEnv(config, observation="float", twin=variant)
        moved = 0.0
        for seed in (0, 3, 5):
            env.reset(seed=seed)
            world = env.sim
            before = [world.pose(i)[0] for i in range(len(world.bodies)) if world.on_table[i]]
            world.step(round(1 / config.time_step))
            after = [world.pose(i)[0] for i in range(len(world.bodies)) if world.on_table[i]]
            moved = max(moved, max(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(before, after, strict=True)))
        env.close()
        out[f"residual_{label}"] = {"solver_residual": variant.solver_residual, "max_moved_um_in_a_second": 1e6 * moved}
    return out


def summary(values) -> dict:
    """n, mean, median, 5th and 95th percentiles, min and max of finite values (None without any)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"n": 0, "mean": None, "median": None, "p05": None, "p95": None, "min": None, "max": None}
    return {"n": int(x.size), "mean": float(x.mean()), "median": float(np.median(x)),
            "p05": float(np.percentile(x, 5)), "p95": float(np.percentile(x, 95)), "min": float(x.min()),
            "max": float(x.max())}


def pushes_compared(records: list[dict]) -> list[dict]:
    """The pushes after which the target is on the table in both worlds (a fallen target's pose means nothing)."""
    return [r for r in records if "fell" not in (r["ending_2d"], r["ending_3d"])]


def push_measures(r: dict) -> dict:
    """A push's outcome in both worlds: displacement lengths (mm), their vector difference (mm), rotations (deg)."""
    d2, d3 = np.array(r["displacement_2d"]), np.array(r["displacement_3d"])
    return {"displacement_2d_mm": 1000 * float(np.hypot(*d2)), "displacement_3d_mm": 1000 * float(np.hypot(*d3)),
            "displacement_difference_mm": 1000 * float(np.hypot(*(d3 - d2))),
            "rotation_2d_deg": math.degrees(r["rotation_2d"]), "rotation_3d_deg": math.degrees(r["rotation_3d"]),
            "abs_rotation_2d_deg": abs(math.degrees(r["rotation_2d"])),
            "abs_rotation_3d_deg": abs(math.degrees(r["rotation_3d"])),
            "rotation_difference_deg": abs(math.degrees(math.remainder(r["rotation_3d"] - r["rotation_2d"],
                                                                       2 * math.pi)))}


def summarise(records: list[dict]) -> dict:
    """The record's summary: the initial views, the pushes, the endings and the cost."""
    views = {kind: {name: summary([r[kind][name] for r in records]) for name in records[0][kind]}
             for kind in ("camera", "exact", "after_push")}
    compared = pushes_compared(records)
    measures = [push_measures(r) for r in compared]
    pushes = {name: summary([m[name] for m in measures]) for name in measures[0]}
    d2 = np.array([m["displacement_2d_mm"] for m in measures])
    d3 = np.array([m["displacement_3d_mm"] for m in measures])
    r2 = np.array([m["rotation_2d_deg"] for m in measures])
    r3 = np.array([m["rotation_3d_deg"] for m in measures])
    pushes["displacement_correlation"] = float(np.corrcoef(d2, d3)[0, 1])
    pushes["rotation_correlation"] = float(np.corrcoef(r2, r3)[0, 1])
    pushes["compared"] = len(compared)
    endings = {}
    for r in records:
        key = f"{r['ending_2d'] or 'continues'} -> {r['ending_3d'] or 'continues'}"
        endings[key] = endings.get(key, 0) + 1
    same = sum(r["ending_2d"] == r["ending_3d"] for r in records)
    tilts = [r["target_tilt_3d"] for r in records]
    return {
        "initial_views": {"camera": views["camera"], "exact": views["exact"]},
        "after_push_exact": views["after_push"],
        "pushes": pushes,
        "endings": {"counts": dict(sorted(endings.items())), "same": same, "same_fraction": same / len(records)},
        "tipping_3d": {"targets": sum(t > TIPPED for t in tilts if math.isfinite(t)),
                       "pushes_with_an_obstacle_tipped": sum(r["obstacles_tipped_3d"] > 0 for r in records),
                       "threshold_deg": math.degrees(TIPPED)},
        "settle": {"unsettled_2d": sum(not r["settled_2d"] for r in records),
                   "unsettled_3d": sum(not r["settled_3d"] for r in records),
                   "unsettled_3d_at_reset": sum(not r["settled_3d_at_reset"] for r in records)},
        "cost": cost(records),
    }


def cost(records: list[dict]) -> dict:
    """Pushes (and resets) per second of each world and the twin / 2D time ratios, wall and CPU clocks."""
    out = {}
    for what in ("push", "reset"):
        for clock, column in (("wall", 0), ("cpu", 1)):
            t2 = np.array([r["seconds"][f"{what}_2d"][column] for r in records])
            t3 = np.array([r["seconds"][f"{what}_3d"][column] for r in records])
            out[f"{what}_{clock}"] = {
                "per_second_2d": float(len(t2) / t2.sum()), "per_second_3d": float(len(t3) / t3.sum()),
                "mean_seconds_2d": float(t2.mean()), "mean_seconds_3d": float(t3.mean()),
                "ratio_of_means": float(t3.sum() / t2.sum()),
                "ratio_median": float(np.median(t3 / np.maximum(t2, 1e-9)))}
    return out


def draw(record: dict, path: Path) -> None:
    """The figure: the initial views' agreement and the push outcomes of both worlds, 2 x 3 panels."""
    records = record["records"]
    compared = [push_measures(r) for r in pushes_compared(records)]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5))
    ax = axes[0, 0]
    bins = np.linspace(0, 1, 41)
    ax.hist([r["camera"]["target_iou"] for r in records], bins=bins, alpha=0.7, label="depth camera (perspective)")
    ax.hist([r["exact"]["target_iou"] for r in records], bins=bins, alpha=0.7, label="twin's boxes, exact render")
    ax.set(xlabel="IoU of the target mask M, 3D vs 2D", ylabel="scenes", title="initial scene: M")
    ax.legend(fontsize=8, loc="upper left")
    ax = axes[0, 1]
    errors = [r["camera"]["height_error_mm"] for r in records], [r["exact"]["height_error_mm"] for r in records]
    bins = np.linspace(0, max(max(e) for e in errors) * 1.02, 41)
    ax.hist(errors[0], bins=bins, alpha=0.7, label="depth camera")
    ax.hist(errors[1], bins=bins, alpha=0.7, label="exact render")
    ax.set(xlabel="mean |H 3D - H 2D| over box pixels (mm)", ylabel="scenes", title="initial scene: H")
    ax.legend(fontsize=8)
    ax = axes[0, 2]
    counts = record["summary"]["endings"]["counts"]
    names = list(counts)
    bars = ax.barh(range(len(names)), [counts[n] for n in names])
    ax.bar_label(bars, fontsize=8, padding=2)
    ax.set_yticks(range(len(names)), [n.replace("max_steps", "15 pushes") for n in names], fontsize=8)
    ax.set(xlabel="pushes", title="ending after the push: 2D -> 3D")
    ax = axes[1, 0]
    d2 = [m["displacement_2d_mm"] for m in compared]
    d3 = [m["displacement_3d_mm"] for m in compared]
    top = max(max(d2), max(d3)) * 1.05
    ax.scatter(d2, d3, s=6, alpha=0.5)
    ax.plot([0, top], [0, top], color="k", lw=0.8)
    ax.set(xlabel="target displacement 2D (mm)", ylabel="target displacement 3D (mm)",
           title="the same push: displacement", xlim=(0, top), ylim=(0, top))
    ax = axes[1, 1]
    r2 = [m["rotation_2d_deg"] for m in compared]
    r3 = [m["rotation_3d_deg"] for m in compared]
    top = max(np.abs(r2).max(), np.abs(r3).max()) * 1.05
    ax.scatter(r2, r3, s=6, alpha=0.5)
    ax.plot([-top, top], [-top, top], color="k", lw=0.8)
    ax.set(xlabel="target rotation 2D (deg)", ylabel="target rotation 3D (deg)", title="the same push: rotation",
           xlim=(-top, top), ylim=(-top, top))
    ax = axes[1, 2]
    differences = ([m["displacement_difference_mm"] for m in compared],
                   [m["rotation_difference_deg"] for m in compared])
    bins = np.linspace(0, max(max(d) for d in differences) * 1.02, 41)
    ax.hist(differences[0], bins=bins, alpha=0.7, label="|displacement 3D - 2D| (mm)")
    ax.hist(differences[1], bins=bins, alpha=0.7, label="|rotation 3D - 2D| (deg)")
    ax.set(xlabel="difference between the worlds", ylabel="pushes", title="the same push: 3D - 2D")
    ax.legend(fontsize=8)
    n, m = len(records), len(compared)
    fig.suptitle(f"2D world vs 3D twin (PyBullet): {n} scenes, one random push each ({m} with the target on the "
                 f"table in both)", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def doc_numbers(record: dict) -> set[str]:
    """The numbers environment.md's "3D twin" section may quote from this record, as it formats them: every
    number of the record but the per-push records (summary, probes, configs, machine) with 0 to 2 decimals, every
    fraction also as a percentage with one decimal, and the counts."""
    found = set()

    def visit(value):
        if isinstance(value, dict):
            for v in value.values():
                visit(v)
        elif isinstance(value, (list, tuple)):
            for v in value:
                visit(v)
        elif isinstance(value, bool) or value is None:
            return
        elif isinstance(value, int):
            found.add(str(value))
        elif isinstance(value, float) and math.isfinite(value):
            found.update({f"{value:.0f}", f"{value:.1f}", f"{value:.2f}"})
            if 0 <= value <= 1:
                found.add(f"{100 * value:.1f}")
    visit({key: value for key, value in record.items() if key != "records"})
    found.add(str(len(record["records"])))
    return {s.replace("-", "") for s in found} | found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pushes", type=int, default=500, help="scenes, one push each (default 500)")
    parser.add_argument("--seed", type=int, default=1, help="the scene set's seed (default 1, the evaluation's)")
    parser.add_argument("--out", type=Path, default=Path("results/twin/fidelity.json"))
    parser.add_argument("--figure", type=Path, default=Path("figures/twin_fidelity.png"))
    args = parser.parse_args(argv)
    if args.pushes < 2:
        parser.error(f"--pushes must be at least 2, got {args.pushes}")
    if args.seed < 0:
        parser.error(f"--seed must be a non-negative integer, got {args.seed}")
    try:
        check_writable(args.out, "fidelity record")
        check_writable(args.figure, "figure")
    except OSError as error:
        parser.error(str(error))
    config, twin = SingulationConfig(), TwinConfig()
    env2 = SingulationEnv(config, observation="float")
    env3 = Singulation3DEnv(config, observation="float", twin=twin)
    seeds = scene_seeds("evaluation", args.pushes, args.seed)
    load_before = os.getloadavg()
    started = time.perf_counter()
    records = []
    for i, scene_seed in enumerate(seeds):
        records.append(measure(scene_seed, env2, env3))
        if (i + 1) % 50 == 0 or i + 1 == len(seeds):
            elapsed = time.perf_counter() - started
            print(f"{i + 1}/{len(seeds)} pushes, {elapsed:.0f} s", flush=True)
    record = {
        "format": FORMAT,
        "command": f"python experiments/twin_fidelity.py --pushes {args.pushes} --seed {args.seed}",
        "scenes": {"set": "evaluation", "seed": args.seed, "count": len(seeds),
                   "of_the_2d_evaluation": min(len(seeds), REPRODUCTION.episodes)},
        "push_policy": "the random policy's first action on each scene (RandomPolicy reseeded by the scene seed)",
        "world_config": config.to_dict(), "twin_config": twin.to_dict(),
        "tipped_threshold_deg": math.degrees(TIPPED),
        "machine": {"python": platform.python_version(), "pybullet": version("pybullet"),
                    "pymunk": version("pymunk"), "cpus": os.cpu_count(), "threads": os.environ.get("OMP_NUM_THREADS"),
                    "load_average_before": list(load_before), "load_average_after": list(os.getloadavg()),
                    "seconds": time.perf_counter() - started},
        "summary": summarise(records),
        "off_axis_probe": {"half_extents": list(PROBE_TARGET), "push_distance": 0.06,
                           "pushes": off_axis_probe(env2, env3)},
        "settings_probe": settings_probe(config, twin),
        "records": records,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    env3.close()
    atomic_write_json(args.out, record, digest=True)
    reseal(args.out.parent)                     # into results/twin's SHA256SUMS (a folder never sealed: a sidecar)
    draw(record, args.figure)
    s = record["summary"]
    camera, exact, pushes = s["initial_views"]["camera"], s["initial_views"]["exact"], s["pushes"]
    push_cost = s["cost"]["push_cpu"]
    print(f"initial M IoU: camera {camera['target_iou']['mean']:.2f}, exact render {exact['target_iou']['mean']:.2f}; "
          f"|displacement 3D - 2D| median {pushes['displacement_difference_mm']['median']:.1f} mm; "
          f"endings the same in {100 * s['endings']['same_fraction']:.1f} %; pushes/s 2D "
          f"{push_cost['per_second_2d']:.1f}, 3D {push_cost['per_second_3d']:.1f} (CPU)")
    print(f"wrote {args.out} and {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
