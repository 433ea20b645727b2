"""How still the hand is after arrival, and how the object's goal distance evolves (docs/results.md "Session 15").

Runs an Adroit state policy (an SB3 zip with its ``.json`` sidecar) deterministically in test
mode at stage 2. It prints, per phase (0 pre-grasp, 1 manipulation, 2 hold), the mean per step of
sum clip(qvel, -1, 1)^2 for the root slides, the root hinges and the fingers, and per episode the
goal distance (cm) over the last 22 steps, every second step. Per episode it also splits the
hold phase's drift (docs/results.md "Session 18"): "hand" is how far the grasp site moves from the
hold's first step to the last, "slip" how far the object's COM moves relative to the grasp site
(the observation's grasp site - COM, in the world frame), and "offset" the final COM - goal (cm).

Usage::

    python examples/hold_speed_probe.py policies/relocate/<sequence>.zip --data ../shared/vividex-data --episodes 12
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401
from vividex_envs.rl.evaluate import load_policy_metadata

GROUPS = {"root slides": slice(0, 3), "root hinges": slice(3, 6), "fingers": slice(6, 30)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("--data", default=None, help="data directory (default: $VIVIDEX_DATA)")
    ap.add_argument("--episodes", type=int, default=12)
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    meta = load_policy_metadata(args.policy)
    kw = {k: v for k, v in meta.get("env_kwargs", {}).items() if k not in ("data_dir", "mode", "stage")}
    env = gym.make(meta.get("env_id", "ViViDex-Relocate-v0"), **kw, data_dir=args.data, mode="test", stage=2)
    task = env.unwrapped._task
    model = PPO.load(args.policy, device="cpu")
    speeds: dict[int, list[np.ndarray]] = {0: [], 1: [], 2: []}
    for seed in range(args.episodes):
        obs, _ = env.reset(seed=seed)
        dist, stages, grasp_com, grasp_goal = [], [], [], []
        while True:
            a = np.clip(model.predict(obs, deterministic=True)[0], -1.0, 1.0)
            obs, _, terminated, truncated, info = env.step(a)
            qvel = np.asarray(task.proprioception(), np.float64)[30:]
            speeds[int(info["stage"])].append(np.clip(qvel, -1.0, 1.0) ** 2)
            dist.append(100.0 * info["goal_distance"])
            stages.append(int(info["stage"]))
            o = np.asarray(obs, np.float64)
            grasp_com.append(o[314:317].copy())  # grasp site - object COM (Adroit layout)
            grasp_goal.append(o[332:335].copy())  # grasp site - goal
            offset = o[335:338]  # object COM - goal
            if terminated or truncated:
                break
        hold = stages.index(2) if 2 in stages else None
        tail = " ".join(f"{d:.1f}" for d in dist[-22::2])
        print(f"seed {seed:3d}  hold from step {hold}  closest {min(dist):.1f} cm at step {int(np.argmin(dist))}"
              f"  final {dist[-1]:.1f} cm  last 22 steps: {tail}")
        if hold is not None:
            hand = 100.0 * np.linalg.norm(grasp_goal[-1] - grasp_goal[hold])
            slip = 100.0 * np.linalg.norm(grasp_com[-1] - grasp_com[hold])
            off = " ".join(f"{100.0 * x:+.1f}" for x in offset)
            print(f"          hold drift: hand {hand:.1f} cm, slip {slip:.1f} cm; final offset (x y z) {off} cm")
    print("\nmean per step of sum clip(qvel, -1, 1)^2")
    for phase, rows in speeds.items():
        if rows:
            v = np.array(rows)
            print(f"phase {phase}: " + ", ".join(f"{name} {v[:, s].sum(1).mean():.3f}" for name, s in GROUPS.items()))


if __name__ == "__main__":
    main()
