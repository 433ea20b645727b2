"""Where a visual student leaves its teacher: runs a LeRobot checkpoint in its own env and, on the
student's own states, asks the teacher (a PPO zip) what it would do. Prints every few steps the
largest gap between the two actions on the root slides and on the other joints, the object's
height and the hand-object contact (docs/results.md, "Session 33: Adroit students").

    python examples/student_teacher_gap.py runs/s33/bc512fold-adroit-can \\
        policies/relocate/<sequence>.zip --seeds 1 4 --data ../shared/vividex-data

With a `--fold-servo` student the teacher's action is its policy output, not the folded action:
after the lift (the object servo acts from 1 cm up) the slides' gap includes the servo's share.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("student", help="LeRobot checkpoint (train-visual run directory or pretrained_model)")
    ap.add_argument("teacher", help="the teacher's PPO zip")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--every", type=int, default=4, help="print every N-th step")
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO

    from vividex_envs.lerobot.evaluate import _PolicyActor, load_lerobot_policy

    torch.set_num_threads(1)
    policy, pre, post, side = load_lerobot_policy(args.student, "cpu")
    actor = _PolicyActor(policy, pre, post)
    teacher = PPO.load(args.teacher, device="cpu")
    kw = dict(side["env_kwargs"], obs_mode="state+pointcloud")  # the teacher reads "state"
    for seed in args.seeds:
        env = gym.make("ViViDex-Relocate-v0", **kw, data_dir=args.data, mode="test", stage=2)
        obs, _ = env.reset(seed=seed)
        actor.reset()
        torch.manual_seed(seed)
        t = 0
        print(f"seed {seed}")
        while True:
            a = actor({k: v for k, v in obs.items() if k != "state"}, env)
            gap = np.abs(a - np.clip(teacher.predict(obs["state"], deterministic=True)[0], -1.0, 1.0))
            obs, _, terminated, truncated, info = env.step(a)
            if t % args.every == 0:
                print(f"  t={t:3d}  slides gap {gap[:3].max():.2f}  other joints gap {gap[3:].max():.2f}  "
                      f"object z {float(info['object_pos'][2]):.3f} m  contact {int(bool(info['robot_object_contact']))}")
            t += 1
            if terminated or truncated:
                break
        print(f"  final object-goal distance {env.unwrapped.metrics()['final_goal_distance'] * 100:.1f} cm")
        env.close()


if __name__ == "__main__":
    main()
