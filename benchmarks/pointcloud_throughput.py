#!/usr/bin/env python3
"""Cost of one point-cloud observation against the physics control step and against Open3D.

What is measured (all in one process, interleaved step by step so that load on the shared machine
hits every figure alike)
----------------------------------------------------------------------------------------------
* **control step**: ``TaskEnv(obs_mode="state").step(a)``: one 25 ms control step (2.5 ms x 10
  physics steps, upstream), reward and the 346-D state observation; ``a`` replays the reference
  (``reference_actions()``, mode "test"), so the hand reaches, grasps and lifts the object.
* **ours**: ``TaskEnv(obs_mode="pointcloud").point_cloud_observation()`` on a second env stepped with
  the same actions (same states), timed right after that env's own step: three 256 x 256 upstream cameras rasterised in Rust, fused,
  cropped, N = 2048 points sampled uniformly (upstream), world frame. Also N = 512 by farthest-point
  sampling (DP3), N = 2048 with all 24 channels, and N = 2048 on the undecimated meshes
  (``mesh_error = 0``; the default decimates the object and hand meshes within 0.5 mm), on the
  same states.
* **Open3D peer**: ``open3d.t.geometry.RaycastingScene`` on the same triangle meshes at the same poses
  (``depth_meshes()``: the meshes as our cameras see them, decimated within ``mesh_error``), the
  same three pinhole cameras (``point_cloud_cameras()``): build the scene, cast 3 x 65 536 rays,
  unproject the hits, crop z > 1.2 mm, sample 2048 uniformly. Timed whole (the meshes move every
  step, so the BVH is rebuilt) and cast-only; ``nthreads`` = ``--o3d-threads`` (default 1, like ours).
* **depth agreement**: per pixel, our depth vs Open3D's hit distance along the optical axis at the
  same states: share of pixels both see that agree within 1 mm, and share seen by only one of them.

Each figure is the median over the steps (``--steps`` of the reference replay, after 3 untimed
warm-up steps). The main thread is pinned to ``--cpu`` (default 0; -1: not pinned).

The last line is ``ratio_vs_control_step: X`` = ours (3 cameras, N = 2048) / control step; the
target is <= 0.5.

Usage::

    python benchmarks/pointcloud_throughput.py [--data DIR] [--steps 55] [--cpu 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    SEQUENCES,
    BackgroundLoad,
    default_data_dir,
    machine_info,
    pin_current_thread,
    quiet_import_gymnasium_robotics,
    trajectory_path,
)

CROP_Z = 0.0012


def task(data: str, seq: str, obs_mode: str, point_cloud: dict | None = None):
    from vividex_envs import _vividex
    from vividex_envs.envs.relocate import env_kwargs

    kw = env_kwargs(None, trajectory_path(data, seq), data, "test", 2, "absolute", None, None, None)
    return _vividex.TaskEnv(**kw, seed=0, obs_mode=obs_mode, point_cloud=point_cloud)


class Open3DPeer:
    """Depth by ray casting in Open3D on the same meshes and cameras, then the same fuse/crop/sample."""

    def __init__(self, cameras: list[dict], nthreads: int) -> None:
        import open3d as o3d

        self.o3d = o3d
        self.nthreads = nthreads
        self.rays = []
        flip = np.diag([1.0, -1.0, -1.0, 1.0])  # MuJoCo camera (looks along -z, y up) -> OpenCV
        for c in cameras:
            # Open3D puts pixel (u, v)'s ray through (u + 0.5, v + 0.5); ours through (u, v).
            k = np.array([[c["focal"], 0, c["cx"] + 0.5], [0, c["focal"], c["cy"] + 0.5], [0, 0, 1]])
            extrinsic = flip @ np.linalg.inv(c["pose"])
            rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
                o3d.core.Tensor(k), o3d.core.Tensor(extrinsic), c["width"], c["height"])
            self.rays.append((rays, c))
        self.rng = np.random.default_rng(0)

    def build(self, meshes: list[dict]):
        o3d = self.o3d
        scene = o3d.t.geometry.RaycastingScene(nthreads=self.nthreads)
        for m in meshes:
            scene.add_triangles(o3d.core.Tensor(m["vertices"]), o3d.core.Tensor(m["triangles"]))
        return scene

    def cast(self, scene) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per camera: (ray origins+directions (H, W, 6), t_hit (H, W))."""
        return [(rays, scene.cast_rays(rays, nthreads=self.nthreads)["t_hit"].numpy()) for rays, _ in self.rays]

    def observe(self, meshes: list[dict], num_points: int = 2048) -> np.ndarray:
        scene = self.build(meshes)
        pts = []
        for rays, t in self.cast(scene):
            r = rays.numpy()
            hit = np.isfinite(t)
            p = r[hit][:, :3] + r[hit][:, 3:] * t[hit][:, None]
            pts.append(p[p[:, 2] > CROP_Z])
        p = np.concatenate(pts)
        if len(p) >= num_points:
            return p[self.rng.choice(len(p), num_points, replace=False)].astype(np.float32)
        return np.concatenate([p, np.ones((num_points - len(p), 3))]).astype(np.float32)

    def depth(self, meshes: list[dict]) -> list[np.ndarray]:
        """Depth along each optical axis (0 = no hit)."""
        scene = self.build(meshes)
        out = []
        for (rays, t), (_, c) in zip(self.cast(scene), self.rays):
            r = rays.numpy()
            axis = -c["pose"][:3, 2]  # optical axis (camera -z) in the world
            d = t * (r[..., 3:] @ axis)
            out.append(np.where(np.isfinite(t), d, 0.0))
        return out


def ms(f) -> float:
    t = time.perf_counter()
    f()
    return (time.perf_counter() - t) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=default_data_dir())
    ap.add_argument("--sequence", default=SEQUENCES[0])
    ap.add_argument("--steps", type=int, default=55, help="timed steps of the reference replay (at most 57)")
    ap.add_argument("--cpu", type=int, default=0, help="CPU to pin to (-1: no pinning)")
    ap.add_argument("--o3d-threads", type=int, default=1)
    args = ap.parse_args()
    quiet_import_gymnasium_robotics()
    pinned = pin_current_thread(args.cpu)

    state = task(args.data, args.sequence, "state")
    ours = task(args.data, args.sequence, "pointcloud")  # upstream: 3 x 256^2, 2048 uniform, world
    fps = task(args.data, args.sequence, "pointcloud", {"num_points": 512, "sampling": "fps"})
    allc = task(args.data, args.sequence, "pointcloud", {"frame": "all"})
    exact = task(args.data, args.sequence, "pointcloud", {"mesh_error": 0.0})  # undecimated meshes
    envs = [state, ours, fps, allc, exact]
    for e in envs:
        e.reset(0)
    actions = state.reference_actions()
    try:
        peer = Open3DPeer(ours.point_cloud_cameras(), args.o3d_threads)
        import open3d

        peer_name = f"open3d {open3d.__version__} RaycastingScene"
    except ImportError:
        peer, peer_name = None, "open3d not installed (pip install open3d)"

    rows: dict[str, list[float]] = {k: [] for k in (
        "control step", "ours 3 cams N=2048 uniform", "ours N=512 fps", "ours N=2048 all (24 ch)",
        "ours exact meshes (mesh_error 0)", "open3d build+cast+fuse", "open3d cast only")}
    agree, only_one, both = 0, 0, 0
    load = BackgroundLoad().start()
    n = min(args.steps + 3, len(actions))
    for t in range(n):
        a = actions[t]
        step_ms = ms(lambda: state.step(a))
        # Each observation is timed right after its own env's step, as in use.
        ours.step(a)
        o = ms(ours.point_cloud_observation)
        fps.step(a)
        f = ms(fps.point_cloud_observation)
        allc.step(a)
        c = ms(allc.point_cloud_observation)
        exact.step(a)
        x = ms(exact.point_cloud_observation)
        if peer is not None:
            meshes = ours.depth_meshes()
            p_all = ms(lambda: peer.observe(meshes))
            scene = peer.build(meshes)
            p_cast = ms(lambda: peer.cast(scene))
            if t % 10 == 0:  # depth agreement on a few states
                mine = ours.depth_images()
                for d_ours, d_peer in zip(mine, peer.depth(meshes)):
                    hit_o, hit_p = d_ours > 0, d_peer > 0
                    b = hit_o & hit_p
                    both += int(b.sum())
                    agree += int((np.abs(d_ours[b] - d_peer[b]) < 1e-3).sum())
                    only_one += int((hit_o ^ hit_p).sum())
        else:
            p_all = p_cast = float("nan")
        if t < 3:
            continue
        for k, v in zip(rows, (step_ms, o, f, c, x, p_all, p_cast)):
            rows[k].append(v)
    other = load.stop()

    med = {k: statistics.median(v) if v else float("nan") for k, v in rows.items()}
    print(f"# {machine_info()}")
    print(f"# sequence {args.sequence}, {len(rows['control step'])} timed steps, main thread {pinned}, "
          f"other load {other:.2f} cores")
    print(f"# peer: {peer_name}, nthreads={args.o3d_threads}")
    print(f"# fused points per observation (last state): {ours.point_cloud_valid_points} kept of "
          f"{len(ours.fused_point_cloud()[0])} fused")
    print(f"{'what':32} {'median ms':>10} {'x control step':>15}")
    for k, v in med.items():
        print(f"{k:32} {v:10.3f} {v / med['control step']:15.3f}")
    if both:
        print(f"depth agreement: {agree / both:.4f} of {both} pixels seen by both within 1 mm; "
              f"{only_one} pixels seen by only one ({only_one / (both + only_one):.4f})")
    print(f"speedup_vs_open3d: {med['open3d build+cast+fuse'] / med['ours 3 cams N=2048 uniform']:.2f}")
    print(f"ratio_vs_control_step: {med['ours 3 cams N=2048 uniform'] / med['control step']:.3f}")


if __name__ == "__main__":
    main()
