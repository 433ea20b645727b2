#!/usr/bin/env python3
"""Step cost of the UR5 arm's colliders (``sim={"arm_collisions": ...}``) with trained policies.

What is measured
----------------
For each Allegro relocate policy in ``policies/allegro/relocate/`` (``--objects`` picks a subset),
``gym.make("ViViDex-Relocate-v0", **policy_kwargs, mode="test", stage=2)`` through the Python API,
single env, main thread pinned to one CPU (``--cpu``), the policy's deterministic actions, full
episodes with resets (seeds 0, 1, ...). Three settings, interleaved within each repeat so that
drift of a shared machine hits all alike:

* ``off``: the hand-only robot (the hand's 21 primitives collide);
* ``objects`` (the default): also the 15 convex hulls of the arm, sensor and mounting, colliding
  with the object (not the table);
* ``all``: the hulls also collide with the table.

Only ``env.step`` is timed (the policy's forward pass and the resets are outside the timer). Each
figure is the median over ``--repeats`` windows of ``--episodes`` episodes. The MuJoCo peer
(``shared/tools/mujoco_peer.py``, the Adroit relocate scene replaying the same object's Adroit
Protocol #1 reference open loop, 25 ms control step) is timed in the same run for scale: it has
no arm, and its control step is half as long, so its row is per 25 ms and ours per 50 ms.

The last line is ``ratio_objects_vs_off: X`` (ms per step with the default arm colliders / without,
median over the objects).

Usage::

    python benchmarks/arm_collision_cost.py [--data DIR] [--repeats 3] [--episodes 3] [--objects can mustard]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym

import _common as C
import vividex_envs  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent
POLICIES = ROOT / "policies" / "allegro" / "relocate"
SETTINGS = ("off", "objects", "all")
# short name -> Protocol #1 sequence prefix (same sequence names for the Adroit peer)
OBJECTS = {"sugar": "ycb-004", "can": "ycb-005", "mustard": "ycb-006", "mug": "ycb-025", "clamp": "ycb-052"}


def policy_for(short: str) -> Path:
    hits = sorted(POLICIES.glob(f"{OBJECTS[short]}_*.zip"))
    if not hits:
        raise FileNotFoundError(f"no Allegro relocate policy for '{short}' under {POLICIES}")
    return hits[0]


def timed_episodes(env, model, episodes: int, first_seed: int) -> tuple[float, int]:
    """Runs ``episodes`` full episodes; returns (ms per env.step, steps)."""
    spent, steps = 0.0, 0
    for k in range(episodes):
        obs, _ = env.reset(seed=first_seed + k)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            t0 = time.perf_counter()
            obs, _, term, trunc, _ = env.step(action)
            spent += time.perf_counter() - t0
            steps += 1
            done = term or trunc
    return 1e3 * spent / steps, steps


def main() -> int:
    from stable_baselines3 import PPO

    from vividex_envs.rl.evaluate import load_policy_metadata

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=C.default_data_dir(),
                    help="vividex-data directory (default: $VIVIDEX_DATA or ../shared/vividex-data)")
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=list(OBJECTS))
    ap.add_argument("--repeats", type=int, default=3, help="timed windows per setting (median taken)")
    ap.add_argument("--episodes", type=int, default=3, help="episodes per timed window")
    ap.add_argument("--peer", default=C.default_peer_path(), help="path of mujoco_peer.py")
    ap.add_argument("--cpu", type=int, default=0, help="CPU for the runs (-1: no pinning)")
    a = ap.parse_args()
    if a.repeats < 1 or a.episodes < 1:
        ap.error("--repeats and --episodes must be >= 1")

    print(f"# arm_collision_cost: {C.machine_info()}")
    print(f"# data {a.data}; repeats {a.repeats} x {a.episodes} episodes; stage 2, test mode, deterministic")
    pinned = C.pin_current_thread(a.cpu)
    load = C.BackgroundLoad()
    rows, ratios = [], []
    peer = C.MujocoPeer(a.peer, a.data)
    for short in a.objects:
        path = policy_for(short)
        kwargs = dict(load_policy_metadata(path)["env_kwargs"])
        sim = dict(kwargs.pop("sim", {}) or {})
        model = PPO.load(path, device="cpu")
        envs = {s: gym.make("ViViDex-Relocate-v0", **kwargs, sim={**sim, "arm_collisions": s},
                            data_dir=a.data, mode="test", stage=2) for s in SETTINGS}
        per = {s: [] for s in SETTINGS}
        load.start()
        for r in range(a.repeats):
            for s in SETTINGS:
                ms, _ = timed_episodes(envs[s], model, a.episodes, first_seed=r * a.episodes)
                per[s].append(ms)
        other = load.stop()
        for env in envs.values():
            env.close()
        med = {s: statistics.median(v) for s, v in per.items()}
        sequence = path.stem
        peer.replay_ms(sequence)  # warm-up
        peer_ms = statistics.median(peer.replay_ms(sequence) for _ in range(a.repeats))
        rows.append((short, med, peer_ms, other))
        ratios.append(med["objects"] / med["off"])
    peer.close()
    C.unpin_current_thread()
    print(f"# {pinned}; 'other load' = CPU cores used by other processes meanwhile")
    print()
    hdr = (f"{'object':<10}" + "".join(f"{'ms/step ' + s:>16}" for s in SETTINGS)
           + f"{'objects/off':>13}{'all/off':>10}{'MuJoCo peer ms/25ms':>22}{'other load':>12}")
    print(hdr)
    print("-" * len(hdr))
    for short, med, peer_ms, other in rows:
        print(f"{short:<10}" + "".join(f"{med[s]:>16.3f}" for s in SETTINGS)
              + f"{med['objects'] / med['off']:>13.2f}{med['all'] / med['off']:>10.2f}{peer_ms:>22.3f}{other:>12.2f}")
    print()
    print(f"ratio_objects_vs_off: {statistics.median(ratios):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
