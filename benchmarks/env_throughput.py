#!/usr/bin/env python3
"""Environment throughput through the Python API: env steps per second (and simulated s per wall s).

What is measured
----------------
* **ours, single env**: ``gym.make("ViViDex-Relocate-v0", mode="train")`` on one reference,
  uniform random actions in [-1, 1], ``reset()`` whenever an episode terminates or truncates (with
  random actions train-mode episodes end early, so resets are a sizeable part of the work and are
  included in the time). Main thread pinned to one CPU (``--cpu``).
* **ours, batched**: ``vividex_envs.vector.make_batch(N, num_threads=--threads)`` for each N in
  ``--num-envs``, random actions, auto-reset in Rust; steps/s counts env steps (N per ``step``).
  Uses ``--threads`` cores, unpinned.
* **MuJoCo peer**: ``shared/tools/mujoco_peer.py`` replaying the same reference open loop, imported
  in-process; its ms per 25 ms control step (bare physics: ctrl + gravity compensation + 10
  ``mj_step``, no observation or reward) converted to steps/s. Pinned like the single env.
* **gymnasium-robotics ``AdroitHandRelocate-v1``**: random actions, reset on truncation; its
  control step is 10 ms (2 ms x 5), so compare simulated seconds per wall-clock second, not steps/s.
  Pinned like the single env.

Each figure is the median over ``--repeats`` timed windows of at least ``--seconds`` each, after a
short untimed warm-up. Actions are drawn beforehand, outside the timer.

The last line is ``ratio_vs_mujoco: X`` = our single-env steps/s / MuJoCo peer steps/s (both 25 ms
control steps); above 1 means ours is faster. The ``other load`` column is the CPU (in cores) that
other processes used during each measurement: figures taken with it well above 0 are disturbed.

* **ours, Allegro** (``--allegro``): the single env and the largest batch again with
  ``hand="allegro"`` (UR5 + Allegro, 22-D twist actions, 50 ms control step), same sequence.

Usage::

    python benchmarks/env_throughput.py [--data DIR] [--repeats 3] [--seconds 4] [--num-envs 8 16] [--allegro]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import gymnasium as gym
import numpy as np

import _common as C

C.quiet_import_gymnasium_robotics()
import gymnasium_robotics  # noqa: E402
import vividex_envs  # noqa: E402,F401  (registers ViViDex-Relocate-v0)
from vividex_envs.vector import make_batch  # noqa: E402

N_ACTIONS = 4096  # pre-drawn random actions, cycled


def timed_windows(step_fn, repeats: int, seconds: float, warmup: int = 20) -> list[float]:
    """Call ``step_fn()`` (returns env steps done) in ``repeats`` windows of >= ``seconds``; steps/s each."""
    for _ in range(warmup):
        step_fn()
    rates = []
    for _ in range(repeats):
        steps, t0 = 0, time.perf_counter()
        while True:
            for _ in range(10):
                steps += step_fn()
            dt = time.perf_counter() - t0
            if dt >= seconds:
                break
        rates.append(steps / dt)
    return rates


def bench_single_env(data: str, sequence: str, repeats: int, seconds: float, seed: int,
                     hand: str = "adroit") -> tuple[float, float]:
    """Our gym env, train mode, random actions: (steps/s, mean episode length)."""
    env = gym.make("ViViDex-Relocate-v0", data_dir=data, trajectory=sequence, mode="train", hand=hand)
    n_act = env.action_space.shape[0]
    actions = np.random.default_rng(seed).uniform(-1, 1, (N_ACTIONS, n_act)).astype(np.float32)
    env.reset(seed=seed)
    state = {"i": 0, "episodes": 0, "steps": 0}

    def step() -> int:
        _, _, term, trunc, _ = env.step(actions[state["i"] % N_ACTIONS])
        state["i"] += 1
        state["steps"] += 1
        if term or trunc:
            env.reset()
            state["episodes"] += 1
        return 1

    rates = timed_windows(step, repeats, seconds)
    env.close()
    return statistics.median(rates), state["steps"] / max(state["episodes"], 1)


def bench_batch(data: str, sequence: str, num_envs: int, threads: int, repeats: int, seconds: float,
                seed: int, hand: str = "adroit") -> float:
    """Our Rust batch, auto-reset: env steps/s."""
    batch = make_batch(num_envs, seed=seed, num_threads=threads, data_dir=data, trajectory=sequence, mode="train",
                       hand=hand)
    actions = np.random.default_rng(seed).uniform(-1, 1, (N_ACTIONS // num_envs, num_envs, batch.action_size))
    batch.reset(None)
    state = {"i": 0}

    def step() -> int:
        batch.step(actions[state["i"] % len(actions)])
        state["i"] += 1
        return num_envs

    return statistics.median(timed_windows(step, repeats, seconds))


def bench_gym_robotics(repeats: int, seconds: float, seed: int) -> tuple[float, float]:
    """gymnasium-robotics AdroitHandRelocate-v1, random actions: (steps/s, control dt in s)."""
    gym.register_envs(gymnasium_robotics)
    env = gym.make("AdroitHandRelocate-v1")
    space = env.action_space
    actions = np.random.default_rng(seed).uniform(space.low, space.high, (N_ACTIONS, space.shape[0])).astype(space.dtype)
    env.reset(seed=seed)
    state = {"i": 0}

    def step() -> int:
        _, _, term, trunc, _ = env.step(actions[state["i"] % N_ACTIONS])
        state["i"] += 1
        if term or trunc:
            env.reset()
        return 1

    rate = statistics.median(timed_windows(step, repeats, seconds))
    dt = float(env.unwrapped.dt)
    env.close()
    return rate, dt


def bench_peer(peer: C.MujocoPeer, sequence: str, repeats: int, seconds: float) -> float:
    """MuJoCo peer open-loop replay: steps/s (1000 / ms per control step), median over windows."""
    peer.replay_ms(sequence)  # warm-up
    rates = []
    for _ in range(repeats):
        ms, t0 = [], time.perf_counter()
        while not ms or time.perf_counter() - t0 < seconds:
            ms.append(peer.replay_ms(sequence))
        rates.append(1e3 / statistics.fmean(ms))
    return statistics.median(rates)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=C.default_data_dir(),
                    help="vividex-data directory (default: $VIVIDEX_DATA or ../shared/vividex-data)")
    ap.add_argument("--sequence", default=C.SEQUENCES[0], help="reference for our env and the peer")
    ap.add_argument("--repeats", type=int, default=3, help="timed windows per measurement (median taken)")
    ap.add_argument("--seconds", type=float, default=4.0, help="minimum length of one timed window")
    ap.add_argument("--num-envs", type=int, nargs="+", default=[8, 16], help="batch sizes")
    ap.add_argument("--threads", type=int, default=2, help="Rust threads of the batched env")
    ap.add_argument("--peer", default=C.default_peer_path(), help="path of mujoco_peer.py")
    ap.add_argument("--cpu", type=int, default=0, help="CPU for the single-threaded runs (-1: no pinning)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--allegro", action="store_true", help="also measure hand='allegro' (single env, largest batch)")
    a = ap.parse_args()
    if a.repeats < 1 or a.seconds <= 0:
        ap.error("--repeats must be >= 1 and --seconds > 0")

    print(f"# env_throughput: {C.machine_info()}")
    print(f"# data {a.data}; sequence {a.sequence}; repeats {a.repeats} x >= {a.seconds:g} s")

    load = C.BackgroundLoad()
    pinned = C.pin_current_thread(a.cpu)
    load.start()
    single, ep_len = bench_single_env(a.data, a.sequence, a.repeats, a.seconds, a.seed)
    single_row = (f"ours single env (train, mean episode {ep_len:.1f} steps)", "1", single, C.CONTROL_DT, load.stop())
    peer = C.MujocoPeer(a.peer, a.data)
    load.start()
    peer_rate = bench_peer(peer, a.sequence, a.repeats, a.seconds)
    peer_row = ("MuJoCo peer open-loop replay (bare physics)", "1", peer_rate, C.CONTROL_DT, load.stop())
    peer.close()
    load.start()
    gr_rate, gr_dt = bench_gym_robotics(a.repeats, a.seconds, a.seed)
    gr_row = ("gymnasium-robotics AdroitHandRelocate-v1", "1", gr_rate, gr_dt, load.stop())
    C.unpin_current_thread()  # the batch's Rust threads may use every CPU
    batch_rows = []
    for n in a.num_envs:
        load.start()
        rate = bench_batch(a.data, a.sequence, n, a.threads, a.repeats, a.seconds, a.seed)
        batch_rows.append((f"ours batched, {n} envs, {a.threads} threads", str(a.threads), rate, C.CONTROL_DT,
                           load.stop()))

    allegro_rows = []
    if a.allegro:
        allegro_dt = 0.05  # [SP] 5 ms x 10
        C.pin_current_thread(a.cpu)
        load.start()
        rate, ep = bench_single_env(a.data, a.sequence, a.repeats, a.seconds, a.seed, hand="allegro")
        allegro_rows.append((f"ours allegro single env (mean episode {ep:.1f} steps)", "1", rate, allegro_dt, load.stop()))
        C.unpin_current_thread()
        n = max(a.num_envs)
        load.start()
        rate = bench_batch(a.data, a.sequence, n, a.threads, a.repeats, a.seconds, a.seed, hand="allegro")
        allegro_rows.append((f"ours allegro batched, {n} envs, {a.threads} threads", str(a.threads), rate, allegro_dt,
                             load.stop()))

    print(f"# single-threaded rows: {pinned}; 'other load' = CPU cores used by other processes meanwhile")
    print()
    hdr = (f"{'environment':<50}{'cores':>6}{'control dt':>12}{'steps/s':>9}{'wall ms/step':>14}"
           f"{'sim s/wall s':>14}{'other load':>12}")
    print(hdr)
    print("-" * len(hdr))
    for label, cores, rate, dt, other in [single_row, *batch_rows, peer_row, gr_row, *allegro_rows]:
        print(f"{label:<50}{cores:>6}{1e3 * dt:>9.0f} ms{rate:>9.0f}{1e3 / rate:>14.3f}{rate * dt:>14.2f}"
              f"{other:>12.2f}")
    print()
    print(f"ratio_vs_mujoco: {single / peer_rate:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
