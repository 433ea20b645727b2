"""Open-loop replay of the reference trajectories: the baseline every policy must beat.

For each sequence, N seeded test-mode episodes replay ``env.unwrapped.reference_actions()`` (the
augmented reference's joint targets) and report the pre-grasp error, the maximum object lift, the
final object-goal distance and SR10. Writes a markdown table.

    python examples/reference_replay.py --data ../shared/vividex-data --episodes 10 --out docs/reference_replay.md
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401

SEQUENCES = {
    "mustard bottle": ["ycb-006_mustard_bottle-20200709-subject-01-20200709_143211", "ycb-006_mustard_bottle-20200908-subject-05-20200908_144439", "ycb-006_mustard_bottle-20200928-subject-07-20200928_144226"],
    "tomato soup can": ["ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853", "ycb-005_tomato_soup_can-20201015-subject-09-20201015_143403", "ycb-005_tomato_soup_can-20200709-subject-01-20200709_142926"],
    "sugar box": ["ycb-004_sugar_box-20200918-subject-06-20200918_113441", "ycb-004_sugar_box-20200903-subject-04-20200903_104157", "ycb-004_sugar_box-20200709-subject-01-20200709_142553"],
    "large clamp": ["ycb-052_extra_large_clamp-20200709-subject-01-20200709_152843", "ycb-052_extra_large_clamp-20200820-subject-03-20200820_144829", "ycb-052_extra_large_clamp-20201002-subject-08-20201002_112816"],
    "mug": ["ycb-025_mug-20200709-subject-01-20200709_150949", "ycb-025_mug-20200928-subject-07-20200928_154547", "ycb-025_mug-20200820-subject-03-20200820_143304"],
}


def replay(data: str, seq: str, episodes: int, stage: int, sim: dict | None) -> dict[str, float]:
    env = gym.make("ViViDex-Relocate-v0", data_dir=data, trajectory=seq, mode="test", stage=stage, sim=sim)
    rows = []
    for ep in range(episodes):
        env.reset(seed=ep)
        for a in env.unwrapped.reference_actions():
            _, _, te, tr, info = env.step(a)
            if te or tr:
                break
        rows.append(info["episode_metrics"])
    mean = lambda k: float(np.mean([r[k] for r in rows]))  # noqa: E731
    return {k: mean(k) for k in ("pregrasp_error", "max_lift", "final_goal_distance", "SR10", "SR3", "E_o")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=os.environ.get("VIVIDEX_DATA", "../shared/vividex-data"))
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--stage", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    lines = [
        f"Reference replay, {args.episodes} test-mode episodes per sequence (seeds 0..{args.episodes - 1}), stage {args.stage}.",
        "",
        "| Object | Sequence | pre-grasp error (cm) | max lift (cm) | final object-goal distance (cm) | SR10 | SR3 |",
        "|---|---|---|---|---|---|---|",
    ]
    for obj, seqs in SEQUENCES.items():
        for seq in seqs:
            m = replay(args.data, seq, args.episodes, args.stage, None)
            line = (f"| {obj} | `{seq}` | {100 * m['pregrasp_error']:.1f} | {100 * m['max_lift']:.1f} | "
                    f"{100 * m['final_goal_distance']:.1f} | {m['SR10']:.2f} | {m['SR3']:.2f} |")
            print(line, flush=True)
            lines.append(line)
    text = "\n".join(lines) + "\n"
    if args.out:
        args.out.write_text(text)
    else:
        print(text)


if __name__ == "__main__":
    main()
