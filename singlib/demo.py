"""The demo (``singlib demo``): a few episodes pushed by a policy, drawn as a strip of frames per episode.

With ``gif=True`` (``singlib demo --gif``) every episode is also written as an animated GIF of its
pushes, ``demo_<policy>_seed<S>.gif``, from the frames the env records (``singlib.render``).
"""

from __future__ import annotations

from pathlib import Path

from tqdm.auto import tqdm

from .agents import make_policy
from .config import SingulationConfig
from .env import SingulationEnv
from .files import atomic_open
from .render import write_gif
from .rollout import episode_frames


def run_episode_frames(env: SingulationEnv, policy, seed: int, max_frames: int = 16) -> tuple[list, list[str]]:
    """Run one episode; return the rendered frames (start + one per push) and a caption per frame."""
    policy.reset(seed)
    _, info = env.reset(seed=seed)
    frames, captions = [env.render()], [f"seed {seed}: start, {info['obstacles']} obstacles"]
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(policy.act(info["visual_state"], info))
        done = terminated or truncated
        if len(frames) < max_frames:
            frames.append(env.render())
            captions.append(f"push {info['pushes']}" + (f": {info['terminal']}" if done else ""))
    return frames, captions


def run_demo(episodes: int = 3, seed: int = 0, policy: str = "random", out: str | Path = "out",
             config: SingulationConfig | None = None, gif: bool = False) -> Path:
    """Run ``episodes`` episodes and save ``demo_<policy>.png`` in ``out``; returns the picture's path.

    gif: also write each episode (seeds seed, seed + 1, ...) as ``demo_<policy>_seed<S>.gif``.
    """
    import matplotlib  # here, not at the top: Agg (files only) must not replace a notebook's backend

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after the switch to Agg

    config = config or SingulationConfig()
    env = SingulationEnv(config, render_mode="rgb_array", render_size=256)
    agent = make_policy(policy, config, seed)
    rows = [run_episode_frames(env, agent, seed + i)
            for i in tqdm(range(episodes), desc=f"demo {policy}: episodes", unit="episode")]
    print(f"drawing {episodes} episodes ...", flush=True)
    columns = max(len(frames) for frames, _ in rows)
    fig, axes = plt.subplots(episodes, columns, figsize=(2.2 * columns, 2.4 * episodes), squeeze=False)
    for r, (frames, captions) in enumerate(rows):
        for c in range(columns):
            ax = axes[r, c]
            ax.axis("off")
            if c < len(frames):
                ax.imshow(frames[c])
                ax.set_title(captions[c], fontsize=8)
    fig.suptitle(f"singlib: {episodes} episodes, policy '{policy}'", fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"demo_{policy}.png"
    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=90)
    plt.close(fig)
    endings = [c[-1].split(": ")[-1] for _, c in rows]
    print(f"wrote {path} ({episodes} episodes: {', '.join(endings)})")
    if gif:
        recording = SingulationEnv(config, record_frames=True)
        for i in tqdm(range(episodes), desc=f"demo {policy}: GIFs", unit="episode"):
            frames, captions = episode_frames(recording, agent, seed + i)
            gif_path = write_gif(frames, out / f"demo_{policy}_seed{seed + i}.gif", captions)
            print(f"wrote {gif_path} ({len(frames)} frames, {frames[-1].time - frames[0].time:.1f} s simulated)")
    return path


if __name__ == "__main__":
    run_demo()
