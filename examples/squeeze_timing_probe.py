"""When the squeeze starts decides whether the replayed grasp holds (docs/results.md, "Session 30").

Two probes, no training:

1. The scripted grasp of ``vividex_envs.grasp_check`` (hand placed at the reference's pre-grasp
   frame, the reference followed 3x slower to the frame where the object starts to rise, squeeze,
   lift) with the squeeze starting at a fraction of the way from the pre-grasp frame to that lift
   frame: 0 is the env's default timing, 1 the script's own.
2. The env's zero-residual replay (the recipe of ``examples/servo_from_scratch.sh``: slowed,
   open-handed approach, object servo) with ``grasp_squeeze_at_lift`` off and on, over stage 2 test
   episodes from the grasp search's seeds.

    python examples/squeeze_timing_probe.py --data ../shared/vividex-data \
        [--sequence ycb-006_mustard_bottle-20200709-subject-01-20200709_143211] [--episodes 12] \
        [--squeeze 1.0] [--palm-offset 0 0.06 0.03]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

BOTTLE = "ycb-006_mustard_bottle-20200709-subject-01-20200709_143211"
RECIPE = {"action_mode": "residual", "residual_scale": 0.3, "residual_finger_scale": 0.75,
          "hand_init": "reference", "sim": {"timestep": 0.005, "substeps": 5}, "tail_ease_steps": 8,
          "fit_root_in_range": True, "approach_slowdown": 3.0, "approach_open": 0.35, "object_servo": [4.0, 0.36],
          "reward": {"gate_hand_term": False, "pregrasp_contact_terminates": False, "imitation_success_err": 0.2}}


def scripted(data: str, sequence: str, squeeze: float) -> None:
    from vividex_envs.grasp_check import scripted_grasp

    path = str(Path(data) / "trajectories" / "ycb" / f"{sequence}.npz")
    print("| squeeze from (fraction of the way to the lift frame) | lift (cm) | held after hold + carry (cm) | fingertips on it |")
    print("|---|---|---|---|")
    for start in (0.0, 0.25, 0.5, 0.8, 1.0):
        r = scripted_grasp(path, data, {"timestep": 0.005, "substeps": 5}, squeeze=squeeze, squeeze_start=start)
        print(f"| {start:g} | {100 * r.lift:.1f} | {100 * r.held_lift:.1f} | {r.contacts} |")


def replay(data: str, sequence: str, episodes: int, squeeze: float, offset: list[float] | None) -> None:
    from vividex_envs.rl.evaluate import evaluate
    from vividex_envs.rl.grasp_search import SEARCH_SEED

    print("\n| grasp_squeeze_at_lift | SR10 | SR3 | mean largest lift (cm) | lifted 5 cm |")
    print("|---|---|---|---|---|")
    for at_lift in (False, True):
        kw = {**RECIPE, "trajectory": sequence, "grasp_squeeze": squeeze, "grasp_squeeze_at_lift": at_lift}
        if offset is not None:
            kw["grasp_palm_offset"] = offset
        # The zero-residual replay ("reference" = reference_actions(), zeros in residual mode).
        res = evaluate("reference", episodes=episodes, seed=SEARCH_SEED, data_dir=data, env_kwargs=kw,
                       mode="test", stage=2)
        m, lifts = res["mean"], np.array([r["max_lift"] for r in res["episodes"]])
        print(f"| {at_lift} | {m['SR10']:.2f} | {m['SR3']:.2f} | {100 * m['max_lift']:.1f} | {(lifts > 0.05).mean():.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, help="data directory (../shared/vividex-data)")
    ap.add_argument("--sequence", default=BOTTLE)
    ap.add_argument("--episodes", type=int, default=12)
    ap.add_argument("--squeeze", type=float, default=1.0, help="grasp_squeeze (rad)")
    ap.add_argument("--palm-offset", type=float, nargs=3, default=None, help="grasp_palm_offset (m) for the replay")
    args = ap.parse_args()
    scripted(args.data, args.sequence, args.squeeze)
    replay(args.data, args.sequence, args.episodes, args.squeeze, args.palm_offset)


if __name__ == "__main__":
    main()
