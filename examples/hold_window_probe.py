"""How many steps each test episode leaves for the hold phase, and what a short hold costs SR3.

Imitation success is judged once, at the last frame of the episode's augmented reference (pre-grasp
window + manipulation frames up to the lift, then the tail to the goal, eased over
``tail_ease_steps``); the hold phase runs from there to the fixed horizon (relocate: 60 steps).
A goal farther from the lift point lengthens the tail and shortens the hold. This script resets
the policy's env for the seeds of an evaluation (no stepping), reads each episode's reference
length, and splits the evaluation's per-episode CSV (from ``vividex evaluate ... --out``) by the
hold steps left (docs/results.md "Session 20").

    python examples/hold_window_probe.py policies/relocate/<seq>.zip docs/eval_<name>.csv [more CSVs, more policies and their CSVs: pooled] --data ../shared/vividex-data
"""

from __future__ import annotations


import numpy as np
from reach_probe import per_policy, policy_and_evaluation, policy_test_env, print_split  # the sibling script in examples/


def hold_steps_left(policy: str, data: str | None, seeds: list[int]) -> tuple[np.ndarray, int]:
    """Per seed, the horizon minus the augmented reference's length (pre-grasp + manipulation frames)."""
    env = policy_test_env(policy, data)
    horizon = int(env.unwrapped._task.horizon)
    left = []
    for s in seeds:
        env.reset(seed=s)
        ref = env.unwrapped.episode_reference()
        left.append(horizon - int(ref["pregrasp_steps"]) - len(ref["object_pos"]))
    env.close()
    return np.asarray(left), horizon


def main() -> None:
    a, d = policy_and_evaluation(__doc__)
    horizons: set[int] = set()

    def left_of(policy: str, seeds: list[int]) -> list[int]:
        left, horizon = hold_steps_left(policy, a.data, seeds)
        horizons.add(horizon)
        return list(left)

    left = np.asarray(per_policy(d, left_of))
    horizon = "/".join(str(h) for h in sorted(horizons))
    dist = d["final_goal_distance"].to_numpy()
    cut = int(np.median(left))
    print(f"hold steps left of {horizon}: mean {left.mean():.1f}, min {left.min()}, max {left.max()}")
    print_split(dist, [(f"hold steps < {cut}", left < cut), (f"hold steps >= {cut}", left >= cut),
                       ("all", np.ones_like(left, bool))])


if __name__ == "__main__":
    main()
