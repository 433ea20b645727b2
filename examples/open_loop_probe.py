"""Open-loop controllers on the relocate reference: can a fixed controller replace the learned policy?

Diagnostic for docs/results.md. Each variant drives ViViDex-Relocate-v0 (absolute actions, test mode,
stage 2) with servo targets computed from the episode's reference only (no learning):

* ``replay``: the reference's joint targets (what residual 0 replays);
* ``lead K``: root targets pushed ahead of the root servo by K x (reference - current root joints);
* ``feedforward``: root targets that invert the measured servo dynamics along the reference
  (u = q_ref + (c dq_ref + m ddq_ref) / kp, m 4.9 kg on the slides; docs/results.md);
* any of them with ``hand_init="reference"`` (the hand starts at the pre-grasp window's first frame)
  and with the squeeze applied from the reference's lift onset instead of the end of the pre-grasp.

Prints one row per variant: pre-grasp error at the end of the window, max object lift, final
goal distance, SR10 (mean over seeds). Usage::

    python examples/open_loop_probe.py --data ../shared/vividex-data --seeds 4
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import vividex_envs  # noqa: F401
from vividex_envs import _vividex

SQUEEZE = {"FFJ2": 1.0, "MFJ2": 1.0, "RFJ2": 1.0, "LFJ2": 1.0, "THJ3": 1.0, "THJ0": -1.0}
#: Root servo model measured from step responses (5 ms x 5): slides m 4.9 kg, c 20 N s/m, kp 175;
#: hinges kp 150, c 20 (inertia ~1 kg m^2 as an order of magnitude).
MASS = np.array([4.9, 4.9, 4.9, 1.0, 1.0, 1.0])
DAMPING = np.full(6, 20.0)
KP = np.array([175.0, 175.0, 175.0, 150.0, 150.0, 150.0])


def run(path: str, data: str, seeds: int, lead: float, feedforward: bool, hand_init: str, squeeze_onset: int | None):
    obj = _vividex.load_trajectory(path)["object_name"]
    sim = _vividex.Simulator(object=obj, data_dir=data)
    ranges = np.asarray(sim.ctrl_ranges)
    mid, half = ranges.mean(1), (ranges[:, 1] - ranges[:, 0]) / 2
    names = sim.joint_names
    env = gym.make("ViViDex-Relocate-v0", trajectory=path, data_dir=data, mode="test", stage=2,
                   action_mode="absolute", grasp_squeeze=1.0 if squeeze_onset is None else 0.0,
                   sim={"timestep": 0.005, "substeps": 5}, hand_init=hand_init).unwrapped
    dt = 0.025
    rows = []
    for seed in range(seeds):
        env.reset(seed=seed)
        targets = mid + env.reference_actions() * half
        p = env.episode_reference()["pregrasp_steps"]
        if squeeze_onset is not None:
            for k in range(len(targets)):
                if k >= p - 1 + squeeze_onset:
                    for n, sign in SQUEEZE.items():
                        targets[k, names.index(n)] += sign
        n = len(targets)
        for k in range(env.horizon):
            c = targets[k].copy()
            if feedforward:
                q = lambda i: targets[min(max(i, 0), n - 1), :6]  # noqa: E731
                v = (q(k + 1) - q(k - 1)) / (2 * dt)
                a = (q(k + 1) - 2 * q(k) + q(k - 1)) / dt**2
                c[:6] = q(k + 1) + (DAMPING * v + MASS * a) / KP
            c[:6] += lead * (c[:6] - env._task.qpos()[:6])
            _, _, term, trunc, _ = env.step(np.clip((c - mid) / half, -1, 1))
            if term or trunc:
                break
        m = env.metrics()
        rows.append([m["pregrasp_error"], m["max_lift"], m["final_goal_distance"], m["SR10"]])
    return np.mean(rows, 0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--sequence", default="ycb-005_tomato_soup_can-20200709-subject-01-20200709_142853")
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args()
    path = f"{args.data}/trajectories/ycb/{args.sequence}.npz"
    variants = [
        ("replay", 0.0, False, "zero", None),
        ("replay, hand_init=reference", 0.0, False, "reference", None),
        ("lead 1", 1.0, False, "zero", None),
        ("lead 1, hand_init=reference", 1.0, False, "reference", None),
        ("lead 2, hand_init=reference", 2.0, False, "reference", None),
        ("lead 1, hand_init=reference, squeeze at lift onset", 1.0, False, "reference", 10),
        ("feedforward, hand_init=reference", 0.0, True, "reference", None),
    ]
    print(f"{args.sequence}, {args.seeds} seeds, test mode, stage 2, 5 ms x 5\n")
    print("| controller | pre-grasp error | max lift | final goal distance | SR10 |")
    print("|---|---|---|---|---|")
    for name, lead, ff, init, onset in variants:
        pe, lift, dist, sr = run(path, args.data, args.seeds, lead, ff, init, onset)
        print(f"| {name} | {100 * pe:.1f} cm | {100 * lift:.1f} cm | {100 * dist:.1f} cm | {sr:.2f} |", flush=True)


if __name__ == "__main__":
    main()
