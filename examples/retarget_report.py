"""Retargeting quality on the five Protocol #1 references (numbers of docs/retarget.md).

For each sequence:

* *jpos*: the reference's own ``robot_jpos`` (palm + 5 fingertip points) as targets;
* *human 11*: a "human" hand in MANO order built from the reference's Adroit bodies (wrist,
  thumb CMC/MCP/IP/tip, finger MCP/PIP/DIP/tip), retargeted through the DexYCB helper with the
  11-keypoint table (wrist, 5 tips, 5 middle phalanges); pre-grasp step from the kinematic replay;
* *scaled*: the same hand scaled about the wrist by 0.8 and 1.25 (smaller / larger than the robot).

Errors are mean distances over keypoints and frames (mm); jump = largest frame-to-frame change of
any joint (rad or m).

    python examples/retarget_report.py --data ../shared/vividex-data
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from vividex_envs import kinematics
from vividex_envs.retarget import hand_table, retarget, retarget_dexycb

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "benchmarks"))
from _common import SEQUENCES, default_data_dir, short_name, trajectory_path  # noqa: E402

MANO_FROM_ADROIT = [
    "wrist_point",
    "thknuckle_point", "thmiddle_point", "thdistal", "thdistal_point",
    "ffknuckle_point", "ffmiddle_point", "ffdistal", "ffdistal_point",
    "mfknuckle_point", "mfmiddle_point", "mfdistal", "mfdistal_point",
    "rfknuckle_point", "rfmiddle_point", "rfdistal", "rfdistal_point",
    "lfknuckle_point", "lfmiddle_point", "lfdistal", "lfdistal_point",
]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=default_data_dir())
    a = ap.parse_args()
    info = kinematics.robot_info("adroit", data_dir=a.data)
    table = hand_table("adroit", data_dir=a.data)
    print("| sequence | T | jpos err (mm) | jpos frame-0 err (mm) | jpos jump | human 11 err (mm) | pregrasp ours / stored | scaled 0.8 err (mm) | scaled 1.25 err (mm) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for s in SEQUENCES:
        with np.load(trajectory_path(a.data, s)) as d:
            t = {k: d[k] for k in d.files}
        q, e = retarget("adroit", info["jpos_bodies"], t["robot_jpos"], data_dir=a.data, return_info=True)
        err = e["keypoint_error"]
        pos = kinematics.forward("adroit", t["robot_qpos"].astype(np.float64), MANO_FROM_ADROIT, data_dir=a.data)
        joints = np.stack([pos[n] for n in MANO_FROM_ADROIT], axis=1)
        pose = np.concatenate([quat_to_matrix(t["object_orientation"]), t["object_translation"][:, :, None]], axis=2)
        res = retarget_dexycb(joints, pose, str(t["object_name"]), data_dir=a.data)
        scaled = []
        for k in (0.8, 1.25):
            sj = joints[:, :1] + k * (joints - joints[:, :1])
            _, se = retarget("adroit", [b for _, b in table], sj[:, [m for m, _ in table]], data_dir=a.data, return_info=True)
            scaled.append(se["keypoint_error"].mean() * 1e3)
        print(f"| {short_name(s)} | {len(err)} | {err.mean() * 1e3:.2f} | {err[0] * 1e3:.2f} | "
              f"{np.abs(np.diff(q, axis=0)).max():.3f} | {res['keypoint_error'].mean() * 1e3:.2f} | "
              f"{res['pregrasp_step']} / {int(t['pregrasp_step'])} | {scaled[0]:.2f} | {scaled[1]:.2f} |")


if __name__ == "__main__":
    main()
