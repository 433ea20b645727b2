"""Retargeting speed and accuracy: our Rust Eq. 1 optimiser vs dex-retargeting, same keypoints.

Targets: the ``robot_jpos`` of the five Protocol #1 Adroit references (palm + 5 fingertip points,
world frame), i.e. positions the hand can reach exactly. Both solvers retarget every frame of every
sequence in order, warm-started from the previous frame, starting from the mean of the joint limits.

* **ours**: ``vividex_envs.retarget.retarget("adroit", links, targets)`` (projected
  Levenberg-Marquardt on Eq. 1, alpha = 4e-3, analytic Jacobians, couplings exact).
* **dex-retargeting** (``PositionOptimizer``, NLopt SLSQP on a Huber position loss + 4e-3
  ||q - q_prev||^2, pinocchio kinematics). It needs a URDF: dex-retargeting cannot read the Adroit
  MJCF, so the benchmark writes our kinematics-only URDF export (``vividex_envs.kinematics.urdf``)
  into a temporary directory and checks that pinocchio's FK of it equals ours (printed). The four
  Adroit finger couplings are given to it as a ``MimicJointKinematicAdaptor``; the leader joints'
  bounds are the same as ours (own limits intersected with the follower's).

Keypoint error: mean over keypoints and frames of ||x_j(q_t) - psi_j,t||, computed with our FK for
both. Frames/s: all frames of the five sequences over the wall time of the solve only, median of
``--repeats`` runs, one thread. Last line: ``ratio_vs_dex_retargeting: X`` = our frames/s / theirs.

    python benchmarks/retarget_throughput.py --data ../shared/vividex-data
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _common import SEQUENCES, default_data_dir, pin_current_thread, short_name, trajectory_path  # noqa: E402

from vividex_envs import kinematics  # noqa: E402
from vividex_envs.retarget import ALPHA, retarget  # noqa: E402


def leader_bounds(info: dict) -> dict[str, tuple[float, float]]:
    names = info["joint_names"]
    lim = {n: tuple(info["joint_limits"][i]) for i, n in enumerate(names)}
    for leader, follower, c in info["couplings"]:
        lo, hi = lim[follower][0] / c, lim[follower][1] / c
        lo, hi = min(lo, hi), max(lo, hi)
        lim[leader] = (max(lim[leader][0], lo), min(lim[leader][1], hi))
    return lim


class DexPeer:
    """dex-retargeting's PositionOptimizer on our URDF export of the Adroit hand."""

    def __init__(self, data_dir: str, links: list[str], info: dict, tmp: str):
        import pinocchio as pin
        from dex_retargeting.kinematics_adaptor import MimicJointKinematicAdaptor
        from dex_retargeting.optimizer import PositionOptimizer
        from dex_retargeting.robot_wrapper import RobotWrapper

        path = os.path.join(tmp, "adroit_kinematic.urdf")
        with open(path, "w") as f:
            f.write(kinematics.urdf("adroit", data_dir=data_dir))
        self.robot = RobotWrapper(path)
        pin_names = self.robot.dof_joint_names
        self.ours_names = info["joint_names"]
        self.perm = [self.ours_names.index(n) for n in pin_names]  # pin index -> our index
        mimic = [f for _, f, _ in info["couplings"]]
        self.target_names = [n for n in pin_names if n not in mimic]
        self.opt = PositionOptimizer(self.robot, self.target_names, links, np.arange(len(links)),
                                     huber_delta=0.02, norm_delta=ALPHA)
        self.opt.set_kinematic_adaptor(MimicJointKinematicAdaptor(
            self.robot, self.target_names, [l for l, _, _ in info["couplings"]], mimic,
            [c for _, _, c in info["couplings"]], [0.0] * len(mimic)))
        bounds = leader_bounds(info)
        self.opt.set_joint_limit(np.array([bounds[n] for n in self.target_names]))
        self.q0_target = np.array([info["initial_qpos"][self.ours_names.index(n)] for n in self.target_names])
        # FK agreement of the exported URDF with ours.
        self.pin, self.model = pin, self.robot.model
        self.links = links

    def fk_error(self, qpos: np.ndarray, jpos: np.ndarray) -> float:
        data = self.model.createData()
        ids = [self.model.getFrameId(b) for b in self.links]
        err = 0.0
        for q, j in zip(qpos, jpos):
            self.pin.framesForwardKinematics(self.model, data, np.asarray(q, np.float64)[self.perm])
            err = max(err, float(np.abs(np.stack([data.oMf[i].translation for i in ids]) - j).max()))
        return err

    def retarget(self, targets: np.ndarray) -> np.ndarray:
        last = self.q0_target.copy()
        out = np.empty((len(targets), len(self.ours_names)))
        pin_q = np.zeros(self.robot.dof)
        for t, tg in enumerate(targets):
            last = self.opt.retarget(tg, np.array([]), last).astype(np.float64)
            pin_q[self.opt.idx_pin2target] = last
            full = self.opt.adaptor.forward_qpos(pin_q.copy())
            out[t, self.perm] = full
        return out


def keypoint_error(qpos: np.ndarray, targets: np.ndarray, links: list[str], data_dir: str) -> np.ndarray:
    pos = kinematics.forward("adroit", qpos, links, data_dir=data_dir)
    return np.linalg.norm(np.stack([pos[b] for b in links], 1) - targets, axis=2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=default_data_dir())
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cpu", type=int, default=0, help="pin to this CPU (-1: no pinning)")
    a = ap.parse_args()
    pinned = pin_current_thread(a.cpu)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    from importlib.metadata import version

    info = kinematics.robot_info("adroit", data_dir=a.data)
    links = info["jpos_bodies"]
    seqs = {}
    for s in SEQUENCES:
        with np.load(trajectory_path(a.data, s)) as d:
            seqs[s] = (d["robot_jpos"].astype(np.float64), d["robot_qpos"].astype(np.float64))
    frames = sum(len(j) for j, _ in seqs.values())
    with tempfile.TemporaryDirectory() as tmp:
        peer = DexPeer(a.data, links, info, tmp)
        fk = max(peer.fk_error(q, j) for j, q in seqs.values())
        print(f"dex-retargeting {version('dex-retargeting')} on our URDF export; pinocchio FK vs stored robot_jpos: "
              f"max {fk:.1e} m; {frames} frames in {len(seqs)} sequences, {pinned}, {a.repeats} repeats")
        times = {"ours": [], "dex": []}
        results: dict[str, dict[str, np.ndarray]] = {"ours": {}, "dex": {}}
        for _ in range(a.repeats):  # interleaved
            t0 = time.perf_counter()
            for s, (j, _) in seqs.items():
                results["ours"][s] = retarget("adroit", links, j, data_dir=a.data)
            times["ours"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            for s, (j, _) in seqs.items():
                results["dex"][s] = peer.retarget(j)
            times["dex"].append(time.perf_counter() - t0)
    lim = info["joint_limits"]
    print(f"\n| sequence | frames | ours mean / max err (mm) | dex-retargeting mean / max err (mm) |")
    print("|---|---|---|---|")
    all_err = {"ours": [], "dex": []}
    for s, (j, _) in seqs.items():
        row = [short_name(s), str(len(j))]
        for k in ("ours", "dex"):
            e = keypoint_error(results[k][s], j, links, a.data)
            all_err[k].append(e.ravel())
            row.append(f"{e.mean() * 1e3:.2f} / {e.max() * 1e3:.2f}")
        print("| " + " | ".join(row) + " |")
    fps = {k: frames / statistics.median(v) for k, v in times.items()}
    print("\n| solver | frames/s | mean err (mm) | median err (mm) | max frame jump | limit violations |")
    print("|---|---|---|---|---|---|")
    for k, name in (("ours", "ours (Rust, Eq. 1)"), ("dex", "dex-retargeting PositionOptimizer")):
        e = np.concatenate(all_err[k]) * 1e3
        q = np.concatenate(list(results[k].values()))
        jump = max(np.abs(np.diff(v, axis=0)).max() for v in results[k].values())
        viol = int(np.sum((q < lim[:, 0] - 1e-9) | (q > lim[:, 1] + 1e-9)))
        print(f"| {name} | {fps[k]:.0f} | {e.mean():.2f} | {np.median(e):.2f} | {jump:.3f} | {viol} |")
    print(f"\nratio_vs_dex_retargeting: {fps['ours'] / fps['dex']:.1f}")


if __name__ == "__main__":
    main()
