"""Follow seeded test episodes of the UR5 + Allegro relocate policy and print, per episode, the
start yaw, success, the mean |action| of the six arm offsets over steps 15-40 (fractions of the
relative bound), the fingertip error at steps 21 / 30 and the first step with palm contact
(docs/allegro.md, "PPO": the policy's two grasp modes).

    python examples/allegro_mode_probe.py --data ../shared/vividex-data --seeds 0,1,2,5,6,7
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)

POLICY = "policies/allegro/relocate/full_reward/ycb-006_mustard_bottle-20200709-subject-01-20200709_143211"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    ap.add_argument("--policy", default=POLICY, help="policy path without .zip (its .json beside it)")
    ap.add_argument("--seeds", default="0,1,2,5,6,7")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    kw = json.load(open(args.policy + ".json"))["env_kwargs"]
    env = gym.make("ViViDex-Relocate-v0", **kw, data_dir=args.data, mode="test", stage=2)
    model = PPO.load(args.policy + ".zip", device="cpu")
    print("| seed | start yaw | SR10 | mean |arm action|, steps 15-40 | fingertip error, step 21 / 30 | first palm contact |")
    print("|---|---|---|---|---|---|")
    for seed in (int(s) for s in args.seeds.split(",")):
        obs, info = env.reset(seed=seed)
        q = info["object_quat"]  # w, x, y, z
        yaw = np.degrees(2 * np.arctan2(q[3], q[0]))
        actions, h_err, palm = [], {}, None
        for t in range(60):
            a, _ = model.predict(obs, deterministic=True)
            actions.append(a)
            obs, _, terminated, truncated, info = env.step(a)
            h_err[t] = info["hand_error"]
            # fingertip_contact: thumb, index, middle, ring, palm
            if palm is None and bool(np.asarray(info["fingertip_contact"])[4]):
                palm = t
            if terminated or truncated:
                break
        arm = np.abs(np.array(actions)[15:40, :6]).mean(0)
        sr10 = info["episode_metrics"]["SR10"] if "episode_metrics" in info else float("nan")
        print(f"| {seed} | {yaw:+.1f} deg | {sr10:.0f} | {' '.join(f'{x:.2f}' for x in arm)} | "
              f"{100 * h_err.get(21, np.nan):.1f} / {100 * h_err.get(30, np.nan):.1f} cm | {palm if palm is not None else 'never'} |")
    env.close()


if __name__ == "__main__":
    main()
