"""Where a relocate policy loses SR3: on the way, or after arriving at the goal?

Diagnostic for docs/results.md (session 4). Runs a state policy (an SB3 zip with its ``.json``
sidecar) deterministically in test mode at stage 2 and prints, per episode, the closest approach
to the goal, the step of that approach, the step the reference stops (its last frame) and the
final goal distance. The summary says how many episodes came within 3 / 5 cm of the goal at some
step and how many were still there at the end: when the first number is much larger than the
second, precision is lost after arrival (the hand overshoots or drifts once the reference stops),
not on the way.

Usage::

    python examples/goal_arrival_probe.py policies/relocate/<sequence>.zip --data ../shared/vividex-data --episodes 50
    python examples/goal_arrival_probe.py runs/ease/<sequence>/best.zip --data ../shared/vividex-data --override '{"tail_ease_steps": 8}'
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401
from vividex_envs.rl.evaluate import load_policy_metadata


def probe(policy: str, data: str | None, episodes: int, seed: int, override: dict | None) -> list[dict]:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    meta = load_policy_metadata(policy)
    kw = {k: v for k, v in meta.get("env_kwargs", {}).items() if k not in ("data_dir", "mode", "stage")}
    kw.update(override or {})
    env = gym.make(meta.get("env_id", "ViViDex-Relocate-v0"), **kw, data_dir=data, mode="test", stage=2)
    model = PPO.load(policy, device="cpu")
    rows = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        ref = env.unwrapped.episode_reference()
        stop = int(ref["pregrasp_steps"]) + len(ref["object_pos"]) - 1  # step of the reference's last frame
        dist = []
        while True:
            obs, _, terminated, truncated, info = env.step(model.predict(obs, deterministic=True)[0])
            dist.append(float(info["goal_distance"]))
            if terminated or truncated:
                break
        d = np.asarray(dist)
        rows.append({"seed": seed + k, "closest": float(d.min()), "closest_step": int(d.argmin()) + 1,
                     "reference_stop_step": stop, "final": float(d[-1]), "steps": len(d)})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("--data", default=None, help="data directory (default: $VIVIDEX_DATA)")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--override", type=json.loads, default=None, help="env kwargs merged over the policy's")
    a = ap.parse_args()
    rows = probe(a.policy, a.data, a.episodes, a.seed, a.override)
    print("| seed | closest (cm) | at step | reference stops at step | final (cm) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['seed']} | {100 * r['closest']:.1f} | {r['closest_step']} | {r['reference_stop_step']} | "
              f"{100 * r['final']:.1f} |")
    closest = np.array([r["closest"] for r in rows])
    final = np.array([r["final"] for r in rows])
    n = len(rows)
    print(f"\n{n} episodes: within 3 cm at some step {np.mean(closest < 0.03):.2f}, at the end (SR3) "
          f"{np.mean(final < 0.03):.2f}; within 5 cm at some step {np.mean(closest < 0.05):.2f}, at the end (SR5) "
          f"{np.mean(final < 0.05):.2f}; mean drift after the closest approach {100 * np.mean(final - closest):.1f} cm")


if __name__ == "__main__":
    main()
