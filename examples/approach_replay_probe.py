"""Zero-residual replays of the five Adroit Protocol #1 sequences with the ``fast`` preset's env
kwargs, with and without the slowed, open-handed approach (task options ``approach_slowdown`` and
``approach_open``): what PPO starts from (docs/results.md, "Session 25").

    python examples/approach_replay_probe.py [--episodes 10] [--slowdown 3] [--open B] [--squeeze S] \
        [--servo GAIN,DAMPING] [--data ../shared/vividex-data]

Prints a markdown table (means over seeded stage 2 test-mode episodes): SR10, SR3, the largest lift
and the pre-grasp success. ``approach_open`` is 0.35 except for the large clamp (0.2) unless
``--open`` sets it for all; ``--squeeze`` replaces the preset's ``grasp_squeeze`` (1 rad);
``--servo 4,0.36`` adds a third row per object, the slowed replay with the object servo (env
``object_servo``, docs/results.md "Session 26").
"""
from __future__ import annotations

import argparse

import numpy as np
from pregrasp_window_probe import replay  # the same zero-residual test-mode episode

from vividex_envs.rl.presets import get_preset

SEQUENCES = {  # object: (first Protocol #1 sequence, approach_open)
    "mustard bottle": ("ycb-006_mustard_bottle-20200709-subject-01-20200709_143211", 0.35),
    "tomato soup can": ("ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853", 0.35),
    "sugar box": ("ycb-004_sugar_box-20200918-subject-06-20200918_113441", 0.35),
    "large clamp": ("ycb-052_extra_large_clamp-20200709-subject-01-20200709_152843", 0.2),
    "mug": ("ycb-025_mug-20200709-subject-01-20200709_150949", 0.35),
}
KEYS = ("SR10", "SR3", "max_lift", "pregrasp_success")


def replay_mean(kwargs: dict, data: str, episodes: int) -> dict[str, float]:
    rows = [replay(kwargs, data, seed) for seed in range(episodes)]
    return {k: float(np.mean([r[k] for r in rows])) for k in KEYS}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--slowdown", type=float, default=3.0)
    ap.add_argument("--open", type=float, default=None, help="approach_open for every object")
    ap.add_argument("--squeeze", type=float, default=None, help="grasp_squeeze (rad)")
    ap.add_argument("--servo", default=None, help="object_servo gain,damping (s) for a third row")
    ap.add_argument("--data", default="../shared/vividex-data")
    args = ap.parse_args()
    base = {**get_preset("fast").env_kwargs(), "fit_root_in_range": True}
    if args.squeeze is not None:
        base["grasp_squeeze"] = args.squeeze
    print("| object | approach | SR10 | SR3 | max lift (cm) | pre-grasp success |")
    print("|---|---|---|---|---|---|")
    for name, (seq, open_) in SEQUENCES.items():
        open_ = open_ if args.open is None else args.open
        slowed = {"approach_slowdown": args.slowdown, "approach_open": open_}
        rows = [("human pace, fingers as retargeted", {}), (f"slowdown {args.slowdown:g}, open {open_:g}", slowed)]
        if args.servo:
            servo = [float(x) for x in args.servo.split(",")]
            rows.append((f"slowdown {args.slowdown:g}, open {open_:g}, object servo {args.servo}", {**slowed, "object_servo": servo}))
        for label, extra in rows:
            m = replay_mean({**base, **extra, "trajectory": seq}, args.data, args.episodes)
            print(f"| {name} | {label} | {m['SR10']:.2f} | {m['SR3']:.2f} | {100 * m['max_lift']:.1f} | {m['pregrasp_success']:.2f} |",
                  flush=True)


if __name__ == "__main__":
    main()
