"""What moves after a relocate policy reaches the goal: slides or hinges? (docs/results.md "Session 8")

Runs an Adroit state policy (an SB3 zip with its ``.json`` sidecar) deterministically in test mode
at stage 2. Per episode it prints the hold phase (after imitation success) and how far the root
slides (cm) and hinges (rad) move in it, and where the slides end against the reference's
last frame. It also gives the final object error along and across
the reference's direction of travel (its last 5 frames). With ``--clip-hinges C`` the ARRx/y/z
actions are clipped to +-C (``--hold-only``: only in the hold phase), to test whether a smaller
hinge residual would stop the drift.

Usage::

    python examples/hold_drift_probe.py policies/relocate/<sequence>.zip --data ../shared/vividex-data --episodes 40
    python examples/hold_drift_probe.py policies/relocate/<sequence>.zip --data ../shared/vividex-data --episodes 40 --clip-hinges 0.33 --hold-only
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401
from vividex_envs.rl.evaluate import load_policy_metadata

HINGES = [3, 4, 5]  # ARRx, ARRy, ARRz in the Adroit action / qpos order


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("--data", default=None, help="data directory (default: $VIVIDEX_DATA)")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--clip-hinges", type=float, default=None)
    ap.add_argument("--hold-only", action="store_true")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    meta = load_policy_metadata(args.policy)
    kw = {k: v for k, v in meta.get("env_kwargs", {}).items() if k not in ("data_dir", "mode", "stage")}
    env = gym.make(meta.get("env_id", "ViViDex-Relocate-v0"), **kw, data_dir=args.data, mode="test", stage=2)
    model = PPO.load(args.policy, device="cpu")
    final, along, across = [], [], []
    for seed in range(args.episodes):
        obs, _ = env.reset(seed=seed)
        ref = env.unwrapped.episode_reference()
        goal, path = np.asarray(ref["goal"]), np.asarray(ref["object_pos"])
        stage, q_hold, q_end = 0, None, None
        while True:
            a = np.clip(model.predict(obs, deterministic=True)[0], -1.0, 1.0)
            if args.clip_hinges is not None and (not args.hold_only or stage == 2):
                a[HINGES] = np.clip(a[HINGES], -args.clip_hinges, args.clip_hinges)
            obs, _, terminated, truncated, info = env.step(a)
            stage = int(info["stage"])
            q = np.asarray(env.unwrapped._task.qpos())[:6]
            if stage == 2 and q_hold is None:
                q_hold = q.copy()
            q_end = q
            if terminated or truncated:
                break
        err = np.asarray(info["object_pos"]) - goal
        u = (path[-1] - path[-6])[:2]
        u = u / (np.linalg.norm(u) + 1e-9)
        final.append(np.linalg.norm(err))
        along.append(float(err[:2] @ u))
        across.append(float(np.linalg.norm(err[:2] - (err[:2] @ u) * u)))
        below = (q_end - np.asarray(ref["qpos"])[-1][:6])[:3] * 100
        moved = "no hold phase" if q_hold is None else (
            f"slides moved {np.round((q_end - q_hold)[:3] * 100, 1)} cm, hinges {np.round((q_end - q_hold)[3:], 2)} rad; "
            f"slides - last reference frame at the end {np.round(below, 1)} cm")
        print(f"seed {seed:3d}  final {final[-1] * 100:5.1f} cm  along travel {along[-1] * 100:+5.1f} cm  {moved}")
    d = np.asarray(final)
    print(f"SR10 {np.mean(d < 0.10):.2f}  SR5 {np.mean(d < 0.05):.2f}  SR3 {np.mean(d < 0.03):.2f}  "
          f"mean final {d.mean() * 100:.2f} cm; error along travel {np.mean(along) * 100:+.1f} cm "
          f"(> 0 in {np.mean(np.asarray(along) > 0):.0%}), across {np.mean(across) * 100:.1f} cm")


if __name__ == "__main__":
    main()
