"""Evaluate a LeRobot policy checkpoint (``vividex train-visual`` or ``lerobot-train`` output) in the env.

The policy runs in the env it was trained for (``vividex.json`` beside the checkpoint: the env
kwargs of the collected dataset, with its ``point_cloud`` settings, in ``obs_mode="pointcloud"``:
agent_pos and the cloud, no privileged state), at
``mode="test"`` and stage 2 by default, and is reset at every episode start, so diffusion action
chunks are respected (``select_action`` pops one action of the current ``n_action_steps`` chunk per
step and plans again when it is empty). The metrics and output files are those of
``vividex_envs.rl.evaluate`` (SR10 / SR5 / SR3, E_o, E_h, SR_o, SR_h).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["evaluate_lerobot", "evaluate_lerobot_suite", "is_lerobot_checkpoint", "load_lerobot_policy",
           "resolve_checkpoint", "suite_cases", "suite_markdown"]


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """The ``pretrained_model`` folder of a checkpoint, a checkpoint step, or a training run."""
    p = Path(path).expanduser()
    for cand in (p, p / "pretrained_model", p / "checkpoints" / "last" / "pretrained_model"):
        if (cand / "config.json").is_file() and (cand / "model.safetensors").is_file():
            return cand
    raise FileNotFoundError(
        f"{str(p)!r} is not a LeRobot checkpoint (no config.json + model.safetensors in it, its "
        f"pretrained_model/ or checkpoints/last/pretrained_model/)")


def is_lerobot_checkpoint(path: str | os.PathLike) -> bool:
    try:
        resolve_checkpoint(path)
        return True
    except FileNotFoundError:
        return False


def load_lerobot_policy(path: str | os.PathLike, device: str = "cpu"):
    """(policy, preprocessor, postprocessor, sidecar dict) of a checkpoint."""
    import vividex_envs.lerobot.policies  # noqa: F401  (registers the policy types)
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    d = resolve_checkpoint(path)
    cfg = PreTrainedConfig.from_pretrained(d)
    cfg.device = device
    policy = get_policy_class(cfg.type).from_pretrained(d, config=cfg)
    policy.eval()
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(d))
    return policy, pre, post, load_lerobot_policy_sidecar(d)


class _PolicyActor:
    """``(obs, env) -> action`` for ``run_episodes``; resets the policy's queues on env reset."""

    def __init__(self, policy, pre, post):
        import torch

        from vividex_envs.lerobot.dataset import CLOUD_KEY, STATE_KEY, proprioception

        self.torch, self.policy, self.pre, self.post = torch, policy, pre, post
        self.keys = set(policy.config.input_features)
        self.state_key, self.cloud_key, self.proprio = STATE_KEY, CLOUD_KEY, proprioception

    def reset(self):
        self.policy.reset()

    def __call__(self, obs, _env) -> np.ndarray:
        t = self.torch
        batch = {self.state_key: t.from_numpy(self.proprio(obs))}
        if self.cloud_key in self.keys:
            if not isinstance(obs, dict) or "point_cloud" not in obs:
                raise ValueError("the policy needs point clouds: evaluate it in a point-cloud obs_mode")
            batch[self.cloud_key] = t.from_numpy(np.asarray(obs["point_cloud"], dtype=np.float32))[None]
        with t.inference_mode():
            a = self.post(self.policy.select_action(self.pre(batch)))
        return a.reshape(-1).numpy()


def evaluate_lerobot(
    checkpoint: str | os.PathLike,
    episodes: int = 100,
    seed: int = 0,
    data_dir: str | os.PathLike | None = None,
    env_kwargs: dict[str, Any] | None = None,
    mode: str = "test",
    stage: int = 2,
    *,
    trajectory: str | os.PathLike | None = None,
    object: str | None = None,
    out: str | os.PathLike | None = None,
    device: str = "cpu",
    loaded: tuple | None = None,
    env_overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate a LeRobot checkpoint; the result has the layout of ``rl.evaluate.evaluate``.

    ``loaded``: ``load_lerobot_policy(checkpoint)``'s result, when the caller already has it.
    ``env_overrides``: gym.make keyword arguments merged over the env kwargs chosen (the
    checkpoint's, or ``env_kwargs``), e.g. ``{"object_servo": None}`` (``vividex evaluate --override``)."""
    import gymnasium as gym

    import vividex_envs  # noqa: F401
    from vividex_envs.paths import resolve_data_dir
    from vividex_envs.rl.evaluate import _strip, run_episodes, summarize, write_outputs

    if int(episodes) <= 0:
        raise ValueError(f"episodes must be positive, got {episodes!r}")
    d = resolve_checkpoint(checkpoint)
    policy, pre, post, side = loaded if loaded is not None else load_lerobot_policy(d, device)
    kw = _strip(side.get("env_kwargs", {}) if env_kwargs is None else env_kwargs)
    kw.update(_strip(env_overrides or {}))
    if trajectory is not None:
        kw["trajectory"] = os.fspath(trajectory)
        if object is None:
            kw.pop("object", None)
    if object is not None:
        kw["object"] = object
    if kw.get("obs_mode") == "state+pointcloud":
        kw["obs_mode"] = "pointcloud"  # the visual policy never sees the privileged state
    data = resolve_data_dir(data_dir)
    if data is None:
        for s in side.get("sources", []):
            from vividex_envs.rl.evaluate import load_policy_metadata

            if s["policy"] != "reference" and Path(s["policy"]).exists():
                trained = load_policy_metadata(s["policy"]).get("data_dir")
                if trained and Path(trained).is_dir():
                    data = Path(trained)
                    print(f"vividex evaluate: note: data_dir not given: using {trained!r}", file=sys.stderr)
                    break
    import torch

    torch.set_num_threads(1)  # one observation at a time: more threads only add synchronisation
    torch.manual_seed(int(seed))  # diffusion sampling noise: same seed, same actions
    actor = _PolicyActor(policy, pre, post)

    class _ResetPolicy(gym.Wrapper):
        def reset(self, **k):
            actor.reset()
            return self.env.reset(**k)

    env = _ResetPolicy(gym.make("ViViDex-Relocate-v0", **kw, data_dir=data, mode=mode, stage=stage))
    try:
        t0 = time.perf_counter()
        rows = run_episodes(env, actor, [int(seed) + k for k in range(int(episodes))])
        dt = time.perf_counter() - t0
        object_id, ref_source = env.unwrapped.object_id, env.unwrapped.reference_source
    finally:
        env.close()
    steps = sum(r["length"] for r in rows)
    result = {
        "policy": str(d), "policy_type": policy.config.type, "mean": summarize(rows), "episodes": rows,
        "env_kwargs": kw, "metadata_source": str(d / "vividex.json") if side else None,
        "data_dir": None if data is None else str(data), "object": object_id, "reference": ref_source,
        "mode": mode, "stage": stage, "deterministic": True, "seed": int(seed), "notes": [],
        "timing": {"seconds": dt, "env_steps": steps, "env_steps_per_s": steps / dt if dt > 0 else math.nan},
    }
    if out is not None:
        result["written"] = [str(p) for p in write_outputs(result, out)]
    return result


def suite_cases(checkpoint: str | os.PathLike, *, sources: bool = False,
                trajectories: list[str] | None = None,
                env_kwargs: dict[str, Any] | None = None) -> list[tuple[str, dict[str, Any]]]:
    """``(label, env kwargs)`` per evaluation of a multi-sequence (unified) policy.

    ``sources``: one case per source policy of the checkpoint's dataset, in the env kwargs that
    source was collected with (its sequence, reference options and point-cloud settings).
    ``trajectories``: one case per sequence, in ``env_kwargs`` (default: the first source's) with
    the trajectory replaced and the object taken from it (e.g. the paper's unseen objects).
    """
    side = load_lerobot_policy_sidecar(checkpoint)
    srcs = side.get("sources", [])
    cases: list[tuple[str, dict[str, Any]]] = []
    if sources:
        if not srcs:
            raise ValueError(f"{str(checkpoint)!r}: its vividex.json lists no sources to evaluate on")
        for s in srcs:
            kw = dict(s["env_kwargs"])
            cases.append((Path(str(kw.get("trajectory") or s.get("object") or s["policy"])).stem, kw))
    base = dict(env_kwargs if env_kwargs is not None else (srcs[0]["env_kwargs"] if srcs else side.get("env_kwargs", {})))
    for t in trajectories or []:
        kw = {**base, "trajectory": os.fspath(t)}
        kw.pop("object", None)
        cases.append((Path(os.fspath(t)).stem, kw))
    if not cases:
        raise ValueError("nothing to evaluate: give sources=True or trajectories")
    return cases


def load_lerobot_policy_sidecar(checkpoint: str | os.PathLike) -> dict[str, Any]:
    """The checkpoint's ``vividex.json`` (``{}`` when it has none)."""
    d = resolve_checkpoint(checkpoint)
    f = d / "vividex.json"
    return json.loads(f.read_text()) if f.is_file() else {}


def evaluate_lerobot_suite(
    checkpoint: str | os.PathLike,
    cases: list[tuple[str, dict[str, Any]]],
    episodes: int = 100,
    seed: int = 0,
    data_dir: str | os.PathLike | None = None,
    mode: str = "test",
    stage: int = 2,
    *,
    out: str | os.PathLike | None = None,
    device: str = "cpu",
    env_overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """``evaluate_lerobot`` on each ``(label, env kwargs)`` case (``suite_cases``), ``episodes`` each,
    with ``env_overrides`` merged over every case's kwargs.

    With ``out``: ``OUT/<label>.{md,csv,json}`` per case and ``OUT/summary.{md,json}``, a table with
    one row per case (object, SR10, SR5, SR3, E_o, E_h) and the mean over the cases.
    """
    from vividex_envs.rl.evaluate import _strip

    rows = []
    t0 = time.perf_counter()
    loaded = load_lerobot_policy(checkpoint, device)  # once: each case resets the policy itself
    for label, kw in cases:
        r = evaluate_lerobot(checkpoint, episodes=episodes, seed=seed, data_dir=data_dir, env_kwargs=_strip(kw),
                             mode=mode, stage=stage, out=None if out is None else Path(out) / label, device=device,
                             loaded=loaded, env_overrides=env_overrides)
        m = r["mean"]
        rows.append({"case": label, "object": r["object"], **{k: m.get(k) for k in _SUITE_COLS}})
        print(f"vividex evaluate: {label}: SR10 {m.get('SR10'):.2f} SR3 {m.get('SR3'):.2f}", file=sys.stderr)
    mean = {k: float(np.mean([row[k] for row in rows])) for k in _SUITE_COLS}
    summary = {"policy": str(resolve_checkpoint(checkpoint)), "episodes_per_case": int(episodes), "seed": int(seed),
               "mode": mode, "stage": stage, "cases": rows, "mean": mean, "seconds": time.perf_counter() - t0}
    if out is not None:
        o = Path(out)
        o.mkdir(parents=True, exist_ok=True)
        (o / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
        (o / "summary.md").write_text(suite_markdown(summary))
        summary["written"] = [str(o / "summary.md"), str(o / "summary.json")]
    return summary


_SUITE_COLS = ("SR10", "SR5", "SR3", "E_o", "E_h")


def suite_markdown(summary: dict[str, Any]) -> str:
    def fmt(k, v):
        return f"{100 * v:.2f} cm" if k in ("E_o", "E_h") else f"{v:.2f}"

    head = "| case | object | " + " | ".join(_SUITE_COLS) + " |\n|---|---|" + "---|" * len(_SUITE_COLS) + "\n"
    body = "".join(f"| {r['case']} | {r['object']} | " + " | ".join(fmt(k, r[k]) for k in _SUITE_COLS) + " |\n"
                   for r in summary["cases"])
    mean = f"| **mean of {len(summary['cases'])}** | | " + " | ".join(fmt(k, summary["mean"][k]) for k in _SUITE_COLS) + " |\n"
    return (head + body + mean + f"\n{summary['episodes_per_case']} episodes per case, seeds {summary['seed']}.., "
            f"mode {summary['mode']}, stage {summary['stage']}; policy {summary['policy']}.\n")
