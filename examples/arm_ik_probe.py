"""UR5 + Allegro: how the per-reset IK bound ``arm_ik_max_step`` changes an episode's arm reference
and its zero-residual replay (docs/allegro.md, "Session 13").

Per bound (0 = unbounded, each frame's palm pose solved exactly), over seeded stage 2 test
episodes: the largest arm joint change from one reference frame to the next (after the first
frame), the frames with a change above 0.5 rad, the worst wrist 2 distance from pi, and the
zero-residual replay's pre-grasp error, SR10, SR3, E_o, E_h and lift.

    python examples/arm_ik_probe.py policies/allegro/relocate/<teacher>.json <sequence> \\
        --bounds 0,0.157 --override '{"pregrasp_window": 7}' --data ../shared/vividex-data
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)

ARM_DOF = 6
REPLAY_KEYS = ("pregrasp_error", "SR10", "SR3", "E_o", "E_h", "max_lift")


def arm_jumps(ref: dict) -> tuple[float, int, float]:
    """(largest per-frame arm joint change, frames with a change > 0.5 rad, min |wrist 2 - pi|)."""
    q = np.concatenate([ref["pre_qpos"], ref["qpos"]])[:, :ARM_DOF]
    step = np.abs(np.diff(q, axis=0)).max(axis=1)
    wrist2 = np.abs(np.abs(q[:, 4]) - np.pi).min()
    return float(step.max()), int((step > 0.5).sum()), float(wrist2)


def episode(kwargs: dict, data: str, seed: int) -> dict[str, float]:
    env = gym.make("ViViDex-Relocate-v0", **kwargs, data_dir=data, mode="test", stage=2)
    env.reset(seed=seed)
    jump, big, wrist2 = arm_jumps(env.unwrapped.episode_reference())
    for _ in range(env.unwrapped.horizon):
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
        if terminated or truncated:
            break
    m = env.unwrapped.metrics()
    env.close()
    return {"max_jump": jump, "jumps_over_0.5": big, "wrist2_to_pi": wrist2, **{k: m[k] for k in REPLAY_KEYS}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy_json", help="a policy's json (its env kwargs are replayed)")
    ap.add_argument("sequence", help="the trajectory to replay")
    ap.add_argument("--bounds", default="0,0.157", help="arm_ik_max_step values, rad (0: unbounded)")
    ap.add_argument("--override", default="{}", help="env kwargs as JSON merged over the policy's")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    args = ap.parse_args()
    base = {**json.load(open(args.policy_json))["env_kwargs"], **json.loads(args.override), "trajectory": args.sequence}
    cols = ("max_jump", "jumps_over_0.5", "wrist2_to_pi", *REPLAY_KEYS)
    print("| arm_ik_max_step | " + " | ".join(cols) + " |")
    print("|---" * (len(cols) + 1) + "|")
    for b in (float(x) for x in args.bounds.split(",")):
        rows = [episode({**base, "arm_ik_max_step": b}, args.data, s) for s in range(args.seeds)]
        print(f"| {b:g} | " + " | ".join(f"{np.mean([r[k] for r in rows]):.3f}" for k in cols) + " |")


if __name__ == "__main__":
    main()
