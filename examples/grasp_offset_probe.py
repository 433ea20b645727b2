"""Where a relocate policy's final object error comes from: the palm's own error against the
reference's last frame, and the change of the object's offset from the palm (the grasp) against
the reference's. object - goal = (palm - reference palm) + ((object - palm) - (goal - reference palm)).

    python examples/grasp_offset_probe.py POLICY.zip [--episodes 20] [--seed 0] [--data ../shared/vividex-data]

Runs the policy deterministically in test mode at stage 2 with the kwargs stored beside it and
prints the three vectors' means over the episodes (cm, world frame) with their mean lengths.
"""
from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO

import vividex_envs  # noqa: F401  (registers the envs)
from vividex_envs.kinematics import forward
from vividex_envs.rl.evaluate import load_policy_metadata


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--data", default="../shared/vividex-data")
    args = ap.parse_args()
    kw = load_policy_metadata(args.policy)["env_kwargs"]
    env = gym.make("ViViDex-Relocate-v0", data_dir=args.data, mode="test", stage=2, **kw)
    model = PPO.load(args.policy, device="cpu")
    task = env.unwrapped._task
    palm_err, obj_err = [], []
    for s in range(args.seed, args.seed + args.episodes):
        obs, info = env.reset(seed=s)
        ref = task.episode_reference()
        while True:
            obs, _, te, tr, info = env.step(np.clip(model.predict(obs, deterministic=True)[0], -1, 1))
            if te or tr:
                break
        palm = forward("adroit", np.asarray(task.qpos())[:30], ["palm"], data_dir=args.data)["palm"]
        palm_err.append(palm - np.asarray(ref["jpos"])[-1][0])
        obj_err.append(np.asarray(info["object_pos"]) - np.asarray(ref["goal"]))
    p, o = np.array(palm_err) * 100, np.array(obj_err) * 100
    for name, v in (("palm - reference palm", p), ("grasp offset change", o - p), ("object - goal", o)):
        print(f"{name:24s} mean {np.round(v.mean(0), 2)} cm, mean length {np.linalg.norm(v, axis=1).mean():.2f} cm")


if __name__ == "__main__":
    main()
