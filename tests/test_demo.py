"""singlib.demo: one episode's frames and captions, as `singlib demo` draws them."""

from singlib.demo import run_episode_frames
from singlib.env import SingulationEnv
from singlib.policies import RandomPolicy


def test_an_episode_gives_its_start_then_one_frame_a_push_up_to_the_limit():
    env = SingulationEnv(render_mode="rgb_array", render_size=32)
    frames, captions = run_episode_frames(env, RandomPolicy(), seed=3, max_frames=3)
    assert len(frames) == len(captions) <= 3
    assert captions[0].startswith("seed 3: start, ") and captions[0].endswith(" obstacles")
    assert all(c.startswith("push ") for c in captions[1:])
    assert all(f.shape == (32, 32, 3) for f in frames)
