"""Record one episode as a video: the reference replay or an SB3 PPO checkpoint, rendered in Rust.

``vividex render reference --out episode.mp4`` and ``examples/render_episode.py`` use
:func:`record_episode`. Videos are written with imageio (``.mp4`` needs the ``imageio-ffmpeg``
package, ``.gif`` does not).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["record_episode", "write_video"]


def write_video(frames: list[np.ndarray], out: str | os.PathLike, fps: int) -> Path:
    """Writes (H, W, 3) uint8 frames to ``out`` (.mp4 via imageio-ffmpeg, or .gif)."""
    import imageio.v2 as imageio

    out = Path(out).expanduser()
    suffix = out.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video path must end in .mp4 or .gif, got {str(out)!r}")
    if not frames:
        raise ValueError("no frames to write")
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError("writing .mp4 needs imageio-ffmpeg (pip install imageio-ffmpeg), or use .gif") from None
        imageio.mimwrite(out, frames, fps=fps, macro_block_size=1)
    else:
        imageio.mimwrite(out, frames, duration=1000.0 / fps, loop=0)
    return out


def record_episode(
    policy: str | os.PathLike,
    out: str | os.PathLike,
    *,
    seed: int = 0,
    data_dir: str | os.PathLike | None = None,
    env_kwargs: dict[str, Any] | None = None,
    trajectory: str | os.PathLike | None = None,
    object: str | None = None,
    mode: str = "test",
    stage: int = 2,
    camera: str | dict[str, Any] | None = None,
    size: tuple[int, int] = (480, 480),
    deterministic: bool = True,
) -> dict[str, Any]:
    """Runs one episode (reset with ``seed``) and writes its frames to ``out``.

    Args:
        policy: ``"reference"`` (replay the episode's augmented reference) or an SB3 PPO ``.zip`` /
            run directory (its env kwargs are read from its metadata, as ``vividex evaluate`` does).
        out: ``.mp4`` or ``.gif`` path.
        camera: ``None`` (a view from the far side of the table), ``"front"``, ``"left"``, ``"right"``
            or a camera dict (``pos`` and ``quat`` or ``target``).
        size: (width, height) of the frames.

    Returns:
        ``{"path", "frames", "fps", "episode_metrics"}``.
    """
    import gymnasium as gym

    import vividex_envs  # noqa: F401  (registers the env)
    from vividex_envs.paths import resolve_data_dir
    from vividex_envs.rl.evaluate import _resolve_policy_path, _strip, load_policy_metadata

    is_ref = str(policy) == "reference"
    kw: dict[str, Any] = {}
    model = None
    if not is_ref:
        path = _resolve_policy_path(policy)
        meta = load_policy_metadata(path)
        kw = dict(meta.get("env_kwargs", {}))
        if data_dir is None and meta.get("data_dir") and Path(meta["data_dir"]).is_dir():
            data_dir = meta["data_dir"]
        from stable_baselines3 import PPO

        model = PPO.load(str(path), device="cpu")
    if env_kwargs is not None:
        kw.update(_strip(env_kwargs))
    if trajectory is not None:
        kw["trajectory"] = os.fspath(trajectory)
        if object is None:
            kw.pop("object", None)
    if object is not None:
        kw["object"] = object
    kw.update(render_mode="rgb_array", render_camera=camera, render_size=tuple(size))
    env = gym.make("ViViDex-Relocate-v0", **kw, data_dir=resolve_data_dir(data_dir), mode=mode, stage=stage)
    try:
        obs, _ = env.reset(seed=seed)
        frames = [env.render()]
        actions = env.unwrapped.reference_actions() if is_ref else None
        info: dict[str, Any] = {}
        t = 0
        while True:
            if is_ref:
                a = actions[min(t, len(actions) - 1)]
            else:
                a, _ = model.predict(obs, deterministic=deterministic)
            obs, _, terminated, truncated, info = env.step(a)
            frames.append(env.render())
            t += 1
            if terminated or truncated:
                break
        fps = env.metadata.get("render_fps", 40)
    finally:
        env.close()
    path = write_video(frames, out, fps)
    return {"path": str(path), "frames": len(frames), "fps": fps, "episode_metrics": info.get("episode_metrics", {})}


if __name__ == "__main__":  # pragma: no cover
    print(record_episode(sys.argv[1] if len(sys.argv) > 1 else "reference", "episode.mp4"))
