"""LeRobot side of ViViDex on the CPU: dataset frames written per second, a diffusion training step
(batch 64) and ``select_action`` latency of ``vividex_dp3_cpu``.

1. Frames written: ``vividex_envs.lerobot.dataset.collect`` of reference-replay episodes with
   ``--points``-point clouds (upstream 2048); the time of the commits (``resume`` + ``add_frame`` x
   60 + ``save_episode`` + ``finalize`` per episode) only, not the rollouts.
2. Training step: forward + backward + AdamW step on batches of 64 windows (n_obs 2, horizon 16) from
   that dataset, normalised by the LeRobot preprocessor (sampling and normalisation outside the
   timer). Peer in the same run: LeRobot's stock ``diffusion`` policy with the same UNet, conditioned
   on ``observation.state`` and a 60-D ``observation.environment_state`` instead of the cloud (what
   the point-cloud encoder costs on top).
3. ``select_action``: planning latency (the call that runs 10 DDIM steps and fills the 8-action
   chunk) and the mean over the steps of a chunk; preprocessor and postprocessor included.

Targets on this machine: training step <= 0.5 s, select_action <= 50 ms (issue 8). The last line is
``ratio_vs_lerobot_diffusion_state_only: X`` = peer step time / our step time (below 1: the cloud
encoder costs that much extra).

    PYTHONPATH=. /work/lerobot-venv/bin/python benchmarks/lerobot_throughput.py --points 512
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def _time_steps(runs, steps: int, warmup: int) -> list[tuple[list[float], list[float]]]:
    """Wall and CPU (process) seconds per step of each ``(policy, batches)`` in ``runs``, their steps
    interleaved (ours, peer, ours, ...) so that a slower or faster spell of this shared VM (its
    speed drifts by up to 1.6x between minutes) falls on both alike and their ratio holds. With
    one torch thread the CPU time is what the step costs on an idle core; the wall time also counts
    the waits for other processes."""
    import torch

    opts = [torch.optim.AdamW(p.parameters(), lr=1e-4, weight_decay=1e-6) for p, _ in runs]
    out = [([], []) for _ in runs]
    for policy, _ in runs:
        policy.train()
    for i in range(warmup + steps):
        for (policy, batches), opt, (wall, cpu) in zip(runs, opts, out):
            b = batches[i % len(batches)]
            c0 = time.process_time()
            t0 = time.perf_counter()
            loss, _ = policy.forward(b)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            dt = time.perf_counter() - t0
            if i >= warmup:
                wall.append(dt)
                cpu.append(time.process_time() - c0)
    return out


def _time_encoder(pointnet, clouds, reps: int = 10) -> tuple[float, float]:
    """Median seconds of forward + backward of ``pointnet`` on ``clouds`` (B, N, C), in its own
    order (``DP3PointNet.forward``: in-place ReLUs, the last after the max-pool) and in the plain
    ``head(max(point_mlp(x)))`` order of the same layers, interleaved."""
    plain = lambda x: pointnet.head(pointnet.point_mlp(x).max(dim=-2).values)  # noqa: E731
    own, ref = [], []
    for i in range(reps + 2):
        for f, acc in ((pointnet, own), (plain, ref)):
            t0 = time.perf_counter()
            f(clouds).sum().backward()
            if i >= 2:
                acc.append(time.perf_counter() - t0)
    return statistics.median(own), statistics.median(ref)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--points", type=int, default=512, help="points per cloud (DP3: 512, upstream BC: 2048)")
    ap.add_argument("--episodes", type=int, default=3, help="episodes collected for the write benchmark")
    ap.add_argument("--steps", type=int, default=10, help="timed training steps (after 2 warm-up steps)")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1: best on this shared 2-core VM)")
    ap.add_argument("--policy", default="vividex_dp3_cpu", choices=("vividex_dp3_cpu", "vividex_dp3"))
    ap.add_argument("--video", action="store_true", help="write the datasets with the 256 x 256 rendered video too")
    a = ap.parse_args()

    import numpy as np
    import torch

    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.datasets import LeRobotDataset
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    from vividex_envs.lerobot.dataset import collect
    from vividex_envs.lerobot.train import WindowSampler, _to_torch, make_policy_for_dataset

    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} CPUs, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}; "
          f"torch {torch.__version__}, {a.threads} thread(s)")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ds"
        s = collect(["reference"], root=root, repo_id="local/bench", episodes=a.episodes, keep="all",
                    point_cloud={"num_points": a.points}, video=True if a.video else None)
        t = s["timing"]
        print(f"write: {t['frames_written']} frames with ({a.points}, 3) clouds{' and 256 x 256 video' if a.video else ''} in {t['write_s']:.2f} s: "
              f"{t['frames_written_per_s']:.0f} frames/s ({t['write_s'] / a.episodes:.2f} s per 60-frame episode commit); "
              f"rollout {t['rollout_s'] / t['frames_written'] * 1e3:.1f} ms/frame")

        ds = LeRobotDataset("local/bench", root=root)
        policy, pre, post = make_policy_for_dataset(a.policy, ds.meta)
        cfg = policy.config
        sampler = WindowSampler(ds, list(cfg.input_features), cfg.n_obs_steps, cfg.horizon)
        rng = np.random.default_rng(0)
        batches = [pre(_to_torch(sampler.sample(rng, a.batch_size))) for _ in range(3)]

        # Peer: LeRobot's diffusion policy, same UNet and schedule, state + a 60-D environment state.
        pcfg = DiffusionConfig(
            n_obs_steps=cfg.n_obs_steps, horizon=cfg.horizon, n_action_steps=cfg.n_action_steps,
            down_dims=cfg.down_dims, diffusion_step_embed_dim=cfg.diffusion_step_embed_dim,
            noise_scheduler_type="DDIM", num_inference_steps=10, prediction_type="sample", device="cpu",
            pretrained_backbone_weights=None)
        pcfg.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (60,)),
                               "observation.environment_state": PolicyFeature(FeatureType.ENV, (60,))}
        pcfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (30,))}
        peer = DiffusionPolicy(pcfg)
        pb = [{"observation.state": b["observation.state"], "observation.environment_state": b["observation.state"],
               "action": b["action"], "action_is_pad": b["action_is_pad"]} for b in batches]
        (ours, ours_cpu), (theirs, theirs_cpu) = _time_steps([(policy, batches), (peer, pb)], a.steps, 2)
        enc = policy.diffusion.encoder.pointnet
        cloud = batches[0]["observation.point_cloud"]
        own_s, plain_s = _time_encoder(enc, cloud.reshape(-1, *cloud.shape[-2:]))

        n_params = sum(p.numel() for p in policy.parameters())
        print(f"train step, batch {a.batch_size}, {a.points} points, {a.policy} ({n_params / 1e6:.1f} M params, "
              f"down_dims {tuple(cfg.down_dims)}): median {statistics.median(ours):.3f} s "
              f"(min {min(ours):.3f}), CPU time {statistics.median(ours_cpu):.3f} s, over {len(ours)} steps; target <= 0.5 s")
        print(f"peer lerobot diffusion, state + env_state, same UNet: median {statistics.median(theirs):.3f} s, "
              f"CPU time {statistics.median(theirs_cpu):.3f} s (steps interleaved with ours)")
        print(f"point encoder forward + backward on the batch's {cloud.shape[0] * cloud.shape[1]} clouds: "
              f"{own_s:.3f} s (the plain Sequential order of the same layers: {plain_s:.3f} s)")

        # select_action: one episode's worth of calls on real observations.
        policy.eval()
        cols = ds.hf_dataset.with_format("numpy")
        plans, others, plans_cpu = [], [], []
        for rep in range(2):
            policy.reset()
            for k in range(cfg.n_action_steps * 2):
                obs = {"observation.state": torch.from_numpy(np.asarray(cols["observation.state"][k], dtype=np.float32)),
                       "observation.point_cloud": torch.from_numpy(
                           np.asarray(cols["observation.point_cloud"][k], dtype=np.float32))[None]}
                t0, c0 = time.perf_counter(), time.process_time()
                with torch.inference_mode():
                    act = post(policy.select_action(pre(obs)))
                dt = time.perf_counter() - t0
                (plans if k % cfg.n_action_steps == 0 else others).append(dt)
                if k % cfg.n_action_steps == 0:
                    plans_cpu.append(time.process_time() - c0)
        assert tuple(act.shape) == (1, 30)
        per_step = (sum(plans) + sum(others)) / (len(plans) + len(others))
        print(f"select_action: planning call (10 DDIM steps, {cfg.n_action_steps}-action chunk) median "
              f"{statistics.median(plans) * 1e3:.1f} ms (CPU time {statistics.median(plans_cpu) * 1e3:.1f} ms), queued calls {statistics.median(others) * 1e3:.2f} ms, "
              f"mean per env step {per_step * 1e3:.1f} ms; target <= 50 ms")
    ratio = statistics.median(theirs) / statistics.median(ours)
    print(f"ratio_vs_lerobot_diffusion_state_only: {ratio:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
