"""Train a LeRobot visual policy (``vividex_dp3``, ``vividex_dp3_cpu``, ``vividex_pointnet_bc``) on a
dataset written by ``vividex collect``.

Two engines:

``engine="vividex"`` (default)
    A small loop for CPUs: the dataset columns are read once into memory
    (``hf_dataset.with_format("numpy")``) and windows of ``n_obs_steps`` observations and
    ``horizon`` actions are cut per episode the way LeRobot's ``delta_timestamps`` do (copies of the
    first / last frame at the edges, ``action_is_pad`` marks them), instead of LeRobot's per-item
    ``__getitem__`` (~70 ms an item for a 2048-point cloud on this CPU). Policy, pre/post-processors,
    optimiser and scheduler are LeRobot's (``make_policy``, ``make_pre_post_processors``, the
    config's optimiser / scheduler presets). Checkpoints have LeRobot's layout:
    ``OUT/checkpoints/<step>/pretrained_model`` (``config.json``, ``model.safetensors``, processors),
    plus ``vividex.json`` (the env the dataset was collected in), ``OUT/checkpoints/last`` -> latest.
``engine="lerobot"``
    LeRobot's own trainer, ``lerobot-train`` in this process with the plugin registered; extra
    arguments pass through (``--policy.down_dims=[...]`` and so on).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["WindowSampler", "make_policy_for_dataset", "resume_visual", "run_lerobot_train", "train_visual"]


class WindowSampler:
    """Random training windows from a LeRobot dataset held in memory.

    ``sample(rng, batch_size)`` returns numpy arrays: each observation key ``(B, n_obs, ...)``
    (or ``(B, ...)`` when ``n_obs`` is None), ``action`` ``(B, horizon, A)`` (or ``(B, A)``) and
    ``action_is_pad`` ``(B, horizon)``.
    """

    def __init__(self, dataset, obs_keys: Sequence[str], n_obs: int | None, horizon: int | None):
        cols = dataset.hf_dataset.with_format("numpy")
        self.obs = {k: _column(cols, k) for k in obs_keys}
        self.action = _column(cols, "action")
        ep = dataset.meta.episodes
        starts = np.asarray(ep["dataset_from_index"], dtype=np.int64)
        ends = np.asarray(ep["dataset_to_index"], dtype=np.int64)
        base = int(starts.min())
        self.starts, self.ends = starts - base, ends - base
        self.frame_start = np.zeros(len(self.action), dtype=np.int64)
        self.frame_end = np.zeros(len(self.action), dtype=np.int64)
        for s, e in zip(self.starts, self.ends):
            self.frame_start[s:e], self.frame_end[s:e] = s, e
        self.n_obs, self.horizon = n_obs, horizon

    def __len__(self) -> int:
        return len(self.action)

    def sample(self, rng: np.random.Generator, batch_size: int) -> dict[str, np.ndarray]:
        idx = rng.integers(0, len(self.action), size=batch_size)
        lo, hi = self.frame_start[idx][:, None], self.frame_end[idx][:, None] - 1
        out: dict[str, np.ndarray] = {}
        if self.n_obs is None:
            for k, v in self.obs.items():
                out[k] = v[idx]
        else:
            o = idx[:, None] + np.arange(1 - self.n_obs, 1)[None]
            o = np.clip(o, lo, hi)
            for k, v in self.obs.items():
                out[k] = v[o]
        if self.horizon is None:
            out["action"] = self.action[idx]
        else:
            first = 1 - (self.n_obs or 1)
            a = idx[:, None] + np.arange(first, first + self.horizon)[None]
            out["action_is_pad"] = (a < lo) | (a > hi)
            out["action"] = self.action[np.clip(a, lo, hi)]
        return out


def _column(cols, key: str) -> np.ndarray:
    """A whole column as one float32 array ``(frames, ...)``."""
    v = cols[key][:] if not isinstance(cols[key], np.ndarray) else cols[key]
    v = np.asarray(v)
    if v.dtype == object:
        v = np.stack([np.asarray(x) for x in v])
    return np.ascontiguousarray(v, dtype=np.float32)


def make_policy_for_dataset(policy_type: str, meta, overrides: dict[str, Any] | None = None, device: str = "cpu"):
    """(policy, preprocessor, postprocessor) for a dataset's features and stats."""
    import vividex_envs.lerobot.policies  # noqa: F401  (registers the policy types)
    from lerobot.policies.factory import make_policy, make_policy_config, make_pre_post_processors

    cfg = make_policy_config(policy_type, device=device, push_to_hub=False, **(overrides or {}))
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    return policy, pre, post


def _frame_channels(meta, journal: dict, frame: str) -> tuple[int, ...]:
    """``point_cloud_channels`` for ``frame`` of a dataset whose clouds are ``frame="all"``."""
    from vividex_envs.lerobot.dataset import CLOUD_KEY
    from vividex_envs.lerobot.policies.pointnet import cloud_frame_channels

    ft = meta.features.get(CLOUD_KEY)
    if ft is None:
        raise ValueError(f"cloud_frame={frame!r}: the dataset has no {CLOUD_KEY!r} (collected with --state-only?)")
    frames = _collected_frames(journal)
    if frames != {"all"}:
        raise ValueError(f"cloud_frame={frame!r} selects channels of frame='all' clouds; this dataset's "
                         f"sources were collected with frame {sorted(frames)}")
    return cloud_frame_channels(frame, int(ft["shape"][-1]))


def _collected_frames(journal: dict) -> set[str]:
    """The point-cloud frames the sources of a dataset were collected with (``"world"`` where unset)."""
    return {((s.get("env_kwargs") or {}).get("point_cloud") or {}).get("frame", "world")
            for s in journal.get("sources", [])}


def _to_torch(batch: dict[str, np.ndarray]):
    import torch

    return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in batch.items()}


def train_visual(
    dataset_root: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    policy_type: str = "vividex_dp3_cpu",
    steps: int = 1000,
    batch_size: int = 64,
    seed: int = 0,
    repo_id: str | None = None,
    overrides: dict[str, Any] | None = None,
    device: str = "cpu",
    log_every: int = 50,
    save_every: int | None = None,
    torch_threads: int | None = 1,
    progress: Callable[[str], None] | None = None,
    cloud_frame: str | None = None,
    cloud_jitter: float = 0.0,
    cloud_resample: bool = False,
) -> dict[str, Any]:
    """Train ``policy_type`` on the dataset at ``dataset_root``; checkpoints under ``out_dir``.

    Returns ``{"out_dir", "checkpoint", "losses": [(step, loss)], "first_loss", "last_loss",
    "seconds", "step_s"}``; the loss values are means over ``log_every`` steps. ``torch_threads``
    defaults to 1: on this 2-core machine, shared, 2 threads made a step 6x slower (docs/lerobot.md).
    ``cloud_frame`` (``"world"``, ``"target"``, ``"hand"``, ``"all"``): train on those frame features
    of a dataset collected with ``frame="all"`` (sets the policy's ``point_cloud_channels``).
    ``cloud_jitter`` (m) and ``cloud_resample``: training-time augmentation of the clouds
    (``augment.CloudAugmentation``), recorded in ``train_summary.json``.

    The settings are written to ``OUT/train_args.json`` and every checkpoint carries its
    ``training_state/`` (LeRobot's optimiser, scheduler and RNG files plus ``vividex_state.json``:
    the batch sampler's generator and the losses so far), so ``resume_visual`` continues the run
    exactly. Stopped by Ctrl-C or an error between two updates, the run first saves the last
    finished step.
    """
    root = Path(dataset_root).expanduser().resolve()
    out = Path(out_dir).expanduser()
    if (out / "checkpoints").exists():
        raise FileExistsError(f"{out} already holds checkpoints; choose another --out, or continue it with --resume")
    if int(steps) <= 0 or int(batch_size) <= 0:
        raise ValueError(f"steps and batch_size must be positive, got {steps!r}, {batch_size!r}")
    settings = {"dataset_root": str(root), "repo_id": repo_id, "policy_type": policy_type, "steps": int(steps),
                "batch_size": int(batch_size), "seed": int(seed), "overrides": overrides or None,
                "log_every": int(log_every), "save_every": int(save_every) if save_every else None,
                "cloud_frame": cloud_frame, "cloud_jitter": float(cloud_jitter), "cloud_resample": bool(cloud_resample)}
    return _train(out, settings, device=device, torch_threads=torch_threads, progress=progress, resume_from=None)


#: ``OUT/train_args.json``: the settings of a ``train_visual`` run, read back by ``resume_visual``.
RUN_SETTINGS = "train_args.json"
#: ``<checkpoint>/training_state/vividex_state.json``: what LeRobot's training state does not hold.
RESUME_STATE = "vividex_state.json"


def resume_visual(
    out_dir: str | os.PathLike,
    *,
    steps: int | None = None,
    device: str = "cpu",
    torch_threads: int | None = 1,
    progress: Callable[[str], None] | None = None,
    expect: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Continue the ``train_visual`` run in ``out_dir`` from ``checkpoints/last`` up to ``steps`` in all.

    ``steps`` defaults to the run's own total: a run stopped early and resumed gives the weights of
    the run that was never stopped, bit for bit. A larger total extends it (a scheduler, as DP3's
    cosine, then plans its remaining steps for the new total). ``expect``: settings the caller
    names (``dataset_root``, ``seed``, ...); any that differ from the run's raise ``ValueError``.
    """
    out = Path(out_dir).expanduser()
    settings_path = out / RUN_SETTINGS
    if not settings_path.is_file():
        raise FileNotFoundError(f"{settings_path}: no train-visual settings to resume from "
                                f"(runs written before resume existed cannot be resumed)")
    settings = json.loads(settings_path.read_text())
    for key, value in (expect or {}).items():
        if value is None:
            continue
        if key not in settings:
            raise ValueError(f"resume {out}: unknown setting {key!r}")
        mine = settings[key]
        if key == "dataset_root":
            value, mine = str(Path(value).expanduser().resolve()), str(Path(mine).resolve())
        if json.dumps(value, sort_keys=True) != json.dumps(mine, sort_keys=True):
            raise ValueError(f"resume {out}: {key}={value!r} differs from the run's {mine!r} ({settings_path})")
    last = out / "checkpoints" / "last"
    state_file = last / "training_state" / RESUME_STATE
    if not state_file.is_file():
        raise FileNotFoundError(f"{state_file}: the run's last checkpoint holds no training state to resume from")
    done = int(json.loads(state_file.read_text())["step"])
    total = int(steps) if steps is not None else int(settings["steps"])
    if total <= done:
        raise ValueError(f"resume {out}: the run is at step {done}; steps={total} must be larger")
    return _train(out, {**settings, "steps": total}, device=device, torch_threads=torch_threads, progress=progress,
                  resume_from=last.resolve())


def _train(out: Path, settings: dict[str, Any], *, device: str, torch_threads: int | None,
           progress: Callable[[str], None] | None, resume_from: Path | None) -> dict[str, Any]:
    """The training loop of ``train_visual`` / ``resume_visual``."""
    import torch
    from lerobot.datasets import LeRobotDataset
    from lerobot.utils.random_utils import get_rng_state, set_rng_state

    from vividex_envs.lerobot.augment import CloudAugmentation
    from vividex_envs.lerobot.dataset import CLOUD_KEY, load_journal
    from vividex_envs.rl.train_state import stop_signals_interrupt

    save_state, load_state = _lerobot_training_state()
    say = progress or (lambda _m: None)
    root = Path(settings["dataset_root"])
    steps, batch_size, log_every = int(settings["steps"]), int(settings["batch_size"]), int(settings["log_every"])
    journal = load_journal(root) or {}
    repo_id = settings["repo_id"] or journal.get("repo_id") or f"local/{root.name}"
    cloud_frame, overrides = settings["cloud_frame"], settings["overrides"]
    torch.manual_seed(settings["seed"])
    rng = np.random.default_rng(settings["seed"])
    if torch_threads:
        torch.set_num_threads(int(torch_threads))

    frames = _collected_frames(journal) or {"world"}
    if (settings["cloud_jitter"] or settings["cloud_resample"]) and len(frames) != 1:
        raise ValueError(f"cloud_jitter / cloud_resample need one cloud frame; the sources were collected with {sorted(frames)}")
    augment = CloudAugmentation(float(settings["cloud_jitter"]), bool(settings["cloud_resample"]), min(frames))
    ds = LeRobotDataset(repo_id, root=root)
    if cloud_frame is not None:
        overrides = {**(overrides or {}), "point_cloud_channels": _frame_channels(ds.meta, journal, cloud_frame)}
    policy_type = settings["policy_type"]
    policy, pre, post = make_policy_for_dataset(policy_type, ds.meta, overrides, device)
    cfg = policy.config
    obs_keys = [k for k in cfg.input_features]
    n_obs = cfg.n_obs_steps if policy_type.startswith("vividex_dp3") else None
    horizon = cfg.horizon if policy_type.startswith("vividex_dp3") else None
    sampler = WindowSampler(ds, obs_keys, n_obs, horizon)
    if augment.active and CLOUD_KEY not in sampler.obs:
        raise ValueError(f"cloud_jitter / cloud_resample need {CLOUD_KEY!r} among the policy inputs {obs_keys}")
    opt_cfg = cfg.get_optimizer_preset()
    optimizer = opt_cfg.build(policy.get_optim_params())
    sched_cfg = cfg.get_scheduler_preset()
    scheduler = sched_cfg.build(optimizer, steps) if sched_cfg is not None else None
    grad_clip = getattr(opt_cfg, "grad_clip_norm", None)

    losses: list[tuple[int, float]] = []
    acc, n_acc, seconds, start = 0.0, 0, 0.0, 0
    if resume_from is not None:
        from safetensors.torch import load_model

        load_model(policy, str(resume_from / "pretrained_model" / "model.safetensors"))
        start, optimizer, scheduler = load_state(resume_from, optimizer, scheduler)
        extra = json.loads((resume_from / "training_state" / RESUME_STATE).read_text())
        rng.bit_generator.state = extra["sampler_rng"]
        losses = [tuple(x) for x in extra["losses"]]
        acc, n_acc, seconds = float(extra["loss_acc"]), int(extra["loss_n"]), float(extra["seconds"])
        say(f"resumed {out} at step {start} of {steps}")
    out.mkdir(parents=True, exist_ok=True)
    (out / RUN_SETTINGS).write_text(json.dumps(settings, indent=2) + "\n")  # on resume: the new total

    def checkpoint(step: int) -> Path:
        d = save_checkpoint(out, step, policy, pre, post, journal, root, repo_id, keep_last=False)
        save_state(d.parent, step, optimizer, scheduler)
        state = {"step": step, "sampler_rng": rng.bit_generator.state, "losses": losses, "loss_acc": acc,
                 "loss_n": n_acc, "seconds": seconds + (time.perf_counter() - t0)}
        (d.parent / "training_state" / RESUME_STATE).write_text(json.dumps(state) + "\n")
        _point_last(out, step)
        return d

    def update() -> float:
        """One optimiser step on a fresh batch; returns the loss."""
        nonlocal updating
        raw = sampler.sample(rng, batch_size)
        if augment.active:
            raw[CLOUD_KEY] = augment(raw[CLOUD_KEY], rng)
        batch = pre(_to_torch(raw))
        loss, _ = policy.forward(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        updating = True
        if grad_clip:
            torch.nn.utils.clip_grad_norm_(policy.parameters(), grad_clip)
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        return float(loss.detach())

    policy.train()
    t0 = time.perf_counter()
    save_every = int(settings["save_every"]) if settings["save_every"] else steps
    ckpt = None
    done, saved, updating, snapshot = start, start, False, None
    with stop_signals_interrupt():  # kill <pid> stops the run as Ctrl-C does
        try:
            for step in range(start + 1, steps + 1):
                acc += update()
                n_acc += 1
                if step % log_every == 0 or step == steps or step == 1:
                    losses.append((step, acc / n_acc))
                    acc, n_acc = 0.0, 0
                done, updating = step, False
                snapshot = (step, get_rng_state(), rng.bit_generator.state)
                if losses[-1][0] == step:
                    say(f"step {step}/{steps} loss {losses[-1][1]:.4f} "
                        f"({(time.perf_counter() - t0) / (step - start):.3f} s/step)")
                if step % save_every == 0 or step == steps:
                    ckpt, saved = checkpoint(step), step
        except BaseException:
            # Keep the last finished step, unless the stop came inside an optimiser update.
            if done > saved and not updating and snapshot is not None and snapshot[0] == done:
                set_rng_state(snapshot[1])
                rng.bit_generator.state = snapshot[2]
                checkpoint(done)
                say(f"stopped after step {done}: saved {out / 'checkpoints' / f'{done:06d}'}; --resume continues it")
            raise
    seconds += time.perf_counter() - t0
    summary = {"out_dir": str(out), "checkpoint": str(ckpt), "policy_type": policy_type, "steps": steps,
               "batch_size": batch_size, "losses": losses, "first_loss": losses[0][1],
               "last_loss": losses[-1][1], "seconds": seconds, "step_s": seconds / steps, "frames": len(sampler),
               "seed": int(settings["seed"]), "cloud_frame": cloud_frame, "augmentation": augment.to_dict(),
               "resumed_from_step": start if resume_from is not None else None}
    (out / "train_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def _lerobot_training_state():
    """LeRobot's ``save_training_state`` / ``load_training_state`` (``lerobot.common`` from 0.6 on)."""
    try:
        from lerobot.common.train_utils import load_training_state, save_training_state
    except ImportError:  # lerobot 0.5
        from lerobot.utils.train_utils import load_training_state, save_training_state
    return save_training_state, load_training_state


def save_checkpoint(out: Path, step: int, policy, pre, post, journal: dict, root: Path, repo_id: str,
                    keep_last: bool = True) -> Path:
    """``OUT/checkpoints/<step>/pretrained_model`` in LeRobot's layout, plus ``vividex.json``."""
    d = out / "checkpoints" / f"{step:06d}" / "pretrained_model"
    d.mkdir(parents=True, exist_ok=True)
    policy.save_pretrained(d)
    pre.save_pretrained(d)
    post.save_pretrained(d)
    # The env each source's actions act in: without the object servo for a fold_servo dataset.
    sources = [{**s, "env_kwargs": s.get("student_env_kwargs", s["env_kwargs"])} for s in journal.get("sources", [])]
    side = {"format": "vividex-visual-policy/1", "dataset_root": str(root), "repo_id": repo_id,
            "env_kwargs": sources[0]["env_kwargs"] if sources else {},
            "sources": [{"policy": s["policy"], "object": s.get("object"), "env_kwargs": s["env_kwargs"]} for s in sources],
            "step": step}
    (d / "vividex.json").write_text(json.dumps(side, indent=2, default=str) + "\n")
    if keep_last:
        _point_last(out, step)
    return d


def _point_last(out: Path, step: int) -> None:
    """``OUT/checkpoints/last`` -> ``<step>``, moved only once the checkpoint is complete."""
    last = out / "checkpoints" / "last"
    if last.is_symlink() or last.exists():
        last.unlink()
    last.symlink_to(f"{step:06d}")


def run_lerobot_train(args: Sequence[str]) -> int:
    """``lerobot-train ARGS`` in this process, with the vividex policy types registered."""
    import vividex_envs.lerobot.policies  # noqa: F401
    from lerobot.scripts import lerobot_train

    old = sys.argv
    sys.argv = ["lerobot-train", *args]
    try:
        lerobot_train.main()
    finally:
        sys.argv = old
    return 0
