"""Step-by-step trace of one zero-residual replay: per step the phase, the object position, which
fingertips touch the object and the goal distance, after a line on the reference's grasp frame
(each hand point's distance to the object's centre). It shows where in an episode an object is
knocked or thrown (docs/allegro.md, "Session 14").

    python examples/replay_trace.py policies/allegro/relocate/<teacher>.json <sequence> \\
        --override '{"approach_slowdown": 4.0}' --seed 0 --data ../shared/vividex-data
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy_json", help="a policy's json (its env kwargs are replayed)")
    ap.add_argument("sequence", help="the trajectory to replay")
    ap.add_argument("--override", default="{}", help="env kwargs as JSON merged over the policy's")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stage", type=int, default=2)
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    args = ap.parse_args()
    with open(args.policy_json) as f:
        kwargs = json.load(f)["env_kwargs"]
    kwargs.update(trajectory=args.sequence, object=None, **json.loads(args.override))
    env = gym.make("ViViDex-Relocate-v0", **kwargs, data_dir=args.data, mode="test", stage=args.stage).unwrapped
    env.reset(seed=args.seed)
    ref = env.episode_reference()
    n_pre = int(ref["pregrasp_steps"])
    grasp = np.linalg.norm(ref["pre_jpos"][-1] - ref["object_pos"][0], axis=1)
    print(f"grasp frame: hand point - object centre distances (m): {np.round(grasp, 3).tolist()}")
    print(f"pre-grasp steps {n_pre}, horizon {env.horizon}")
    print("| step | phase | object x | object y | object z | fingertip contacts | goal distance |")
    print("|---|---|---|---|---|---|---|")
    for t in range(env.horizon):
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        x, y, z = info["object_pos"]
        tips = "".join(str(int(c)) for c in info["fingertip_contact"])
        phase = "pre-grasp" if t < n_pre else "manipulation"
        print(f"| {t} | {phase} | {x:.3f} | {y:.3f} | {z:.3f} | {tips} | {info['goal_distance']:.3f} |")
        if terminated or truncated:
            break
    print({k: round(float(v), 4) for k, v in env.metrics().items()})


if __name__ == "__main__":
    main()
