"""Zero-residual replays of the UR5 + Allegro relocate references with the fingers opened during
the approach (env option ``approach_open``): per object and blend, the train-mode episode length
at stage 0 (the pre-grasp check ends an episode early) and SR10 / SR3 / E_o / lift over seeded
stage 2 test episodes (docs/allegro.md, "approach_open").

    python examples/approach_open_probe.py --data ../shared/vividex-data --seeds 8
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)

#: The `fast` preset's Allegro kwargs with the R1 reward (docs/allegro.md), squeeze off.
KWARGS = dict(hand="allegro", action_mode="relative", residual_scale=0.3, residual_finger_scale=0.75,
              hand_init="reference", tail_ease_steps=8, grasp_squeeze=0.0, sim={"timestep": 0.005, "substeps": 10},
              reward={"variant": "sapien", "use_pregrasp_hand_reward": False})


def replay(data: str, obj: str, blend: float, mode: str, stage: int, seed: int) -> tuple[int, dict]:
    env = gym.make("ViViDex-Relocate-v0", **KWARGS, data_dir=data, object=obj, mode=mode, stage=stage,
                   approach_open=blend)
    env.reset(seed=seed)
    steps = 0
    for steps in range(1, env.unwrapped.horizon + 1):
        _, _, terminated, truncated, _ = env.step(np.zeros(22))
        if terminated or truncated:
            break
    return steps, env.unwrapped.metrics()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    ap.add_argument("--objects", default="tomato_soup_can,mustard_bottle,sugar_box,mug,large_clamp")
    ap.add_argument("--blends", default="0,0.35,0.5")
    ap.add_argument("--seeds", type=int, default=8, help="stage 2 test episodes per row")
    args = ap.parse_args()
    print("| object | approach_open | train steps (stage 0) | stage 0 lift | stage 2 SR10 | SR3 | E_o | lift |")
    print("|---|---|---|---|---|---|---|---|")
    for obj in args.objects.split(","):
        for b in (float(x) for x in args.blends.split(",")):
            steps, m0 = replay(args.data, obj, b, "train", 0, 0)
            rows = [replay(args.data, obj, b, "test", 2, s)[1] for s in range(args.seeds)]
            mean = {k: float(np.mean([r[k] for r in rows])) for k in ("SR10", "SR3", "E_o", "max_lift")}
            print(f"| {obj} | {b:g} | {steps} | {100 * m0['max_lift']:.1f} cm | {mean['SR10']:.2f} | {mean['SR3']:.2f} | "
                  f"{100 * mean['E_o']:.1f} cm | {100 * mean['max_lift']:.1f} cm |")


if __name__ == "__main__":
    main()
