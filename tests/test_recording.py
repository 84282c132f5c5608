"""Recorded pushes: frames at a steady rate of simulated time, and physics that does not notice the recording."""

import math

import numpy as np
import pytest

from singlib.env import SingulationEnv
from singlib.sim import FRAME_RATE, Frame

ACTIONS = [(0.0, 0.5), (0.5, 0.0), (-0.75, 1.0), (1.0, -0.5), (0.3, 0.3)]


def _body_state(sim) -> bytes:
    """Every pymunk body's position, angle and velocities, as raw bytes (a bit-for-bit fingerprint)."""
    rows = [(*o.body.position, o.body.angle, *o.body.velocity, o.body.angular_velocity, float(o.on_table))
            for o in sim.objects]
    return np.array(rows, dtype=np.float64).tobytes()


def _run(seed, record):
    env = SingulationEnv(record_frames=record)
    obs, info = env.reset(seed=seed)
    steps = []
    for action in ACTIONS:
        obs, reward, terminated, truncated, info = env.step(action)
        steps.append((obs["visual_state"].tobytes(), info["full_state"].tobytes(), reward, info["sim_steps"],
                      info["terminal"], _body_state(env.sim), env.sim.time))
        if terminated or truncated:
            break
    return steps, info


@pytest.mark.parametrize("seed", [0, 3, 11])
def test_recording_does_not_change_the_physics(seed):
    plain, plain_info = _run(seed, record=False)
    recorded, recorded_info = _run(seed, record=True)
    assert plain == recorded                       # observations, rewards, body states, time: bit for bit
    assert "frames" not in plain_info and len(recorded_info["frames"]) >= 2


def test_frames_are_evenly_spaced_in_simulated_time():
    env = SingulationEnv(record_frames=True)
    _, info = env.reset(seed=3)
    assert len(info["frames"]) == 1 and isinstance(info["frames"][0], Frame)
    start = info["frames"][0]
    assert start.finger is None and len(start.boxes) == info["obstacles"] + 1
    _, _, _, _, info = env.step([0.0, 0.5])
    frames = info["frames"]
    times = np.array([f.time for f in frames])
    interval = round(1 / (FRAME_RATE * env.config.time_step)) * env.config.time_step
    gaps = np.diff(times)
    np.testing.assert_allclose(gaps[:-1], interval, rtol=1e-9)    # the last frame is the settled state
    assert 0 < gaps[-1] <= interval + 1e-12
    assert 20 <= 1 / interval <= 30
    assert times[-1] - times[0] == pytest.approx(info["sim_steps"] * env.config.time_step)
    # The last frame is the state the observation shows, and the finger appears only during the stroke.
    last = frames[-1]
    assert [(b.x, b.y, b.yaw) for b in last.boxes] == [tuple(row[:3]) for row in info["boxes"]]
    assert last.finger is None
    with_finger = [f for f in frames if f.finger is not None]
    assert with_finger, "the stroke should be in the frames"
    stroke = np.array([f.finger[:2] for f in with_finger])
    p1, p2 = np.array(info["push"]["p1"]), np.array(info["push"]["p2"])
    along = (stroke - p1) @ (p2 - p1) / np.linalg.norm(p2 - p1) ** 2
    assert np.all(np.diff(along) > 0) and along[0] > 0 and 0.9 < along[-1] <= 1 + 1e-9   # p1 toward p2
    assert all(f.finger[2] == pytest.approx(math.atan2(*(p2 - p1)[::-1])) for f in with_finger)


def test_an_invalid_push_records_the_unchanged_table():
    env = SingulationEnv(record_frames=True)
    env.reset(seed=3)
    env.sim.start_recording()
    frames = env.sim.stop_recording()
    assert len(frames) == 1 and frames[0].boxes == tuple(env.sim.boxes())


def test_recording_misuse_is_reported():
    env = SingulationEnv()
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="without start_recording"):
        env.sim.stop_recording()
    with pytest.raises(ValueError, match="frame_rate must be positive"):
        env.sim.start_recording(frame_rate=0)


def test_an_episode_becomes_a_gif_and_an_inline_animation(tmp_path):
    from PIL import Image

    from singlib.agents import make_policy
    from singlib.render import animate_episode, show_episode, write_gif
    from singlib.rollout import episode_frames

    env = SingulationEnv(record_frames=True)
    frames, captions = episode_frames(env, make_policy("es"), scene_seed=0)
    assert len(frames) == len(captions) and captions[0] == "seed 0: start"
    assert captions[-1].startswith(f"push {env.pushes}: {env.terminal}")
    times = [f.time for f in frames]
    assert times == sorted(set(times))                     # no repeated frame where two pushes meet

    def shown(every):                                      # every n-th frame, and always the last one
        return len(range(0, len(frames), every)) + ((len(frames) - 1) % every != 0)

    path = write_gif(frames, tmp_path / "episode.gif", captions, size=128, every=2)
    with Image.open(path) as gif:
        assert gif.n_frames == shown(2) and gif.size == (128, 128)
    html = show_episode(frames, captions, every=3).data
    assert html.count("data:image/png;base64") == shown(3)
    animation = animate_episode(frames, captions, every=4)
    animation.save(tmp_path / "episode_mpl.gif", writer="pillow")
    with Image.open(tmp_path / "episode_mpl.gif") as gif:
        assert gif.n_frames == shown(4)
    with pytest.raises(ValueError, match="record_frames=True"):
        episode_frames(SingulationEnv(), make_policy("es"), scene_seed=0)
    with pytest.raises(ValueError, match="no frames"):
        write_gif([], tmp_path / "empty.gif")


def test_demo_writes_one_gif_per_episode(tmp_path, capsys):
    from PIL import Image

    from singlib.cli import main

    assert main(["demo", "--episodes", "2", "--seed", "3", "--policy", "es", "--gif", "--out", str(tmp_path)]) == 0
    gifs = sorted(p.name for p in tmp_path.glob("*.gif"))
    assert gifs == ["demo_es_seed3.gif", "demo_es_seed4.gif"]
    for name in gifs:
        with Image.open(tmp_path / name) as gif:
            assert gif.n_frames >= 3
    captured = capsys.readouterr()
    assert "demo_es_seed4.gif" in captured.out
    assert "demo es: episodes" in captured.err and "demo es: GIFs" in captured.err, "progress while it works"
