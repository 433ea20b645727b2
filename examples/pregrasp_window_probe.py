"""Zero-residual replays of a reference with shorter pre-grasp windows (env option
``pregrasp_window``): per window, the pre-grasp error at the window's end, the pre-grasp success and
the relocate metrics over seeded stage 2 test episodes (docs/allegro.md, "pregrasp_window").

    python examples/pregrasp_window_probe.py policies/allegro/relocate/<teacher>.json <sequence> \\
        --windows 0,7,6 --data ../shared/vividex-data
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)

KEYS = ("pregrasp_error", "pregrasp_success", "SR10", "SR3", "E_o", "max_lift")


def replay(kwargs: dict, data: str, seed: int) -> dict[str, float]:
    env = gym.make("ViViDex-Relocate-v0", **kwargs, data_dir=data, mode="test", stage=2)
    env.reset(seed=seed)
    for _ in range(env.unwrapped.horizon):
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
        if terminated or truncated:
            break
    return env.unwrapped.metrics()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy_json", help="a policy's json (its env kwargs are replayed)")
    ap.add_argument("sequence", help="the trajectory to replay")
    ap.add_argument("--windows", default="0,7", help="pregrasp_window values (0: the task's window)")
    ap.add_argument("--override", default="{}", help="env kwargs as JSON merged over the policy's")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    args = ap.parse_args()
    base = {**json.load(open(args.policy_json))["env_kwargs"], **json.loads(args.override), "trajectory": args.sequence}
    print("| window | " + " | ".join(KEYS) + " |")
    print("|---" * (len(KEYS) + 1) + "|")
    for w in (int(x) for x in args.windows.split(",")):
        rows = [replay({**base, "pregrasp_window": w}, args.data, s) for s in range(args.seeds)]
        print(f"| {w} | " + " | ".join(f"{np.mean([r[k] for r in rows]):.3f}" for k in KEYS) + " |")


if __name__ == "__main__":
    main()
