#!/usr/bin/env python3
"""Step cost of ViViDex-Pour-v0 and ViViDex-PlaceInside-v0 relative to ViViDex-Relocate-v0.

What is measured
----------------
For each task, ``gym.make(ID, mode="test", action_mode="residual", stage=2)``, through the Python
API, single env, main thread pinned to one CPU (``--cpu``):

* **replay**: the episode's reference replay (zero residuals; the hand reaches, grasps and carries
  the object along the reference, so containers and particles are in play), reset at the end of
  each episode (test mode: full episodes);
* **random**: uniform random residual actions in [-1, 1], reset at the end of each episode.

Each figure is the median over ``--repeats`` timed windows of at least ``--seconds`` each (tasks
interleaved within a repeat), reset time included, actions drawn outside the timer. Without
``--data`` the built-in objects and references are used; with it the upstream sequences (relocate:
the mustard bottle's Protocol #1 sequence; pour: the 025_mug sequence; place inside: the 011_banana
sequence). ``--pour-particles N`` adds a pour row with N particles of 4 mm.

The last line is ``ratio_pour_vs_relocate: X`` (pour ms per step / relocate ms per step, replay
workload); the line before it gives the same for place inside. The ``other load`` column is the
CPU (in cores) other processes used during the measurements.

Usage::

    python benchmarks/task_step_cost.py [--data DIR] [--repeats 3] [--seconds 3] [--pour-particles 300]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import gymnasium as gym
import numpy as np

import _common as C
import vividex_envs  # noqa: F401


def make(env_id: str, data: str | None, **kw):
    if data:
        kw["data_dir"] = data
    return gym.make(env_id, mode="test", action_mode="residual", stage=2, **kw).unwrapped


def stepper(env, workload: str, seed: int):
    """A function doing one env step (resetting at episode ends); returns 1."""
    rng = np.random.default_rng(seed)
    state = {"t": 0, "ref": None, "ep": 0}

    def reset():
        env.reset(seed=seed + state["ep"])
        state["ep"] += 1
        state["t"] = 0
        state["ref"] = env.reference_actions() if workload == "replay" else \
            rng.uniform(-1, 1, (env.horizon, 30))

    reset()

    def step():
        a = state["ref"][min(state["t"], len(state["ref"]) - 1)]
        _, _, te, tr, _ = env.step(a)
        state["t"] += 1
        if te or tr:
            reset()
        return 1

    return step


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="data directory (default: built-in objects and references)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--cpu", type=int, default=0, help="CPU to pin to (-1: no pinning)")
    ap.add_argument("--pour-particles", type=int, default=0, help="also measure pour with N particles of 4 mm")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    pinned = C.pin_current_thread(a.cpu) if a.cpu >= 0 else "unpinned"
    print(C.machine_info())
    print(f"single env, {pinned}; data: {a.data or 'built-in'}; {a.repeats} x >= {a.seconds} s per figure")
    rows = [("relocate", "ViViDex-Relocate-v0", {}), ("pour", "ViViDex-Pour-v0", {}),
            ("place_inside", "ViViDex-PlaceInside-v0", {})]
    if a.pour_particles:
        rows.append((f"pour ({a.pour_particles} x 4 mm)", "ViViDex-Pour-v0",
                     {"particle_count": a.pour_particles, "particle_radius": 0.004}))
    ms: dict[tuple[str, str], list[float]] = {}
    load = C.BackgroundLoad().start()
    for workload in ("replay", "random"):
        fns = {name: stepper(make(eid, a.data, **kw), workload, a.seed) for name, eid, kw in rows}
        for f in fns.values():
            for _ in range(20):
                f()
        for _ in range(a.repeats):
            for name, f in fns.items():
                steps, t0 = 0, time.perf_counter()
                while time.perf_counter() - t0 < a.seconds:
                    for _ in range(10):
                        steps += f()
                ms.setdefault((name, workload), []).append(1e3 * (time.perf_counter() - t0) / steps)
    other = load.stop()
    base = {w: statistics.median(ms[("relocate", w)]) for w in ("replay", "random")}
    print(f"{'task':<24} {'replay ms/step':>15} {'x relocate':>11} {'random ms/step':>15} {'x relocate':>11}"
          f" {'other load':>11}")
    for name, _, _ in rows:
        r, q = statistics.median(ms[(name, "replay")]), statistics.median(ms[(name, "random")])
        print(f"{name:<24} {r:15.3f} {r / base['replay']:11.2f} {q:15.3f} {q / base['random']:11.2f} {other:11.2f}")
    place = statistics.median(ms[("place_inside", "replay")]) / base["replay"]
    pour = statistics.median(ms[("pour", "replay")]) / base["replay"]
    print(f"ratio_place_inside_vs_relocate: {place:.2f}")
    print(f"ratio_pour_vs_relocate: {pour:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
