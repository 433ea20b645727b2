#!/usr/bin/env python3
"""Write an mp4 of one episode: the reference replay (default) or a PPO checkpoint, plus one
point-cloud observation of its first frame as a .npy.

    python examples/render_episode.py [reference|runs/x/best.zip] [--data ../shared/vividex-data] [--out episode.mp4]

Same as ``vividex render reference --out episode.mp4``.
"""

import argparse

import numpy as np

from vividex_envs.envs.relocate import RelocateEnv
from vividex_envs.render_video import record_episode

ap = argparse.ArgumentParser()
ap.add_argument("policy", nargs="?", default="reference")
ap.add_argument("--data", default=None)
ap.add_argument("--out", default="episode.mp4")
ap.add_argument("--seed", type=int, default=0)
a = ap.parse_args()

res = record_episode(a.policy, a.out, seed=a.seed, data_dir=a.data)
print(f"wrote {res['path']} ({res['frames']} frames, {res['fps']} fps)")

env = RelocateEnv(data_dir=a.data, mode="test", stage=2, obs_mode="pointcloud",
                  point_cloud={"num_points": 2048, "frame": "all"})
obs, _ = env.reset(seed=a.seed)
np.save(a.out.rsplit(".", 1)[0] + "_pointcloud.npy", obs["point_cloud"])
print("point cloud", obs["point_cloud"].shape, "agent_pos", obs["agent_pos"].shape)
