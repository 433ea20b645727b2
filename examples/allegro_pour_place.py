"""Pour and place inside with the UR5 + Allegro (``hand="allegro"``): the scripted controller along
the reference (``grasp_check.follow_reference_allegro``) on a few episodes, and the numbers of
docs/allegro.md ("Pour and place inside").

    python examples/allegro_pour_place.py --data ../shared/vividex-data
    python examples/allegro_pour_place.py --data ../shared/vividex-data --place-grid   # + 13 settings x 6
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401  (registers the envs)
from vividex_envs.grasp_check import follow_reference_allegro

#: (stage, seed) of the episodes run.
EPISODES = [(0, 0), (1, 1), (1, 2), (2, 3), (2, 4), (2, 5)]
#: The big mug's offset from the banana's start (TaskParams::place_inside_sapien, [MJ] layout).
MUG_FROM_BANANA = np.array([-0.2208, 0.0])


#: (slow, thumb, squeeze) settings of ``--place-grid``.
PLACE_GRID = [(2.0, t, q) for t in [(0.4, 0.4, 0.6, 0.6), (0.5, 0.5, 0.6, 0.6), (0.3, 0.5, 0.7, 0.7)]
              for q in (0.0, 0.1, 0.2) if (t, q) != ((0.4, 0.4, 0.6, 0.6), 0.0)]
PLACE_GRID += [(s, t, q) for s in (3.0, 4.0) for t, q in [((0.4, 0.4, 0.6, 0.6), 0.0), ((0.3, 0.5, 0.7, 0.7), 0.2)]]


def follow(env_id, data, stage, seed, **kw):
    env = gym.make(env_id, hand="allegro", data_dir=data, mode="test", stage=stage, action_mode="joint",
                   hand_init="reference").unwrapped
    env.reset(seed=seed)
    return env, follow_reference_allegro(env, **kw)


def lookahead_replay(env_id, data, k=0):
    """The relocate check's replay (tests/test_allegro_env.py::replay): ``relative`` actions, the arm
    targets the reference k steps ahead (0: the reference; its drives have velocity targets),
    fingers open until 3 steps after the pre-grasp."""
    from vividex_envs import _vividex

    env = gym.make(env_id, hand="allegro", data_dir=data, mode="test", stage=0, action_mode="relative",
                   residual_scale=1.0, residual_finger_scale=1.0, hand_init="reference").unwrapped
    _, info = env.reset(seed=0)
    ref = env.episode_reference()
    pre, man = ref["pre_qpos"], ref["qpos"]
    p, n = len(pre), len(man)
    lo, hi = np.asarray(_vividex.Simulator(data_dir=str(data), hand="allegro").joint_ranges).T
    at = lambda t: pre[t] if t < p else man[min(t - p + 1, n - 1)]  # noqa: E731
    z0, lift, succ = info["object_pos"][2], 0.0, 0.0
    for t in range(env.horizon):
        r, target = at(t), at(t + k).copy()
        target[6:] = np.clip(0.0, lo[6:], hi[6:]) if t < p + 3 else r[6:]
        a = np.zeros(22)
        a[:6] = target[:6] - r[:6]
        a[6:] = (target[6:] - r[6:]) / (0.5 * (hi[6:] - lo[6:]))
        _, _, _, _, info = env.step(np.clip(a, -1, 1))
        lift, succ = max(lift, info["object_pos"][2] - z0), info["success"]
    return lift, succ


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="../shared/vividex-data")
    ap.add_argument("--place-grid", action="store_true",
                    help="also the place controller over thumb / finger squeeze / speed settings, 6 episodes each")
    args = ap.parse_args()
    for env_id in ("ViViDex-Pour-v0", "ViViDex-PlaceInside-v0"):
        lift, succ = lookahead_replay(env_id, args.data)
        print(f"{env_id}: open-hand replay (relative actions), stage 0: lift {100 * lift:.1f} cm, "
              f"success {succ:.3f}")
    print("pour (ViViDex-Pour-v0, hand='allegro'): lift, max tilt of the mug's axis, particles in the tank "
          "at the end")
    for slow in (1.0, 2.0):
        for stage, seed in EPISODES[:5]:
            _, r = follow("ViViDex-Pour-v0", args.data, stage, seed, slow=slow)
            tilt = r.axis_angle_to_vertical([0, 0, 1])
            print(f"  slow {slow:.0f} stage {stage} seed {seed}: lift {100 * r.max_lift:5.1f} cm, "
                  f"tilt {tilt.max():5.1f} deg, tips at max tilt {r.tips[np.argmax(tilt)]}, "
                  f"in tank {round(12 * r.success[-1]):2d} / 12")
    print("place inside (ViViDex-PlaceInside-v0, hand='allegro'): lift, closest approach to the mug's axis "
          "above its rim, volume fraction in the mug at the end")
    settings = [("reference grasp", dict(slow=2.0)),
                ("thumb +0.4/0.4/0.6/0.6 rad", dict(slow=2.0, thumb=(0.4, 0.4, 0.6, 0.6)))]
    if args.place_grid:
        settings += [(f"slow {s} thumb {t} squeeze {q}", dict(slow=s, thumb=t, squeeze=q))
                     for s, t, q in PLACE_GRID]
    for name, kw in settings:
        for stage, seed in EPISODES:
            env, r = follow("ViViDex-PlaceInside-v0", args.data, stage, seed, **kw)
            mug = np.asarray(env.episode_reference()["object_pos"][0][:2]) + MUG_FROM_BANANA
            high = r.object_pos[:, 2] > 0.15  # above the rim (0.144 m)
            d = np.linalg.norm(r.object_pos[high, :2] - mug, axis=1)
            near = f"{100 * d.min():5.1f} cm" if high.any() else "  never above the rim"
            print(f"  {name}, stage {stage} seed {seed}: lift {100 * r.max_lift:5.1f} cm, closest {near}, "
                  f"in mug {r.success[-1]:.3f}")


if __name__ == "__main__":
    main()
