"""``vividex collect``, ``vividex merge-datasets``, ``vividex drop-sources`` and ``vividex train-visual`` (added to ``vividex_envs.cli``'s parser).

Only argparse here: LeRobot is imported when a command runs, so ``vividex --help`` works without it.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["COMMANDS", "add_commands", "lerobot_missing_message"]

COMMANDS = ("collect", "merge-datasets", "drop-sources", "train-visual")


def lerobot_missing_message(err: ImportError) -> str:
    return (f"LeRobot is not installed ({err}); install the extra: pip install -e '.[lerobot]' "
            "(Python >= 3.12), see docs/lerobot.md")


def add_commands(sub, positive_int, nonneg_int, json_dict) -> None:
    c = sub.add_parser(
        "collect", help="roll out state policies and write the successful episodes as a LeRobot dataset",
        description="Roll out state policies (PPO zips / run directories, or 'reference') at stage 2 with "
                    "deterministic actions and keep the episodes that succeed (SR10 by default) until --episodes "
                    "are kept per policy. Writes a LeRobot v3.0 dataset in --root; running it again resumes.",
    )
    c.add_argument("--policy", action="append", default=[], metavar="PATH",
                   help="policy zip, run directory or 'reference'; repeat for several sequences "
                        "(may be left out when resuming)")
    c.add_argument("--episodes", type=positive_int, default=100, help="kept episodes per policy (default 100)")
    c.add_argument("--root", required=True, help="dataset directory (created, or resumed)")
    c.add_argument("--repo-id", required=True, help="LeRobot repo id, e.g. local/vividex-relocate or USER/NAME")
    c.add_argument("--seed", type=int, default=0, help="attempt k is reset with seed SEED + k")
    c.add_argument("--max-attempts", type=positive_int, default=None,
                   help="attempts per policy before giving up (default 10 x --episodes)")
    c.add_argument("--keep", choices=("success", "all"), default="success",
                   help="'success' (default: the task's success filter) or 'all' (every episode)")
    c.add_argument("--success-metric", choices=("SR10", "SR5", "SR3"), default="SR10")
    c.add_argument("--data-dir", default=None, help="data directory (default: $VIVIDEX_DATA, else the policy's)")
    c.add_argument("--env-kwargs", type=json_dict, default=None,
                   help="env kwargs merged over each policy's, e.g. '{\"obs_mode\": \"state+pointcloud\"}'")
    c.add_argument("--points", type=positive_int, default=None,
                   help="points per cloud (default: the env's, 2048); the env runs in obs_mode state+pointcloud")
    c.add_argument("--frame", choices=("world", "target", "hand", "all"), default=None,
                   help="point channels: world xyz (3), target (6), hand (21), all (24); default world")
    c.add_argument("--sampling", choices=("uniform", "fps"), default=None, help="point sampling (default uniform)")
    c.add_argument("--state-only", action="store_true", help="no point clouds: observation.state only")
    c.add_argument("--video", action="store_true",
                   help="also store the env's RGB render of each frame as observation.images.scene (H.264 mp4)")
    c.add_argument("--video-size", type=positive_int, nargs=2, default=None, metavar=("WIDTH", "HEIGHT"),
                   help="with --video: frame size (default 256 256)")
    c.add_argument("--fold-servo", action="store_true",
                   help="record the actions of the env without object_servo (the servo's share folded into the "
                        "root slides' residuals): the student then runs without the object's state")
    c.add_argument("--push-to-hub", action="store_true", help="upload the dataset at the end")
    c.add_argument("--private", action="store_true", help="with --push-to-hub: a private repository")
    c.add_argument("--quiet", action="store_true", help="no per-episode lines")
    c.set_defaults(lerobot_func=_cmd_collect)

    m = sub.add_parser(
        "merge-datasets", help="merge datasets written by vividex collect (e.g. one collector per core)",
        description="Merge the datasets given by --root into --out (their episodes written again with LeRobot's writer). They must share "
                    "features and collection settings; a policy in several of them (collected with different "
                    "--seed) becomes one source. The parts are not modified; the merged dataset is not resumed.",
    )
    m.add_argument("--root", action="append", required=True, metavar="DIR", help="a part (repeat, two or more)")
    m.add_argument("--out", required=True, help="new directory for the merged dataset")
    m.add_argument("--repo-id", default=None, help="default: the first part's")
    m.set_defaults(lerobot_func=_cmd_merge_datasets)

    d = sub.add_parser(
        "drop-sources", help="copy a collected dataset without the episodes of some of its source policies",
        description="Copy the dataset at --root to --out without the episodes of the given --policy sources "
                    "(LeRobot's delete_episodes). The copy's journal lists the other sources, so 'vividex collect "
                    "--root OUT' with them and a new --policy after them replaces a teacher without collecting "
                    "the rest again. --root is not modified.",
    )
    d.add_argument("--root", required=True, help="dataset written by vividex collect")
    d.add_argument("--out", required=True, help="new directory for the copy")
    d.add_argument("--policy", action="append", required=True, metavar="PATH",
                   help="source policy to drop, as the journal lists it (repeat for several)")
    d.set_defaults(lerobot_func=_cmd_drop_sources)

    t = sub.add_parser(
        "train-visual", help="train a LeRobot point-cloud policy on a collected dataset",
        description="Train vividex_dp3 / vividex_dp3_cpu / vividex_pointnet_bc on a dataset written by "
                    "'vividex collect'. Checkpoints in LeRobot's layout: OUT/checkpoints/<step>/pretrained_model "
                    "and training_state/. --resume --out OUT continues a run from its last checkpoint "
                    "(Ctrl-C saves the last finished step). "
                    "With --engine lerobot, the arguments after '--' go to lerobot-train.",
    )
    t.add_argument("--dataset", default=None, help="dataset root written by vividex collect (required unless --resume)")
    t.add_argument("--repo-id", default=None, help="default: the dataset's own")
    t.add_argument("--policy", default=None, choices=("vividex_dp3", "vividex_dp3_cpu", "vividex_pointnet_bc"),
                   help="default vividex_dp3_cpu")
    t.add_argument("--steps", type=positive_int, default=None,
                   help="training steps in all (default 1000; on --resume: the run's own total)")
    t.add_argument("--batch-size", type=positive_int, default=None, help="default 64")
    t.add_argument("--out", required=True, help="output directory")
    t.add_argument("--resume", action="store_true",
                   help="continue the run in OUT from checkpoints/last up to --steps; the settings are the run's "
                        "(OUT/train_args.json), and any given here must match them")
    t.add_argument("--seed", type=int, default=None, help="default 0")
    t.add_argument("--device", default="cpu")
    t.add_argument("--policy-kwargs", type=json_dict, default=None,
                   help="policy config overrides as JSON, e.g. '{\"down_dims\": [128, 256, 512]}'")
    t.add_argument("--cloud-frame", choices=("world", "target", "hand", "all"), default=None,
                   help="train on these frame features of a dataset collected with --frame all "
                        "(the Table V variants from one dataset)")
    t.add_argument("--cloud-jitter", type=float, default=None, metavar="M",
                   help="training-time Gaussian noise (m) on the visible points, every frame channel moved "
                        "consistently (default 0: off)")
    t.add_argument("--cloud-resample", action="store_true", default=None,
                   help="training-time redraw of each cloud's points with replacement (a random sub-cloud)")
    t.add_argument("--threads", type=positive_int, default=1,
                   help="torch threads (default 1; 2 on an idle 2-core machine: docs/lerobot.md \"Measured\")")
    t.add_argument("--log-every", type=positive_int, default=None, help="default 50")
    t.add_argument("--save-every", type=positive_int, default=None, help="steps between checkpoints (default: end)")
    t.add_argument("--engine", choices=("vividex", "lerobot"), default="vividex",
                   help="'vividex' (in-memory windows, fast on CPU) or 'lerobot' (lerobot-train)")
    t.add_argument("lerobot_args", nargs=argparse.REMAINDER, help="with --engine lerobot: extra lerobot-train args")
    t.set_defaults(lerobot_func=_cmd_train_visual)


def _cmd_collect(a: argparse.Namespace) -> int:
    from vividex_envs.lerobot.dataset import collect

    pc: Any = False
    if not a.state_only:
        pc = {k: v for k, v in (("num_points", a.points), ("frame", a.frame), ("sampling", a.sampling)) if v is not None}
        pc = pc or True
    elif a.points or a.frame or a.sampling:
        raise ValueError("--points / --frame / --sampling need point clouds; drop --state-only")
    if a.video_size and not a.video:
        raise ValueError("--video-size needs --video")
    video = ({"width": a.video_size[0], "height": a.video_size[1]} if a.video_size else True) if a.video else None
    s = collect(a.policy, root=a.root, point_cloud=pc, video=video, repo_id=a.repo_id, episodes=a.episodes, seed=a.seed,
                max_attempts=a.max_attempts, keep=a.keep, success_metric=a.success_metric, data_dir=a.data_dir,
                env_kwargs=a.env_kwargs, fold_servo=a.fold_servo, push_to_hub=a.push_to_hub, private=a.private,
                progress=None if a.quiet else (lambda m: print(m, file=sys.stderr)))
    for src in s["sources"]:
        print(f"{src['object'] or src['policy']}: kept {src['kept']} of {src['attempts']} attempts")
    t = s["timing"]
    print(f"{s['root']}: {s['episodes']} episodes, {s['frames']} frames"
          f"{' (resumed)' if s['resumed'] else ''}{' (rolled back an interrupted commit)' if s['recovered'] else ''}; "
          f"{t['frames_written']} frames written this run at {t['frames_written_per_s']:.0f} frames/s")
    return 130 if s["interrupted"] else 0


def _cmd_merge_datasets(a: argparse.Namespace) -> int:
    from vividex_envs.lerobot.dataset import merge_datasets

    s = merge_datasets(a.root, a.out, repo_id=a.repo_id, progress=lambda m: print(m, file=sys.stderr))
    for src in s["sources"]:
        print(f"{src['object'] or src['policy']}: {src['kept']} episodes of {src['attempts']} attempts")
    print(f"{s['out']}: {s['episodes']} episodes, {s['frames']} frames")
    return 0


def _cmd_drop_sources(a: argparse.Namespace) -> int:
    from vividex_envs.lerobot.dataset import drop_sources

    s = drop_sources(a.root, a.out, a.policy, progress=lambda m: print(m, file=sys.stderr))
    print(f"{s['out']}: {s['episodes']} episodes, {s['frames']} frames "
          f"({s['episodes_dropped']} episodes of {len(s['dropped'])} source(s) dropped)")
    return 0


#: ``vividex train-visual`` flags that are training settings: (attribute, default, train_args.json key).
_TRAIN_SETTINGS = (("dataset", None, "dataset_root"), ("repo_id", None, "repo_id"),
                   ("policy", "vividex_dp3_cpu", "policy_type"), ("batch_size", 64, "batch_size"), ("seed", 0, "seed"),
                   ("policy_kwargs", None, "overrides"), ("log_every", 50, "log_every"), ("save_every", None, "save_every"),
                   ("cloud_frame", None, "cloud_frame"), ("cloud_jitter", 0.0, "cloud_jitter"),
                   ("cloud_resample", False, "cloud_resample"))


def _cmd_train_visual(a: argparse.Namespace) -> int:
    from vividex_envs.lerobot.train import resume_visual, run_lerobot_train, train_visual

    say = lambda m: print(m, file=sys.stderr)  # noqa: E731
    if a.resume:
        if a.engine != "vividex":
            raise ValueError("--resume continues runs of the 'vividex' engine (lerobot-train has its own --resume)")
        given = {key: getattr(a, attr) for attr, _default, key in _TRAIN_SETTINGS}
        s = resume_visual(a.out, steps=a.steps, device=a.device, torch_threads=a.threads, progress=say, expect=given)
        print(f"{s['policy_type']}: resumed at step {s['resumed_from_step']}, {s['steps']} steps, "
              f"loss {s['first_loss']:.4f} -> {s['last_loss']:.4f}; checkpoint {s['checkpoint']}")
        return 0
    for attr, default, _key in _TRAIN_SETTINGS:
        if getattr(a, attr) is None:
            setattr(a, attr, default)
    if a.steps is None:
        a.steps = 1000
    if a.dataset is None:
        raise ValueError("train-visual needs --dataset (or --resume --out RUN)")
    if a.engine == "lerobot":
        if a.cloud_jitter or a.cloud_resample:
            raise ValueError("--cloud-jitter / --cloud-resample are applied by the 'vividex' engine only")
        from vividex_envs.lerobot.dataset import load_journal

        extra = [x for x in a.lerobot_args if x != "--"]
        repo = a.repo_id or (load_journal(a.dataset) or {}).get("repo_id", "local/dataset")
        args = [f"--dataset.repo_id={repo}", f"--dataset.root={a.dataset}", f"--policy.type={a.policy}",
                f"--policy.device={a.device}", "--policy.push_to_hub=false", f"--steps={a.steps}",
                f"--batch_size={a.batch_size}", "--num_workers=0", f"--output_dir={a.out}", "--wandb.enable=false",
                f"--seed={a.seed}", f"--log_freq={a.log_every}", f"--save_freq={a.save_every or a.steps}"]
        kwargs = dict(a.policy_kwargs or {})
        if a.cloud_frame is not None:
            from lerobot.datasets import LeRobotDatasetMetadata

            from vividex_envs.lerobot.train import _frame_channels

            meta = LeRobotDatasetMetadata(repo, root=a.dataset)
            kwargs["point_cloud_channels"] = list(_frame_channels(meta, load_journal(a.dataset) or {}, a.cloud_frame))
        for k, v in kwargs.items():
            args.append(f"--policy.{k}={json.dumps(v) if not isinstance(v, str) else v}")
        return run_lerobot_train(args + extra)
    if a.lerobot_args and [x for x in a.lerobot_args if x != "--"]:
        raise ValueError(f"extra arguments {a.lerobot_args} need --engine lerobot")
    s = train_visual(a.dataset, a.out, policy_type=a.policy, steps=a.steps, batch_size=a.batch_size, seed=a.seed,
                     repo_id=a.repo_id, overrides=a.policy_kwargs, device=a.device, log_every=a.log_every,
                     save_every=a.save_every, progress=say,
                     cloud_frame=a.cloud_frame, torch_threads=a.threads, cloud_jitter=a.cloud_jitter,
                     cloud_resample=a.cloud_resample)
    print(f"{a.policy}: {s['steps']} steps, loss {s['first_loss']:.4f} -> {s['last_loss']:.4f}, "
          f"{s['step_s']:.3f} s/step; checkpoint {s['checkpoint']}")
    return 0


def evaluate_command(a: argparse.Namespace) -> dict[str, Any]:
    """``vividex evaluate CHECKPOINT`` for a LeRobot checkpoint (called by vividex_envs.cli)."""
    from vividex_envs.lerobot.evaluate import evaluate_lerobot

    if a.stochastic:
        raise ValueError("--stochastic applies to PPO policies; a LeRobot policy samples as it was trained")
    return evaluate_lerobot(a.policy, episodes=a.episodes, seed=a.seed, data_dir=a.data_dir, env_kwargs=a.env_kwargs,
                            mode=a.mode, stage=a.stage, trajectory=a.trajectory, object=a.object, out=a.out,
                            env_overrides=getattr(a, "override", None))
